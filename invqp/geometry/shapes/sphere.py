"""A sphere: its core is its centre, a point."""

from __future__ import annotations

from dataclasses import dataclass

import coal
import numpy as np
from numpy.typing import NDArray

from invqp.geometry.features import ORIGIN, POINT, TOLERANCE, Features, LocalFeature, MeshPlanes
from invqp.geometry.shapes.base import MjcfGeom, Placement, Shape
from invqp.geometry.values import positive

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Sphere(Shape):
    """Sphere of radius [m] centred at the frame origin."""

    radius: float
    kind = "sphere"
    point_core = True
    feature_switches = False

    def __post_init__(self) -> None:
        positive(self.radius, "radius")

    @property
    def swept_radius(self) -> float:
        return self.radius

    def to_coal(self) -> coal.CollisionGeometry:
        return coal.Sphere(self.radius)

    def mjcf_geom(self, bounding_box: bool = False) -> MjcfGeom:
        return MjcfGeom("sphere", [self.radius, 0.0, 0.0])

    def _fill_features(self, f: Features, at: Placement) -> None:
        center = at.center
        f.ref[:] = center
        f.radius[:] = self.radius

    def classify(
        self,
        x: Array,
        planes: MeshPlanes | None = None,
        outside: Array | None = None,
        tol: float = TOLERANCE,
        triangle: int = -1,
    ) -> LocalFeature:
        return LocalFeature(POINT, ORIGIN, ORIGIN, self.radius)
