"""The safe start of the augmented supervisor: τ_c(0) for a new integrator chain.

The torque nearest τ_no (in the QP's norm) with every row's Φ(0) ≤ 0 where a torque can
achieve it. At degree 0 each row's h⁽ᵇ⁾ (b = r − v, where the torque enters) is affine in
τ_c, h⁽ᵇ⁾ = aᵀτ_c + c, and Φ of the augmented row, with h⁽ᵇ⁾ as its last derivative, is
non-decreasing in it: bisection gives the largest admissible h⁽ᵇ⁾, and one QP on τ_c meets
all rows. Rows that no h⁽ᵇ⁾ can bring to Φ ≤ 0 (a start inside the set) are left out and
named in the warnings.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
from numpy.typing import NDArray

from invqp.controllers.controller import NominalController
from invqp.exceptions import NumericalFailure
from invqp.geometry import ObstacleState
from invqp.invariance.functions import phi_rows
from invqp.qp import CorrectiveQP
from invqp.supervisor.rows import ConstraintRows

Array = NDArray[np.float64]


def largest_admissible(d: Array, x: Array, g: Array) -> Array:
    """Per row, the largest value X of the derivative appended to d with Φ([d, X]) ≤ 0,
    found by bisection (Φ is non-decreasing in its last derivative); +inf when any X is,
    NaN when none is (Φ > 0 however negative X)."""
    k = len(x)
    if d.shape[1] == 0:  # the row is the torque itself: Φ = X
        return np.zeros(k)
    scale = 1.0 + np.abs(x)
    lo, hi = x - 1e6 * scale, x + 1e6 * scale

    def phi(value: Array) -> Array:
        return phi_rows(np.column_stack((d, value)), g)

    out = np.full(k, np.nan)
    feasible = phi(lo) <= 0.0
    always = phi(hi) <= 0.0
    out[always] = np.inf
    todo = feasible & ~always
    a, b = lo.copy(), hi.copy()
    for _ in range(80):
        mid = 0.5 * (a + b)
        good = phi(mid) <= 0.0
        a = np.where(good, mid, a)
        b = np.where(good, b, mid)
    out[todo] = a[todo]
    return out


def safe_start(
    rows: ConstraintRows,
    controller: NominalController,
    qp: CorrectiveQP,
    inverse_inertia: bool,
    t: float,
    q: Array,
    dq: Array,
    states: Mapping[str, ObstacleState],
    tau_d: Array | None,
) -> tuple[Array, list[str]]:
    """τ_c(0) [Nm] at (t, q, q̇) and why it could not be made safe (empty: it was).

    Args:
        rows: the supervisor's rows; controller: its nominal controller; qp: its QP,
            weighted by M⁻¹ when `inverse_inertia`.
        states: the obstacles' states; tau_d: τ̂_d [Nm] or None.

    Raises:
        NumericalFailure: a constraint's terms are not finite.
    """
    robot = rows.robot
    tau_no = controller.torques(t, q, dq, None, 0)[0]
    warnings: list[str] = []
    if not len(rows):
        return tau_no, warnings
    dyn = robot.dynamics(q, dq, disturbance=tau_d)
    terms = rows.terms(t, q, dq, dyn, np.zeros((0, robot.n)), states, 0)
    G, bounds, prio, bad = [], [], [], []
    for i, (tm, c) in enumerate(zip(terms, rows.constraints, strict=True)):
        d, g = tm.derivatives, rows.gamma[rows.rows_of(i)]
        if not math.isfinite(d.sum() + tm.rows.sum() + tm.drifts.sum()):
            raise NumericalFailure(c.name, tm, "finite terms")
        x = tm.rows @ tau_no + tm.drifts
        top = largest_admissible(d, x, g)
        ok = np.isfinite(top)
        for j in np.nonzero(~ok)[0]:
            bad.append(c.row_names[j])
        G.append(tm.rows[ok])
        bounds.append(top[ok] - tm.drifts[ok])
        prio.append(np.full(int(ok.sum()), c.priority, dtype=int))
    if inverse_inertia:
        qp.set_inertia_weight(dyn.Minv, dyn.M)
    sol = qp.solve(tau_no, np.vstack(G), np.concatenate(bounds), np.concatenate(prio))
    if bad:
        warnings.append(
            f"start outside the augmented safe set: no torque gives Φ(0) ≤ 0 for {', '.join(bad)}"
        )
    if sol.relaxed:
        warnings.append(
            f"safe start relaxed (largest slack {sol.relaxation:.3g}): Φ(0) > 0 remains"
        )
    return np.asarray(sol.u, dtype=float), warnings
