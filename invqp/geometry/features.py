"""Features: the point, line, plane or circle of a shape that holds a closest point.

A closest point between two convex shapes lies, for a short while, on one feature of each
shape, and the distance is then the distance between those features as they move (a
capsule's core segment is a line while the point is inside it and an end point beyond, a
box has faces, edges and vertices, a cylinder a side (its axis, with the radius), two caps
and two rims, a convex mesh faces, edges and vertices). Each shape names that feature
(`Shape.classify`, one feature in the shape's frame: `LocalFeature`) and the closest
features of many points at once (`Shape.closest_features`, in the world: `Features`); the
caller moves them with the body or the obstacle.

Every feature has a *core* and a radius: the surface is the set of points at `radius` from
the core (radius 0 except for spheres, capsules and a cylinder's side).
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass
from typing import NamedTuple, Protocol

import coal
import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

_EYE = np.eye(3)

POINT, LINE, PLANE, CIRCLE = 0, 1, 2, 3
KIND_NAMES = ("point", "line", "plane", "circle")

#: a surface point within this distance [m] of a face boundary is on the boundary
TOLERANCE = 1e-6


@dataclass(frozen=True)
class LocalFeature:
    """A feature in its shape's frame.

    Attributes:
        kind: POINT, LINE, PLANE or CIRCLE.
        point: (3,) a point of the core: the point itself, a point of the line, of the
            plane, or the circle's centre [m].
        direction: (3,) unit line direction, outward plane normal or circle axis.
        radius: radius around the core [m] (sphere, capsule, cylinder side).
        circle_radius: the circle's radius [m] (circles only).
    """

    kind: int
    point: Array
    direction: Array
    radius: float = 0.0
    circle_radius: float = 0.0


Z_AXIS = np.array([0.0, 0.0, 1.0])  # shared, never written to
ORIGIN = np.zeros(3)  # shared, never written to


class HasVertices(Protocol):
    """A convex mesh (`invqp.geometry.ConvexMesh`): its vertices (k, 3) [m]."""

    @property
    def vertices(self) -> Array: ...


class HasTriangles(HasVertices, Protocol):
    """A triangle mesh (`invqp.geometry.Mesh`): vertices and (m, 3) triangle indices."""

    @property
    def triangles(self) -> Array: ...


class MeshPlanes:
    """Face planes {x : nᵢᵀx = bᵢ} (outward nᵢ) and vertices of a convex mesh's hull."""

    def __init__(self, mesh: HasVertices) -> None:
        # lazy: scipy.spatial takes ~0.3 s to import and only convex meshes need it
        from scipy.spatial import ConvexHull

        hull = ConvexHull(np.asarray(mesh.vertices, float))
        eq = hull.equations  # nᵀx + c ≤ 0 inside
        keys = np.round(eq, 9)
        _, first = np.unique(keys, axis=0, return_index=True)
        eq = eq[np.sort(first)]
        self.normals = eq[:, :3] / np.linalg.norm(eq[:, :3], axis=1)[:, None]
        self.offsets = -eq[:, 3] / np.linalg.norm(eq[:, :3], axis=1)
        self.vertices = np.asarray(mesh.vertices, float)[hull.vertices]

    def classify(self, x: Array, tol: float = TOLERANCE) -> LocalFeature:
        """Feature of the hull holding the surface point x (3,) [m]."""
        gap = self.normals @ x - self.offsets
        active = np.flatnonzero(np.abs(gap) < tol)
        if len(active) == 0:  # not on the surface (inside): the nearest face
            active = np.array([int(np.argmax(gap))])
        if len(active) == 1:
            n = self.normals[active[0]]
            return LocalFeature(PLANE, x - n * gap[active[0]], n)
        if len(active) == 2:
            # the edge: a = n₁ × n₂, and the point of its line nearest x, x − Aᵀλ with
            # (A Aᵀ) λ = A x − b (unit normals: A Aᵀ = [[1, c], [c, 1]], c = n₁ᵀn₂); plain
            # floats, since this runs once per pair and cycle
            i, j = active.tolist()
            n1, n2 = self.normals[i].tolist(), self.normals[j].tolist()
            a = _cross(n1, n2)
            norm = math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])
            c = n1[0] * n2[0] + n1[1] * n2[1] + n1[2] * n2[2]
            r1, r2 = float(gap[i]), float(gap[j])
            det = 1.0 - c * c
            l1, l2 = (r1 - c * r2) / det, (r2 - c * r1) / det
            xs = x.tolist()
            base = [xs[m] - l1 * n1[m] - l2 * n2[m] for m in range(3)]
            return LocalFeature(LINE, np.array(base), np.array(a) / norm)
        rel = self.vertices - x
        v = self.vertices[np.argmin(np.einsum("ij,ij->i", rel, rel))]
        return LocalFeature(POINT, v, ORIGIN)


def _cross(a: list[float], b: list[float]) -> list[float]:
    """a × b of two 3-vectors given as floats (np.cross costs ~20 µs a call)."""
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def triangle_feature(
    mesh: HasTriangles, triangle: int, x: Array, toward: Array | None, tol: float = TOLERANCE
) -> LocalFeature:
    """Feature of a mesh's `triangle` holding the point x (3,) [m] (shape frame): its
    plane where the direction to `toward` (the other closest point) is the triangle's
    normal (this covers edges shared by coplanar triangles), else the edge or vertex x
    lies on."""
    tri = np.asarray(mesh.triangles)[triangle]
    a, b, c = np.asarray(mesh.vertices, float)[tri]
    normal = np.cross(b - a, c - a)
    normal /= np.linalg.norm(normal)
    if toward is not None:
        gap = toward - x
        g = np.linalg.norm(gap)
        if g > 1e-12 and abs(normal @ gap) >= (1.0 - 1e-6) * g:
            return LocalFeature(PLANE, x, np.copysign(1.0, normal @ gap) * normal)
    # barycentric coordinates of x
    T = np.column_stack((b - a, c - a))
    uv = np.linalg.lstsq(T, x - a, rcond=None)[0]
    bary = np.array([1.0 - uv.sum(), uv[0], uv[1]])
    scale = max(np.linalg.norm(b - a), np.linalg.norm(c - a), 1e-12)
    zero = np.abs(bary) * scale < tol
    corners = (a, b, c)
    if zero.sum() >= 2:
        return LocalFeature(POINT, corners[int(np.argmax(bary))], ORIGIN)
    if zero.sum() == 1:
        i = int(np.argmax(zero))
        p, q = corners[(i + 1) % 3], corners[(i + 2) % 3]
        return LocalFeature(LINE, p, (q - p) / np.linalg.norm(q - p))
    sign = 1.0 if toward is None else np.copysign(1.0, normal @ (toward - x))
    return LocalFeature(PLANE, x, sign * normal)


def core_point(feature: LocalFeature, x: Array) -> Array:
    """The point of the feature's core nearest the local point x (3,) [m]."""
    f = feature
    if f.kind == POINT:
        return f.point
    if f.kind == LINE:
        return f.point + f.direction * (f.direction @ (x - f.point))
    if f.kind == PLANE:
        return x - f.direction * (f.direction @ (x - f.point))
    rel = x - f.point
    radial = rel - f.direction * (f.direction @ rel)
    nr = np.linalg.norm(radial)
    if nr < 1e-12:  # on the axis: any rim point is nearest
        radial = np.cross(f.direction, [1.0, 0.0, 0.0])
        if np.linalg.norm(radial) < 1e-6:
            radial = np.cross(f.direction, [0.0, 1.0, 0.0])
        nr = np.linalg.norm(radial)
    return f.point + radial / nr * f.circle_radius


class Features(NamedTuple):
    """Closest obstacle features of k points.

    Attributes:
        ref: (k, 3) a point of the feature [m] (moves with the obstacle).
        projector: (k, 3, 3) P (I for points, I − aaᵀ for lines, nnᵀ for planes).
        planar: (k,) True where the feature is a plane (signed distance nᵀ(x − ref)).
        normal: (k, 3) unit plane normals, pointing out of the obstacle (planes only).
        radius: (k,) radius of the obstacle around its feature [m].
        circle: (k,) True where the feature is a cylinder's rim: a circle of centre
            `circle_center` (k, 3) [m], axis `normal` and radius `circle_radius` (k,) [m].
    """

    ref: Array
    projector: Array
    planar: NDArray[np.bool_]
    normal: Array
    radius: Array
    circle: NDArray[np.bool_]
    circle_center: Array
    circle_radius: Array


def empty_features(k: int) -> Features:
    return Features(
        np.zeros((k, 3)),
        np.tile(_EYE, (k, 1, 1)),
        np.zeros(k, bool),
        np.zeros((k, 3)),
        np.zeros(k),
        np.zeros(k, bool),
        np.zeros((k, 3)),
        np.zeros(k),
    )


def set_line(f: Features, mask: NDArray[np.bool_], axis: Array) -> None:
    """Rows in mask become lines of direction axis (k, 3) or (3,)."""
    a = np.broadcast_to(axis, (int(mask.sum()), 3))
    f.projector[mask] = _EYE - a[:, :, None] * a[:, None, :]


def set_plane(f: Features, mask: NDArray[np.bool_], normal: Array) -> None:
    n = np.broadcast_to(normal, (int(mask.sum()), 3))
    f.projector[mask] = n[:, :, None] * n[:, None, :]
    f.planar[mask] = True
    f.normal[mask] = n


def nearest_on_mesh(
    geom: coal.CollisionGeometry, R: Array, center: Array, x: Array
) -> Iterator[tuple[int, Array, int]]:
    """For each point x[i]: (i, the nearest point of the mesh `geom` placed at (R, center),
    in the mesh's frame [m], the index of the nearest triangle), by one Coal query each."""
    tf_o = coal.Transform3s(R, center)
    probe = coal.Sphere(1e-9)
    req = coal.DistanceRequest()
    for i in range(len(x)):
        res = coal.DistanceResult()  # a fresh result: Coal prunes with a reused one
        coal.distance(geom, tf_o, probe, coal.Transform3s(_EYE, x[i]), req, res)
        yield i, R.T @ (np.asarray(res.getNearestPoint1()) - center), int(res.b1)


def set_feature(f: Features, i: int, R: Array, center: Array, feat: LocalFeature) -> None:
    """Row i of f from a feature given in the mesh's frame (point, line or plane)."""
    f.ref[i] = center + R @ feat.point
    row = np.arange(len(f.ref)) == i
    if feat.kind == PLANE:
        set_plane(f, row, R @ feat.direction)
    elif feat.kind == LINE:
        set_line(f, row, R @ feat.direction)
