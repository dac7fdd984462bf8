"""Non-convex triangle-mesh obstacles (a two-board shelf read from an OBJ file): the nearest
triangle's face, edge and vertex give exact derivatives for robot spheres and capsules."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import test_robot_features_fd as F  # noqa: N812
from test_constraints_fd import T0, check_against_fd, coal_distance, motion_at, robot, traj

import invqp

__all__ = ["robot", "traj"]  # fixtures

BOARD = (0.4, 0.3, 0.02)  # [m]
TOP = 0.3  # [m] height of the upper board's centre


def _box_triangles(centre: np.ndarray, size: tuple[float, float, float], base: int):
    h = 0.5 * np.asarray(size)
    v = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * h + centre
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    tris = [(a, b, c) for a, b, c, d in quads] + [(a, c, d) for a, b, c, d in quads]
    return v, np.array(tris) + base


@pytest.fixture(scope="module")
def shelf(tmp_path_factory: pytest.TempPathFactory) -> invqp.Mesh:
    """Two boards 0.3 m apart, written as OBJ and read back through Coal's loader."""
    v1, t1 = _box_triangles(np.zeros(3), BOARD, 0)
    v2, t2 = _box_triangles(np.array([0.0, 0.0, TOP]), BOARD, 8)
    path = Path(tmp_path_factory.mktemp("mesh")) / "shelf.obj"
    lines = [f"v {x} {y} {z}" for x, y, z in np.vstack((v1, v2))]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in np.vstack((t1, t2))]
    path.write_text("\n".join(lines) + "\n")
    mesh = invqp.Mesh.from_file(path)
    assert mesh.triangles.shape == (24, 3)
    return mesh


_top = TOP + 0.5 * BOARD[2]
REGIONS = {  # on the upper board: (point, outward normal, feature kind)
    "face": (np.array([0.05, 0.03, _top]), np.array([0.0, 0.0, 1.0])),
    "edge": (np.array([0.2, 0.05, _top]), F._unit([1.0, 0.0, 1.0])),
    "vertex": (np.array([0.2, 0.15, _top]), F._unit([1.0, 1.0, 1.2])),
}
SHAPES = {"sphere": invqp.Sphere(0.05), "capsule": invqp.Capsule(0.04, 0.2)}
#: (body shape, body region, shelf region); a capsule's core is parallel to a face: its end
CASES = [("sphere", "point", r) for r in REGIONS] + [
    ("capsule", "end", "face"),
    ("capsule", "core", "edge"),
    ("capsule", "core", "vertex"),
]


@pytest.mark.parametrize("v", [0, 1])
@pytest.mark.parametrize("motion", ["static", "waypoints"])
@pytest.mark.parametrize("case", CASES, ids=["-".join(c) for c in CASES])
def test_trimesh_distance_matches_fd(robot, traj, shelf, case, motion, v):
    """Robot sphere / capsule against a shelf's face, edge, vertex: orders 0–3 match FD."""
    body_shape, body_region, region = case
    shape = SHAPES[body_shape]
    body = invqp.RobotBody("body", F.BODY_FRAME, shape, F.BODY_OFFSET, F.BODY_ROT)
    xa, na, _ = F.regions(shape)[body_region]
    o, R = robot.frame_placement(traj.state(T0)[0], F.BODY_FRAME)
    Rb = R @ F.BODY_ROT
    pa, nw = o + R @ F.BODY_OFFSET + Rb @ xa, Rb @ na
    xb, nb = REGIONS[region]
    Ro = F._axis_rotation(-nw, 0.7) @ F._rotation_between(nb, -nw)
    centre = pa + F.GAP * nw - Ro @ xb
    obs = invqp.Obstacle("shelf", shelf, motion_at(motion, centre), Ro)
    obstacles = {"shelf": obs}
    c = invqp.DistanceConstraint([body], switch_safe=False)
    c.bind(robot, obstacles)
    pred, _ = check_against_fd(c, robot, traj, v, obstacles, 0.01, f"trimesh/{body_shape}")
    dist = coal_distance(shape, Rb, o + R @ F.BODY_OFFSET, shelf, Ro, centre)
    assert abs(dist - F.GAP) < 1e-6 and abs(pred[0, 0] + dist) < 1e-6


def test_mesh_input_is_checked(tmp_path: Path) -> None:
    """Bad triangle indices and a missing file are named in the error."""
    with pytest.raises(invqp.InvalidInput, match="triangles"):
        invqp.Mesh(np.eye(3), np.array([[0, 1, 3]]))
    with pytest.raises(invqp.InvalidInput, match="file"):
        invqp.Mesh.from_file(tmp_path / "missing.stl")
