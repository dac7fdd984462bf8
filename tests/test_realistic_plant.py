"""Closed loop at 500 Hz against a Pinocchio plant that is not the supervisor's model
(masses ×1.1, joint friction), and the sensing compensation (delay, q̇ from positions)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from lwr4 import HOLD, Q0, URDF

import invqp
from invqp.estimation.sensing import ramp_mean, ramp_value
from invqp.sim.plants.pinocchio import PinocchioPlant, scaled_masses

DT = 0.002
FRICTION = [0.02, 0.02, 0.02, 0.02, 0.0, 0.0, 0.0]  # [Nm] smoothed Coulomb (see docs)
DAMPING = [0.5, 0.5, 0.5, 0.5, 0.05, 0.01, 0.0]  # [Nms/rad] viscous, unknown to the model


def supervisor(
    robot: invqp.RobotModel,
    degree: int,
    motion: invqp.geometry.Motion | None = None,
    **kw: object,
) -> invqp.Supervisor:
    """The paper's set-up: ee sphere 0.1 m, ball 0.2 m at 0.1 m/s passing 0.156 m below
    (or moving as `motion`)."""
    p0, _ = robot.frame_placement(Q0, "lwr_link_7")
    start = p0 + np.array([0.0, -0.35, -0.156])
    motion = invqp.Linear(start, [0.0, 0.1, 0.0]) if motion is None else motion
    ball = invqp.Obstacle("ball", invqp.Sphere(0.2), motion)
    ee = invqp.RobotBody("ee", "lwr_link_7", invqp.Sphere(0.1))
    return invqp.Supervisor(
        robot,
        invqp.CartesianImpedance("lwr_link_7", 300.0, 100.0, **HOLD),  # type: ignore[arg-type]
        [invqp.DistanceConstraint([ee])],
        [ball],
        degree=degree,
        dt=DT,
        weight="inverse_inertia",
        **kw,  # type: ignore[arg-type]
    )


def run(sup: invqp.Supervisor, plant: PinocchioPlant, duration: float) -> dict[str, float]:
    """Closed loop; the largest true h [m] and the worst predicted-state error."""
    worst, state_err = -np.inf, 0.0
    for _ in range(int(round(duration / DT))):
        t, q_m, dq_m = plant.measure()
        _, q, dq = plant.true_state()
        tau, rep = sup.step(t, q_m, dq_m)
        worst = max(worst, float(sup.values(t, q, dq)[0]))
        state_err = max(state_err, float(np.abs(rep.q - q).max()))
        assert np.isfinite(tau).all() and np.abs(dq).max() < 20.0
        plant.apply(tau, coefficients=rep.torque_coefficients)
    return {"h": worst, "q_err": state_err}


@pytest.mark.parametrize("degree", [0, 1])
def test_observer_keeps_both_supervisors_safe_on_a_wrong_model(degree: int) -> None:
    """Masses ×1.1, viscous and Coulomb joint friction the model lacks: with the momentum
    observer both
    supervisors keep h ≤ 1 mm; without it the same run breaks the constraint more."""
    robot = invqp.RobotModel(URDF)
    results = {}
    for observer in (True, False):
        true = scaled_masses(robot, 1.1, DAMPING)
        plant = PinocchioPlant(true, Q0, friction=FRICTION, substeps=4)
        obs = invqp.MomentumObserver(robot, 100.0) if observer else None
        results[observer] = run(supervisor(robot, degree, observer=obs), plant, 3.2)["h"]
    assert results[True] <= 1e-3
    assert results[False] > results[True] + 1e-4


@pytest.mark.parametrize("sensing", ["delay", "positions"])
def test_prediction_recovers_the_current_state(sensing: str) -> None:
    """Two cycles of delay, or q̇ from positions through a 5 ms filter: the supervisor's
    predicted state is far closer to the true one than the raw reading."""
    robot = invqp.RobotModel(URDF)
    kw = (
        {"delay_cycles": 2}
        if sensing == "delay"
        else {"velocity_from_positions": True, "velocity_filter": 0.005}
    )
    plant = PinocchioPlant(robot, Q0, substeps=4, **kw)  # type: ignore[arg-type]
    sup = supervisor(robot, 1, sensing=invqp.Sensing(**kw))  # type: ignore[arg-type]
    raw_err = pred_err = 0.0
    for _ in range(int(1.6 / DT)):
        t, q_m, dq_m = plant.measure()
        _, q, dq = plant.true_state()
        _, rep = sup.step(t, q_m, dq_m)
        raw_err = max(raw_err, float(np.abs(np.concatenate((q_m - q, dq_m - dq))).max()))
        pred_err = max(pred_err, float(np.abs(np.concatenate((rep.q - q, rep.dq - dq))).max()))
        plant.apply(rep.tau_c, coefficients=rep.torque_coefficients)
    assert raw_err > 1e-3
    assert pred_err < 0.1 * raw_err


def test_observer_pairs_with_filtered_velocity() -> None:
    """On a matched model with q̇ from filtered positions, the momentum observer paired with
    torques of the same age and filtering sees (almost) no disturbance; unpaired it does."""
    robot = invqp.RobotModel(URDF)
    kw = {"velocity_from_positions": True, "velocity_filter": 0.005}
    peaks = {}
    for paired in (True, False):
        plant = PinocchioPlant(robot, Q0, substeps=4, **kw)  # type: ignore[arg-type]
        sup = supervisor(
            robot,
            0,
            observer=invqp.MomentumObserver(robot, 100.0),
            sensing=invqp.Sensing(**kw),  # type: ignore[arg-type]
            compensate_sensing=paired,
        )
        peak = 0.0
        for _ in range(int(2.4 / DT)):  # the plain supervisor's torque jumps at contact
            t, q_m, dq_m = plant.measure()
            tau, rep = sup.step(t, q_m, dq_m)
            peak = max(peak, float(np.abs(rep.disturbance).max()))
            plant.apply(tau, coefficients=rep.torque_coefficients)
        peaks[paired] = peak
    assert peaks[True] < 0.3 * peaks[False]


def test_measured_rate_uses_k_identity_in_the_implicit_step() -> None:
    """nominal_rate="measured": u_no = (Δτ_no/Δt − k(τ_c − τ_no)) / (1 + Δt k)."""
    robot = invqp.RobotModel(URDF)
    sup = supervisor(robot, 1, nominal_rate="measured", gains=[3.0])
    plant = PinocchioPlant(robot, Q0 + 0.05, substeps=4)
    reps = []
    for _ in range(3):
        t, q, dq = plant.measure()
        _, rep = sup.step(t, q, dq)
        reps.append(rep)
        plant.apply(rep.tau_c, coefficients=rep.torque_coefficients)
    a, b = reps[1], reps[2]
    rate = (b.tau_no - a.tau_no) / DT
    expected = (rate - 3.0 * (b.tau_c - b.tau_no)) / (1.0 + DT * 3.0)
    np.testing.assert_allclose(b.u_no, expected, rtol=1e-10, atol=1e-10)


@pytest.mark.parametrize("degree", [2, 3])
def test_chain_takes_the_exact_taylor_step_the_plant_applies(degree: int) -> None:
    """v ≥ 2: the next τ_c, τ̇_c, … are the derivatives of this cycle's torque polynomial at
    Δt, and the plant's substep torques are that polynomial's exact means."""
    robot = invqp.RobotModel(URDF)
    sup = supervisor(robot, degree)
    plant = PinocchioPlant(robot, Q0 + 0.05, substeps=4)
    prev = None
    for _ in range(4):
        t, q, dq = plant.measure()
        _, rep = sup.step(t, q, dq)
        if prev is not None:
            c = prev.torque_coefficients
            np.testing.assert_allclose(rep.tau_c, ramp_value(c, DT), rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(rep.tau_rate, ramp_value(c[1:], DT), rtol=1e-12, atol=1e-9)
        plant.apply(rep.tau_c, coefficients=rep.torque_coefficients)
        prev = rep
    c = prev.torque_coefficients  # type: ignore[union-attr]
    assert c.shape == (degree + 1, 7)
    # the mean over the cycle of the polynomial equals the mean of 4 substep means
    h = DT / 4
    sub = [
        ramp_mean(np.array([ramp_value(c[j:], i * h) for j in range(len(c))]), h) for i in range(4)
    ]
    np.testing.assert_allclose(np.mean(sub, axis=0), ramp_mean(c, DT), rtol=1e-12)
    assert math.isfinite(float(np.abs(c).max()))


def downward_speed_run(degree: int, safe_start: bool) -> float:
    """A target 0.2 m below the start and a 0.05 m/s downward speed limit from t = 0:
    the largest downward speed [m/s] over 1 s (true state)."""
    robot = invqp.RobotModel(URDF)
    p0, _ = robot.frame_placement(Q0, "lwr_link_7")
    ctrl = invqp.CartesianImpedance(
        "lwr_link_7",
        300.0,
        100.0,
        target=p0 - [0.0, 0.0, 0.2],
        **HOLD,  # type: ignore[arg-type]
    )
    limit = invqp.CartesianSpeedConstraint("lwr_link_7", 0.05, directions=[[0.0, 0.0, -1.0]])
    sup = invqp.Supervisor(robot, ctrl, [limit], degree=degree, dt=DT, weight="inverse_inertia")
    plant = PinocchioPlant(robot, Q0, substeps=4)
    if not safe_start and degree:
        sup.reset(ctrl.torques(0.0, Q0, np.zeros(7), None, 0)[0])  # the paper's τ_c(0) = τ_no
    fastest = 0.0
    for _ in range(int(1.0 / DT)):
        t, q, dq = plant.measure()
        tau, rep = sup.step(t, q, dq)
        J = robot.frame_jacobian(q, "lwr_link_7")[:3]
        fastest = max(fastest, float(-(J @ dq)[2]))
        plant.apply(tau, coefficients=rep.torque_coefficients)
    return fastest


def test_safe_start_keeps_a_speed_limit_from_the_first_cycle() -> None:
    """Augmented: τ_c(0) = τ_no starts outside the augmented safe set and the downward speed
    overshoots its limit; the safe start keeps it, as the plain supervisor does."""
    limit = 0.05
    assert downward_speed_run(1, safe_start=False) > limit + 0.05
    assert downward_speed_run(1, safe_start=True) <= limit + 1e-3
    assert downward_speed_run(0, safe_start=True) <= limit + 1e-3


def test_recovery_from_inside_within_two_seconds() -> None:
    """Starting 5 cm inside a static ball, both supervisors bring h ≤ 0 within 2 s and
    report the rows they are recovering."""
    robot = invqp.RobotModel(URDF)
    p0, _ = robot.frame_placement(Q0, "lwr_link_7")
    inside = invqp.Static(p0 - [0.0, 0.0, 0.25])  # 5 cm inside the 0.3 m safety distance
    for degree in (0, 1):
        sup = supervisor(robot, degree, inside)
        plant = PinocchioPlant(robot, Q0, substeps=4)
        first_out, recovering = None, False
        for _ in range(int(2.0 / DT)):
            t, q, dq = plant.measure()
            tau, rep = sup.step(t, q, dq)
            recovering |= bool(rep.recovering.any())
            if first_out is None and sup.values(t, q, dq)[0] <= 0.0:
                first_out = t
            plant.apply(tau, coefficients=rep.torque_coefficients)
        assert recovering and first_out is not None and first_out < 2.0
        if degree:
            assert any("start outside" in w for w in sup.start_warnings)


@pytest.mark.parametrize("degree", [0, 1])
def test_margin_covers_coulomb_friction_the_observer_cannot_follow(degree: int) -> None:
    """Masses ×1.1 and Coulomb friction [1, 1, 1, 1, 0.4, 0.1, 0.1] Nm: the observer alone
    lets the ball in (augmented 2.9 mm; plain 0.67 mm since rows outside their set are
    restored, 3.4 mm before); with the realistic scene's settings (0.3 Nm margin on joints
    1–4, γ = −10, augmented k₀ = 10) both supervisors keep h ≤ 1 mm, 5× below that."""
    robot = invqp.RobotModel(URDF)
    friction = [1.0, 1.0, 1.0, 1.0, 0.4, 0.1, 0.1]
    real = {"gamma": -10.0, "disturbance_margin": [0.3] * 4 + [0.0] * 3}
    if degree:
        real["gains"] = [10.0]
    worst = {}
    for name, kw in (("observer", {}), ("real", real)):
        plant = PinocchioPlant(scaled_masses(robot, 1.1, DAMPING), Q0, friction=friction)
        obs = invqp.MomentumObserver(robot, 100.0)
        worst[name] = run(supervisor(robot, degree, observer=obs, **kw), plant, 3.2)["h"]
    assert worst["observer"] > (1e-3 if degree else 5e-4)
    assert worst["real"] <= 1e-3 and worst["observer"] > 5.0 * max(worst["real"], 1e-4)
