"""Augmentation degree v ≥ 2: flow-stencil terms and the closed loop."""

from __future__ import annotations

import numpy as np
import pytest
from lwr4 import HOLD, Q0, URDF
from scipy.integrate import solve_ivp

import invqp
from invqp.sim.plants.pinocchio import PinocchioPlant
from invqp.supervisor.augmentation import flow_stencil


def flow_terms(sup: invqp.Supervisor, t, q, dq, dyn, chain, states):  # type: ignore[no-untyped-def]
    """The supervisor's nominal derivatives and terms of degree v ≥ 2 with its chain at
    `chain` (`IntegratorChain.flow_terms`)."""
    sup.chain.values = chain
    return sup.chain.flow_terms(
        t, q, dq, dyn, sup.table.terms, sup.controller.torques, sup.estimator.dynamics_at,
        lambda s: sup.table.states_later(t, s, states, True),
    )  # fmt: skip


def test_stencil_is_exact_on_polynomials() -> None:
    """The flow stencil differentiates polynomials of its degree exactly."""
    for order in (1, 2, 3):
        pts, W = flow_stencil(order, 0.1)
        coeffs = np.arange(1.0, len(pts) + 1)
        f = np.array([np.polyval(coeffs[::-1], s) for s in pts])
        for m in range(order + 1):
            exact = float(np.prod(np.arange(1, m + 1))) * coeffs[m]
            assert W[m] @ f == pytest.approx(exact, rel=1e-9, abs=1e-9)


@pytest.mark.parametrize("omega", [2.0, 10.0])
def test_degree_two_fourth_derivative_matches_finite_differences(omega: float) -> None:
    """For v = 2, h⁽⁴⁾ = aᵀτ̈_c + b matches a finite difference of h along a trajectory,
    also for a fast circling obstacle (its fourth derivative enters b)."""
    robot = invqp.RobotModel(URDF)
    q0 = np.array([0.3, -0.5, 0.2, 1.0, 0.4, -1.2, 0.5])
    dq0 = np.array([0.2, -0.1, 0.3, 0.1, -0.2, 0.3, 0.1])
    ball = invqp.Obstacle(
        "ball", invqp.Sphere(0.2), invqp.Circular(np.array([0.5, 0.2, 0.4]), 0.1, omega)
    )
    ee = invqp.RobotBody("ee", "lwr_link_7", invqp.Sphere(0.1), offset=np.array([0.01, 0, 0.05]))
    sup = invqp.Supervisor(
        robot, invqp.JointImpedance(10.0, 1.0), [invqp.DistanceConstraint([ee])], [ball],
        degree=2, backend="analytic",
    )  # fmt: skip
    g0, A, w = robot.gravity(q0), 0.5 * np.sin(np.arange(7.0)), 3.0
    tau = lambda t: g0 + A * np.sin(w * t)  # noqa: E731
    dtau = lambda t: A * w * np.cos(w * t)  # noqa: E731
    ddtau = lambda t: -A * w * w * np.sin(w * t)  # noqa: E731

    def rhs(t: float, x: np.ndarray) -> np.ndarray:
        return np.concatenate([x[7:], robot.forward_dynamics(x[:7], x[7:], tau(t))])

    step = 2e-4
    times = 0.1 + step * np.arange(-3, 4)
    sol = solve_ivp(rhs, (0, 0.11), np.concatenate([q0, dq0]), dense_output=True,
                    rtol=1e-13, atol=1e-13, method="DOP853")  # fmt: skip

    def terms(t: float):
        x = sol.sol(t)
        dyn = robot.dynamics(x[:7], x[7:], tau(t), derivatives=True)
        chain = np.array([tau(t), dtau(t)])
        return flow_terms(sup, t, x[:7], x[7:], dyn, chain, sup.obstacle_states(t))[1][0]

    h = np.array([terms(t).derivatives[0, 0] for t in times])
    fd4 = (-h[0] + 12 * h[1] - 39 * h[2] + 56 * h[3] - 39 * h[4] + 12 * h[5] - h[6]) / (6 * step**4)
    tm = terms(0.1)
    pred = float(tm.rows[0] @ ddtau(0.1) + tm.drifts[0])
    assert tm.derivatives.shape == (1, 4)
    assert pred == pytest.approx(fd4, rel=1e-3)


def test_degree_two_keeps_distance_with_continuous_torque_rate() -> None:
    """v = 2 at 2 kHz keeps h ≤ 1 mm with a C¹ torque (tiny second differences)."""
    robot = invqp.RobotModel(URDF)
    p0, _ = robot.frame_placement(Q0, "lwr_link_7")
    ball = invqp.Obstacle(
        "ball", invqp.Sphere(0.2), invqp.Linear(p0 + [0.0, -0.35, -0.156], [0.0, 0.1, 0.0])
    )
    ee = invqp.RobotBody("ee", "lwr_link_7", invqp.Sphere(0.1))
    dt, sub = 0.0005, 2
    plant = PinocchioPlant(invqp.RobotModel(URDF), Q0, 1.0 / dt, substeps=sub)
    sup = invqp.Supervisor(
        robot, invqp.CartesianImpedance("lwr_link_7", 300.0, 100.0, **HOLD),  # type: ignore[arg-type]
        [invqp.DistanceConstraint([ee])], [ball], degree=2, gains=[4.0, 4.0], dt=dt,
        weight="inverse_inertia",
    )  # fmt: skip
    hs, taus, active = [], [], False
    for _ in range(int(3.0 / dt)):
        t, q, dq = plant.measure()
        tau, rep = sup.step(t, q, dq)
        hs.append(rep.h[0])
        taus.append(tau)
        active |= rep.any_active
        plant.apply(tau, coefficients=rep.torque_coefficients)
    T = np.array(taus)
    assert active
    assert max(hs) <= 1e-3
    assert np.abs(np.diff(T, 2, axis=0)).max() < 1e-2


def test_degree_three_agrees_with_degree_two() -> None:
    """For v = 3 the fourth derivative column equals v = 2's h⁽⁴⁾ = aᵀτ̈_c + b (same state)."""
    robot = invqp.RobotModel(URDF)
    ball = invqp.Obstacle(
        "ball", invqp.Sphere(0.2), invqp.Circular(np.array([0.5, 0.2, 0.4]), 0.1, 3.0)
    )
    ee = invqp.RobotBody("ee", "lwr_link_7", invqp.Sphere(0.1), offset=np.array([0.01, 0, 0.05]))
    sups = {
        v: invqp.Supervisor(
            robot,
            invqp.JointImpedance(10.0, 1.0),
            [invqp.DistanceConstraint([ee])],
            [ball],
            degree=v,
            backend="analytic",
        )  # fmt: skip
        for v in (2, 3)
    }
    rng = np.random.default_rng(5)
    q, dq = Q0 + 0.1 * rng.normal(size=7), 0.3 * rng.normal(size=7)
    tau, dtau, ddtau = robot.gravity(q), rng.normal(size=7), 5 * rng.normal(size=7)
    dyn = robot.dynamics(q, dq, tau, derivatives=True)
    t2 = flow_terms(sups[2], 0.4, q, dq, dyn, np.array([tau, dtau]), ball_state(sups[2]))[1][0]
    chain3 = np.array([tau, dtau, ddtau])
    t3 = flow_terms(sups[3], 0.4, q, dq, dyn, chain3, ball_state(sups[3]))[1][0]
    assert t3.derivatives.shape == (1, 5)
    np.testing.assert_allclose(t3.derivatives[:, :4], t2.derivatives, rtol=1e-6)
    h4 = t2.rows @ ddtau + t2.drifts
    np.testing.assert_allclose(t3.derivatives[:, 4], h4, rtol=1e-5)


def ball_state(sup: invqp.Supervisor) -> dict:
    return sup.obstacle_states(0.4)
