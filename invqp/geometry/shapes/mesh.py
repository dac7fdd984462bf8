"""Meshes: a convex mesh (faces, edges and vertices of its hull) and a triangle mesh,
convex or not (the nearest triangle's face, edge or vertex)."""

from __future__ import annotations

from abc import abstractmethod
from dataclasses import dataclass, field
from pathlib import Path

import coal
import numpy as np
from numpy.typing import NDArray

from invqp.exceptions import InvalidInput
from invqp.geometry.features import (
    TOLERANCE,
    Features,
    LocalFeature,
    MeshPlanes,
    nearest_on_mesh,
    set_feature,
    triangle_feature,
)
from invqp.geometry.shapes.base import MjcfGeom, Placement, Shape
from invqp.geometry.values import numeric_array

Array = NDArray[np.float64]


class MeshShape(Shape):
    """What convex and triangle meshes share: Coal finds the nearest point of the mesh to
    each point, and the feature holding it is the mesh's (`_nearest_feature`); the
    curvature term is always left out near their feature switches (κ = 0)."""

    def _fill_features(self, f: Features, at: Placement) -> None:
        local, R, center, x = at.local, at.rotation, at.center, at.x
        geometry, planes = at.geometry, at.planes
        geom = self.to_coal() if geometry is None else geometry
        hull = self.hull_planes() if planes is None else planes
        for i, local_w, triangle in nearest_on_mesh(geom, R, center, x):
            set_feature(f, i, R, center, self._nearest_feature(local_w, triangle, local[i], hull))

    @abstractmethod
    def _nearest_feature(
        self, x: Array, triangle: int, toward: Array, planes: MeshPlanes | None
    ) -> LocalFeature:
        """The feature holding the mesh point x (3,) [m] nearest the point `toward`, both in
        the shape frame (`triangle`: Coal's nearest triangle; `planes`: the hull planes)."""

    def region_boundaries(
        self, kinds: NDArray[np.int_], y: Array, dy: Array, band: float
    ) -> list[tuple[Array, Array]] | None:
        """Meshes: κ = 0 everywhere (the curvature term is always left out)."""
        return None


@dataclass(frozen=True)
class ConvexMesh(MeshShape):
    """Convex hull of `vertices` (k, 3) [m] in the shape frame (e.g. read from an STL)."""

    vertices: Array = field(repr=False)
    kind = "mesh"

    def __post_init__(self) -> None:
        v = numeric_array(self.vertices, "vertices", "at least 4 finite 3-D points")
        if v.ndim != 2 or v.shape[1] != 3 or v.shape[0] < 4 or not np.isfinite(v).all():
            raise InvalidInput("vertices", v.shape, "at least 4 finite 3-D points")

    @classmethod
    def from_file(cls, path: str | Path, scale: float = 1.0) -> ConvexMesh:
        """Vertices of a mesh file (STL, OBJ, … through Coal's assimp loader) [m]."""
        p = Path(path)
        if not p.is_file():
            raise InvalidInput("file", str(p), "an existing mesh file")
        loader = coal.MeshLoader()
        bvh = loader.load(str(p), np.full(3, float(scale)))
        return cls(np.array(bvh.vertices()))

    def to_coal(self) -> coal.CollisionGeometry:
        bvh = coal.BVHModelOBBRSS()
        verts = np.asarray(self.vertices, dtype=float)
        bvh.beginModel(0, len(verts))
        bvh.addVertices(verts)
        bvh.endModel()
        bvh.buildConvexHull(True, "Qt")
        return bvh.convex

    def mjcf_geom(self, bounding_box: bool = False) -> MjcfGeom | None:
        v = np.asarray(self.vertices, dtype=float)
        if bounding_box:
            lo, hi = v.min(axis=0), v.max(axis=0)
            return MjcfGeom("box", (0.5 * (hi - lo)).tolist(), (0.5 * (lo + hi)).tolist())
        return MjcfGeom("mesh", [], vertices=v)

    def hull_planes(self) -> MeshPlanes:
        return MeshPlanes(self)

    def _nearest_feature(
        self, x: Array, triangle: int, toward: Array, planes: MeshPlanes | None
    ) -> LocalFeature:
        assert planes is not None, "convex meshes need their hull planes"
        return planes.classify(x)

    def classify(
        self,
        x: Array,
        planes: MeshPlanes | None = None,
        outside: Array | None = None,
        tol: float = TOLERANCE,
        triangle: int = -1,
    ) -> LocalFeature:
        assert planes is not None, "convex meshes need their hull planes"
        return planes.classify(x, tol)


@dataclass(frozen=True)
class Mesh(MeshShape):
    """Triangle mesh, convex or not (e.g. a shelf read from an STL or OBJ file).

    Args:
        vertices: (k, 3) [m] in the shape frame.
        triangles: (m, 3) vertex indices of each triangle.

    Distances go through Coal's BVH; the nearest triangle's face, edge or vertex is the
    feature (docs/geometry.md). Where another triangle becomes the nearest, d is
    continuous but its derivatives may jump (non-convex: the witness point can jump).
    """

    vertices: Array = field(repr=False)
    triangles: Array = field(repr=False)
    kind = "trimesh"
    coal_triangles = True

    def __post_init__(self) -> None:
        v = numeric_array(self.vertices, "vertices", "at least 3 finite 3-D points")
        t = np.asarray(self.triangles)
        if v.ndim != 2 or v.shape[1] != 3 or v.shape[0] < 3 or not np.isfinite(v).all():
            raise InvalidInput("vertices", v.shape, "at least 3 finite 3-D points")
        if t.ndim != 2 or t.shape[1] != 3 or t.shape[0] < 1:
            raise InvalidInput("triangles", t.shape, "(m, 3) vertex indices, m >= 1")
        if not np.issubdtype(t.dtype, np.integer) or t.min() < 0 or t.max() >= len(v):
            raise InvalidInput("triangles", "indices", f"integers in 0..{len(v) - 1}")

    @classmethod
    def from_file(cls, path: str | Path, scale: float = 1.0) -> Mesh:
        """Triangles of a mesh file (STL, OBJ, … through Coal's assimp loader) [m]."""
        p = Path(path)
        if not p.is_file():
            raise InvalidInput("file", str(p), "an existing mesh file")
        bvh = coal.MeshLoader().load(str(p), np.full(3, float(scale)))
        tris = [bvh.tri_indices(i) for i in range(bvh.num_tris)]
        triangles = np.array([[t[0], t[1], t[2]] for t in tris], dtype=int)
        return cls(np.array(bvh.vertices()), triangles)

    def to_coal(self) -> coal.CollisionGeometry:
        bvh = coal.BVHModelOBBRSS()
        verts = np.asarray(self.vertices, dtype=float)
        tris = np.asarray(self.triangles, dtype=int)
        bvh.beginModel(len(tris), len(verts))
        bvh.addVertices(verts)
        bvh.addTriangles(tris)
        bvh.endModel()
        return bvh

    def mjcf_geom(self, bounding_box: bool = False) -> MjcfGeom | None:
        """None: a triangle mesh has no MJCF form here (the MuJoCo plant refuses it)."""
        return None

    def _nearest_feature(
        self, x: Array, triangle: int, toward: Array, planes: MeshPlanes | None
    ) -> LocalFeature:
        return triangle_feature(self, triangle, x, toward)

    def classify(
        self,
        x: Array,
        planes: MeshPlanes | None = None,
        outside: Array | None = None,
        tol: float = TOLERANCE,
        triangle: int = -1,
    ) -> LocalFeature:
        return triangle_feature(self, triangle, x, outside, tol)
