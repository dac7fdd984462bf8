"""Finite-difference checks of distances between robot bodies of every shape and obstacles of
every shape, with the closest points in each feature region of both (face, edge, vertex of
boxes and meshes; core and end of capsules; side, cap and rim of cylinders).

Placement. A region of a shape is a surface point x and an outward normal n strictly inside
the normal cone there (so the region holds over the stencil's ±8 ms). The obstacle is
rotated so that its region's normal opposes the robot region's (and turned about it by
0.7 rad, so that two lines are never parallel) and placed so that the two surface points
are 8 cm apart along the normal at T0: by convexity they are then the closest points.
The derivatives h, …, h⁽ʳ⁾ = aᵀu + b are checked against FD of h(t) (orders 0–3 for
the augmented supervisor), with exact curvature (switch_safe=False), and h against Coal.
"""

from __future__ import annotations

import numpy as np
import pytest
from test_constraints_fd import (  # the FD machinery (trajectory, stencils, tolerances)
    T0,
    Trajectory,
    check_against_fd,
    coal_distance,
    evaluate,
    motion_at,
    robot,
    traj,
)

import invqp
from invqp.geometry import rpy_matrix
from invqp.geometry.features import CIRCLE, LINE, PLANE, POINT, MeshPlanes

__all__ = ["robot", "traj"]  # fixtures

Array = np.ndarray
GAP = 0.08  # surface separation at T0 [m]

MESH = invqp.ConvexMesh(
    np.array(
        [
            [0.06, 0.05, 0.08],
            [0.06, -0.05, 0.08],
            [-0.06, 0.05, 0.08],
            [-0.06, -0.05, 0.06],
            [0.06, 0.05, -0.08],
            [0.07, -0.05, -0.08],
            [-0.06, 0.05, -0.08],
            [-0.06, -0.05, -0.08],
            [0.0, 0.09, 0.0],
        ]
    )
)


def _unit(x: Array) -> Array:
    x = np.asarray(x, float)
    return x / np.linalg.norm(x)


def _mesh_regions(mesh: invqp.ConvexMesh) -> dict[str, tuple[Array, Array, int]]:
    """A face, an edge and a vertex of the mesh's hull with normals inside their cones."""
    hp = MeshPlanes(mesh)
    v = hp.vertices
    on = np.abs(v @ hp.normals.T - hp.offsets) < 1e-9  # (vertices, planes)
    face = int(np.argmax(on.sum(axis=0)))
    verts = v[on[:, face]]
    out = {"face": (verts.mean(axis=0), hp.normals[face], PLANE)}
    for j in range(len(hp.offsets)):
        shared = on[:, face] & on[:, j]
        if j != face and shared.sum() == 2:
            mid = v[shared].mean(axis=0)
            out["edge"] = (mid, _unit(hp.normals[face] + hp.normals[j]), LINE)
            break
    corner = int(np.argmax(on.sum(axis=1)))
    out["vertex"] = (v[corner], _unit(hp.normals[on[corner]].sum(axis=0)), POINT)
    return out


#: shape → region → (surface point, outward normal, feature kind) in the shape's frame
def regions(shape: invqp.geometry.Shape) -> dict[str, tuple[Array, Array, int]]:
    if isinstance(shape, invqp.Sphere):
        n = _unit([0.3, -0.4, 0.8])
        return {"point": (shape.radius * n, n, POINT)}
    if isinstance(shape, invqp.Capsule):
        r, half = shape.radius, 0.5 * shape.length
        n_core = _unit([0.6, 0.8, 0.0])
        n_end = _unit([0.3, -0.2, 0.9])
        return {
            "core": (np.array([0.0, 0.0, 0.3 * half]) + r * n_core, n_core, LINE),
            "end": (np.array([0.0, 0.0, half]) + r * n_end, n_end, POINT),
        }
    if isinstance(shape, invqp.Box):
        h = shape.half
        n_edge = _unit([1.0, 0.0, 0.8])
        n_vert = _unit([1.0, -0.9, 1.1])
        return {
            "face": (np.array([0.3 * h[0], -0.2 * h[1], h[2]]), np.array([0.0, 0.0, 1.0]), PLANE),
            "edge": (np.array([h[0], 0.25 * h[1], h[2]]), n_edge, LINE),
            "vertex": (h * np.array([1.0, -1.0, 1.0]), n_vert, POINT),
        }
    if isinstance(shape, invqp.Cylinder):
        R, half = shape.radius, 0.5 * shape.length
        u = _unit([0.8, -0.6, 0.0])
        n_rim = _unit(u + np.array([0.0, 0.0, 0.9]))
        return {
            "side": (R * u + np.array([0.0, 0.0, 0.2 * half]), u, LINE),
            "cap": (np.array([0.3 * R, 0.2 * R, half]), np.array([0.0, 0.0, 1.0]), PLANE),
            "rim": (R * u + np.array([0.0, 0.0, half]), n_rim, CIRCLE),
        }
    if isinstance(shape, invqp.ConvexMesh):
        return _mesh_regions(shape)
    if isinstance(shape, invqp.HalfSpace):
        n = shape.unit_normal
        return {"plane": (shape.offset * n + np.array([0.03, -0.02, 0.0]), n, PLANE)}
    raise AssertionError(shape)


BODY_SHAPES = {
    "sphere": invqp.Sphere(0.05),
    "capsule": invqp.Capsule(0.04, 0.2),
    "box": invqp.Box((0.08, 0.06, 0.12)),
    "cylinder": invqp.Cylinder(0.05, 0.14),
    "mesh": MESH,
}
OBSTACLE_SHAPES = {
    **{k: v for k, v in BODY_SHAPES.items()},
    "halfspace": invqp.HalfSpace((0.0, 0.0, 1.0), 0.02),
}
OBSTACLE_SHAPES["sphere"] = invqp.Sphere(0.1)
OBSTACLE_SHAPES["box"] = invqp.Box((0.3, 0.2, 0.25))
OBSTACLE_SHAPES["capsule"] = invqp.Capsule(0.06, 0.4)
OBSTACLE_SHAPES["cylinder"] = invqp.Cylinder(0.12, 0.3)

_EXACT = {
    (POINT, POINT),
    (POINT, LINE),
    (LINE, POINT),
    (POINT, PLANE),
    (PLANE, POINT),
    (LINE, LINE),
    (POINT, CIRCLE),
    (CIRCLE, POINT),
}


def _cases() -> list[tuple[str, str, str, str]]:
    out = []
    for bs, bshape in BODY_SHAPES.items():
        for os_, oshape in OBSTACLE_SHAPES.items():
            for br, (_, _, bk) in regions(bshape).items():
                for or_, (_, _, ok) in regions(oshape).items():
                    if (bk, ok) in _EXACT:
                        out.append((bs, br, os_, or_))
    return out


CASES = _cases()

BODY_FRAME = "lwr_link_6"
BODY_OFFSET = np.array([0.01, 0.02, 0.03])
BODY_ROT = rpy_matrix((0.4, -0.3, 0.2))


def _rotation_between(a: Array, b: Array) -> Array:
    """A rotation taking the unit vector a to the unit vector b."""
    v, c = np.cross(a, b), float(a @ b)
    if np.linalg.norm(v) < 1e-12:
        if c > 0:
            return np.eye(3)
        p = _unit(np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0]))
        return 2.0 * np.outer(p, p) - np.eye(3)
    K = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + K + K @ K / (1.0 + c)


def _axis_rotation(axis: Array, angle: float) -> Array:
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def placed(
    robot: invqp.RobotModel, traj: Trajectory, case: tuple[str, str, str, str], motion: str
) -> tuple[invqp.RobotBody, invqp.Obstacle]:
    """The robot body and the obstacle of the case, with the regions facing at T0."""
    bs, br, os_, or_ = case
    body = invqp.RobotBody("body", BODY_FRAME, BODY_SHAPES[bs], BODY_OFFSET, BODY_ROT)
    xa, na, _ = regions(body.shape)[br]
    o, R = robot.frame_placement(traj.state(T0)[0], BODY_FRAME)
    Rb = R @ BODY_ROT
    pa, nw = o + R @ BODY_OFFSET + Rb @ xa, Rb @ na
    oshape = OBSTACLE_SHAPES[os_]
    xb, nb, _ = regions(oshape)[or_]
    Ro = _axis_rotation(-nw, 0.7) @ _rotation_between(nb, -nw)
    centre = pa + GAP * nw - Ro @ xb
    return body, invqp.Obstacle("obs", oshape, motion_at(motion, centre), Ro)


@pytest.mark.parametrize("v", [0, 1])
@pytest.mark.parametrize("motion", ["static", "waypoints"])
@pytest.mark.parametrize("case", CASES, ids=["-".join(c) for c in CASES])
def test_robot_feature_distance_matches_fd(robot, traj, case, motion, v):
    """Body feature × obstacle feature: h … h⁽ʳ⁾ match FD (orders 0–3), h matches Coal."""
    body, obs = placed(robot, traj, case, motion)
    obstacles = {"obs": obs}
    c = invqp.DistanceConstraint([body], margin=0.01, switch_safe=False)
    c.bind(robot, obstacles)
    pred, _ = check_against_fd(c, robot, traj, v, obstacles, 0.01, f"features/{case[0]}")
    q = traj.state(T0)[0]
    o, R = robot.frame_placement(q, BODY_FRAME)
    dist = coal_distance(
        body.shape,
        R @ BODY_ROT,
        o + R @ BODY_OFFSET,
        obs.shape,
        obs.rotation,
        obs.motion.state(T0).position,
    )
    assert abs(dist - GAP) < 1e-6  # the placement is what the case says
    assert abs(pred[0, 0] - (0.01 - dist)) < 1e-6
    evaluate(c, robot, traj, T0, v, obstacles)
    _, _, bk = regions(body.shape)[case[1]]
    _, _, ok = regions(obs.shape)[case[3]]
    if not isinstance(body.shape, invqp.Sphere):  # the feature path named the right features
        assert c.pairs.feature_kinds.tolist() == [[bk, ok]]
