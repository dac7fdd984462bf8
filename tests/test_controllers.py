"""Tests of the nominal controllers: τ̇_no against finite differences along integrated
closed-loop trajectories, gravity at rest, and input validation.

τ̇_no = `torques(t, q, q̇, q̈, 1)[1]` is compared with the 9-point central difference
(accuracy order 8, step 2 ms) of τ_no recorded along a trajectory of the robot driven by
τ_no itself (Pinocchio forward dynamics, scipy DOP853, rtol = atol = 1e-12). The error is
max_j |τ̇_pred,j − τ̇_fd,j| / max(max_j |τ̇_fd,j|, 1 Nm/s): relative to the size of the
whole torque-rate vector, floored at 1 Nm/s. Tolerance 1e-5.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from numpy.typing import NDArray
from scipy.integrate import solve_ivp

import invqp
from invqp.controllers.controller import NominalController

Array = NDArray[np.float64]

URDF = Path(__file__).resolve().parents[1] / "robots" / "lwr4plus" / "lwr4plus.urdf"
Q0 = np.array([0.3, -0.5, 0.2, 1.0, 0.4, -1.2, 0.5])
DQ0 = np.array([0.4, -0.3, 0.5, 0.2, -0.6, 0.5, -0.4])
Q_TARGET = Q0 + np.array([0.1, -0.05, 0.08, -0.1, 0.05, 0.1, -0.07])
HALF, DT, TOL = 4, 2e-3, 1e-5
OFFSETS = np.arange(-HALF, HALF + 1)


def _first_derivative_weights() -> Array:
    V = np.vander(OFFSETS.astype(float), increasing=True).T
    rhs = np.zeros(len(OFFSETS))
    rhs[1] = 1.0
    return np.linalg.solve(V, rhs)


W1 = _first_derivative_weights()


@pytest.fixture(scope="module")
def robot() -> invqp.RobotModel:
    return invqp.RobotModel(URDF)


@pytest.fixture(scope="module")
def damped_robot() -> invqp.RobotModel:
    return invqp.RobotModel(URDF, joint_damping=0.3)


def ee_point(robot: invqp.RobotModel, q: Array, frame: str = "lwr_ee") -> Array:
    return robot.frame_placement(q, frame)[0]


def controllers(robot: invqp.RobotModel) -> dict[str, NominalController]:
    p_target = ee_point(robot, Q0) + np.array([0.05, -0.03, 0.04])
    return {
        "joint-scalar": invqp.JointImpedance(50.0, 5.0, target=Q_TARGET),
        "joint-per-joint": invqp.JointImpedance(
            [80.0, 70.0, 60.0, 50.0, 20.0, 10.0, 5.0],
            [8.0, 7.0, 6.0, 5.0, 2.0, 1.0, 0.5],
            target=Q_TARGET,
        ),
        "cartesian": invqp.CartesianImpedance("lwr_ee", 300.0, 100.0, target=p_target),
        "cartesian-per-axis": invqp.CartesianImpedance(
            "lwr_ee", [200.0, 300.0, 450.0], [60.0, 80.0, 100.0], target=p_target
        ),
        "cartesian-joint-damping": invqp.CartesianImpedance(
            "lwr_link_7",
            [250.0, 300.0, 350.0],
            50.0,
            target=p_target,
            joint_damping=[0.5, 0.5, 0.4, 0.4, 0.2, 0.1, 0.1],
        ),
        "cartesian-held": invqp.CartesianImpedance(
            "lwr_link_7",
            300.0,
            100.0,
            target=p_target,
            inertial_damping=2.0,
            nullspace_stiffness=[50.0] * 6 + [1.0],
            nullspace_damping=[5.0] * 4 + [0.5, 0.5, 0.01],
            posture=Q_TARGET,
        ),
    }


CONTROLLERS = [
    "joint-scalar",
    "joint-per-joint",
    "cartesian",
    "cartesian-per-axis",
    "cartesian-joint-damping",
    "cartesian-held",
]


@pytest.mark.parametrize("model_damping", [False, True])
@pytest.mark.parametrize("name", CONTROLLERS)
def test_torque_rate_matches_fd_along_closed_loop(robot, damped_robot, name, model_damping):
    """τ̇_no = torques(…, 1)[1] equals the FD of τ_no along a closed-loop trajectory."""
    plant = damped_robot if model_damping else robot
    ctrl = controllers(plant)[name]
    ctrl.bind(plant)
    n = plant.n

    def rhs(t: float, x: Array) -> Array:
        q, dq = x[:n], x[n:]
        tau = ctrl.torques(t, q, dq, None, 0)[0]
        return np.concatenate((dq, plant.forward_dynamics(q, dq, tau)))

    t_end = 0.12
    sol = solve_ivp(
        rhs,
        (0.0, t_end),
        np.concatenate((Q0, DQ0)),
        method="DOP853",
        rtol=1e-12,
        atol=1e-12,
        dense_output=True,
    )
    assert sol.success
    worst = 0.0
    for t0 in (0.03, 0.09):
        taus = []
        for t in t0 + OFFSETS * DT:
            x = sol.sol(t)
            taus.append(ctrl.torques(t, x[:n], x[n:], None, 0)[0])
        fd_rate = np.tensordot(W1, np.array(taus), axes=(0, 0)) / DT
        x = sol.sol(t0)
        q, dq = x[:n], x[n:]
        tau0 = ctrl.torques(t0, q, dq, None, 0)[0]
        ddq = plant.forward_dynamics(q, dq, tau0)
        out = ctrl.torques(t0, q, dq, ddq, 1)
        assert out.shape == (2, n)
        np.testing.assert_allclose(out[0], tau0, rtol=0, atol=1e-12)
        err = float(np.abs(out[1] - fd_rate).max() / max(np.abs(fd_rate).max(), 1.0))
        worst = max(worst, err)
        assert err <= TOL, (name, t0, err)
    print(f"WORST controller {name} model_damping={model_damping}: {worst:.2e}")


@pytest.mark.parametrize("name", CONTROLLERS)
def test_torque_at_rest_at_target_is_gravity(robot, name):
    """At rest at the target, τ_no = g(q) (and τ̇_no = 0 when q̈ = 0)."""
    ctrl = controllers(robot)[name]
    if isinstance(ctrl, invqp.CartesianImpedance):
        q = Q0 + np.array([0.05, 0.1, -0.1, 0.2, 0.0, -0.1, 0.3])
        ctrl.target = ee_point(robot, q, ctrl.frame)
        ctrl.posture = q.copy()
    else:
        q = Q_TARGET
    ctrl.bind(robot)
    out = ctrl.torques(0.0, q, np.zeros(7), np.zeros(7), 1)
    np.testing.assert_allclose(out[0], robot.gravity(q), rtol=0, atol=1e-10)
    np.testing.assert_allclose(out[1], 0.0, atol=1e-10)


@pytest.mark.parametrize("name", CONTROLLERS)
def test_acceleration_gain_is_the_derivative_of_the_rate_wrt_ddq(robot, name):
    """acceleration_gain(q, q̇) = ∂τ̇_no/∂q̈ (τ̇_no is affine in q̈: differences are exact)."""
    ctrl = controllers(robot)[name]
    ctrl.bind(robot)
    rng = np.random.default_rng(7)
    q, dq, ddq = Q0 + 0.1 * rng.normal(size=7), rng.normal(size=7), rng.normal(size=7)
    base = ctrl.torques(0.0, q, dq, ddq, 1)[1]
    numeric = np.column_stack(
        [ctrl.torques(0.0, q, dq, ddq + np.eye(7)[j], 1)[1] - base for j in range(7)]
    )
    np.testing.assert_allclose(ctrl.acceleration_gain(q, dq), numeric, rtol=1e-9, atol=1e-9)


def test_default_target_is_first_configuration(robot):
    """With target=None both controllers hold the first configuration: τ_no = g there."""
    q = Q0 + 0.1
    for ctrl in (invqp.JointImpedance(40.0, 4.0), invqp.CartesianImpedance("lwr_ee", 300, 50)):
        ctrl.bind(robot)
        np.testing.assert_allclose(
            ctrl.torques(0.0, q, np.zeros(7), None, 0)[0], robot.gravity(q), atol=1e-10
        )


@pytest.mark.parametrize(
    "make",
    [
        lambda: invqp.JointImpedance(-1.0, 5.0),
        lambda: invqp.JointImpedance(10.0, -5.0),
        lambda: invqp.JointImpedance(0.0, 5.0),
        lambda: invqp.JointImpedance([10.0] * 6, 5.0),
        lambda: invqp.JointImpedance(10.0, [1.0] * 8),
        lambda: invqp.JointImpedance(10.0, 1.0, target=np.zeros(6)),
        lambda: invqp.JointImpedance(float("nan"), 1.0),
        lambda: invqp.CartesianImpedance("lwr_ee", -300.0, 100.0),
        lambda: invqp.CartesianImpedance("lwr_ee", 300.0, -100.0),
        lambda: invqp.CartesianImpedance("lwr_ee", [300.0, 300.0], 100.0),
        lambda: invqp.CartesianImpedance("lwr_ee", 300.0, [1.0, 2.0, 3.0, 4.0]),
        lambda: invqp.CartesianImpedance("lwr_ee", [300.0, -1.0, 300.0], 100.0),
        lambda: invqp.CartesianImpedance("lwr_ee", 300.0, 100.0, joint_damping=-0.1),
        lambda: invqp.CartesianImpedance("lwr_ee", 300.0, 100.0, joint_damping=[0.1] * 3),
        lambda: invqp.CartesianImpedance("lwr_ee", 300.0, 100.0, joint_damping=[0.1]),
        lambda: invqp.CartesianImpedance("lwr_ee", 300.0, 100.0, target=[0.1, 0.2]),
    ],
)
def test_bad_gains_raise_invalid_input(robot, make):
    """Negative, zero, non-finite or wrongly sized gains (and bad targets) raise InvalidInput."""
    with pytest.raises(invqp.InvalidInput):
        make().bind(robot)


def test_unknown_frame_raises_unknown_name(robot):
    """A Cartesian impedance on a frame the robot does not have raises UnknownName."""
    with pytest.raises(invqp.UnknownName) as info:
        invqp.CartesianImpedance("no_such_frame", 300.0, 100.0).bind(robot)
    assert "lwr_ee" in info.value.valid


@pytest.mark.parametrize("order", [-1, 2])
def test_bad_order_or_missing_ddq_raise(robot, order):
    """Orders outside 0..max_order, or order 1 without q̈, raise InvalidInput."""
    ctrl = invqp.JointImpedance(10.0, 1.0, target=Q0)
    ctrl.bind(robot)
    with pytest.raises(invqp.InvalidInput):
        ctrl.torques(0.0, Q0, DQ0, np.zeros(7), order)
    with pytest.raises(invqp.InvalidInput):
        ctrl.torques(0.0, Q0, DQ0, None, 1)
