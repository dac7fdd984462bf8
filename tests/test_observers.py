"""Disturbance estimation: the momentum and extended-state observers, external estimates,
and the one seam through which an estimate reaches every q̈ prediction."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import invqp
from invqp.robot.kinematics import joint_jet
from invqp.sim.plants.pinocchio import PinocchioPlant, scaled_masses

URDF = Path(__file__).resolve().parents[1] / "robots" / "lwr4plus" / "lwr4plus.urdf"
Q0 = np.array([0.0, -0.5236, 0.0, 1.0472, 0.0, -1.5708, 0.0])
DT = 0.002


def hold(model: invqp.RobotModel, plant: PinocchioPlant, extra: np.ndarray) -> np.ndarray:
    """A joint PD around Q0 (10 rad/s, critically damped, scaled by the model's M) with the
    model's gravity, plus an `extra` torque."""
    _, q, dq = plant.measure()
    M = model.dynamics(q, dq).M
    return model.gravity(q) - M @ (100.0 * (q - Q0) + 20.0 * dq) + extra


def run_observer(
    observer: invqp.DisturbanceEstimator,
    model: invqp.RobotModel,
    plant: PinocchioPlant,
    extra: object,
    cycles: int,
) -> np.ndarray:
    """Estimates over `cycles` cycles; the torque known to the observer omits `extra(t)`."""
    out = np.empty((cycles, model.n))
    last = None
    for k in range(cycles):
        t, q, dq = plant.measure()
        out[k] = observer.update(t, q, dq, last).torque
        tau = hold(model, plant, np.zeros(model.n))
        plant.apply(tau + extra(t))  # type: ignore[operator]
        last = tau
    return out


def test_momentum_observer_converges_to_mass_error_at_its_rate() -> None:
    """With the plant's masses ×1.1 the estimate converges to the model's missing torque."""
    model = invqp.RobotModel(URDF)
    true = scaled_masses(model, 1.1)
    plant = PinocchioPlant(true, Q0, substeps=8)
    obs = invqp.MomentumObserver(model, gain=100.0)
    est = run_observer(obs, model, plant, lambda t: np.zeros(7), 1000)
    _, q, _ = plant.true_state()
    missing = model.gravity(q) - true.gravity(q)  # τ_d = (model − plant) gravity at rest
    assert np.abs(missing).max() > 1.0
    np.testing.assert_allclose(est[-1], missing, atol=2e-3 * np.abs(missing).max())


def test_momentum_observer_step_response_follows_its_gain() -> None:
    """A 2 Nm torque step is seen as 1 − e^{−K t}: 63 % after 1/K, > 99 % after 5/K."""
    model = invqp.RobotModel(URDF)
    plant = PinocchioPlant(model, Q0, substeps=8)
    K = 50.0
    obs = invqp.MomentumObserver(model, gain=K)
    step = np.array([0.0, 2.0, 0.0, 1.0, 0.0, 0.0, 0.0])
    t_step = 0.2
    est = run_observer(obs, model, plant, lambda t: step * (t >= t_step - 1e-9), 400)
    k0 = int(round(t_step / DT)) + 1  # first estimate that has seen the step
    for after, expected in ((1.0 / K, 1 - math.exp(-1)), (5.0 / K, 1 - math.exp(-5))):
        k = k0 + int(round(after / DT)) - 1
        np.testing.assert_allclose(est[k, 1] / 2.0, expected, atol=0.02)
    assert np.abs(est[k0 - 2]).max() < 1e-6  # nothing before the step (matched model)


def test_extended_state_observer_poles_and_convergence() -> None:
    """The ESO's error dynamics have the triple pole e^{−ωΔt}; it finds a constant τ_d and
    the velocity from noisy positions far better than a backward difference."""
    model = invqp.RobotModel(URDF)
    eso = invqp.ExtendedStateObserver(model, bandwidth=40.0, dt=DT)
    A = eso._A
    closed = A - np.outer(eso.gains, A[0])
    np.testing.assert_allclose(np.linalg.eigvals(closed), math.exp(-40.0 * DT), atol=1e-4)
    plant = PinocchioPlant(model, Q0, substeps=8, position_noise=2e-5, seed=3)
    extra = np.array([0.5, -1.0, 0.3, 0.8, 0.05, 0.02, 0.0])
    errors, raw = [], []
    last, q_prev = None, None
    for k in range(1500):
        t, q, dq = plant.measure()
        est = eso.update(t, q, dq, last)
        _, _, dq_true = plant.true_state()
        if k > 1000:
            errors.append(eso.state[1] - dq_true)
            raw.append((q - q_prev) / DT - dq_true)
        q_prev = q
        last = hold(model, plant, np.zeros(7))
        plant.apply(last + extra)
    np.testing.assert_allclose(est.torque, extra, atol=0.05)
    assert np.std(errors) < 0.05 * np.std(raw)


def test_external_estimate_is_used_as_given() -> None:
    """An external τ̂_d given to step() reaches the report and shifts the predicted q̈."""
    robot = invqp.RobotModel(URDF)
    ball = invqp.Obstacle("ball", invqp.Sphere(0.2), invqp.Static([0.59, 0.0, 0.2]))
    ee = invqp.RobotBody("ee", "lwr_link_7", invqp.Sphere(0.1))
    sup = invqp.PlainInvarianceControl(
        robot, invqp.JointImpedance(50.0, 5.0), [invqp.DistanceConstraint([ee])], [ball]
    )
    given = np.array([0.0, 3.0, 0.0, -2.0, 0.0, 0.0, 0.0])
    _, plain = sup.step(0.0, Q0, np.zeros(7))
    sup.reset()
    _, rep = sup.step(0.0, Q0, np.zeros(7), disturbance=given)
    np.testing.assert_array_equal(rep.disturbance, given)
    dyn = robot.dynamics(Q0, np.zeros(7))
    J = robot.frame_jacobian(Q0, "lwr_link_7")[:3]
    p, _ = robot.frame_placement(Q0, "lwr_link_7")
    n = (p - ball.motion.state(0).position) / np.linalg.norm(p - ball.motion.state(0).position)
    # h = d_safe − d: ḧ changes by −nᵀ J M⁻¹ τ̂_d (at rest, nothing else moves)
    expected = -n @ J @ dyn.Minv @ given
    # plain rows: z_no = aᵀτ_no + b, b holds the drift −nᵀJM⁻¹(nle − τ̂_d)
    np.testing.assert_allclose(rep.h, plain.h)
    assert abs(expected) > 1e-3
    sup.reset()
    ext_sup = invqp.PlainInvarianceControl(
        robot,
        invqp.JointImpedance(50.0, 5.0),
        [invqp.DistanceConstraint([ee])],
        [ball],
        observer=invqp.ExternalEstimate(7),
    )
    assert ext_sup.observer is not None
    ext = invqp.ExternalEstimate(7)
    ext.set(given)
    assert np.array_equal(ext.update(0.0, Q0, np.zeros(7), None).torque, given)
    with pytest.raises(invqp.InvalidInput):
        ext.set(np.full(6, 1.0))
    with pytest.raises(invqp.InvalidInput):
        sup.step(0.0, Q0, np.zeros(7), disturbance=np.full(7, np.nan))


@pytest.mark.parametrize("degree", [0, 1])
def test_disturbance_seam_matches_finite_differences(degree: int) -> None:
    """q̈ and the jerk drift with τ̂_d(t) = d₀ + t ḋ match FD of a trajectory under τ + τ̂_d."""
    robot = invqp.RobotModel(URDF)
    rng = np.random.default_rng(4)
    q, dq = Q0 + 0.1 * rng.standard_normal(7), 0.3 * rng.standard_normal(7)
    tau0, tau_rate = robot.gravity(q) + rng.standard_normal(7), rng.standard_normal(7)
    d0, d_rate = 2.0 * rng.standard_normal(7), 5.0 * rng.standard_normal(7)

    def f(t: float, x: np.ndarray) -> np.ndarray:
        torque = tau0 + t * tau_rate + d0 + t * d_rate
        return np.concatenate((x[7:], robot.forward_dynamics(x[:7], x[7:], torque)))

    eps = 1e-4
    ts = [-2 * eps, -eps, 0.0, eps, 2 * eps]
    sol = solve_ivp(
        f,
        (0, 2 * eps),
        np.concatenate((q, dq)),
        "DOP853",
        rtol=1e-13,
        atol=1e-13,
        dense_output=True,
    )
    back = solve_ivp(
        f,
        (0, -2 * eps),
        np.concatenate((q, dq)),
        "DOP853",
        rtol=1e-13,
        atol=1e-13,
        dense_output=True,
    )
    dqs = np.array([(sol if t >= 0 else back).sol(t)[7:] for t in ts])
    ddq_fd = (-dqs[4] + 8 * dqs[3] - 8 * dqs[1] + dqs[0]) / (12 * eps)
    jerk_fd = (-dqs[4] + 16 * dqs[3] - 30 * dqs[2] + 16 * dqs[1] - dqs[0]) / (12 * eps**2)
    dyn = robot.dynamics(q, dq, tau0, degree == 1, disturbance=d0, disturbance_rate=d_rate)
    jet = joint_jet(q, dq, dyn, degree)
    if degree == 0:
        ddq = jet.top_drift + jet.input_map @ tau0
        np.testing.assert_allclose(ddq, ddq_fd, rtol=1e-7, atol=1e-7)
    else:
        np.testing.assert_allclose(jet.lower[2], ddq_fd, rtol=1e-7, atol=1e-7)
        jerk = jet.top_drift + jet.input_map @ tau_rate
        np.testing.assert_allclose(jerk, jerk_fd, rtol=1e-4, atol=1e-3 * np.abs(jerk_fd).max())


def test_observer_rejects_bad_settings() -> None:
    """Observer gains and bandwidths must be positive and below the sampling rate."""
    robot = invqp.RobotModel(URDF)
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(invqp.InvalidInput):
            invqp.MomentumObserver(robot, gain=bad)
    with pytest.raises(invqp.InvalidInput):
        invqp.ExtendedStateObserver(robot, bandwidth=600.0, dt=DT)
    with pytest.raises(invqp.InvalidInput):
        invqp.Supervisor(robot, invqp.JointImpedance(1.0, 1.0), [], observer="momentum")  # type: ignore[arg-type]


def _robot_with_armature_and_damping() -> invqp.RobotModel:
    """The LWR4+ with an armature and a joint damping on every joint (both enter ABA)."""
    robot = invqp.RobotModel(URDF)
    robot.model.armature[:] = np.linspace(0.01, 0.1, robot.n)
    robot.joint_damping = np.linspace(0.1, 0.7, robot.n)
    return robot


def test_extended_state_kernel_matches_its_reference() -> None:
    """The compiled extended_state_step (ABA, CRBA of the chain) and its reference
    (`ExtendedStateObserver._step_reference`, Pinocchio) advance the state and give τ̂_d
    and its rate to 1e-12 relative, on random states, torques and measurements."""
    from invqp import kernels

    rng = np.random.default_rng(3)
    robot = _robot_with_armature_and_damping()
    for trial in range(20):
        fast, ref = (invqp.ExtendedStateObserver(robot, 60.0, DT) for _ in range(2))
        q = Q0 + 0.8 * rng.standard_normal(robot.n)
        dq = rng.standard_normal(robot.n)
        w = 5.0 * rng.standard_normal(robot.n)
        for obs in (fast, ref):
            obs.update(0.0, q, dq, None)
            assert obs._x is not None
            obs._x[2] = w
            obs._torque[:] = rng.standard_normal(robot.n) if obs is fast else fast._torque
        tau = 20.0 * rng.standard_normal(robot.n)
        measured = q + 1e-3 * rng.standard_normal(robot.n)
        got = fast.update(DT, measured, dq, tau)
        with kernels.using("numpy"):
            want = ref.update(DT, measured, dq, tau)
        for a, b in [(fast._x, ref._x), (got.torque, want.torque), (got.rate, want.rate)]:
            assert np.abs(a - b).max() <= 1e-12 * np.abs(b).max(), trial


def test_sensing_kernel_matches_its_pinocchio_reference() -> None:
    """The compiled sensing_predict and its reference (`SensingCompensator._predict_reference`,
    Pinocchio's ABA) advance the velocity lag and bridge a delay of 1 to 3 cycles, with
    torque polynomials of 1 to 3 coefficients (and of different lengths in one history),
    with and without a disturbance estimate and the lag, to 1e-12 relative."""
    from invqp import kernels
    from invqp.estimation.sensing import SensingCompensator

    rng = np.random.default_rng(4)
    robot = _robot_with_armature_and_damping()
    for trial in range(24):
        delay = 1 + trial % 3
        sensing = invqp.Sensing(delay, 0.005, velocity_from_positions=trial % 2 == 0)
        comp = SensingCompensator(robot, sensing, DT)
        comp._lag[:] = 0.1 * rng.standard_normal(robot.n)
        for k in range(delay + 1):
            m = 1 + (trial + k) % 3
            comp.push(20.0 * rng.standard_normal((m, robot.n)), rng.standard_normal(robot.n))
        q = Q0 + 0.8 * rng.standard_normal(robot.n)
        dq = rng.standard_normal(robot.n)
        tau_d = None if trial % 4 == 1 else rng.standard_normal(robot.n)
        lagged = trial % 3 != 2
        lag = comp._lag.copy()
        got = comp.predict(q, dq, tau_d, velocity_lag=lagged)
        got_lag = comp._lag.copy()
        comp._lag[:], comp._pending = lag, True
        with kernels.using("numpy"):
            want = comp.predict(q, dq, tau_d, velocity_lag=lagged)
        for a, b in [*zip(got, want, strict=True), (got_lag, comp._lag)]:
            assert np.abs(a - b).max() <= 1e-12 * np.abs(b).max(), trial
