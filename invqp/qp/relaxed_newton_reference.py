"""The scalar NumPy-free reference of the compiled `relaxed_newton` kernel
(`invqp.qp.relaxed_newton`): the same semi-smooth Newton steps in plain floats, operation
for operation as the kernel (these problems are ill-conditioned, and two correct solvers
differ there in the last digits, which a closed loop carries on)."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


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
        if _same_rows(Gl, hl, sl, e, e_new, u_new):
            u = u_new
            solved = 1
            break
        gradf = _gradient(L, top, u, n)  # damp the step until f decreases enough (Armijo)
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


#: a row within this much of its boundary, relative to 1 + |h_i| + Σ_j |g_ij u_j|, is on
#: it (the kernel's RN_EDGE)
EDGE = 1e-12


def _same_rows(
    G: list[list[float]],
    h: list[float],
    soft: list[bool],
    e: list[float],
    e_new: list[float],
    u: list[float],
) -> bool:
    """The soft rows violated at the minimiser u (e_new) are those of S (violated at e),
    a row that left or joined S within EDGE of its boundary counting as either: on a kink of
    f (a row exactly on its bound at the optimum) the quadratics with and without it share
    the minimiser, and the set would cycle between them by rounding (seen: two joint
    bounds at ±2e-15 on a fuzzed lwr4 scene, 25 steps without settling)."""
    for i, g in enumerate(G):
        if not soft[i] or (e_new[i] > 0.0) == (e[i] > 0.0):
            continue
        scale = 1.0 + abs(h[i])
        for j in range(len(u)):
            scale += abs(g[j] * u[j])
        if abs(e_new[i]) > EDGE * scale:
            return False
    return True


def _gradient(A: list[list[float]], b: list[float], u: list[float], n: int) -> list[float]:
    """Aᵀ(A u − b), row by row in the kernel's order."""
    grad = [0.0] * n
    for row, bi in zip(A, b, strict=True):
        r = -bi
        for j in range(n):
            r += row[j] * u[j]
        for j in range(n):
            grad[j] += row[j] * r
    return grad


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
            grad = _gradient(A, b, u, n)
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


__all__ = ["relaxed_newton_reference"]
