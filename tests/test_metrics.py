"""compute_metrics on synthetic series whose every figure is known by hand (reproduction.md §7)."""

from __future__ import annotations

import numpy as np
import pytest

from invqp.sim.metrics import SETTLE_RADIUS_M, activation_pulses, compute_metrics, torque_steps

DT = 0.1
N = 10
T = DT * np.arange(N)  # 0.0, 0.1, …, 0.9 s


def metrics(
    active: list[int] | None = None,
    tau: np.ndarray | None = None,
    force: np.ndarray | None = None,
    h: np.ndarray | None = None,
    error: np.ndarray | None = None,
    cycle_s: np.ndarray | None = None,
    fallbacks: list[int] | None = None,
    relaxed: list[int] | None = None,
) -> dict:
    """compute_metrics on the 10-sample series T with neutral defaults for what is not given."""
    zeros = np.zeros(N, bool)
    return compute_metrics(
        T,
        np.zeros((N, 2)) if tau is None else tau,
        np.zeros((N, 3)) if force is None else force,
        np.full((N, 1), -0.1) if h is None else h,
        zeros if active is None else np.array(active, bool),
        np.zeros(N) if error is None else error,
        np.full(N, 1e-4) if cycle_s is None else cycle_s,
        zeros if fallbacks is None else np.array(fallbacks, bool),
        zeros if relaxed is None else np.array(relaxed, bool),
    )


def test_pulses_count_off_to_on_transitions():
    """Three separate activation runs are three pulses; an active first sample counts too."""
    assert activation_pulses(np.array([0, 1, 1, 0, 1, 0, 0, 1, 0, 0], bool)) == 3
    assert activation_pulses(np.array([1, 1, 0, 1], bool)) == 2
    assert activation_pulses(np.zeros(5, bool)) == 0
    assert activation_pulses(np.zeros(0, bool)) == 0


def test_chattering_is_pulses_over_first_activation_to_last_deactivation():
    """3 pulses from t = 0.1 s (first on) to t = 0.8 s (first off after the last on): 3/0.7 Hz."""
    m = metrics(active=[0, 1, 1, 0, 1, 0, 0, 1, 0, 0])
    assert m["activation_pulses"] == 3
    assert m["first_activation_s"] == pytest.approx(0.1)
    assert m["chattering_hz"] == pytest.approx(3 / 0.7)


def test_chattering_when_still_active_at_the_end():
    """Active through the last sample: the last deactivation is one period after it."""
    m = metrics(active=[0, 0, 0, 0, 0, 1, 1, 0, 1, 1])
    assert m["first_activation_s"] == pytest.approx(0.5)
    assert m["chattering_hz"] == pytest.approx(2 / (0.9 + DT - 0.5))


def test_single_long_activation_is_one_pulse_over_its_length():
    """One activation from 0.2 s to 0.6 s (off again at 0.6 s) is 1 pulse in 0.4 s: 2.5 Hz."""
    m = metrics(active=[0, 0, 1, 1, 1, 1, 0, 0, 0, 0])
    assert m["activation_pulses"] == 1
    assert m["chattering_hz"] == pytest.approx(2.5)


def test_never_active_gives_none_for_activation_figures():
    """Without any activation, chattering and first activation are null and there are 0 pulses."""
    m = metrics()
    assert m["chattering_hz"] is None
    assert m["first_activation_s"] is None
    assert m["activation_pulses"] == 0


def test_max_torque_step_is_the_largest_infinity_norm_of_the_difference():
    """Steps (3, −4) and (0.5, 0) give ‖Δτ‖∞ = 4 (not the 2-norm 5), and torque_steps lists them."""
    tau = np.zeros((N, 2))
    tau[3:] += [3.0, -4.0]  # step at k = 3
    tau[7:] += [0.5, 0.0]  # step at k = 7
    steps = torque_steps(tau)
    assert steps.shape == (N - 1,)
    assert steps[2] == pytest.approx(4.0) and steps[6] == pytest.approx(0.5)
    assert np.count_nonzero(steps) == 2
    assert metrics(tau=tau)["max_torque_step_Nm"] == pytest.approx(4.0)


def test_constant_torque_has_zero_step_and_short_series_have_none_to_take():
    """A constant torque has max step 0; a single sample has no step at all."""
    assert metrics(tau=np.full((N, 2), 7.0))["max_torque_step_Nm"] == 0.0
    assert torque_steps(np.ones((1, 7))).size == 0


def test_force_integrals_and_peak():
    """∫|F_z| dt and ∫‖F‖ dt are Σ·Δt (each sample held one period); max |F_z| drops the sign."""
    force = np.zeros((N, 3))
    force[:, 0] = 3.0  # ‖(3, 0, ±4)‖ = 5 where F_z = ±4
    force[2, 2], force[3, 2], force[4, 2] = 4.0, -4.0, -6.0
    m = metrics(force=force)
    assert m["integrated_abs_force_Ns"] == pytest.approx((4 + 4 + 6) * DT)
    norms = 3.0 * (N - 3) + 5.0 + 5.0 + np.hypot(3.0, 6.0)
    assert m["integrated_force_norm_Ns"] == pytest.approx(norms * DT)
    assert m["max_abs_force_N"] == pytest.approx(6.0)


def test_constant_force_integrates_to_force_times_duration():
    """F_z = −2 N over 10 periods of 0.1 s is 2 Ns of |F_z| and of ‖F‖."""
    force = np.tile([0.0, 0.0, -2.0], (N, 1))
    m = metrics(force=force)
    assert m["integrated_abs_force_Ns"] == pytest.approx(2.0)
    assert m["integrated_force_norm_Ns"] == pytest.approx(2.0)


def test_max_violation_is_the_largest_h_over_rows_and_time():
    """max h over all distance rows and cycles (positive: inside the margin); none without rows."""
    h = np.full((N, 3), -0.2)
    h[4, 1] = 0.003
    h[6, 2] = -0.001
    assert metrics(h=h)["max_violation_m"] == pytest.approx(0.003)
    assert metrics(h=np.full((N, 2), -0.05))["max_violation_m"] == pytest.approx(-0.05)
    assert metrics(h=np.zeros((N, 0)))["max_violation_m"] is None


def test_settle_time_after_the_last_deactivation():
    """Off at 0.5 s, out of the 1 cm ball until 0.7 s, inside from 0.8 s on: settled 0.3 s later."""
    error = np.array([0.0, 0.0, 0.05, 0.05, 0.05, 0.04, 0.005, 0.02, 0.009, 0.0])
    m = metrics(active=[0, 0, 1, 1, 1, 0, 0, 0, 0, 0], error=error)
    assert m["settle_time_s"] == pytest.approx(0.8 - 0.5)


def test_settle_time_zero_when_already_inside_at_deactivation():
    """Inside the 1 cm ball from the deactivation on: settle time 0."""
    error = np.full(N, 0.5 * SETTLE_RADIUS_M)
    m = metrics(active=[0, 1, 1, 0, 0, 0, 0, 0, 0, 0], error=error)
    assert m["settle_time_s"] == pytest.approx(0.0)


def test_settle_time_none_when_never_back_or_active_to_the_end():
    """Null when the frame ends outside 1 cm, or when the run ends while still active."""
    far = np.full(N, 0.02)
    assert metrics(active=[0, 1, 0, 0, 0, 0, 0, 0, 0, 0], error=far)["settle_time_s"] is None
    near = np.zeros(N)
    assert metrics(active=[0, 0, 0, 0, 0, 0, 0, 0, 1, 1], error=near)["settle_time_s"] is None
    assert metrics(error=far)["settle_time_s"] is None  # never active, never at the target
    assert metrics(error=near)["settle_time_s"] is None  # never active: nothing to settle from


def test_cycle_counts_and_times():
    """cycles = N; median and p99 (linear interpolation) of 1…10 µs are 5.5 and 9.91 µs."""
    m = metrics(cycle_s=1e-6 * np.arange(1, N + 1))
    assert m["cycles"] == N
    assert m["cycle_time_us_median"] == pytest.approx(5.5)
    assert m["cycle_time_us_p99"] == pytest.approx(9.91)


def test_fallback_and_relaxed_counts():
    """qp_fallbacks and relaxed_cycles count the flagged cycles."""
    m = metrics(fallbacks=[0, 1, 1, 0, 0, 0, 1, 0, 0, 0], relaxed=[0, 0, 0, 0, 1, 0, 0, 0, 0, 0])
    assert m["qp_fallbacks"] == 3
    assert m["relaxed_cycles"] == 1
    assert metrics()["qp_fallbacks"] == 0 and metrics()["relaxed_cycles"] == 0


def test_metrics_are_plain_json_types():
    """Every value is a Python float, int or None (metrics.json is written with json.dumps)."""
    m = metrics(active=[0, 1, 0, 1, 0, 0, 0, 0, 0, 0], fallbacks=[1] + [0] * 9)
    for key, value in m.items():
        assert value is None or type(value) in (int, float), (key, type(value))
