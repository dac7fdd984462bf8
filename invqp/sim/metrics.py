"""The figures of merit of a run (docs/reproduction.md, section 7), from its logged time series."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

SETTLE_RADIUS_M = 0.01  # "within 1 cm of its target"
#: a run that ends farther than this from its target is warned of ("stuck") [m]
TARGET_RADIUS_M = 0.05
#: σ₀ [m]: a pose whose controlled frame has a 3 × n translational Jacobian with smallest
#: singular value below σ₀ is called singular (warned of at the end of a run), and below σ₀
#: the force metric is damped (`end_effector_forces`)
SINGULAR_SIGMA_M = 0.01
#: Φ within PHI_TOLERANCE × (1 + |h|) of 0 is on the boundary (Φ's unit is the row's h's
#: unit per sʲ; the relative part covers rows whose h is large): a start there is not
#: "outside the safe set", and a one-cycle activation there is not a chattering pulse
PHI_TOLERANCE = 1e-9
#: the values of `StepReport.status`, in the order of their codes in log.npz "status"
STATUSES = ("ok", "relaxed", "recovering", "stopping", "failed")
#: statuses of a fail-safe stop: the cycle it was triggered and every later one
STOP_STATUSES = ("failed", "stopping")


def end_effector_forces(jacobians: Array, effort: Array) -> Array:
    """The Cartesian force F (N, 3) [N] at a frame from the joint torques without gravity,
    by damped least squares, for every cycle at once.

    F = (J Jᵀ + λ² I)⁻¹ J (τ − g) with J (N, 3, n) [m/rad] the world-aligned translational
    Jacobians and `effort` (N, n) = τ − g [Nm]. The damping λ depends on the smallest
    singular value σ of J: λ² = σ₀² − σ² below σ₀ = `SINGULAR_SIGMA_M`, 0 above it. So F
    is the exact least-squares solution of Jᵀ F = τ − g at regular poses (σ ≥ σ₀), and at
    singular ones the smallest eigenvalue of J Jᵀ + λ² I is σ₀²: a torque e along the
    singular direction gives at most |e| σ/σ₀² ≤ |e|/σ₀ (100 N per Nm) instead of |e|/σ.
    """
    J = np.asarray(jacobians, dtype=float)
    e = np.asarray(effort, dtype=float)
    if J.shape[0] == 0:
        return np.zeros((0, 3))
    A = J @ np.swapaxes(J, 1, 2)  # (N, 3, 3) J Jᵀ
    smallest = np.linalg.eigvalsh(A)[:, 0]  # σ² of the smallest singular value
    damping = np.maximum(SINGULAR_SIGMA_M**2 - np.maximum(smallest, 0.0), 0.0)
    A = A + damping[:, None, None] * np.eye(3)
    rhs = (J @ e[:, :, None])[:, :, 0]
    return np.asarray(np.linalg.solve(A, rhs[:, :, None])[:, :, 0])


def smallest_singular_value(jacobian: Array) -> float:
    """Smallest singular value [m/rad] of a frame's translational Jacobian (3, n)."""
    J = np.asarray(jacobian, dtype=float)
    return float(np.linalg.svd(J, compute_uv=False).min()) if J.size else 0.0


def single_boundary_touches(
    any_active: NDArray[np.bool_], on_boundary: NDArray[np.bool_]
) -> NDArray[np.bool_]:
    """`any_active` without its one-cycle activations whose every active row was on the
    boundary (|Φ| ≤ PHI_TOLERANCE (1 + |h|), `on_boundary` (N,)): e.g. a start with
    Φ(0) = 1e-14, which the correction leaves in the next cycle."""
    a = np.asarray(any_active, bool).copy()
    b = np.asarray(on_boundary, bool)
    if a.size == 0:
        return a
    before = np.concatenate(([False], a[:-1]))
    after = np.concatenate((a[1:], [False]))
    a[a & ~before & ~after & b] = False
    return a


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
    on_boundary: NDArray[np.bool_] | None = None,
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
        on_boundary: (N,) every active row of the cycle had |Φ| ≤ PHI_TOLERANCE (1 + |h|)
            (None: no cycle): a one-cycle activation there is no activation
            (`single_boundary_touches`), so that a start on the boundary is not counted
            as 1/Δt of chattering.

    settle_time_s is measured from the last deactivation; a run that never activates has
    no settling (None), like one whose frame never stays within 1 cm.
    """
    N = len(t)
    if on_boundary is not None:
        any_active = single_boundary_touches(any_active, on_boundary)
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
