"""The relaxed corrective QP solved in u alone (`newton_in_u`): a semi-smooth Newton method on
the penalty form in one compiled call, with the hard bounds on single inputs (torque
limits, the plain supervisor's step box) kept exactly by an active set
(`bounded_relaxed_in_u`, what `Relaxation` tries first on well-conditioned relaxed
problems) or without bounds (`relaxation.relaxed_in_u`, any weights), before the QP in
(u, t)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from invqp import kernels
from invqp.qp.relaxed_newton_reference import relaxed_newton_reference

if TYPE_CHECKING:
    from .relaxation import Problem

Array = NDArray[np.float64]

#: semi-smooth Newton steps of the relaxed problem in u (here and in
#: relaxation.relaxed_in_u) before it is solved as a QP in (u, t) instead (seen: 3–7 on a
#: crowded fuzzed scene)
NEWTON_STEPS = 25
#: the bounded Newton runs only while the soft rows' weights are within this factor of
#: each other (beyond, `relaxation.relaxed_in_u`: the same Newton without bounds)
BOUNDED_SPREAD = 1e6
#: a hard row (or the box) may be exceeded by this much, relative to 1 + |h|, by the
#: minimiser of the relaxed problem [unit of h]
HARD_TOL = 1e-9


def bounded_relaxed_in_u(
    problem: Problem, rho: Array, box: tuple[Array, Array] | None
) -> Array | None:
    """The relaxed problem's u in n variables with its bounds kept, or None (then
    `relaxation.relaxed_in_u` or the QP solves it).

    It is min f(u) = ½ (u − u_no)ᵀ W (u − u_no) + ½ Σ ρ_i max(0, g_i u − h_i)² over the
    soft rows (the optimal slack of a row is its violation) within lo ≤ u ≤ hi: the hard
    rows on one input (g_i = c e_j: torque limits) and the box (the plain supervisor's step
    box). A damped semi-smooth Newton method: each step minimises the quadratic of the rows
    S violated within the bounds, the weighted least squares ‖Lᵀ(u − u_no)‖² + Σ_S ρ_i (g_i
    u − h_i)² (W = L Lᵀ) by an active set of bounds; when the rows the minimiser violates
    are S again, f and the quadratic have the same gradient there, so u meets f's KKT
    conditions within the bounds: the exact minimiser. In one compiled call
    (`relaxed_newton`). Only for soft weights within BOUNDED_SPREAD of each other: with
    weights 1e12 apart the active set's release test (a gradient within 1e-12 of the
    largest |Aᵀb|) no longer tells a binding bound from rounding, and it stops at a point
    whose f is up to 3× the minimum (seen on the plain supervisor's step box of a fuzzed
    scene); `relaxation.relaxed_in_u`, the same Newton without bounds, is used there.
    None also when another hard row binds, or after NEWTON_STEPS steps.

    Args:
        problem: the corrective QP.
        rho: (k,) slack weights [1/(unit of h)²].
        box: (lower, upper) hard bounds on u, or None.
    """
    W, identity, _, u_no, G, h, _, hard = problem
    n = len(u_no)
    soft = np.ones(len(h), dtype=bool) if hard is None else ~hard
    weights = rho[soft]
    if weights.size and weights.max() > BOUNDED_SPREAD * weights.min():
        return None
    Lt = weight_factor(W, identity)
    if Lt is None:
        return None
    bounds = _bounds(G, h, hard, box, n)
    if bounds is None:
        return None
    lo, hi, other = bounds
    u = newton_in_u(Lt, u_no, G, h, rho, soft, lo, hi)
    if u is None:
        return None
    e = G[other] @ u - h[other]
    if np.any(e > HARD_TOL * (1.0 + np.abs(h[other]))):
        return None
    return u


def newton_in_u(
    Lt: Array, u_no: Array, G: Array, h: Array, rho: Array, soft: NDArray[np.bool_],
    lo: Array, hi: Array,
) -> Array | None:  # fmt: skip
    """At most NEWTON_STEPS damped semi-smooth Newton steps of min ½‖Lt (u − u_no)‖² +
    ½ Σ_soft ρ_i max(0, g_i u − h_i)² within lo ≤ u ≤ hi (±inf: no bound), by the compiled
    `relaxed_newton` (or its reference): the exact minimiser, or None when the violated
    rows do not repeat within those steps, a least squares fails, or a weight is not
    finite (a conflict's CONFLICT_WEIGHT / sensitivity times the priorities' factor can
    overflow: the QP then solves it)."""
    if not np.isfinite(rho).all():
        return None
    n = len(u_no)
    u = np.empty(n)
    c = np.ascontiguousarray
    args = (n, len(h), c(Lt), c(u_no), c(G), c(h), c(rho), c(soft), c(lo), c(hi), NEWTON_STEPS)
    kernel = kernels.compiled_for("relaxed_newton", n=n)
    solved = (kernel or relaxed_newton_reference)(*args, u)
    return u if solved else None


def weight_factor(W: Array, identity: bool) -> Array | None:
    """Lᵀ of the weight W = L Lᵀ (the identity when `identity`), None when W is not
    positive definite (the relaxation then leaves the problem to the QP). Read-only: the
    last answer is kept for a W of the same values (the relaxed cycle's ladder and its
    two Newton methods factor the same W; numpy's cholesky costs tens of µs in the loop)."""
    if identity:
        return np.eye(len(W))
    key = (W.shape, W.tobytes())
    last_key, last = _last_factor[0]  # one read: a tuple (threads replace it whole)
    if last_key == key:
        return last
    try:
        Lt = np.asarray(np.linalg.cholesky(W).T)
    except np.linalg.LinAlgError:
        return None
    Lt.setflags(write=False)
    _last_factor[0] = (key, Lt)
    return Lt


#: weight_factor's last ((W's shape, W's bytes), Lᵀ)
_last_factor: list[tuple[object, Array | None]] = [((), None)]


def _bounds(
    G: Array, h: Array, hard: NDArray[np.bool_] | None, box: tuple[Array, Array] | None, n: int
) -> tuple[Array, Array, NDArray[np.bool_]] | None:
    """(lo, hi, other): the bounds on u of the hard rows on one input and of the box, and
    the other hard rows; None when the bounds contradict each other."""
    lo, hi = np.full(n, -np.inf), np.full(n, np.inf)
    if box is not None:
        lo, hi = np.maximum(lo, box[0]), np.minimum(hi, box[1])
    other = np.zeros(len(h), dtype=bool)
    if hard is not None and hard.any():
        rows = np.flatnonzero(hard)
        nonzero = G[rows] != 0.0
        single = nonzero.sum(axis=1) == 1
        other[rows[~single]] = True
        rows = rows[single]
        j = np.argmax(nonzero[single], axis=1)  # the input of each bound row
        c = G[rows, j]
        bound = h[rows] / c
        np.minimum.at(hi, j[c > 0], bound[c > 0])
        np.maximum.at(lo, j[c < 0], bound[c < 0])
    if np.any(lo > hi):
        return None
    return lo, hi, other
