"""The feature of a shape that holds a closest point: point, line, plane or circle.

A closest point between two convex shapes lies, for a short while, on one feature of each
shape, and the distance is then the distance between those features as they move (a
capsule's core segment is a line while the point is inside it and an end point beyond, a
box has faces, edges and vertices, a cylinder a side (its axis, with the radius), two caps
and two rims, a convex mesh faces, edges and vertices). `classify` names that feature from
a point on the shape's surface, in the shape's own frame; the caller moves it with the
body or the obstacle.

Every feature has a *core* and a radius: the surface is the set of points at `radius` from
the core (radius 0 except for spheres, capsules and a cylinder's side).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import ConvexHull

from invqp.geometry.shapes import Box, Capsule, ConvexMesh, Cylinder, HalfSpace, Mesh, Shape, Sphere

Array = NDArray[np.float64]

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


_Z = np.array([0.0, 0.0, 1.0])
_O = np.zeros(3)


class MeshPlanes:
    """Face planes {x : nᵢᵀx = bᵢ} (outward nᵢ) and vertices of a convex mesh's hull."""

    def __init__(self, mesh: ConvexMesh) -> None:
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
        active = np.nonzero(np.abs(gap) < tol)[0]
        if len(active) == 0:  # not on the surface (inside): the nearest face
            active = np.array([int(np.argmax(gap))])
        if len(active) == 1:
            n = self.normals[active[0]]
            return LocalFeature(PLANE, x - n * gap[active[0]], n)
        if len(active) == 2:
            a = np.cross(self.normals[active[0]], self.normals[active[1]])
            a /= np.linalg.norm(a)
            # the point of the edge line nearest x
            A = self.normals[active]
            base = np.linalg.lstsq(A, self.offsets[active], rcond=None)[0]
            base = base + a * (a @ (x - base))
            return LocalFeature(LINE, base, a)
        v = self.vertices[np.argmin(np.linalg.norm(self.vertices - x, axis=1))]
        return LocalFeature(POINT, v, _O)


def triangle_feature(
    mesh: Mesh, triangle: int, x: Array, toward: Array | None, tol: float = TOLERANCE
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
        return LocalFeature(POINT, corners[int(np.argmax(bary))], _O)
    if zero.sum() == 1:
        i = int(np.argmax(zero))
        p, q = corners[(i + 1) % 3], corners[(i + 2) % 3]
        return LocalFeature(LINE, p, (q - p) / np.linalg.norm(q - p))
    sign = 1.0 if toward is None else np.copysign(1.0, normal @ (toward - x))
    return LocalFeature(PLANE, x, sign * normal)


def mesh_planes(shape: Shape) -> MeshPlanes | None:
    """Hull planes of a convex mesh (None for other shapes)."""
    return MeshPlanes(shape) if isinstance(shape, ConvexMesh) else None


def classify(
    shape: Shape,
    x: Array,
    planes: MeshPlanes | None = None,
    outside: Array | None = None,
    tol: float = TOLERANCE,
    triangle: int = -1,
) -> LocalFeature:
    """The feature of `shape` whose surface holds x (3,) [m] (shape frame).

    `outside`: a point (3,) [m] whose closest point on the shape is x (e.g. the other
    shape's closest point); when given and outside the shape, boxes, capsules and cylinders
    are classified by its Voronoi region, exactly (a witness point on a curved surface is
    only as accurate as GJK's tolerance). `planes`: the hull planes of a convex mesh;
    `triangle`: the nearest triangle of a triangle mesh (Coal's b1 / b2)."""
    if isinstance(shape, Mesh):
        return triangle_feature(shape, triangle, x, outside, tol)
    if isinstance(shape, Sphere):
        return LocalFeature(POINT, _O, _O, shape.radius)
    if isinstance(shape, HalfSpace):
        n = shape.unit_normal
        return LocalFeature(PLANE, shape.offset * n, n)
    if isinstance(shape, ConvexMesh):
        assert planes is not None, "convex meshes need their hull planes"
        return planes.classify(x, tol)
    # boxes, capsules, cylinders: plain floats (this runs once per pair and cycle)
    px, py, pz = x.tolist()
    if outside is not None:
        region = _voronoi(shape, outside.tolist())
        if region is not None:
            px, py, pz = region
    if isinstance(shape, Capsule):
        half = 0.5 * shape.length
        if abs(pz) < half - tol:
            return LocalFeature(LINE, _O, _Z, shape.radius)
        return LocalFeature(POINT, np.array([0.0, 0.0, math.copysign(half, pz)]), _O, shape.radius)
    if isinstance(shape, Box):
        h = [0.5 * float(v) for v in shape.size]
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
        return LocalFeature(POINT, snapped, _O)
    if isinstance(shape, Cylinder):
        half, R = 0.5 * shape.length, shape.radius
        rho = math.hypot(px, py)
        side = rho >= R - tol
        cap = abs(pz) >= half - tol
        if not side and not cap:  # inside: the nearer of side and caps
            side, cap = (R - rho) < (half - abs(pz)), (R - rho) >= (half - abs(pz))
        zc = np.array([0.0, 0.0, math.copysign(half, pz)])
        if side and cap:
            return LocalFeature(CIRCLE, zc, _Z, 0.0, R)
        if side:
            return LocalFeature(LINE, _O, _Z, R)
        return LocalFeature(PLANE, zc, np.array([0.0, 0.0, math.copysign(1.0, pz)]))
    raise TypeError(f"unsupported shape {type(shape).__name__}")  # pragma: no cover


def _voronoi(shape: Shape, y: list[float]) -> tuple[float, float, float] | None:
    """The closest point of a box, capsule or cylinder to y (None if y is inside)."""
    yx, yy, yz = y
    if isinstance(shape, Box):
        hx, hy, hz = (0.5 * float(v) for v in shape.size)
        if abs(yx) <= hx and abs(yy) <= hy and abs(yz) <= hz:
            return None
        return (min(max(yx, -hx), hx), min(max(yy, -hy), hy), min(max(yz, -hz), hz))
    if isinstance(shape, Capsule):
        half = 0.5 * shape.length
        cz = min(max(yz, -half), half)
        gap = math.sqrt(yx * yx + yy * yy + (yz - cz) ** 2)
        if gap <= shape.radius:
            return None
        f = shape.radius / gap
        return (yx * f, yy * f, cz + (yz - cz) * f)
    if isinstance(shape, Cylinder):
        half, R = 0.5 * shape.length, shape.radius
        rho = math.hypot(yx, yy)
        if rho <= R and abs(yz) <= half:
            return None
        f = min(1.0, R / rho) if rho > 0.0 else 1.0
        return (yx * f, yy * f, min(max(yz, -half), half))
    return None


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
