"""RobotModel: loading, names, errors and the frame Jacobian's time derivative."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import invqp

URDF = Path(__file__).resolve().parents[1] / "robots" / "lwr4plus" / "lwr4plus.urdf"


@pytest.fixture(scope="module")
def robot() -> invqp.RobotModel:
    return invqp.RobotModel(URDF)


def test_frame_jacobian_time_variation_matches_finite_differences(robot):
    """J̇ of a frame equals the central difference of J along q + s q̇ (rel. 1e-6)."""
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = rng.uniform(robot.lower, robot.upper) * 0.8
        dq = rng.normal(size=robot.n)
        eps = 1e-6
        fd = (
            robot.frame_jacobian(q + eps * dq, "lwr_ee")
            - robot.frame_jacobian(q - eps * dq, "lwr_ee")
        ) / (2 * eps)
        dJ = robot.frame_jacobian_time_variation(q, dq, "lwr_ee")
        assert np.abs(dJ - fd).max() <= 1e-6 * max(1.0, np.abs(fd).max())


def test_dynamics_are_consistent(robot):
    """M M⁻¹ = I, q̈ = M⁻¹(τ − C q̇ − g) equals ABA, and g is nle at rest."""
    rng = np.random.default_rng(4)
    q, dq, tau = rng.uniform(-1, 1, robot.n), rng.normal(size=robot.n), rng.normal(size=robot.n)
    dyn = robot.dynamics(q, dq, tau)
    np.testing.assert_allclose(dyn.M @ dyn.Minv, np.eye(robot.n), atol=1e-9)
    np.testing.assert_allclose(dyn.ddq, robot.forward_dynamics(q, dq, tau), rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(
        robot.dynamics(q, np.zeros(robot.n)).nle, robot.gravity(q), atol=1e-12
    )


def test_locked_joints_reduce_the_model():
    """Locking two joints leaves five, keeps the names of the others and the values."""
    robot = invqp.RobotModel(URDF, locked_joints={"lwr_joint_3": 0.2, "lwr_joint_7": 0.0})
    assert robot.n == 5
    assert "lwr_joint_3" not in robot.joint_names
    assert robot.locked_joints == {"lwr_joint_3": 0.2, "lwr_joint_7": 0.0}


def test_bad_input_is_refused():
    """A missing URDF, an unknown locked joint, frame, or a bad q raise named errors."""
    with pytest.raises(invqp.InvalidInput, match="urdf"):
        invqp.RobotModel(URDF.parent / "nope.urdf")
    with pytest.raises(invqp.UnknownName, match="lwr_joint_1"):
        invqp.RobotModel(URDF, locked_joints={"elbow": 0.0})
    robot = invqp.RobotModel(URDF)
    with pytest.raises(invqp.UnknownName, match="lwr_link_7"):
        robot.frame_id("hand")
    with pytest.raises(invqp.InvalidInput, match="q"):
        robot.check_configuration(np.full(robot.n, np.nan))
    with pytest.raises(invqp.InvalidInput, match="shape"):
        robot.check_configuration(np.zeros(3))
    with pytest.raises(invqp.InvalidInput, match="joint_damping"):
        invqp.RobotModel(URDF, joint_damping=-1.0)
