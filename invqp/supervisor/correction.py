"""The corrective QP (7)/(8) of a cycle over the rows the policy activated, solved again
with the rows of degree 1 that the correction itself pushes across (`pushed_rows`)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from invqp.invariance.cycle_policy import PolicyRows, one_run
from invqp.qp import CorrectiveQP
from invqp.qp.solution import QPSolution
from invqp.supervisor.fail_safe import StopRequest

Array = NDArray[np.float64]

PUSHED_ROUNDS = 3  # QP solves after the first one for rows the correction pushes across
#: the masks seen so far → the slice of their one run of rows (None: not one run)
_RUNS: dict[bytes, slice | None] = {}


def row_selector(mask: NDArray[np.bool_]) -> slice | NDArray[np.bool_]:
    """What indexes the rows of `mask`: a slice when they are one contiguous run (a view,
    no copy: the same values as the mask's fancy index), else the mask itself. The answer
    for each mask is remembered (a supervisor's masks repeat: its input rows, the rows
    active near one obstacle)."""
    key = mask.tobytes()
    if key not in _RUNS:
        if len(_RUNS) > 4096:  # bounded: a pathological caller cannot grow it forever
            _RUNS.clear()
        _RUNS[key] = one_run(mask)
    sel = _RUNS[key]
    return mask if sel is None else sel


def correct(
    qp: CorrectiveQP,
    u_no: Array,
    rows: PolicyRows,
    priority: NDArray[np.int_],
    row_names: list[str],
    dt: float,
) -> tuple[QPSolution, NDArray[np.bool_]]:
    """The corrected input u nearest u_no with every active row's aᵀu ≤ z_c and every input
    row (r = 0) held hard; returns the solution and the rows that were in the QP.

    Raises:
        StopRequest: the QP failed (the reason names the hard rows that contradict each
            other, if they do): the fail-safe stop takes over.
    """
    input_rows = rows.input_rows
    has_input_rows = len(input_rows) > 0
    in_qp = rows.active | input_rows if has_input_rows else rows.active
    for round_ in range(PUSHED_ROUNDS + 1):
        sel = row_selector(in_qp)
        G = rows.A[sel]
        bound = rows.z_c[sel]
        hard = input_rows[sel] if has_input_rows else None
        sol = qp.solve(u_no, G, bound, priority[sel], hard=hard)
        if round_ == PUSHED_ROUNDS or sol.backend == "nominal" or sol.relaxed:
            break
        pushed = pushed_rows(rows, sol.u, dt)
        if pushed is None:
            break
        in_qp = in_qp | pushed
    if sol.status == "failed":
        reason = failure_reason(
            qp, u_no, G, bound, hard, [row_names[i] for i in np.nonzero(in_qp)[0]]
        )
        raise StopRequest(reason)
    return sol, in_qp


def failure_reason(
    qp: CorrectiveQP,
    u_no: Array,
    G: Array,
    bound: Array,
    hard: NDArray[np.bool_] | None,
    names: list[str],
) -> str:
    """Why the QP failed: the hard rows alone admit no input, or the solvers failed
    (`names`: the name of each QP row)."""
    if hard is not None and hard.any():
        alone = qp.solve(u_no, G[hard], bound[hard])
        if alone.status == "failed" or alone.relaxed:
            rows = [names[i] for i in np.nonzero(hard)[0][:4]]
            return (
                "the hard rows (bounds on the input itself) contradict each other: "
                f"{', '.join(rows)}{' …' if hard.sum() > 4 else ''}"
            )
    return "the corrective QP failed, also relaxed (every backend and weighting)"


def pushed_rows(rows: PolicyRows, u: Array, dt: float) -> NDArray[np.bool_] | None:
    """Rows of degree 1 the correction itself pushes across: inactive under the nominal
    input, but the lookahead activates them under the corrected u (h + Δt ḣ ≥ 0 with
    ḣ = aᵀu + b). A correction for one row (a collision) can drive another (a light
    joint's speed) beyond its bound within the cycle; these rows are marked active,
    given the lookahead's bound ḣ ≤ −h/Δt (in z_pol and z_c), and returned for the
    QP to be solved again with them (None: no such row). Not for degree ≥ 2, whose
    lookahead bound (26) is stricter than one cycle needs: adding them made the
    augmented multi-obstacle scene infeasible (378 relaxed cycles, 1.9 mm)."""
    pushed = None
    active = rows.active
    for sl, h, margin, tm in rows.pushable:
        z_u = np.dot(tm.rows, u)
        z_u += tm.drifts
        new = h + dt * z_u >= 0.0  # Φ(t + Δt) ≥ 0 (r = 1: Φ = h)
        new &= ~active[sl]
        if np.count_nonzero(new):
            pushed = np.zeros(len(active), bool) if pushed is None else pushed
            idx = np.arange(sl.start, sl.stop)[new]
            pushed[idx] = True
            bound = -h[new] / dt - (0.0 if margin is None else margin[new])
            rows.z_pol[idx] = bound
            rows.z_c[idx] = bound - tm.drifts[new]
    if pushed is not None:
        active |= pushed
    return pushed
