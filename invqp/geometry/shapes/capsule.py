"""A capsule: its core is a segment, a line inside and a point beyond either end."""

from __future__ import annotations

import math
from dataclasses import dataclass

import coal
import numpy as np
from numpy.typing import NDArray

from invqp.geometry.features import (
    LINE,
    ORIGIN,
    POINT,
    Z_AXIS,
    Features,
    LocalFeature,
    set_line,
)
from invqp.geometry.shapes.base import AxialShape, MjcfGeom, Placement

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Capsule(AxialShape):
    """Capsule: segment of `length` [m] along z, centred, swept by a sphere of `radius` [m]."""

    kind = "capsule"

    @property
    def swept_radius(self) -> float:
        return self.radius

    def to_coal(self) -> coal.CollisionGeometry:
        return coal.Capsule(self.radius, self.length)

    def mjcf_geom(self, bounding_box: bool = False) -> MjcfGeom:
        return MjcfGeom("capsule", [self.radius, self.length / 2, 0.0])

    def _fill_features(self, f: Features, at: Placement) -> None:
        local, R, center = at.local, at.rotation, at.center
        half = 0.5 * self.length
        z = np.clip(local[:, 2], -half, half)
        f.ref[:] = center + z[:, None] * R[:, 2]
        f.radius[:] = self.radius
        inner = np.abs(local[:, 2]) < half
        set_line(f, inner, R[:, 2])

    def _classify_at(self, px: float, py: float, pz: float, tol: float) -> LocalFeature:
        half = 0.5 * self.length
        if abs(pz) < half - tol:
            return LocalFeature(LINE, ORIGIN, Z_AXIS, self.radius)
        return LocalFeature(
            POINT, np.array([0.0, 0.0, math.copysign(half, pz)]), ORIGIN, self.radius
        )

    def voronoi(self, y: list[float]) -> tuple[float, float, float] | None:
        yx, yy, yz = y
        half = 0.5 * self.length
        cz = min(max(yz, -half), half)
        gap = math.sqrt(yx * yx + yy * yy + (yz - cz) ** 2)
        if gap <= self.radius:
            return None
        f = self.radius / gap
        return (yx * f, yy * f, cz + (yz - cz) * f)

    def region_boundaries(
        self, kinds: NDArray[np.int_], y: Array, dy: Array, band: float
    ) -> list[tuple[Array, Array]] | None:
        """Core and end: δ = ||z| − L/2|."""
        return [self.end_boundary(y, dy)]
