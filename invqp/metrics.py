"""The figures of merit of a run (docs/reproduction.md, section 7), from its logged time series."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

SETTLE_RADIUS_M = 0.01  # "within 1 cm of its target"


def torque_steps(tau_c: Array) -> Array:
    """‖τ_c,k+1 − τ_c,k‖∞ of every cycle (N − 1,) [Nm]."""
    if len(tau_c) < 2:
        return np.zeros(0)
    return np.abs(np.diff(tau_c, axis=0)).max(axis=1)


def activation_pulses(any_active: NDArray[np.bool_]) -> int:
    """Number of off→on transitions of "any constraint active" (an active first sample
    counts as one)."""
    a = np.asarray(any_active, bool)
    if a.size == 0:
        return 0
    return int(a[0]) + int(np.count_nonzero(a[1:] & ~a[:-1]))


def compute_metrics(
    t: Array,
    tau_c: Array,
    force: Array,
    distance_h: Array,
    any_active: NDArray[np.bool_],
    frame_error: Array,
    cycle_time_s: Array,
    fallbacks: NDArray[np.bool_],
    relaxed: NDArray[np.bool_],
) -> dict[str, Any]:
    """The metrics of docs/reproduction.md, section 7.

    Args:
        t: (N,) cycle times [s] (uniform period).
        tau_c: (N, n) applied torque at each cycle start [Nm].
        force: (N, 3) Cartesian force at the controlled frame from τ_c − g [N].
        distance_h: (N, k) h of every distance-constraint row [m] (k may be 0).
        any_active: (N,) some constraint active (Φ ≥ 0).
        frame_error: (N,) distance of the controlled frame from its target [m].
        cycle_time_s: (N,) wall-clock time of each supervisor cycle [s].
        fallbacks, relaxed: (N,) QP fallback / relaxation flags.

    settle_time_s is measured from the last deactivation; a run that never activates has
    no settling (None), like one whose frame never stays within 1 cm.
    """
    N = len(t)
    dt = float(t[1] - t[0]) if N > 1 else 0.0
    fz = np.abs(force[:, 2]) if N else np.zeros(0)
    norm = np.linalg.norm(force, axis=1) if N else np.zeros(0)
    active_idx = np.flatnonzero(any_active)
    first = float(t[active_idx[0]]) if active_idx.size else None
    pulses = activation_pulses(any_active)
    chattering = None
    settle = None
    if active_idx.size:
        last = active_idx[-1]
        # "last deactivation": the first inactive sample after the last active one
        t_end = float(t[last + 1]) if last + 1 < N else float(t[last]) + dt
        span = t_end - float(t[active_idx[0]])
        chattering = pulses / span if span > 0 else None
        after = frame_error[last + 1 :] < SETTLE_RADIUS_M
        if after.size and after[-1]:
            outside = np.flatnonzero(~after)
            start = outside[-1] + 1 if outside.size else 0
            settle = float(t[last + 1 + start] - t_end)
    max_violation = float(distance_h.max()) if distance_h.size else None
    steps = torque_steps(tau_c)
    us = cycle_time_s * 1e6
    return {
        "max_violation_m": max_violation,
        "integrated_abs_force_Ns": float(fz.sum() * dt),
        "integrated_force_norm_Ns": float(norm.sum() * dt),
        "max_abs_force_N": float(fz.max()) if N else 0.0,
        "chattering_hz": chattering,
        "activation_pulses": pulses,
        "first_activation_s": first,
        "max_torque_step_Nm": float(steps.max()) if steps.size else 0.0,
        "settle_time_s": settle,
        "cycles": int(N),
        "cycle_time_us_median": float(np.median(us)) if N else None,
        "cycle_time_us_p99": float(np.percentile(us, 99)) if N else None,
        "qp_fallbacks": int(np.count_nonzero(fallbacks)),
        "relaxed_cycles": int(np.count_nonzero(relaxed)),
    }
