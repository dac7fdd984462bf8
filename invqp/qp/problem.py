"""The corrective QP (7) with the analytic fast path (8) and relaxation.

    u = argmin ½ (u − u_no)ᵀ W (u − u_no)   s.t.   G u ≤ h

The supervisor forms G = A_active and h = z_c − b, so G u_no − h = z_no − z_c.

Per call: K = rows violated by u_no. K empty → u_no. Else the fast path (8)

    u = u_no − W⁻¹ G_Kᵀ λ,   λ = (G_K W⁻¹ G_Kᵀ)⁻¹ (G_K u_no − h_K)

is the exact optimum when |K| < n, G_K has full row rank, λ ≥ 0 and every other row holds
at u (these are the KKT conditions with active set K); otherwise the backend solves the
QP ("fell back"). If the backend reports infeasible/failed, or returns a non-finite x or
one violating G x ≤ h by more than 1e-6, the relaxed problem

    min ½ (u − u_no)ᵀ W (u − u_no) + ½ Σ ρ_i s_i²   s.t.   G u − s ≤ h,  s_hard = 0,
    ρ_i = relax_weight · 1000**(priority_i − lowest priority present)

(feasible whenever the hard rows — bounds on the input itself, e.g. torque and torque-rate
limits — are; higher-priority rows relax less) is solved with the same backend, then with
the analytic solver; when both fail (weights 1e12 apart lose digits), again with the
priorities' ratio 1000 replaced by 30, then 1. With `soften_conflicts` (the plain
supervisor: its input is the torque, with no rate budget), the rows that had to give way
(slack > 0) are then re-weighted, ρ_i = CONFLICT_WEIGHT · 1000**(…) / (g_iᵀ W⁻¹ g_i), and
the problem solved once more: their slack now costs about as much as their correction, so that rows
only an enormous input separates (two nearly opposed rows of a squeeze) give way instead
of being met by it, while the other rows stay as they were. Status "failed" (u = u_no)
remains only when every one of them fails: the supervisor then starts its fail-safe stop.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.linalg.lapack import dpotrf, dpotri, dpotrs

from .. import kernels
from ..exceptions import InvalidInput
from .backend import SOLVED, BackendResult, QPBackend
from .backends.analytic import AnalyticBackend
from .registry import get_backend

Array = NDArray[np.float64]

#: rows with G u_no − h above this are "violated" (enter K)
DETECT_TOL = 1e-12
#: the fast-path u must satisfy every row to this (absolute, units of h)
FAST_FEAS_TOL = 1e-9
#: a backend solution violating a row by more than this is rejected (→ relaxation)
ACCEPT_TOL = 1e-6
#: rows with more slack than this fraction of the largest one are in conflict (the others
#: only yield to the finite ρ of the first solve)
CONFLICT_FRACTION = 0.01
#: a unit of slack of a conflicting row costs this many units of its correction
CONFLICT_WEIGHT = 100.0
#: ratios of the slack weights of successive priorities, tried in turn by the relaxation
#: until one is solved (see CorrectiveQP._relaxed)
PRIORITY_BASES = (1000.0, 30.0, 1.0)
#: G_K W⁻¹ G_Kᵀ with a Cholesky diagonal ratio below this is treated as rank deficient
#: (condition number above ~1e12)
RANK_TOL = 1e-6


@dataclass(slots=True)
class QPSolution:
    """Result of CorrectiveQP.solve.

    Attributes:
        u: the corrected input (always finite).
        backend: "nominal" (no row violated), "fast_path", or the name of the backend that
            produced u ("analytic" when the analytic solver rescued a failed backend).
        fell_back: the fast path was enabled and rows were violated, but (8) was not
            applicable or its answer was rejected, so a backend was used.
        relaxed: the constraints had to be relaxed (infeasible set or failing backend).
        relaxation: max slack used, max(G u − h, 0) [unit of h]; 0 when not relaxed.
        slack: per-row slack max(G u − h, 0) when relaxed, else None.
        max_violation: max(G u − h, 0) of u w.r.t. the original h.
        solve_time_s: wall time of solve() (time.perf_counter).
        status: "solved" (u is the optimum of the QP), "relaxed" (optimum of the relaxed
            QP), or "failed" (every solver failed even on the relaxed QP: u = u_no).
    """

    u: Array
    backend: str
    fell_back: bool
    relaxed: bool
    relaxation: float
    slack: Array | None
    max_violation: float
    solve_time_s: float
    status: str


def _finite_array(value: object, what: str, shape: tuple[int, ...], expected: str) -> Array:
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape != shape:
        raise InvalidInput(what, arr.shape, f"{expected} (shape {shape})")
    if not np.isfinite(arr).all():
        raise InvalidInput(what, value, f"{expected} with finite entries (no NaN/inf)")
    return arr


class CorrectiveQP:
    """Preallocated solver of the corrective QP (7) for a fixed input dimension n.

    Args:
        n: dimension of u.
        backend: backend name (see invqp.qp.available_backends()).
        weight: SPD (n, n) weight W (e.g. M⁻¹); None → identity (the paper's norm).
        fast_path: try the analytic solution (8) before the backend.
        relax_weight: base slack penalty ρ of the relaxed problem.
        soften_conflicts: re-solve a relaxed problem with the conflicting rows' slack priced
            like their correction (see the module docstring); the plain supervisor, whose
            input is the torque itself and has no rate budget, sets it.

    Raises:
        InvalidInput: bad n, weight or relax_weight.
        UnknownName / BackendUnavailable: from get_backend.
    """

    def __init__(
        self,
        n: int,
        backend: str = "daqp",
        weight: NDArray[np.float64] | None = None,
        fast_path: bool = True,
        relax_weight: float = 1e6,
        soften_conflicts: bool = False,
    ) -> None:
        if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
            raise InvalidInput("n", n, "a positive integer")
        self.n = n = int(n)
        if not (isinstance(relax_weight, int | float) and math.isfinite(relax_weight)):
            raise InvalidInput("relax_weight", relax_weight, "a finite positive number")
        if relax_weight <= 0:
            raise InvalidInput("relax_weight", relax_weight, "a finite positive number")
        self.relax_weight = float(relax_weight)
        self.soften_conflicts = bool(soften_conflicts)
        #: (lower, upper) hard bounds on u of the relaxed problem only (the plain supervisor:
        #: its torque step from the last cycle), or None
        self.relaxed_box: tuple[Array, Array] | None = None
        self.fast_path = bool(fast_path)
        self._backend: QPBackend = get_backend(backend)
        # own instance for relaxed problems, so they do not spoil the warm start
        self._relax_backend: QPBackend = get_backend(backend)
        self._analytic = AnalyticBackend()
        self._identity = True
        self._W: Array = np.eye(n)
        self._Winv: Array | None = np.eye(n)
        self._Wchol: Array | None = None
        self.set_weight(weight)
        self._f = np.empty(n)

    def set_weight(self, weight: NDArray[np.float64] | None) -> None:
        """Change the weight W (e.g. M⁻¹(q) every cycle); None → identity.

        W must be symmetric to 1e-10 (relative) and positive definite with a Cholesky
        diagonal ratio above 1e-8 (condition number below ~1e16). Pinocchio's computeMinverse
        filled only the upper triangle before 4.x: symmetrise it first. W⁻¹ (needed by the
        fast path only) is computed lazily from the Cholesky factor.

        Raises:
            InvalidInput: wrong shape, non-finite, not symmetric or not positive definite.
        """
        n = self.n
        if weight is None:
            self._identity = True
            self._W = np.eye(n)
            self._Winv = np.eye(n)
            self._Wchol = None
            return
        W = _finite_array(weight, "weight", (n, n), "a symmetric positive definite matrix")
        scale = float(np.abs(W).max())
        if not float(np.abs(W - W.T).max()) <= 1e-10 * scale:
            raise InvalidInput("weight", weight, "a symmetric positive definite matrix")
        W = 0.5 * (W + W.T)
        c, info = dpotrf(W, lower=1, clean=1)
        d = np.abs(np.diag(c)) if info == 0 else np.zeros(1)
        if info != 0 or not d.min() > 1e-8 * d.max():
            raise InvalidInput("weight", weight, "a well-conditioned SPD matrix")
        self._identity = False
        self._W = W
        self._Wchol = c
        self._Winv = None

    def set_inertia_weight(self, Minv: Array, M: Array) -> None:
        """W = M⁻¹ with its known inverse M, without checks (every cycle, from Pinocchio:
        both symmetric positive definite by construction)."""
        self._identity = False
        self._W = Minv
        self._Winv = M
        self._Wchol = None

    def _weight_inverse(self) -> Array:
        if self._Winv is None:
            assert self._Wchol is not None
            inv, _info = dpotri(self._Wchol, lower=1)
            inv = np.tril(inv)
            self._Winv = inv + np.tril(inv, -1).T
        return self._Winv

    def reset(self) -> None:
        """Drop the backends' warm-start state."""
        self._backend.reset()
        self._relax_backend.reset()

    # ------------------------------------------------------------------ solve
    def solve(
        self,
        u_no: NDArray[np.float64],
        G: NDArray[np.float64],
        h: NDArray[np.float64],
        priority: NDArray[np.integer] | None = None,
        hard: NDArray[np.bool_] | None = None,
    ) -> QPSolution:
        """Corrected input closest to u_no (in W) with G u ≤ h; see the module docstring.

        Args:
            hard: (k,) rows that are never relaxed (they must be feasible together).

        Raises:
            InvalidInput: an argument has the wrong shape or a NaN/inf entry.
        """
        t0 = time.perf_counter()
        n = self.n
        u_no = np.asarray(u_no, dtype=np.float64)
        G = np.asarray(G, dtype=np.float64)
        h = np.asarray(h, dtype=np.float64)
        if u_no.shape != (n,):
            raise InvalidInput("u_no", u_no.shape, f"shape ({n},)")
        if G.ndim != 2 or G.shape[1] != n:
            raise InvalidInput("G", G.shape, f"shape (k, {n})")
        k = G.shape[0]
        if h.shape != (k,):
            raise InvalidInput("h", h.shape, f"shape ({k},) (one entry per row of G)")
        if priority is not None and np.shape(priority) != (k,):
            raise InvalidInput("priority", np.shape(priority), f"shape ({k},) (one per row)")
        if k == 0:
            if not math.isfinite(float(u_no @ u_no)):
                _finite_array(u_no, "u_no", (n,), "an input vector")
            return self._nominal(u_no, t0)
        kernel = kernels.fast()
        if kernel is not None and self.fast_path and n <= 64:
            G = G if G.flags.c_contiguous else np.ascontiguousarray(G)
            h = h if h.flags.c_contiguous else np.ascontiguousarray(h)
            u_no = u_no if u_no.flags.c_contiguous else np.ascontiguousarray(u_no)
            viol, u = np.empty(k), np.empty(n)
            winv = u_no if self._identity else self._weight_inverse()
            code, value = kernel.qp_fast(
                n, k, G, h, u_no, winv, self._identity, DETECT_TOL, RANK_TOL, FAST_FEAS_TOL,
                viol, u,
            )  # fmt: skip
            if code == 0:
                return self._nominal(u_no, t0, value)
            if code == 1:
                return QPSolution(
                    u, "fast_path", False, False, 0.0, None, max(value, 0.0),
                    time.perf_counter() - t0, SOLVED,
                )  # fmt: skip
            if code == 2:
                return self._backend_solve(u_no, G, h, priority, hard, True, t0)
        # the reference of the compiled fast path (and where non-finite input is named)
        # hot path: ndarray.dot / argmax are ~2x cheaper than @ / max on tiny arrays
        viol = G.dot(u_no)
        viol -= h
        if not math.isfinite(float(viol.dot(viol))):
            # NaN/inf somewhere (or overflow of huge finite values): find the culprit
            _finite_array(u_no, "u_no", (n,), "an input vector")
            _finite_array(G, "G", (k, n), "a constraint matrix")
            _finite_array(h, "h", (k,), "a bound vector")
        vmax = float(viol[viol.argmax()])
        if not vmax > DETECT_TOL:
            return self._nominal(u_no, t0, max(vmax, 0.0))

        fell_back = False
        if self.fast_path:
            fast = self._fast(u_no, G, h, viol)
            if fast is not None:
                u, worst = fast
                return QPSolution(
                    u, "fast_path", False, False, 0.0, None, max(worst, 0.0),
                    time.perf_counter() - t0, SOLVED,
                )  # fmt: skip
            fell_back = True
        return self._backend_solve(u_no, G, h, priority, hard, fell_back, t0)

    def _backend_solve(
        self,
        u_no: Array,
        G: Array,
        h: Array,
        priority: NDArray[np.integer] | None,
        hard: NDArray[np.bool_] | None,
        fell_back: bool,
        t0: float,
    ) -> QPSolution:
        """The QP by the backend (the fast path did not apply), relaxed if it must be."""
        n, k = self.n, G.shape[0]

        f = self._f
        if self._identity:
            np.negative(u_no, out=f)
        else:
            np.matmul(self._W, u_no, out=f)
            np.negative(f, out=f)
        acc = self._accept(self._backend.solve(self._W, f, G, h), G, h, n)
        if acc is not None:
            x, worst = acc
            return QPSolution(
                x, self._backend.name, fell_back, False, 0.0, None, max(worst, 0.0),
                time.perf_counter() - t0, SOLVED,
            )  # fmt: skip
        # priorities matter (and are checked) only when the set must be relaxed
        prio = None if priority is None else self._check_priority(priority, k)
        if hard is not None and np.shape(hard) != (k,):
            raise InvalidInput("hard", np.shape(hard), f"shape ({k},) (one per row)")
        return self._relaxed(u_no, G, h, prio, fell_back, t0, hard)

    # ------------------------------------------------------------------ pieces
    def _nominal(self, u_no: Array, t0: float, viol: float = 0.0) -> QPSolution:
        return QPSolution(
            u_no.copy(), "nominal", False, False, 0.0, None, viol,
            time.perf_counter() - t0, SOLVED,
        )  # fmt: skip

    @staticmethod
    def _check_priority(priority: object, k: int) -> NDArray[np.float64]:
        p = np.asarray(priority)
        if p.shape != (k,):
            raise InvalidInput("priority", p.shape, f"shape ({k},) (one entry per row of G)")
        if p.dtype.kind not in "iu" and (
            p.dtype.kind != "f" or not np.isfinite(p).all() or np.any(p != np.round(p))
        ):
            raise InvalidInput("priority", priority, "an integer array")
        if np.any(p < 0) or np.any(p > 5):
            raise InvalidInput("priority", priority, "integers in 0..5")
        return p.astype(np.float64)

    def _fast(self, u_no: Array, G: Array, h: Array, viol: Array) -> tuple[Array, float] | None:
        """(u, max(G u − h)) of the analytic solution (8), or None when it is not the optimum."""
        n = self.n
        idx = (viol > DETECT_TOL).nonzero()[0]
        m = idx.size
        if m >= n:
            return None
        if m == 1:
            i = int(idx[0])
            g = G[i]
            wg = g if self._identity else self._weight_inverse() @ g
            s = float(g.dot(wg))
            if not s > 0.0:
                return None
            u = u_no - (float(viol[i]) / s) * wg
        else:
            GK = G[idx]
            WG = GK if self._identity else GK @ self._weight_inverse()  # rows: (W⁻¹ g_i)ᵀ
            S = WG @ GK.T
            c, info = dpotrf(S, lower=1, clean=0)
            if info != 0:
                return None
            d = np.diag(c)
            if not d.min() > RANK_TOL * d.max():
                return None
            lam, info = dpotrs(c, viol[idx], lower=1)
            if info != 0 or lam.min() < 0.0:
                return None
            u = u_no - lam @ WG
        r = G.dot(u)
        r -= h
        worst = float(r[r.argmax()])
        if not worst <= FAST_FEAS_TOL or not math.isfinite(float(u.dot(u))):
            return None
        return u, worst

    @staticmethod
    def _accept(res: BackendResult, G: Array, h: Array, n: int) -> tuple[Array, float] | None:
        """(x, max(G x − h)) when the backend's answer is usable, else None."""
        x = res.x
        if res.status != SOLVED or x is None or x.shape != (n,):
            return None
        if not math.isfinite(float(x.dot(x))):
            return None
        r = G.dot(x)
        r -= h
        worst = float(r[r.argmax()]) if r.size else 0.0
        if not worst <= ACCEPT_TOL:
            return None
        return x, worst

    def _relaxed(
        self,
        u_no: Array,
        G: Array,
        h: Array,
        priority: NDArray[np.float64] | None,
        fell_back: bool,
        t0: float,
        hard: NDArray[np.bool_] | None = None,
    ) -> QPSolution:
        # priorities 1000× apart rank the rows almost lexicographically, but across 4 levels
        # the slack of the top rows is scaled by 1e-9 and backends lose the digits (seen:
        # daqp, proxqp, clarabel and the analytic solver all failing a feasible problem):
        # then the levels are pressed closer, and at last made equal
        for base in PRIORITY_BASES:
            sol = self._relaxed_with(u_no, G, h, priority, fell_back, t0, hard, base)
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
        soft = self._relaxed_with(u_no, G, h, priority, fell_back, t0, hard, base, conflict)
        return sol if soft.status == "failed" else soft

    def _relaxed_with(
        self,
        u_no: Array,
        G: Array,
        h: Array,
        priority: NDArray[np.float64] | None,
        fell_back: bool,
        t0: float,
        hard: NDArray[np.bool_] | None,
        base: float,
        conflict: NDArray[np.bool_] | None = None,
    ) -> QPSolution:
        """The relaxed problem with slack weights relax_weight · base^(priority − lowest);
        rows in `conflict` weigh CONFLICT_WEIGHT / (g_iᵀ W⁻¹ g_i) · base^(priority − lowest)
        instead: a unit of their slack costs CONFLICT_WEIGHT units of their correction."""
        n = self.n
        k = G.shape[0]
        N = n + k
        rho = np.full(k, self.relax_weight)
        if conflict is not None:
            Winv = self._weight_inverse()
            g = G[conflict]
            sens = np.einsum("ij,ij->i", g, g if self._identity else g @ Winv)
            rho[conflict] = CONFLICT_WEIGHT / np.maximum(sens, 1e-300)
        if priority is not None:
            rho *= base ** (priority - priority.min())
        # slack s = σ t with σ = ρ^-½: ½ Σ ρ s² = ½ ‖t‖², so H = diag(W, I) stays as well
        # conditioned as W whatever the priorities (ρ up to 1e21 made solvers fail or, for
        # clarabel, return a feasible but wrong point)
        sigma = 1.0 / np.sqrt(rho)
        H = np.eye(N)
        H[:n, :n] = self._W
        f = np.zeros(N)
        f[:n] = -(u_no if self._identity else self._W @ u_no)
        Gr = np.zeros((k, N))
        Gr[:, :n] = G
        Gr[np.arange(k), np.arange(n, N)] = -sigma
        box = self.relaxed_box
        if box is not None:  # hard bounds lower ≤ u ≤ upper, without slack
            eye = np.zeros((n, N))
            eye[:, :n] = np.eye(n)
            Gr_box, h_box = np.vstack((eye, -eye)), np.concatenate((box[1], -box[0]))
        if hard is not None and np.any(hard):  # no slack on them: t_i ≤ 0 and −t_i ≤ 0
            idx = np.nonzero(hard)[0]
            Gr[idx, n + idx] = 0.0
            pin_t = np.zeros((2 * len(idx), N))
            pin_t[np.arange(len(idx)), n + idx] = 1.0
            pin_t[len(idx) + np.arange(len(idx)), n + idx] = -1.0
            Gr = np.vstack((Gr, pin_t))
            h = np.concatenate((h, np.zeros(2 * len(idx))))
        if box is not None:
            Gr, h = np.vstack((Gr, Gr_box)), np.concatenate((h, h_box))
        used = self._relax_backend.name
        acc = self._accept(self._relax_backend.solve(H, f, Gr, h), Gr, h, N)
        if acc is None and self._relax_backend.name != "analytic":
            used = "analytic"
            acc = self._accept(self._analytic.solve(H, f, Gr, h), Gr, h, N)
        if acc is None:  # cannot happen for a strictly convex, feasible problem; stay finite
            u = u_no.copy()
            used, status = "nominal", "failed"
        else:
            u = acc[0][:n].copy()
            status = "relaxed"
        slack = np.maximum(G @ u - h[:k], 0.0)
        worst = float(slack.max())
        return QPSolution(
            u, used, fell_back, True, worst, slack, worst, time.perf_counter() - t0, status
        )
