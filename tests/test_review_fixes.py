"""Regressions found in review: rotated body frames, singular postures, priorities."""

from __future__ import annotations

from pathlib import Path

import coal
import numpy as np
import pytest

import invqp
from invqp.constraints.base import CycleContext
from invqp.robot.kinematics import frame_jets, joint_jet

ROOT = Path(__file__).resolve().parents[1]
LWR = ROOT / "robots" / "lwr4plus" / "lwr4plus.urdf"
PANDA = next(
    (ROOT / ".venv").glob(
        "lib/python3*/site-packages/cmeel.prefix/share/example-robot-data/robots/"
        "panda_description/urdf/panda.urdf"
    ),
    None,
)


def test_body_on_a_rotated_frame_gives_coal_distance() -> None:
    """A box on Panda's rotated panda_hand frame: h equals Coal's distance of the shapes."""
    assert PANDA is not None, "example-robot-data (a test dependency) is missing"
    robot = invqp.RobotModel(
        PANDA, locked_joints={"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0}
    )
    box = invqp.Box((0.3, 0.05, 0.02))
    body = invqp.RobotBody("tool", "panda_hand", box, offset=np.array([0.0, 0.0, 0.1]))
    ball = invqp.Obstacle("ball", invqp.Sphere(0.05), invqp.Static(np.array([0.45, 0.12, 0.55])))
    c = invqp.DistanceConstraint([body])
    c.bind(robot, {"ball": ball})
    q = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.785])
    dq = np.zeros(robot.n)
    dyn = robot.dynamics(q, dq)
    jet = joint_jet(q, dq, dyn, 0)
    rows = {f: i for i, f in enumerate(c.frames)}
    ctx = CycleContext(0.0, 0, robot, jet, np.zeros((0, robot.n)),
                       {"ball": ball.motion.state(0.0)}, frame_jets(robot, c.frames, jet, 0),
                       rows)  # fmt: skip
    h = c.terms(ctx).derivatives[0, 0]
    p, R = robot.frame_placement(q, "panda_hand")
    res = coal.DistanceResult()
    coal.distance(box.to_coal(), coal.Transform3s(R, p + R @ np.array([0.0, 0.0, 0.1])),
                  coal.Sphere(0.05), coal.Transform3s(np.eye(3), ball.motion.state(0).position),
                  coal.DistanceRequest(), res)  # fmt: skip
    assert h == pytest.approx(-res.min_distance, abs=1e-9)


def test_null_space_terms_stay_finite_at_a_singularity() -> None:
    """At the stretched LWR4+ (q = 0, J of rank 1) the held Cartesian controller is finite."""
    robot = invqp.RobotModel(LWR)
    ctrl = invqp.CartesianImpedance("lwr_link_7", 300.0, 100.0, inertial_damping=2.0,
                                    nullspace_stiffness=50.0, nullspace_damping=5.0)  # fmt: skip
    ctrl.bind(robot)
    out = ctrl.torques(0.0, np.zeros(7), np.full(7, 0.1), np.zeros(7), 1)
    assert np.isfinite(out).all()
    assert np.isfinite(ctrl.acceleration_gain(np.zeros(7), np.full(7, 0.1))).all()


@pytest.mark.parametrize("priority", [-1, 6, 2.5, True])
def test_priority_outside_the_relaxation_range_is_refused(priority: object) -> None:
    """Priorities outside 0..5 are refused when the constraint is built, not mid-run."""
    with pytest.raises(invqp.InvalidInput, match="priority"):
        invqp.JointPositionConstraint(priority=priority)  # type: ignore[arg-type]


def test_measured_nominal_rate_needs_degree_one() -> None:
    """nominal_rate='measured' is refused for the plain supervisor (it has no τ̇_no)."""
    robot = invqp.RobotModel(LWR)
    with pytest.raises(invqp.InvalidInput, match="nominal_rate"):
        invqp.Supervisor(robot, invqp.JointImpedance(10.0, 1.0), [], degree=0,
                         nominal_rate="measured")  # fmt: skip
