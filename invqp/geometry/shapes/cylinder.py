"""A cylinder: its side (the axis, with the radius), two caps (planes) and two rims
(circles)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import coal
import numpy as np
from numpy.typing import NDArray

from invqp.geometry.features import (
    CIRCLE,
    LINE,
    ORIGIN,
    PLANE,
    Z_AXIS,
    Features,
    LocalFeature,
    set_line,
    set_plane,
)
from invqp.geometry.shapes.base import AxialShape, MjcfGeom, Placement, abs_rate

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Cylinder(AxialShape):
    """Cylinder of `radius` [m] and `length` [m] along z, centred."""

    kind = "cylinder"

    def to_coal(self) -> coal.CollisionGeometry:
        return coal.Cylinder(self.radius, self.length)

    def mjcf_geom(self, bounding_box: bool = False) -> MjcfGeom:
        return MjcfGeom("cylinder", [self.radius, self.length / 2, 0.0])

    def _fill_features(self, f: Features, at: Placement) -> None:
        local, R, center = at.local, at.rotation, at.center
        half = 0.5 * self.length
        rho = np.hypot(local[:, 0], local[:, 1])
        z = local[:, 2]
        in_z = np.abs(z) <= half
        in_r = rho <= self.radius
        cap_nearer = (half - np.abs(z)) < (self.radius - rho)
        side = (in_z & ~in_r) | (in_z & in_r & ~cap_nearer)
        cap = (~in_z & in_r) | (in_z & in_r & cap_nearer)
        rim = ~in_z & ~in_r
        sign = np.where(z >= 0, 1.0, -1.0)
        f.ref[side] = center
        f.radius[side] = self.radius
        set_line(f, side, R[:, 2])
        f.ref[cap] = center + (sign[cap] * half)[:, None] * R[:, 2]
        set_plane(f, cap, sign[cap, None] * R[:, 2])
        if rim.any():
            radial = local[rim, :2] / rho[rim, None] * self.radius
            pts = np.column_stack((radial, sign[rim] * half))
            f.ref[rim] = center + pts @ R.T
            f.circle[rim] = True
            f.circle_center[rim] = center + (sign[rim] * half)[:, None] * R[:, 2]
            f.normal[rim] = R[:, 2]
            f.circle_radius[rim] = self.radius

    def _classify_at(self, px: float, py: float, pz: float, tol: float) -> LocalFeature:
        half, R = 0.5 * self.length, self.radius
        rho = math.hypot(px, py)
        side = rho >= R - tol
        cap = abs(pz) >= half - tol
        if not side and not cap:  # inside: the nearer of side and caps
            side, cap = (R - rho) < (half - abs(pz)), (R - rho) >= (half - abs(pz))
        zc = np.array([0.0, 0.0, math.copysign(half, pz)])
        if side and cap:
            return LocalFeature(CIRCLE, zc, Z_AXIS, 0.0, R)
        if side:
            return LocalFeature(LINE, ORIGIN, Z_AXIS, R)
        return LocalFeature(PLANE, zc, np.array([0.0, 0.0, math.copysign(1.0, pz)]))

    def voronoi(self, y: list[float]) -> tuple[float, float, float] | None:
        yx, yy, yz = y
        half, R = 0.5 * self.length, self.radius
        rho = math.hypot(yx, yy)
        if rho <= R and abs(yz) <= half:
            return None
        f = min(1.0, R / rho) if rho > 0.0 else 1.0
        return (yx * f, yy * f, min(max(yz, -half), half))

    def region_boundaries(
        self, kinds: NDArray[np.int_], y: Array, dy: Array, band: float
    ) -> list[tuple[Array, Array]] | None:
        """Side: δ = ||z| − L/2|; rim: that and |ρ − R|."""
        deltas = [self.end_boundary(y, dy)]
        rho = np.hypot(y[:, 0], y[:, 1])
        safe = np.maximum(rho, 1e-12)
        rate = (y[:, 0] * dy[:, 0] + y[:, 1] * dy[:, 1]) / safe
        dr, rdr = abs_rate(rho - self.radius, rate)
        rim = kinds == CIRCLE
        # the side's region ends only at the rim: |ρ − R| counts on the rim alone
        deltas.append((np.where(rim, dr, band), np.where(rim, rdr, 0.0)))
        return deltas
