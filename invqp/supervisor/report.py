"""What one supervisor cycle did: `StepReport`, its statuses, and the reports of a
supervised cycle and of a cycle of the fail-safe stop."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:  # for annotations only
    from invqp.invariance.cycle_policy import PolicyRows
    from invqp.qp.solution import QPSolution
    from invqp.supervisor.estimate import Estimate

Array = NDArray[np.float64]

#: every `StepReport.status`, in the order of their meaning (see `StepReport`)
STATUSES = ("ok", "relaxed", "recovering", "failed", "stopping")


@dataclass
class StepReport:
    """What one supervisor cycle did.

    Attributes:
        t: time of the cycle [s].
        tau_c: torque applied at the start of the cycle [Nm].
        tau_rate: τ̇_c over the cycle [Nm/s] (augmented; zeros for plain).
        torque_coefficients: (v + 1, n) c_j of the torque over the cycle,
            τ(t + s) = Σ_j c_j s^j / j! for 0 ≤ s ≤ Δt [Nm/sʲ]: (τ_c) plain, (τ_c, τ̇_c)
            for v = 1, the exact Taylor polynomial of the integrator chain for v ≥ 2.
        tau_no: nominal torque [Nm].
        disturbance, disturbance_rate: τ̂_d [Nm] and dτ̂_d/dt [Nm/s] the prediction used
            (zeros without an estimator).
        q, dq: the state the cycle was computed at [rad, rad/s]: the measurement, or its
            prediction to the current time (`Sensing`).
        u, u_no: corrected and nominal input (τ_c for plain, τ_c⁽ᵛ⁾ augmented).
        h: (K,) constraint values [unit] (input rows, r = 0: their value aᵀu + b at the
            input applied);
            phi: (K,) invariance functions Φ(t).
        active: (K,) rows with Φ(t) ≥ 0 or, with lookahead, Φ(t + Δt) ≥ 0;
            corrected: active rows whose bound the nominal input broke.
        backend: who solved: "nominal", "fast_path", "relaxed_newton" (the relaxed QP in
            u alone) or a QP backend name.
        fell_back: the fast path was rejected and a QP solved.
        relaxed, relaxation: the active set was infeasible; largest slack used.
        recovering: (K,) rows inside (h > 0) driven back out by the recovery law.
        slack: (K,) each row's slack in the relaxed problem [unit of h⁽ʳ⁾] (zeros when
            nothing was relaxed).
        cycle_time_s, qp_time_s: wall-clock time of the cycle and of the QP [s].
        estimation_time_s: of which the disturbance estimate and the state prediction [s].
        status: "ok"; "relaxed" (the active set was infeasible and lower priorities gave
            way); "recovering" (rows inside the set are driven out); "failed" (this cycle
            the supervisor could not find a safe torque — the QP failed, the hard rows
            contradict each other, a numerical failure, a state beyond recovery or a
            correction that would make it so — and
            started its fail-safe stop); "stopping" (the stop goes on: braking, then
            holding). Never is the nominal torque passed through in place of a failure.
        stop_reason: why the fail-safe stop started (None while not stopping).
    """

    t: float
    tau_c: Array
    tau_rate: Array
    torque_coefficients: Array
    tau_no: Array
    disturbance: Array
    disturbance_rate: Array
    q: Array
    dq: Array
    u: Array
    u_no: Array
    h: Array
    phi: Array
    active: NDArray[np.bool_]
    corrected: NDArray[np.bool_]
    backend: str
    fell_back: bool
    relaxed: bool
    relaxation: float
    slack: Array
    recovering: NDArray[np.bool_]
    cycle_time_s: float
    qp_time_s: float
    estimation_time_s: float = 0.0
    row_names: list[str] = field(repr=False, default_factory=list)
    status: str = "ok"
    stop_reason: str | None = None

    @property
    def any_active(self) -> bool:
        """At least one constraint is active (Φ ≥ 0)."""
        return bool(self.active.any())


def supervised_report(
    t: float,
    estimate: Estimate,
    coefficients: Array,
    nominal: Array,
    u_no: Array,
    rows: PolicyRows,
    sol: QPSolution,
    in_qp: NDArray[np.bool_],
    row_names: list[str],
) -> StepReport:
    """The report of a supervised cycle: its estimate, the torque polynomial (v + 1, n)
    applied, τ_no … (`nominal`), u_no, the policy's rows (h of the rows on the input
    itself is set here, at u), the QP's solution with the rows it held (`in_qp`, whose
    slack it reports). Its cycle_time_s is 0 here: the supervisor sets it once the report
    is made."""
    v, u, est = len(coefficients) - 1, sol.u, estimate.est
    inputs = rows.inputs
    if inputs is not None:  # rows on the input itself (h = z_nom there): their value at u
        rows.h[inputs] += np.dot(rows.A[inputs], u - u_no)
    slack = np.zeros(len(rows.h))
    if sol.relaxed and sol.slack is not None:
        slack[in_qp] = sol.slack
    if est is None:
        disturbance = disturbance_rate = np.zeros(len(u_no))
    else:
        disturbance, disturbance_rate = est.torque, est.rate
    if v == 0:
        tau_c, tau_rate = u, np.zeros(len(u_no))
    else:
        tau_c, tau_rate = coefficients[0].copy(), np.array(coefficients[1])
    corrected = rows.z_nom > rows.z_pol + 1e-12  # active rows whose bound u_no broke
    corrected &= rows.active
    status = "relaxed" if sol.relaxed else "recovering" if rows.any_recovering else "ok"
    return StepReport(
        t=t,
        tau_c=tau_c,
        tau_rate=tau_rate,
        torque_coefficients=coefficients,
        tau_no=nominal[0],
        disturbance=disturbance,
        disturbance_rate=disturbance_rate,
        q=estimate.q,
        dq=estimate.dq,
        u=u,
        u_no=u_no,
        h=rows.h,
        phi=rows.phi,
        active=rows.active,
        corrected=corrected,
        backend=sol.backend,
        fell_back=sol.fell_back,
        relaxed=sol.relaxed,
        relaxation=sol.relaxation,
        slack=slack,
        recovering=rows.recovering,
        cycle_time_s=0.0,
        estimation_time_s=estimate.time_s,
        qp_time_s=sol.solve_time_s,
        row_names=row_names,
        status=status,
    )


def stopping_report(
    t: float,
    estimate: Estimate,
    coefficients: Array,
    tau_rate: Array,
    tau_no: Array,
    h: Array,
    row_names: list[str],
    status: str,
    reason: str | None,
) -> StepReport:
    """The report of a cycle of the fail-safe stop (status "failed" or "stopping"): no row
    active, Φ unknown (NaN); u is τ_c (plain) or τ̇_c (augmented); cycle_time_s 0 (set by
    the caller once the report is made)."""
    v, n, K, est = len(coefficients) - 1, len(tau_rate), len(h), estimate.est
    zeros = np.zeros(n)
    tau_c = coefficients[0].copy()
    u = tau_c if v == 0 else tau_rate
    return StepReport(
        t=t,
        tau_c=tau_c,
        tau_rate=tau_rate,
        torque_coefficients=coefficients,
        tau_no=tau_no,
        disturbance=zeros if est is None else est.torque,
        disturbance_rate=zeros if est is None else est.rate,
        q=estimate.q,
        dq=estimate.dq,
        u=u,
        u_no=u.copy(),
        h=h,
        phi=np.full(K, np.nan),
        active=np.zeros(K, bool),
        corrected=np.zeros(K, bool),
        backend="fail_safe_stop",
        fell_back=False,
        relaxed=False,
        relaxation=0.0,
        slack=np.zeros(K),
        recovering=np.zeros(K, bool),
        cycle_time_s=0.0,
        estimation_time_s=estimate.time_s,
        qp_time_s=0.0,
        row_names=row_names,
        status=status,
        stop_reason=reason,
    )
