"""The `Shape` interface: a convex shape (or a triangle mesh) in its own frame, which knows
its Coal geometry, its MJCF geom, and its features (docs/geometry.md).

Every shape has a *core* and a radius: the distance between a robot body and an obstacle
is the distance between their cores minus both radii (swept-sphere convention, exact for
spheres and capsules).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import NamedTuple

import coal
import numpy as np
from numpy.typing import NDArray

from invqp.geometry.features import (
    TOLERANCE,
    Features,
    LocalFeature,
    MeshPlanes,
    empty_features,
)
from invqp.geometry.values import positive

Array = NDArray[np.float64]


class MjcfGeom(NamedTuple):
    """The MJCF (MuJoCo) form of a shape, free of MuJoCo (only invqp/sim/ imports it).

    Attributes:
        type: the geom type: "sphere", "capsule", "cylinder", "box" or "mesh".
        size: MuJoCo's size of that type [m] (radii, half-lengths).
        pos: (3,) the geom's position in the shape frame [m].
        normal: (3,) the direction the geom's z axis is turned onto (None: not turned).
        vertices: (k, 3) the mesh's vertices [m] ("mesh" only).
    """

    type: str
    size: list[float]
    pos: list[float] | None = None
    normal: Array | None = None
    vertices: Array | None = None


class Placement(NamedTuple):
    """Points and the shape's pose, as its `closest_features` reads them.

    Attributes:
        rotation: (3, 3) the shape frame's orientation; center: (3,) its origin [m].
        x: (k, 3) the points in the world [m]; local: (k, 3) Rᵀ(x − center), in the shape
            frame [m].
        geometry, planes: the shape's Coal geometry and hull planes (meshes; None: built).
    """

    rotation: Array
    center: Array
    x: Array
    local: Array
    geometry: coal.CollisionGeometry | None
    planes: MeshPlanes | None


def abs_rate(x: Array, rate: Array) -> tuple[Array, Array]:
    """|x| and its rate."""
    return np.abs(x), np.where(x >= 0.0, 1.0, -1.0) * rate


class Shape(ABC):
    """A convex shape in its own frame (z is the axis of capsules and cylinders).

    Class attributes (what the distance code asks of a shape):
        kind: its name in scene files.
        point_core: its core is one point (a ball): the point path applies.
        swept_radius: the radius around its core [m] (spheres and capsules, else 0).
        feature_switches: the nearest feature to a point can change (docs/geometry.md).
        bounded: it can be a robot body (a half-space cannot).
        coal_triangles: Coal holds it as a BVH of triangles (its nearest triangle is
            reported in the DistanceResult's b1 / b2).
    """

    kind: str = ""
    point_core: bool = False
    feature_switches: bool = True
    bounded: bool = True
    coal_triangles: bool = False

    @property
    def swept_radius(self) -> float:
        return 0.0

    @abstractmethod
    def to_coal(self) -> coal.CollisionGeometry:
        """The Coal geometry of the full shape."""

    @abstractmethod
    def mjcf_geom(self, bounding_box: bool = False) -> MjcfGeom | None:
        """Its MJCF geom (None: it has none); with `bounding_box`, a mesh is given as its
        bounding box (the renderer draws that)."""

    def hull_planes(self) -> MeshPlanes | None:
        """The face planes of its convex hull (convex meshes only, else None)."""
        return None

    # -- features ------------------------------------------------------------------------
    def closest_features(
        self,
        rotation: Array,
        center: Array,
        x: Array,
        geometry: coal.CollisionGeometry | None = None,
        planes: MeshPlanes | None = None,
    ) -> Features:
        """Closest features of this shape, placed at (rotation, center), to the points x
        (k, 3) [m] (`invqp.geometry.features.Features`). `geometry`, `planes`: its Coal
        geometry and hull planes (meshes only; built here when None)."""
        f = empty_features(x.shape[0])
        local = (x - center) @ rotation  # Rᵀ(x − c), row-wise
        self._fill_features(f, Placement(rotation, center, x, local, geometry, planes))
        return f

    @abstractmethod
    def _fill_features(self, f: Features, at: Placement) -> None:
        """Fill `f` for the points `at.x` (world) of the shape placed at `at`."""

    def classify(
        self,
        x: Array,
        planes: MeshPlanes | None = None,
        outside: Array | None = None,
        tol: float = TOLERANCE,
        triangle: int = -1,
    ) -> LocalFeature:
        """The feature whose surface holds x (3,) [m] (shape frame).

        `outside`: a point (3,) [m] whose closest point on the shape is x (e.g. the other
        shape's closest point); when given and outside the shape, boxes, capsules and
        cylinders are classified by its Voronoi region, exactly (a witness point on a curved
        surface is only as accurate as GJK's tolerance). `planes`: the hull planes of a
        convex mesh; `triangle`: the nearest triangle of a triangle mesh (Coal's b1 / b2)."""
        # boxes, capsules, cylinders: plain floats (this runs once per pair and cycle)
        px, py, pz = x.tolist()
        if outside is not None:
            region = self.voronoi(outside.tolist())
            if region is not None:
                px, py, pz = region
        return self._classify_at(px, py, pz, tol)

    def _classify_at(self, px: float, py: float, pz: float, tol: float) -> LocalFeature:
        """The feature holding the surface point (px, py, pz) [m] (boxes, capsules and
        cylinders; the other shapes override `classify`)."""
        raise TypeError(f"unsupported shape {type(self).__name__}")  # pragma: no cover

    def voronoi(self, y: list[float]) -> tuple[float, float, float] | None:
        """The closest point of the shape to y [m] (shape frame), None if y is inside
        (boxes, capsules and cylinders; None for the other shapes)."""
        return None

    def region_boundaries(
        self, kinds: NDArray[np.int_], y: Array, dy: Array, band: float
    ) -> list[tuple[Array, Array]] | None:
        """The distances δᵢ [m] of the points y (k, 3) (shape frame, velocities dy [m/s])
        to the boundaries of their features' regions, with their rates, for the switch band
        (`invqp.constraints.pairs.switch_band`); [] where the curvature term is always
        kept, None where it is always left out (meshes)."""
        return []


@dataclass(frozen=True)
class AxialShape(Shape):
    """A shape of `radius` [m] and `length` [m] along its z axis, centred (capsules and
    cylinders)."""

    radius: float
    length: float

    def __post_init__(self) -> None:
        positive(self.radius, "radius")
        positive(self.length, "length")

    def end_boundary(self, y: Array, dy: Array) -> tuple[Array, Array]:
        """δ = ||z| − L/2| of the points y (k, 3) [m] and its rate (velocities dy [m/s])."""
        a, ra = abs_rate(y[:, 2], dy[:, 2])
        return abs_rate(a - 0.5 * self.length, ra)
