"""SelfCollisionConstraint: exact derivatives with both bodies moving, the default pairs, and a
wrist folding back onto the forearm stopped at the margin by both supervisors."""

from __future__ import annotations

import numpy as np
import pytest
from test_constraints_fd import (  # the FD machinery (trajectory, stencils, tolerances)
    T0,
    URDF,
    check_against_fd,
    coal_distance,
    robot,
    traj,
)

import invqp
from invqp.geometry import rpy_matrix
from invqp.sim.plants.pinocchio import PinocchioPlant

__all__ = ["robot", "traj"]  # fixtures

MESH = invqp.ConvexMesh(
    np.array([[x, y, z] for x in (-0.04, 0.05) for y in (-0.03, 0.04) for z in (-0.05, 0.06)])
)
BODIES = [
    invqp.RobotBody("cap2", "lwr_link_2", invqp.Capsule(0.06, 0.25), np.array([0.0, 0.02, 0.1])),
    invqp.RobotBody(
        "mesh3", "lwr_link_3", MESH, np.array([0.03, 0.0, 0.12]), rpy_matrix((0.3, 0.2, 0.1))
    ),
    invqp.RobotBody("sph4", "lwr_link_4", invqp.Sphere(0.07), np.array([0.0, 0.05, 0.1])),
    invqp.RobotBody(
        "cyl6", "lwr_link_6", invqp.Cylinder(0.05, 0.12), rotation=rpy_matrix((0.5, 0.0, 0.2))
    ),
    invqp.RobotBody(
        "box7",
        "lwr_link_7",
        invqp.Box((0.08, 0.06, 0.1)),
        np.array([0.0, 0.0, 0.1]),
        rpy_matrix((0.1, -0.2, 0.3)),
    ),
]
PAIRS = [("cap2", "box7"), ("sph4", "cyl6"), ("mesh3", "box7"), ("cap2", "cyl6"), ("mesh3", "cyl6")]


@pytest.mark.parametrize("v", [0, 1])
def test_self_collision_derivatives_match_fd(robot, traj, v):
    """Both bodies moving: h … h⁽ʳ⁾ = aᵀu + b match FD (both Jacobians in a); h matches Coal."""
    c = invqp.SelfCollisionConstraint(BODIES, pairs=PAIRS, margin=0.01)
    c.bind(robot, {})
    pred, _ = check_against_fd(c, robot, traj, v, {}, 0.01, "self_collision")
    q = traj.state(T0)[0]
    index = {b.name: b for b in BODIES}
    for row, (a, b) in enumerate(PAIRS):
        poses = []
        for body in (index[a], index[b]):
            o, R = robot.frame_placement(q, body.frame)
            poses.append((R @ body.rotation, o + R @ body.offset))
        dist = coal_distance(index[a].shape, *poses[0], index[b].shape, *poses[1])
        assert abs(pred[row, 0] - (0.01 - dist)) < 1e-6, (a, b)


def test_default_pairs_skip_the_same_and_adjacent_links(robot):
    """Default pairs: every pair of bodies on links neither equal nor parent and child."""
    bodies = [invqp.RobotBody(f"s{i}", f"lwr_link_{i}", invqp.Sphere(0.05)) for i in range(1, 8)]
    bodies.append(invqp.RobotBody("ee", "lwr_ee", invqp.Sphere(0.03)))  # on link 7 too
    c = invqp.SelfCollisionConstraint(bodies)
    c.bind(robot, {})
    pairs = {tuple(n.split(":")[1].split("|")) for n in c.row_names}
    link = {f"s{i}": i for i in range(1, 8)} | {"ee": 7}
    expected = {
        (a.name, b.name)
        for i, a in enumerate(bodies)
        for b in bodies[i + 1 :]
        if abs(link[a.name] - link[b.name]) > 1
    }
    assert pairs == expected and ("s1", "s3") in pairs and ("s6", "ee") not in pairs


def test_bad_pairs_are_rejected(robot):
    """Unknown body names and a body paired with itself are named in the error."""
    with pytest.raises(invqp.UnknownName):
        invqp.SelfCollisionConstraint(BODIES, pairs=[("cap2", "nope")]).bind(robot, {})
    with pytest.raises(invqp.InvalidInput, match="two different bodies"):
        invqp.SelfCollisionConstraint(BODIES, pairs=[("cap2", "cap2")]).bind(robot, {})


Q_READY = np.array([0.0, -0.5236, 0.0, 1.0472, 0.0, -1.5708, 0.0])
FOREARM = invqp.RobotBody(
    "forearm", "lwr_link_5", invqp.Capsule(0.07, 0.39), offset=np.array([0.0, 0.0, -0.005])
)
TOOL = invqp.RobotBody("tool", "lwr_link_7", invqp.Capsule(0.04, 0.12), np.array([0.0, 0.0, 0.1]))


def _clearance(robot: invqp.RobotModel, q: np.ndarray) -> float:
    poses = []
    for body in (FOREARM, TOOL):
        o, R = robot.frame_placement(q, body.frame)
        poses.append((R @ body.rotation, o + R @ body.offset))
    return coal_distance(FOREARM.shape, *poses[0], TOOL.shape, *poses[1])


@pytest.mark.parametrize("degree", [0, 1])
def test_wrist_folding_onto_the_forearm_stops_at_the_margin(degree):
    """q₆ → −2.09 rad (inside the joint limit) would put the tool 7 mm into the forearm;
    with SelfCollisionConstraint both supervisors stop it at the margin (within 1 mm)."""
    robot = invqp.RobotModel(URDF)
    target = Q_READY.copy()
    target[5] = -2.09
    assert _clearance(robot, target) < -0.005  # the nominal target collides
    margin = 0.002
    sup = invqp.Supervisor(
        robot,
        invqp.JointImpedance(
            stiffness=[100.0, 100.0, 50.0, 50.0, 10.0, 1.0, 1.0],
            damping=[10.0, 10.0, 5.0, 5.0, 0.5, 0.2, 0.01],  # light wrist: D < 2I/Δt
            target=target,
        ),
        [invqp.SelfCollisionConstraint([FOREARM, TOOL], margin=margin)],
        degree=degree,
        backend="daqp",
        weight="inverse_inertia",
    )
    dt = 0.002
    plant = PinocchioPlant(invqp.RobotModel(URDF), Q_READY, 1.0 / dt, substeps=8)
    worst = -np.inf
    for _ in range(int(1.5 / dt)):
        t, q, dq = plant.measure()
        tau, rep = sup.step(t, q, dq)
        plant.apply(tau, coefficients=rep.torque_coefficients)
        _, q, _ = plant.true_state()
        worst = max(worst, margin - _clearance(robot, q))
    assert worst <= 1e-3, worst
    assert q[5] < -1.7  # it did fold as far as the margin lets it
