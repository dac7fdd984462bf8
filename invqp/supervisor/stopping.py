"""The supervisor's side of the fail-safe stop (`invqp.supervisor.fail_safe`): when a
state is beyond recovery, and one cycle of the stop with its report."""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from invqp.exceptions import InvalidInput, NumericalFailure
from invqp.supervisor.estimate import Estimate
from invqp.supervisor.report import StepReport, stopping_report

if TYPE_CHECKING:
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
    times = (start, time.perf_counter())
    report = stopping_report(
        t, estimate, coefficients, tau_rate, tau_no, h, times, sup.row_names, status,
        sup._stop.reason,
    )  # fmt: skip
    return report.tau_c, report
