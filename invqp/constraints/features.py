"""The obstacle feature closest to robot points: point, line or plane.

A translating obstacle's closest feature to a point x is, over the short horizon a cycle
looks ahead, a point, a line of fixed direction or a plane of fixed normal that moves with
the obstacle. The centre distance is then ‖P(x − ref)‖ (point: P = I, line: P = I − aaᵀ)
or nᵀ(x − ref) (plane), and all its time derivatives follow exactly from those of x and of
the obstacle. What is exact and what is approximated, per shape:

* sphere, capsule, half-space, box (face, edge, vertex), cylinder side and caps: exact.
* cylinder rim (a circle): the closest point (exact h and ḣ) and, in `circle`, the circle
  itself, whose distance the caller differentiates exactly (`feature_distance.py`).
* triangle mesh (non-convex): the nearest triangle's face, edge or vertex: exact while
  that triangle stays the nearest.
* convex mesh: Coal's witness point names a face (plane), edge (line) or vertex (point)
  of the hull (`shape_features.MeshPlanes`): exact.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import NamedTuple

import coal
import numpy as np
from numpy.typing import NDArray

from invqp.constraints.shape_features import (
    LINE,
    PLANE,
    LocalFeature,
    MeshPlanes,
    triangle_feature,
)
from invqp.geometry.shapes import (
    Box,
    Capsule,
    ConvexMesh,
    Cylinder,
    HalfSpace,
    Mesh,
    Obstacle,
    Sphere,
)

Array = NDArray[np.float64]

_EYE = np.eye(3)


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


def _empty(k: int) -> Features:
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


def _set_line(f: Features, mask: NDArray[np.bool_], axis: Array) -> None:
    """Rows in mask become lines of direction axis (k, 3) or (3,)."""
    a = np.broadcast_to(axis, (int(mask.sum()), 3))
    f.projector[mask] = _EYE - a[:, :, None] * a[:, None, :]


def _set_plane(f: Features, mask: NDArray[np.bool_], normal: Array) -> None:
    n = np.broadcast_to(normal, (int(mask.sum()), 3))
    f.projector[mask] = n[:, :, None] * n[:, None, :]
    f.planar[mask] = True
    f.normal[mask] = n


def _nearest_on(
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


def _set_feature(f: Features, i: int, R: Array, center: Array, feat: LocalFeature) -> None:
    """Row i of f from a feature given in the mesh's frame (point, line or plane)."""
    f.ref[i] = center + R @ feat.point
    row = np.arange(len(f.ref)) == i
    if feat.kind == PLANE:
        _set_plane(f, row, R @ feat.direction)
    elif feat.kind == LINE:
        _set_line(f, row, R @ feat.direction)


def closest_features(
    obstacle: Obstacle,
    center: Array,
    x: Array,
    geometry: coal.CollisionGeometry | None = None,
    planes: MeshPlanes | None = None,
) -> Features:
    """Closest features of `obstacle` (frame at `center`) to the points x (k, 3) [m].

    `geometry`, `planes`: the obstacle's Coal geometry and hull planes (meshes only; built
    here when None)."""
    shape, R = obstacle.shape, obstacle.rotation
    k = x.shape[0]
    f = _empty(k)
    local = (x - center) @ R  # Rᵀ(x − c), row-wise
    if isinstance(shape, Sphere):
        f.ref[:] = center
        f.radius[:] = shape.radius
    elif isinstance(shape, Capsule):
        half = 0.5 * shape.length
        z = np.clip(local[:, 2], -half, half)
        f.ref[:] = center + z[:, None] * R[:, 2]
        f.radius[:] = shape.radius
        inner = np.abs(local[:, 2]) < half
        _set_line(f, inner, R[:, 2])
    elif isinstance(shape, Box):
        h = shape.half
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
        for c, setter in ((1, _set_plane), (2, _set_line)):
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
    elif isinstance(shape, Cylinder):
        half = 0.5 * shape.length
        rho = np.hypot(local[:, 0], local[:, 1])
        z = local[:, 2]
        in_z = np.abs(z) <= half
        in_r = rho <= shape.radius
        cap_nearer = (half - np.abs(z)) < (shape.radius - rho)
        side = (in_z & ~in_r) | (in_z & in_r & ~cap_nearer)
        cap = (~in_z & in_r) | (in_z & in_r & cap_nearer)
        rim = ~in_z & ~in_r
        sign = np.where(z >= 0, 1.0, -1.0)
        f.ref[side] = center
        f.radius[side] = shape.radius
        _set_line(f, side, R[:, 2])
        f.ref[cap] = center + (sign[cap] * half)[:, None] * R[:, 2]
        _set_plane(f, cap, sign[cap, None] * R[:, 2])
        if rim.any():
            radial = local[rim, :2] / rho[rim, None] * shape.radius
            pts = np.column_stack((radial, sign[rim] * half))
            f.ref[rim] = center + pts @ R.T
            f.circle[rim] = True
            f.circle_center[rim] = center + (sign[rim] * half)[:, None] * R[:, 2]
            f.normal[rim] = R[:, 2]
            f.circle_radius[rim] = shape.radius
    elif isinstance(shape, HalfSpace):
        n = R @ shape.unit_normal
        f.ref[:] = center + shape.offset * n
        _set_plane(f, np.ones(k, bool), n)
    elif isinstance(shape, ConvexMesh):
        geom = shape.to_coal() if geometry is None else geometry
        hull = MeshPlanes(shape) if planes is None else planes
        for i, local_w, _ in _nearest_on(geom, R, center, x):
            _set_feature(f, i, R, center, hull.classify(local_w))
    elif isinstance(shape, Mesh):  # the nearest triangle's face, edge or vertex
        geom = shape.to_coal() if geometry is None else geometry
        for i, local_w, triangle in _nearest_on(geom, R, center, x):
            _set_feature(f, i, R, center, triangle_feature(shape, triangle, local_w, local[i]))
    else:  # pragma: no cover - shapes are validated on construction
        raise TypeError(f"unsupported obstacle shape {type(shape).__name__}")
    return f
