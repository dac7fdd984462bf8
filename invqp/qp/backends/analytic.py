"""Exact dense QP solver in pure numpy (Goldfarb–Idnani dual active set).

Solves  min ½ xᵀHx + fᵀx  s.t.  Gx ≤ h  for SPD H. The problem is first turned into a
least-distance problem (H = LLᵀ, y = Lᵀx + L⁻¹f: min ½‖y‖² s.t. A y ≤ b), rows are
normalised, and the dual method of Goldfarb & Idnani (1983) adds the most violated row
at a time, dropping rows whose multiplier would turn negative. It starts from the
unconstrained minimum, needs no feasible start, detects infeasibility exactly (a violated
row that is a non-negative combination of the active ones) and terminates finitely; an
iteration cap guards against cycling from rounding. At the end the solution is
recomputed from the final active set (one fresh QR) so it is exact to rounding.

Python loops run per active-set change (≤ a few tens of iterations), never per row; the
factorisation of the active rows is updated per change, not recomputed.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import qr, qr_delete, qr_insert
from scipy.linalg.lapack import dtrtrs

from ..backend import FAILED, INFEASIBLE, SOLVED, BackendResult, QPBackend

Array = NDArray[Any]  # float64 throughout; np.linalg results type as floating[Any]

#: a violated row whose normal is this close (sine of the angle) to the span of the active
#: normals is treated as linearly dependent on them.
_DEPENDENCE_TOL = 1e-10


class KKTResult(NamedTuple):
    """Solution with its multipliers: H x + f + Gᵀ lam = 0, lam ≥ 0, lam_i (Gx − h)_i = 0."""

    x: Array | None
    lam: Array | None
    status: str
    iterations: int
    active: NDArray[np.intp]


class AnalyticBackend(QPBackend):
    """Exact dense active-set solver (numpy only). Always available."""

    name = "analytic"

    def __init__(self, max_iter: int | None = None, feas_tol: float = 1e-12) -> None:
        self.max_iter = max_iter
        self.feas_tol = feas_tol
        self._H_key: Array | None = None
        self._L: Array | None = None  # None: H is the identity

    def reset(self) -> None:
        self._H_key = None
        self._L = None

    def solve(self, H: Array, f: Array, G: Array, h: Array) -> BackendResult:
        r = self.solve_kkt(H, f, G, h)
        return BackendResult(r.x, r.status, r.iterations)

    # ------------------------------------------------------------------ internals
    def _factor(self, H: Array) -> Array | None:
        """Cholesky factor of H (cached), None when H is the identity."""
        if (
            self._H_key is not None
            and self._H_key.shape == H.shape
            and np.array_equal(self._H_key, H)
        ):
            return self._L
        n = H.shape[0]
        L: Array | None = None if np.array_equal(H, np.eye(n)) else np.linalg.cholesky(H)
        self._H_key = H.copy()
        self._L = L
        return L

    def solve_kkt(self, H: Array, f: Array, G: Array, h: Array) -> KKTResult:
        """Solve and also return the multipliers and the active set."""
        n = f.shape[0]
        k = G.shape[0]
        try:
            L = self._factor(H)
        except np.linalg.LinAlgError:
            return KKTResult(None, None, FAILED, 0, np.empty(0, np.intp))
        g: Array
        A: Array
        x: Array
        if L is None:
            g = f
            A = G
        else:
            g = np.linalg.solve(L, f)  # L⁻¹ f
            A = np.linalg.solve(L, G.T).T  # G L⁻ᵀ
        if k == 0:
            x = -f if L is None else np.linalg.solve(L.T, -g)
            return KKTResult(x, np.zeros(0), SOLVED, 0, np.empty(0, np.intp))
        b = h + A @ g
        norms = np.sqrt(np.einsum("ij,ij->i", A, A))
        big = norms.max()
        zero = norms <= 1e-14 * big if big > 0 else np.ones(k, dtype=bool)
        if np.any(b[zero] < -self.feas_tol * (1.0 + np.abs(b[zero]))):
            return KKTResult(None, None, INFEASIBLE, 0, np.empty(0, np.intp))
        scale = np.where(zero, 1.0, norms)
        An = A / scale[:, None]
        bn = b / scale
        bn[zero] = np.inf  # zero rows never bind
        y, lam_n, status, it, active = _goldfarb_idnani(
            An, bn, self.feas_tol, self.max_iter if self.max_iter else 50 + 10 * (k + n)
        )
        if y is None:
            return KKTResult(None, None, status, it, np.empty(0, np.intp))
        lam = np.zeros(k)
        lam[active] = lam_n / scale[active]
        x = y - g if L is None else np.linalg.solve(L.T, y - g)
        if not np.all(np.isfinite(x)):
            return KKTResult(None, None, FAILED, it, np.empty(0, np.intp))
        return KKTResult(x, lam, SOLVED, it, active)


def _goldfarb_idnani(
    A: Array, b: Array, tol: float, max_iter: int
) -> tuple[Array | None, Array, str, int, NDArray[np.intp]]:
    """min ½‖y‖² s.t. A y ≤ b, rows of A unit (or zero with b = inf).

    The active normals are kept as A_Sᵀ = Q R (Q: (n, n) orthogonal, R: (n, q), upper
    triangular), updated per added or dropped row (scipy's qr_insert / qr_delete, Givens
    and Householder steps: O(n²) each, not a fresh O(n q²) QR per iteration)."""
    n = A.shape[1]
    finite_b = b[np.isfinite(b)]
    vtol = tol * (1.0 + (np.abs(finite_b).max() if finite_b.size else 0.0))
    y = np.zeros(n)
    active: list[int] = []
    lam = np.zeros(0)
    it = 0
    Q = np.eye(n)
    R = np.zeros((n, 0))
    while True:
        v = A @ y - b
        p = int(np.argmax(v))
        vp = float(v[p])
        if not vp > vtol:
            break
        ap = A[p]
        lam_p = 0.0
        while True:  # add row p, dropping rows on the way
            it += 1
            if it > max_iter:
                return None, lam, FAILED, it, np.empty(0, np.intp)
            q = len(active)
            if q:
                Q1 = Q[:, :q]
                c = Q1.T @ ap
                r, info = dtrtrs(R[:q], c)
                if info != 0:  # R is nonsingular while the active normals are independent
                    return None, lam, FAILED, it, np.empty(0, np.intp)
                z = Q1 @ c - ap  # −P⊥ a_p
            else:
                r = np.zeros(0)
                z = -ap
            zz = float(z @ z)
            pos = r > 1e-14
            if pos.any():
                ratios = np.full(q, np.inf)
                ratios[pos] = lam[pos] / r[pos]
                l_idx = int(np.argmin(ratios))
                t1 = float(ratios[l_idx])
            else:
                l_idx = -1
                t1 = np.inf
            dependent = zz <= _DEPENDENCE_TOL**2
            t2 = np.inf if dependent else vp / zz
            if dependent and l_idx < 0:
                return None, lam, INFEASIBLE, it, np.empty(0, np.intp)
            if t2 <= t1:  # full step: row p becomes active
                y = y + t2 * z
                lam = np.append(lam - t2 * r, lam_p + t2)
                active.append(p)
                if q:
                    Q, R = qr_insert(Q, R, ap, q, which="col", check_finite=False)
                else:
                    Q, R = qr(ap[:, None], check_finite=False)
                break
            # partial step, drop row l_idx
            if not dependent:
                y = y + t1 * z
                vp -= t1 * zz
            lam = lam - t1 * r
            lam_p += t1
            del active[l_idx]
            lam = np.delete(lam, l_idx)
            if active:
                Q, R = qr_delete(Q, R, l_idx, which="col", check_finite=False)
            else:
                Q = np.eye(n)
                R = np.zeros((n, 0))
    act = np.asarray(active, dtype=np.intp)
    if act.size:
        # polish: exact solution on the final active set, from a fresh QR of its normals
        Q1, R1 = np.linalg.qr(A[act].T)
        w = np.linalg.solve(R1.T, b[act])
        y_ex = Q1 @ w
        lam_ex = -np.linalg.solve(R1, w)
        if np.all(np.isfinite(y_ex)) and np.all(lam_ex >= -1e-9 * (1.0 + np.abs(lam_ex).max())):
            v_ex = A @ y_ex - b
            if v_ex.max() <= max(vtol, 1e-9 * (1.0 + np.abs(y_ex).max())):
                y = y_ex
                lam = np.maximum(lam_ex, 0.0)
    return y, lam, SOLVED, it, act
