"""The relaxed corrective QP solved in u alone (`newton_in_u`): a semi-smooth Newton method on
the penalty form in one compiled call, with the hard bounds on single inputs (torque
limits, the plain supervisor's step box) kept exactly by an active set
(`bounded_relaxed_in_u`, what `Relaxation` tries first on well-conditioned relaxed
problems) or without bounds (`relaxation.relaxed_in_u`, any weights), before the QP in
(u, t)."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from invqp import kernels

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


def relaxed_newton_reference(
    n: int,
    k: int,
    Lt: Array,
    u_no: Array,
    G: Array,
    h: Array,
    rho: Array,
    soft: NDArray[np.bool_],
    lo: Array,
    hi: Array,
    steps: int,
    u_out: Array,
) -> int:
    """The reference of the `relaxed_newton` kernel (its arguments): at most `steps` damped
    semi-smooth Newton steps of min ½‖Lt (u − u_no)‖² + ½ Σ_soft ρ_i max(0, g_i u − h_i)²
    within lo ≤ u ≤ hi; writes u_out, returns 1 when the violated rows repeat (the exact
    minimiser), else 0. In plain floats, operation for operation as the kernel: these
    problems are ill-conditioned (weights 1e12 apart: cond ~1e9), and two correct solvers
    differ there by 1e-7 relative, which a closed loop carries on."""
    L, un, Gl, hl, rl = Lt.tolist(), u_no.tolist(), G.tolist(), h.tolist(), rho.tolist()
    sl, lol, hil = [bool(x) for x in soft.tolist()], lo.tolist(), hi.tolist()
    top = [_dot(L[i], un) for i in range(n)]
    root = [math.sqrt(r) for r in rl]
    gn2 = [_dot(Gl[i], Gl[i]) for i in range(k)]
    weight = [rl[i] * gn2[i] for i in range(k)]

    def value(u: list[float]) -> tuple[float, list[float]]:
        f = 0.0
        for i in range(n):
            d = -top[i]
            for j in range(n):
                d += L[i][j] * u[j]
            f += d * d
        e = []
        for i in range(k):
            s = -hl[i]
            for j in range(n):
                s += Gl[i][j] * u[j]
            e.append(s)
            if sl[i] and s > 0.0:
                f += rl[i] * s * s
        return f / 2.0, e

    u = [min(max(un[j], lol[j]), hil[j]) for j in range(n)]
    f, e = value(u)
    solved = 0
    for _ in range(steps):
        A, b = _violated(Gl, hl, rl, sl, e, gn2, weight, root)
        A, b = A + [list(r) for r in L], b + list(top)
        u_new = _bounded(A, b, lol, hil, n)
        if u_new is None:
            break
        f_new, e_new = value(u_new)
        if all((sl[i] and e_new[i] > 0.0) == (sl[i] and e[i] > 0.0) for i in range(k)):
            u = u_new
            solved = 1
            break
        gradf = [0.0] * n  # damp the step until f decreases enough (Armijo)
        for i in range(n):
            d = -top[i]
            for j in range(n):
                d += L[i][j] * u[j]
            for j in range(n):
                gradf[j] += L[i][j] * d
        for i in range(k):
            w = rl[i] * e[i] if sl[i] and e[i] > 0.0 else 0.0
            for j in range(n):
                gradf[j] += Gl[i][j] * w
        step, slope = [0.0] * n, 0.0
        for j in range(n):
            step[j] = u_new[j] - u[j]
            slope += step[j] * gradf[j]
        alpha = 1.0
        while f_new > f + 1e-4 * alpha * slope and alpha > 1e-6:
            alpha /= 2.0
            f_new, e_new = value([u[j] + alpha * step[j] for j in range(n)])
        u = [u[j] + alpha * step[j] for j in range(n)]
        f, e = f_new, e_new
    u_out[:] = u
    return solved


def _violated(
    G: list[list[float]],
    h: list[float],
    rho: list[float],
    soft: list[bool],
    e: list[float],
    gn2: list[float],
    weight: list[float],
    root: list[float],
) -> tuple[list[list[float]], list[float]]:
    """The least-squares rows (√w g, √w bound) of the soft rows violated at e, by weight
    descending (stable), as the kernel's rn_violated. A violated row equal to an earlier
    one's g up to the sign, bit for bit (both bounds of one joint's speed when the set
    between them is empty), joins it: ρ_i (g u − h_i)² + ρ_j (s g u − h_j)² = (ρ_i + ρ_j)
    (g u − c)² + const with c = (ρ_i h_i + s ρ_j h_j)/(ρ_i + ρ_j). Without it the pair is a
    rank-deficient block of the heaviest rows, and the QR loses 1e-7 of u."""
    n = len(G[0]) if G else 0
    leaders: list[int] = []
    acc_rho: dict[int, float] = {}
    acc_h: dict[int, float] = {}
    count: dict[int, int] = {}
    for i, g in enumerate(G):
        if not (soft[i] and e[i] > 0.0):
            continue
        for j in leaders:
            if gn2[j] != gn2[i]:
                continue
            same = all(g[c] == G[j][c] for c in range(n))
            if not same and not all(g[c] == -G[j][c] for c in range(n)):
                continue
            acc_rho[j] += rho[i]
            acc_h[j] += (h[i] if same else -h[i]) * rho[i]
            count[j] += 1
            break
        else:
            leaders.append(i)
            acc_rho[i], acc_h[i], count[i] = rho[i], h[i] * rho[i], 1
    eff = {i: weight[i] if count[i] == 1 else acc_rho[i] * gn2[i] for i in leaders}
    order: list[int] = []
    for i in leaders:  # insertion sort: descending, stable
        at = len(order)
        order.append(i)
        while at > 0 and eff[order[at - 1]] < eff[i]:
            order[at] = order[at - 1]
            at -= 1
        order[at] = i
    A, b = [], []
    for i in order:
        rt = root[i] if count[i] == 1 else math.sqrt(acc_rho[i])
        A.append([G[i][j] * rt for j in range(n)])
        b.append(h[i] * root[i] if count[i] == 1 else acc_h[i] / rt)
    return A, b


def _dot(x: list[float], y: list[float]) -> float:
    s = 0.0
    for a, b in zip(x, y, strict=True):
        s += a * b
    return s


def _least_squares(A: list[list[float]], b: list[float], cols: list[int]) -> list[float] | None:
    """argmin ‖A_cols x − b‖ by Householder QR (LAPACK's dlarfg reflectors) of [A_cols | b]
    and back substitution, in plain floats as the kernel's rn_least_squares; None when R is
    singular or x not finite."""
    m, p = len(b), len(cols)
    W = [[A[i][c] for i in range(m)] for c in cols] + [list(b)]  # columns
    for j in range(p):
        c = W[j]
        tail = 0.0
        for i in range(j + 1, m):
            tail += c[i] * c[i]
        alpha = c[j]
        beta = -math.copysign(math.sqrt(alpha * alpha + tail), alpha)
        if beta == 0.0:
            return None
        tau = 0.0 if tail == 0.0 else (beta - alpha) / beta
        scal = 1.0 / (alpha - beta)
        if tail != 0.0:
            for i in range(j + 1, m):
                c[i] *= scal
        else:
            beta = alpha
        for col in range(j + 1, p + 1):
            y = W[col]
            s = y[j]
            for i in range(j + 1, m):
                s += c[i] * y[i]
            s *= tau
            y[j] -= s
            for i in range(j + 1, m):
                y[i] -= s * c[i]
        c[j] = beta
    x = [0.0] * p
    for j in range(p - 1, -1, -1):
        s = W[p][j]
        for col in range(j + 1, p):
            s -= W[col][j] * x[col]
        r = W[j][j]
        if r == 0.0:
            return None
        x[j] = s / r
        if not math.isfinite(x[j]):
            return None
    return x


def _bounded(
    A: list[list[float]], b: list[float], lo: list[float], hi: list[float], n: int
) -> list[float] | None:
    """argmin ‖A u − b‖ s.t. lo ≤ u ≤ hi by an active set of bounds (the bounded-variable
    least squares of Stark & Parker), started at the bounds the unbounded minimum breaks:
    the free inputs' least squares with the others at their bounds, a step to the first
    bound it crosses, a bound released when its multiplier has the wrong sign; None when it
    does not settle in 4 n + 10 changes. As the kernel's rn_bounded, in plain floats."""
    m = len(b)
    x = _least_squares(A, b, list(range(n)))
    if x is None:
        return None
    if all(lo[j] <= x[j] <= hi[j] for j in range(n)):
        return x
    scale = 0.0
    for j in range(n):
        s = 0.0
        for i in range(m):
            s += A[i][j] * b[i]
        scale = max(scale, abs(s))
    scale += 1.0
    free = [lo[j] < x[j] < hi[j] for j in range(n)]
    u = [min(max(x[j], lo[j]), hi[j]) for j in range(n)]
    for _ in range(4 * n + 10):
        cols = [j for j in range(n) if free[j]]
        rhs = []
        for i in range(m):
            s = b[i]
            for j in range(n):
                if not free[j]:
                    s -= A[i][j] * u[j]
            rhs.append(s)
        cand = list(u)
        if cols:
            xs = _least_squares(A, rhs, cols)
            if xs is None:
                return None
            for col, value in zip(cols, xs, strict=True):
                cand[col] = value
        outside = [free[j] and (cand[j] < lo[j] or cand[j] > hi[j]) for j in range(n)]
        if not any(outside):
            u = cand
            grad = [0.0] * n
            for i in range(m):
                r = -b[i]
                for j in range(n):
                    r += A[i][j] * u[j]
                for j in range(n):
                    grad[j] += A[i][j] * r
            tol, worst, release = 1e-12 * scale, -1.0, -1
            for j in range(n):
                wrong = not free[j] and (
                    (u[j] <= lo[j] and grad[j] < -tol) or (u[j] >= hi[j] and grad[j] > tol)
                )
                if wrong and abs(grad[j]) > worst:
                    worst, release = abs(grad[j]), j
            if release < 0:
                return u
            free[release] = True
            continue
        alpha = math.inf
        for j in range(n):
            if not outside[j]:
                continue
            d = cand[j] - u[j]
            t = (lo[j] - u[j]) / d if d < 0.0 else (hi[j] - u[j]) / d if d > 0.0 else math.inf
            alpha = min(alpha, t)
        for j in range(n):
            u[j] = min(max(u[j] + alpha * (cand[j] - u[j]), lo[j]), hi[j])
            free[j] = free[j] and lo[j] < u[j] < hi[j]
    return None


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
