"""The supervisor's side of the fail-safe stop (`invqp.supervisor.fail_safe`): when a
state is beyond recovery, when a plain correction would put it there, and one cycle of
the stop with its report."""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from invqp.estimation.sensing import mean_weights
from invqp.exceptions import InvalidInput, NumericalFailure
from invqp.supervisor.estimate import Estimate
from invqp.supervisor.report import StepReport, stopping_report

if TYPE_CHECKING:
    from invqp.robot.dynamics import Dynamics
    from invqp.supervisor.supervisor import Supervisor

Array = NDArray[np.float64]


def beyond_recovery(sup: Supervisor, dq: Array) -> str | None:
    """Why the measured state is beyond recovery (a joint faster than stop_speed × its
    velocity limit [rad/s]), or None."""
    limit = sup._stop_speed
    if limit is None:
        return None
    over = np.abs(dq) > limit
    if not np.count_nonzero(over):
        return None
    j = int(np.argmax(np.abs(dq) / limit))
    return (
        f"state beyond recovery: joint {sup.robot.joint_names[j]} at {dq[j]:.3g} rad/s, "
        f"beyond {sup.stop_speed:g} × its velocity limit ({limit[j]:.3g} rad/s)"
    )


def spun_by_correction(
    sup: Supervisor, dyn: Dynamics, dq: Array, u: Array, u_no: Array
) -> str | None:
    """Why the corrected input u may not be applied, or None: the model predicts that the
    cycle's torque under u spins a joint beyond recovery (stop_speed × its velocity limit
    [rad/s]) by the next sample, faster than under the nominal input u_no. Plain: u is the
    torque held [Nm]; augmented: u = τ_c⁽ᵛ⁾ and the torque is the chain's polynomial over
    the cycle, of mean Σ_j τ_c⁽ʲ⁾ Δtʲ/(j+1)! + u Δtᵛ/(v+1)!. A torque step (plain) or a
    ramp within a user's torque-rate limit (augmented) is not bounded by the rows: a light
    wrist that no speed row holds can reach 40–100 rad/s within one cycle of a correction
    (fuzz seeds 2030 and 2032); the fail-safe stop brakes instead."""
    limit = sup._stop_speed
    if limit is None:
        return None
    # q̇(t + Δt) = q̇ + Δt M⁻¹(τ̄ − nle), the cycle's mean torque τ̄ = held + w u affine in the
    # input: held = 0, w = 1 (plain); held = Σ_{j<v} τ_c⁽ʲ⁾ Δtʲ/(j+1)!, w = Δtᵛ/(v+1)!
    dt, v, Minv = sup.dt, sup.degree, dyn.Minv
    if v:
        chain = sup.chain.values
        assert chain is not None
        weights = mean_weights(v + 1, dt)
        free = (chain[0] if v == 1 else np.dot(weights[:v], chain)) - dyn.nle
        w = float(weights[v])
    else:
        free, w = -dyn.nle, 1.0
    free *= dt
    speed = np.abs(np.dot(Minv, free + (dt * w) * u) + dq)  # q̇(t + Δt) under u
    over = speed > limit
    if not np.count_nonzero(over):
        return None
    nominal = np.abs(np.dot(Minv, free + (dt * w) * u_no) + dq)
    worse = over & (speed > nominal)
    if not np.count_nonzero(worse):
        return None
    j = int(np.argmax(np.where(worse, speed / limit, 0.0)))
    return (
        f"the correction would spin joint {sup.robot.joint_names[j]} to {speed[j]:.3g} rad/s "
        f"by the next sample (the nominal torque: {nominal[j]:.3g} rad/s), beyond "
        f"{sup.stop_speed:g} × its velocity limit ({limit[j]:.3g} rad/s)"
    )


def stopping_cycle(
    sup: Supervisor, start: float, t: float, estimate: Estimate, status: str
) -> tuple[Array, StepReport]:
    """A cycle of the fail-safe stop (`FailSafeStop.cycle`) from the torque applied now.
    The rows' values are still computed for monitoring where they can be (NaN else)."""
    robot, v, n, K = sup.robot, sup.degree, sup.robot.n, sup.rows
    q, dq = estimate.q, estimate.dq
    M, g = robot.inertia(q), robot.gravity(q)
    if v and sup.chain.values is not None:
        tau_now = sup.chain.values[0].copy()
    elif sup._previous_torque is not None:
        tau_now = sup._previous_torque.copy()
    else:
        tau_now = g.copy()
    tau_c, tau_rate, coefficients, tau_next = sup._stop.cycle(tau_now, q, dq, M, g, v)
    if v:
        sup.chain.values = np.zeros((v, n))
        sup.chain.values[0] = tau_next
    try:
        tau_no = sup.controller.torques(t, q, dq, None, 0)[0]
        h = sup.values(t, q, dq, tau=tau_c, previous_tau=sup._previous_torque)
    except (InvalidInput, NumericalFailure, FloatingPointError, np.linalg.LinAlgError):
        tau_no, h = np.full(n, np.nan), np.full(K, np.nan)
    if sup.estimator.keeps_history:
        sup.estimator.push_applied(robot.dynamics(q, dq), coefficients)
    sup._previous_torque = coefficients[0].copy() if v == 0 else None
    report = stopping_report(
        t, estimate, coefficients, tau_rate, tau_no, h, sup.row_names, status, sup._stop.reason,
    )  # fmt: skip
    report.cycle_time_s = time.perf_counter() - start  # the report's making included
    return report.tau_c, report
