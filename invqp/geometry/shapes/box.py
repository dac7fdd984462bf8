"""A box: faces (planes), edges (lines) and vertices (points)."""

from __future__ import annotations

from dataclasses import dataclass

import coal
import numpy as np
from numpy.typing import NDArray

from invqp.geometry.features import (
    LINE,
    ORIGIN,
    PLANE,
    POINT,
    Features,
    LocalFeature,
    set_line,
    set_plane,
)
from invqp.geometry.shapes.base import MjcfGeom, Placement, Shape, abs_rate
from invqp.geometry.values import positive, vector3

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Box(Shape):
    """Box of full side lengths `size` [m], centred."""

    size: tuple[float, float, float]
    kind = "box"

    def __post_init__(self) -> None:
        for i, s in enumerate(vector3(self.size, "size")):
            positive(s, f"size[{i}]")

    def to_coal(self) -> coal.CollisionGeometry:
        return coal.Box(*map(float, self.size))

    @property
    def half(self) -> Array:
        return 0.5 * np.asarray(self.size, dtype=float)

    def mjcf_geom(self, bounding_box: bool = False) -> MjcfGeom:
        return MjcfGeom("box", list(map(float, self.half)))

    def _fill_features(self, f: Features, at: Placement) -> None:
        local, R, center = at.local, at.rotation, at.center
        h = self.half
        w = np.clip(local, -h, h)
        outside = np.abs(local) > h
        count = outside.sum(axis=1)
        inside = count == 0
        if inside.any():  # nearest face: push the witness to it
            depth = h - np.abs(local[inside])
            axis = depth.argmin(axis=1)
            rows = np.nonzero(inside)[0]
            sign = np.where(local[rows, axis] >= 0, 1.0, -1.0)
            w[rows, axis] = sign * h[axis]
            outside[rows, axis] = True
            count[rows] = 1
        f.ref[:] = center + w @ R.T
        for c, setter in ((1, set_plane), (2, set_line)):
            mask = count == c
            if not mask.any():
                continue
            # plane: the one clamped axis; line: the one free axis
            sel = outside[mask] if c == 1 else ~outside[mask]
            axis = sel.argmax(axis=1)
            direction = R[:, axis].T
            if c == 1:
                sign = np.where(local[mask, axis] >= 0, 1.0, -1.0)
                direction = direction * sign[:, None]
            setter(f, mask, direction)

    def _classify_at(self, px: float, py: float, pz: float, tol: float) -> LocalFeature:
        h = [0.5 * float(v) for v in self.size]
        p = (px, py, pz)
        on = [abs(p[i]) >= h[i] - tol for i in range(3)]
        if not any(on):  # inside (penetration): the nearest face
            depth = [h[i] - abs(p[i]) for i in range(3)]
            on[depth.index(min(depth))] = True
        sign = [1.0 if p[i] >= 0.0 else -1.0 for i in range(3)]
        snapped = np.array([sign[i] * h[i] if on[i] else 0.0 for i in range(3)])
        count = sum(on)
        if count == 1:
            normal = np.zeros(3)
            i = on.index(True)
            normal[i] = sign[i]
            return LocalFeature(PLANE, snapped, normal)
        if count == 2:
            a = np.zeros(3)
            a[on.index(False)] = 1.0
            return LocalFeature(LINE, snapped, a)
        return LocalFeature(POINT, snapped, ORIGIN)

    def voronoi(self, y: list[float]) -> tuple[float, float, float] | None:
        yx, yy, yz = y
        hx, hy, hz = (0.5 * float(v) for v in self.size)
        if abs(yx) <= hx and abs(yy) <= hy and abs(yz) <= hz:
            return None
        return (min(max(yx, -hx), hx), min(max(yy, -hy), hy), min(max(yz, -hz), hz))

    def region_boundaries(
        self, kinds: NDArray[np.int_], y: Array, dy: Array, band: float
    ) -> list[tuple[Array, Array]] | None:
        """Edge (free axis j) and vertex: δᵢ = ||yᵢ| − hᵢ| for every axis."""
        deltas = []
        for i in range(3):
            a, ra = abs_rate(y[:, i], dy[:, i])
            deltas.append(abs_rate(a - self.half[i], ra))
        return deltas
