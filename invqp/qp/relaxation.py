"""The relaxed corrective QP: what CorrectiveQP solves when (7) is infeasible or its
backend fails.

If the backend reports infeasible/failed, or returns a non-finite x or one violating
G x ≤ h by more than ACCEPT_TOL, the relaxed problem

    min ½ (u − u_no)ᵀ W (u − u_no) + ½ Σ ρ_i s_i²   s.t.   G u − s ≤ h,  s_hard = 0,
    ρ_i = relax_weight · 1000**(priority_i − lowest priority present)

(feasible whenever the hard rows — bounds on the input itself, e.g. torque and torque-rate
limits — are; higher-priority rows relax less) is solved in u alone by a semi-smooth Newton
method (relaxed_in_u: exact, also for weights 1e15 apart, when the hard rows do not bind);
otherwise as a QP in (u, t) with the same backend, then with the analytic solver; when
both fail (weights 1e12 apart lose digits), again with the priorities' ratio 1000
replaced by 30, then 1 (the priority ladder, PRIORITY_BASES). With
`soften_conflicts` (the plain supervisor: its input is the torque, with no rate budget),
the rows that had to give way (slack > 0) are then re-weighted,
ρ_i = CONFLICT_WEIGHT · 1000**(…) / (g_iᵀ W⁻¹ g_i), and the problem solved once more:
their slack now costs about as much as their correction, so that rows only an enormous
input separates (two nearly opposed rows of a squeeze) give way instead of being met by
it, while the other rows stay as they were. With `box` (lower, upper), u is also held
within those bounds, without slack (the plain supervisor: its torque step from the last
cycle). Status "failed" (u = u_no) remains only when every one of them fails: the
supervisor then starts its fail-safe stop.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from ..exceptions import InvalidInput
from .backend import QPBackend
from .backends.analytic import AnalyticBackend
from .relaxed_newton import HARD_TOL, bounded_relaxed_in_u, newton_in_u, weight_factor
from .solution import QPSolution, accept

Array = NDArray[np.float64]

#: rows with more slack than this fraction of the largest one are in conflict (the others
#: only yield to the finite ρ of the first solve)
CONFLICT_FRACTION = 0.01
#: a unit of slack of a conflicting row costs this many units of its correction
CONFLICT_WEIGHT = 100.0
#: ratios of the slack weights of successive priorities, tried in turn by the relaxation
#: until one is solved (see Relaxation.solve)
PRIORITY_BASES = (1000.0, 30.0, 1.0)
#: the solver QPSolution.backend names for a relaxed u from relaxed_in_u
NEWTON = "relaxed_newton"


def check_priority(priority: object, k: int) -> NDArray[np.float64]:
    """The rows' priorities as floats.

    Raises:
        InvalidInput: not of shape (k,), not integers, or outside 0..5.
    """
    p = np.asarray(priority)
    if p.shape != (k,):
        raise InvalidInput("priority", p.shape, f"shape ({k},) (one entry per row of G)")
    if p.dtype.kind not in "iu" and (
        p.dtype.kind != "f" or not np.isfinite(p).all() or np.any(p != np.round(p))
    ):
        raise InvalidInput("priority", priority, "an integer array")
    if p.size and (p.min() < 0 or p.max() > 5):  # (two reductions: a third of the compares)
        raise InvalidInput("priority", priority, "integers in 0..5")
    return p.astype(np.float64)


class Problem(NamedTuple):
    """A corrective QP as the relaxation reads it.

    Attributes:
        W: (n, n) weight (the identity when `identity`).
        identity: W = I.
        weight_inverse: gives W⁻¹ (computed only when a conflict needs it).
        u_no: (n,) nominal input.
        G, h: (k, n) rows and (k,) bounds of G u ≤ h [unit of h].
        priority: (k,) row priorities 0..5 as floats, or None (all equal).
        hard: (k,) rows never relaxed, or None.
    """

    W: Array
    identity: bool
    weight_inverse: Callable[[], Array]
    u_no: Array
    G: Array
    h: Array
    priority: NDArray[np.float64] | None
    hard: NDArray[np.bool_] | None


class Relaxation:
    """Solver of the relaxed problem (see the module docstring) for a fixed n.

    Args:
        backend: its own backend instance (so that relaxed problems do not spoil the warm
            start of the unrelaxed ones).
        relax_weight: base slack penalty ρ [1/(unit of h)²].
        soften_conflicts: re-solve with the conflicting rows' slack priced like their
            correction.

    Attributes:
        box: (lower, upper) hard bounds on u of the relaxed problem only, or None.
    """

    def __init__(self, backend: QPBackend, relax_weight: float, soften_conflicts: bool) -> None:
        self.backend = backend
        self.relax_weight = relax_weight
        self.soften_conflicts = soften_conflicts
        self.box: tuple[Array, Array] | None = None
        self._analytic = AnalyticBackend()

    def solve(self, problem: Problem, fell_back: bool, t0: float) -> QPSolution:
        """The relaxed solution closest to u_no in W, down the priority ladder, then with
        softened conflicts (`fell_back` and the start time t0 [s] go into the solution)."""
        args = (problem, fell_back, t0)
        # priorities 1000× apart rank the rows almost lexicographically, but across 4 levels
        # the slack of the top rows is scaled by 1e-9 and backends lose the digits (seen:
        # daqp, proxqp, clarabel and the analytic solver all failing a feasible problem):
        # then the levels are pressed closer, and at last made equal
        for base in PRIORITY_BASES:
            sol = self._solve_with(*args, base)
            if sol.status != "failed":
                break
        if sol.status == "failed" or sol.slack is None:
            return sol
        # the rows that had to give way are in conflict; with ρ ≈ 1e6 the solution still
        # spends any torque that shaves their slack (two nearly opposed rows, a squeeze, are
        # "separated" by kilonewton-metres on a light wrist): solve again with their slack
        # priced like their correction (CONFLICT_WEIGHT, unit-free), the others unchanged
        if not self.soften_conflicts:
            return sol
        conflict = sol.slack > CONFLICT_FRACTION * float(sol.slack.max())
        if not conflict.any():
            return sol
        soft = self._solve_with(*args, base, conflict)
        return sol if soft.status == "failed" else soft

    def _solve_with(
        self,
        problem: Problem,
        fell_back: bool,
        t0: float,
        base: float,
        conflict: NDArray[np.bool_] | None = None,
    ) -> QPSolution:
        """The relaxed problem with slack weights relax_weight · base^(priority − lowest);
        rows in `conflict` weigh CONFLICT_WEIGHT / (g_iᵀ W⁻¹ g_i) · base^(priority − lowest)
        instead: a unit of their slack costs CONFLICT_WEIGHT units of their correction."""
        _, identity, weight_inverse, u_no, G, h, priority, _ = problem
        rho = np.full(G.shape[0], self.relax_weight)
        if conflict is not None:
            Winv = weight_inverse()
            g = G[conflict]
            sens = np.einsum("ij,ij->i", g, g if identity else g @ Winv)
            rho[conflict] = CONFLICT_WEIGHT / np.maximum(sens, 1e-300)
        if priority is not None:
            rho *= base ** (priority - priority.min())
        # well-conditioned: the compiled Newton with the bounds kept; else, or when it
        # declines, the same Newton without bounds (bounds checked after); then the QP
        u_newton = bounded_relaxed_in_u(problem, rho, self.box)
        if u_newton is None:
            u_newton = relaxed_in_u(problem, rho, self.box)
        if u_newton is not None:
            u, used, status = u_newton, NEWTON, "relaxed"
        else:
            u, used, status = self._solve_qp(problem, rho)
        slack = np.maximum(G @ u - h, 0.0)
        worst = float(slack.max())
        return QPSolution(
            u, used, fell_back, True, worst, slack, worst, time.perf_counter() - t0, status
        )

    def _solve_qp(self, problem: Problem, rho: Array) -> tuple[Array, str, str]:
        """(u, solver, status) of the relaxed problem as a QP in (u, t), by the backend,
        then by the analytic solver; (u_no, "nominal", "failed") when both fail."""
        W, identity, _, u_no, G, h, _, hard = problem
        n = len(u_no)
        Gr, hr = relaxed_rows(G, h, rho, hard, self.box)
        N = Gr.shape[1]
        H = np.eye(N)
        H[:n, :n] = W
        f = np.zeros(N)
        f[:n] = -(u_no if identity else W @ u_no)
        used = self.backend.name
        acc = accept(self.backend.solve(H, f, Gr, hr), Gr, hr, N)
        if acc is None and self.backend.name != "analytic":
            used = "analytic"
            acc = accept(self._analytic.solve(H, f, Gr, hr), Gr, hr, N)
        if acc is None:  # cannot happen for a strictly convex, feasible problem; stay finite
            return u_no.copy(), "nominal", "failed"
        return acc[0][:n].copy(), used, "relaxed"


def relaxed_in_u(problem: Problem, rho: Array, box: tuple[Array, Array] | None) -> Array | None:
    """The relaxed problem's u in n variables, or None (then it is solved as a QP).

    Without the hard rows it is min f(u) = ½ (u − u_no)ᵀ W (u − u_no) + ½ Σ ρ_i max(0,
    g_i u − h_i)² (the optimal slack of a row is its violation): convex, once continuously
    differentiable and quadratic for a fixed set S of violated rows. A semi-smooth Newton
    step minimises that quadratic, as the weighted least-squares problem ‖Lᵀ(u − u_no)‖² +
    Σ_S ρ_i (g_i u − h_i)² (W = L Lᵀ) by a Householder QR of its rows sorted by weight
    (accurate for weights 1e15 apart, where the (u, t) form loses digits; a violated row
    that is another's up to its sign, both bounds of one joint's speed, is merged with it),
    damped (Armijo) when f would not decrease enough; when the rows the minimiser violates
    are S again, ∇f(u) = 0, so u is the exact minimiser, and the answer when it also keeps
    the hard rows and the box (to HARD_TOL). Otherwise, or after NEWTON_STEPS steps, None.
    The compiled `relaxed_newton` without bounds (`relaxed_newton.newton_in_u`).

    Args:
        problem: the corrective QP.
        rho: (k,) slack weights [1/(unit of h)²].
        box: (lower, upper) hard bounds on u, or None.
    """
    W, identity, _, u_no, G, h, _, hard = problem
    n = len(u_no)
    Lt = weight_factor(W, identity)
    if Lt is None:
        return None
    soft = np.ones(len(h), dtype=bool) if hard is None else ~hard
    u = newton_in_u(Lt, u_no, G, h, rho, soft, np.full(n, -np.inf), np.full(n, np.inf))
    if u is None:
        return None
    if hard is not None:
        e = G[hard] @ u - h[hard]
        if np.any(e > HARD_TOL * (1.0 + np.abs(h[hard]))):
            return None
    if box is not None and (np.any(u > box[1] + HARD_TOL) or np.any(u < box[0] - HARD_TOL)):
        return None
    return u


def relaxed_rows(
    G: Array,
    h: Array,
    rho: Array,
    hard: NDArray[np.bool_] | None,
    box: tuple[Array, Array] | None,
) -> tuple[Array, Array]:
    """Rows and bounds of the relaxed problem in x = (u, t), slack s_i = σ_i t_i, σ = ρ^-½.

    ½ Σ ρ s² = ½ ‖t‖², so H = diag(W, I) stays as well conditioned as W whatever the
    priorities (ρ up to 1e21 made solvers fail or, for clarabel, return a feasible but wrong
    point). Only the relaxable rows have a t (hard rows and the box are rows in u alone),
    and identical rows (same g, h and hardness: their slacks are equal at the optimum) share
    one t with their summed ρ, which is the same problem in fewer variables and rows.

    Args:
        G, h: (k, n) rows and (k,) bounds [unit of h].
        rho: (k,) slack weights [1/(unit of h)²].
        hard: (k,) rows without slack, or None.
        box: (lower, upper) hard bounds on u, or None.

    Returns:
        (Gr, hr): (k' + 2n·[box], n + k_soft') rows and their bounds.
    """
    k, n = G.shape
    soft = np.ones(k, dtype=bool) if hard is None else ~hard
    key = np.column_stack((G, h, soft))
    _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
    if len(first) < k:  # identical rows: keep each first one, in order, with the summed ρ
        order = np.argsort(first)
        group = np.empty_like(order)
        group[order] = np.arange(len(order))
        summed = np.bincount(group[inverse.ravel()], weights=rho, minlength=len(order))
        rho = summed.astype(np.float64, copy=False)
        keep = first[order]
        G, h, soft = G[keep], h[keep], soft[keep]
    idx = np.flatnonzero(soft)
    Gr = np.zeros((len(h), n + len(idx)))
    Gr[:, :n] = G
    Gr[idx, n + np.arange(len(idx))] = -1.0 / np.sqrt(rho[idx])
    if box is None:
        return Gr, h
    eye = np.zeros((n, Gr.shape[1]))
    eye[:, :n] = np.eye(n)
    return np.vstack((Gr, eye, -eye)), np.concatenate((h, box[1], -box[0]))
