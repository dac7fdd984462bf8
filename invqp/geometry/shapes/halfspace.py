"""A half-space: its feature is always its boundary plane."""

from __future__ import annotations

from dataclasses import dataclass

import coal
import numpy as np
from numpy.typing import NDArray

from invqp.exceptions import InvalidInput
from invqp.geometry.features import PLANE, TOLERANCE, Features, LocalFeature, MeshPlanes, set_plane
from invqp.geometry.shapes.base import MjcfGeom, Placement, Shape
from invqp.geometry.values import real, vector3

Array = NDArray[np.float64]

#: the MJCF form: a 4 m x 4 m x 0.5 m slab whose top face is the boundary (half sizes) [m]
SLAB_HALF = (2.0, 2.0, 0.25)


@dataclass(frozen=True)
class HalfSpace(Shape):
    """Half-space {x : n̂ᵀx ≤ offset} in the obstacle frame, n̂ = normal / ‖normal‖: the
    solid side; the normal points out of the solid, into free space; offset [m] along n̂."""

    normal: tuple[float, float, float]
    offset: float = 0.0
    kind = "halfspace"
    feature_switches = False
    bounded = False

    def __post_init__(self) -> None:
        nrm = float(np.linalg.norm(vector3(self.normal, "normal")))
        if nrm < 1e-12:
            raise InvalidInput("normal", self.normal, "a non-zero vector")
        real(self.offset, "offset")

    @property
    def unit_normal(self) -> Array:
        n = np.asarray(self.normal, dtype=float)
        return n / np.linalg.norm(n)

    def to_coal(self) -> coal.CollisionGeometry:
        return coal.Halfspace(self.unit_normal, float(self.offset))

    def mjcf_geom(self, bounding_box: bool = False) -> MjcfGeom:
        """{x : n·x <= offset}: a slab (`SLAB_HALF`) whose top face is the boundary."""
        n, half = self.unit_normal, np.array(SLAB_HALF)
        return MjcfGeom("box", half.tolist(), ((float(self.offset) - half[2]) * n).tolist(), n)

    def _fill_features(self, f: Features, at: Placement) -> None:
        R, center, x = at.rotation, at.center, at.x
        n = R @ self.unit_normal
        f.ref[:] = center + self.offset * n
        set_plane(f, np.ones(x.shape[0], bool), n)

    def classify(
        self,
        x: Array,
        planes: MeshPlanes | None = None,
        outside: Array | None = None,
        tol: float = TOLERANCE,
        triangle: int = -1,
    ) -> LocalFeature:
        n = self.unit_normal
        return LocalFeature(PLANE, self.offset * n, n)
