"""The analytic fast path (8) of the corrective QP (7), and its NumPy reference.

With K the rows violated by u_no (G u_no − h > DETECT_TOL),

    u = u_no − W⁻¹ G_Kᵀ λ,   λ = (G_K W⁻¹ G_Kᵀ)⁻¹ (G_K u_no − h_K)                    (8)

is the exact optimum of (7) when |K| < n, G_K has full row rank, λ ≥ 0 and every other
row holds at u (these are the KKT conditions with active set K); otherwise the caller
solves the QP with a backend ("fell back").

The compiled entry point `qp_fast` (invqp/kernels/_kernel.c) computes it in one call;
`qp_fast_reference` is the same in NumPy and LAPACK, with the same arguments and results
(`invqp.kernels.KERNELS["qp_fast"]`).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray
from scipy.linalg.lapack import dpotrf, dpotrs

Array = NDArray[np.float64]

#: rows with G u_no − h above this are "violated" (enter K) [unit of h]
DETECT_TOL = 1e-12
#: the fast-path u must satisfy every row to this (absolute) [unit of h]
FAST_FEAS_TOL = 1e-9
#: G_K W⁻¹ G_Kᵀ with a Cholesky diagonal ratio below this is treated as rank deficient
#: (condition number above ~1e12)
RANK_TOL = 1e-6

#: `qp_fast` result codes: no row violated (u = u_no), (8) is the optimum, (8) does not
#: apply (solve the QP), a non-finite input or result
NOMINAL, SOLVED_BY_8, NOT_APPLICABLE, NOT_FINITE = 0, 1, 2, 3


def analytic_solution(
    u_no: Array,
    G: Array,
    h: Array,
    viol: Array,
    winv: Array | None,
    detect_tol: float = DETECT_TOL,
    rank_tol: float = RANK_TOL,
    feas_tol: float = FAST_FEAS_TOL,
) -> tuple[Array, float] | None:
    """(u, max(G u − h)) of the analytic solution (8), or None when it is not the optimum.

    Args:
        u_no: (n,) nominal input.
        G, h: (k, n) rows and (k,) bounds of G u ≤ h.
        viol: (k,) G u_no − h.
        winv: (n, n) W⁻¹, or None for W = I.
    """
    n = len(u_no)
    idx = (viol > detect_tol).nonzero()[0]
    m = idx.size
    if m >= n:
        return None
    if m == 1:
        i = int(idx[0])
        g = G[i]
        wg = g if winv is None else winv @ g
        s = float(g.dot(wg))
        if not s > 0.0:
            return None
        u = u_no - (float(viol[i]) / s) * wg
    else:
        GK = G[idx]
        WG = GK if winv is None else GK @ winv  # rows: (W⁻¹ g_i)ᵀ
        S = WG @ GK.T
        c, info = dpotrf(S, lower=1, clean=0)
        if info != 0:
            return None
        d = np.diag(c)
        if not d.min() > rank_tol * d.max():
            return None
        lam, info = dpotrs(c, viol[idx], lower=1)
        if info != 0 or lam.min() < 0.0:
            return None
        u = u_no - lam @ WG
    r = G.dot(u)
    r -= h
    worst = float(r[r.argmax()])
    if not worst <= feas_tol or not math.isfinite(float(u.dot(u))):
        return None
    return u, worst


def qp_fast_reference(
    n: int,
    k: int,
    G: Array,
    h: Array,
    u_no: Array,
    Winv: Array,
    identity: bool,
    detect_tol: float,
    rank_tol: float,
    feas_tol: float,
    viol: Array,
    u: Array,
) -> tuple[int, float]:
    """NumPy reference of the compiled `qp_fast`, with its arguments and results.

    Writes viol = G u_no − h (k,) and u (n,); returns (code, value): (NOMINAL,
    max(viol, 0)) when no row is violated (u = u_no); (SOLVED_BY_8, max(G u − h)) when
    (8) is the optimum; (NOT_APPLICABLE, 0) when it is not (u = u_no: the caller solves
    the QP); (NOT_FINITE, 0) on a non-finite input. Winv (n, n) is read unless identity.
    """
    # hot path: ndarray.dot / argmax are ~2x cheaper than @ / max on tiny arrays
    np.subtract(G.dot(u_no), h, out=viol)
    u[:] = u_no
    if k == 0:  # no row (CorrectiveQP.solve answers this case before)
        return (NOMINAL if math.isfinite(float(u_no.dot(u_no))) else NOT_FINITE), 0.0
    if not math.isfinite(float(viol.dot(viol))):
        return NOT_FINITE, 0.0
    vmax = float(viol[viol.argmax()])
    if not vmax > detect_tol:
        return NOMINAL, max(vmax, 0.0)
    fast = analytic_solution(
        u_no, G, h, viol, None if identity else Winv, detect_tol, rank_tol, feas_tol
    )
    if fast is None:
        return NOT_APPLICABLE, 0.0
    u[:] = fast[0]
    return SOLVED_BY_8, fast[1]
