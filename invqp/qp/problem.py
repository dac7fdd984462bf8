"""The corrective QP (7): the input closest to the nominal one that keeps every row.

    u = argmin ½ (u − u_no)ᵀ W (u − u_no)   s.t.   G u ≤ h

The supervisor forms G = A_active and h = z_c − b, so G u_no − h = z_no − z_c.

Per call: K = rows violated by u_no. K empty → u_no. Else the analytic fast path (8)
(`fast_path.py`: compiled, or its NumPy reference), which is the exact optimum when its
KKT conditions hold; otherwise the backend solves the QP ("fell back"). If the backend
reports infeasible/failed, or returns a non-finite x or one violating G x ≤ h by more than
ACCEPT_TOL, the relaxed problem is solved (`relaxation.py`: slack priced by priority, the
priority ladder, softened conflicts, the relaxed box). Status "failed" (u = u_no) remains
only when every solver fails: the supervisor then starts its fail-safe stop.
"""

from __future__ import annotations

import math
import time

import numpy as np
from numpy.typing import NDArray
from scipy.linalg.lapack import dpotrf, dpotri

from .. import kernels
from ..exceptions import InvalidInput
from .backend import SOLVED, QPBackend
from .fast_path import (
    DETECT_TOL,
    FAST_FEAS_TOL,
    NOMINAL,
    NOT_APPLICABLE,
    RANK_TOL,
    SOLVED_BY_8,
    qp_fast_reference,
)
from .registry import get_backend
from .relaxation import (
    CONFLICT_FRACTION,
    CONFLICT_WEIGHT,
    PRIORITY_BASES,
    Problem,
    Relaxation,
    check_priority,
)
from .solution import ACCEPT_TOL, QPSolution, accept

Array = NDArray[np.float64]

# the tolerances and weights are importable from here as before the split
__all__ = [
    "ACCEPT_TOL",
    "CONFLICT_FRACTION",
    "CONFLICT_WEIGHT",
    "DETECT_TOL",
    "FAST_FEAS_TOL",
    "PRIORITY_BASES",
    "RANK_TOL",
    "CorrectiveQP",
    "QPSolution",
]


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
            like their correction (see `relaxation.py`); the plain supervisor, whose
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
        self.fast_path = bool(fast_path)
        self._backend: QPBackend = get_backend(backend)
        # own backend instance for relaxed problems, so they do not spoil the warm start
        self.relaxation = Relaxation(
            get_backend(backend), float(relax_weight), bool(soften_conflicts)
        )
        self._identity = True
        self._W: Array = np.eye(n)
        self._Winv: Array | None = np.eye(n)
        self._Wchol: Array | None = None
        self.set_weight(weight)
        self._f = np.empty(n)

    @property
    def relax_weight(self) -> float:
        """Base slack penalty ρ of the relaxed problem."""
        return self.relaxation.relax_weight

    @property
    def soften_conflicts(self) -> bool:
        """Whether a relaxed problem is solved again with its conflicts softened."""
        return self.relaxation.soften_conflicts

    @property
    def relaxed_box(self) -> tuple[Array, Array] | None:
        """(lower, upper) hard bounds on u of the relaxed problem only (the plain
        supervisor: its torque step from the last cycle), or None."""
        return self.relaxation.box

    @relaxed_box.setter
    def relaxed_box(self, box: tuple[Array, Array] | None) -> None:
        self.relaxation.box = box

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
        self.relaxation.backend.reset()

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
        if self.fast_path:  # (8): compiled when it applies, else its NumPy reference
            fast = kernels.compiled_for("qp_fast", n=n) or qp_fast_reference
            G = G if G.flags.c_contiguous else np.ascontiguousarray(G)
            h = h if h.flags.c_contiguous else np.ascontiguousarray(h)
            u_no = u_no if u_no.flags.c_contiguous else np.ascontiguousarray(u_no)
            viol, u = np.empty(k), np.empty(n)
            winv = u_no if self._identity else self._weight_inverse()
            code, value = fast(
                n, k, G, h, u_no, winv, self._identity, DETECT_TOL, RANK_TOL, FAST_FEAS_TOL,
                viol, u,
            )  # fmt: skip
            if code == NOMINAL:
                return self._nominal(u_no, t0, value)
            if code == SOLVED_BY_8:
                return QPSolution(
                    u, "fast_path", False, False, 0.0, None, max(value, 0.0),
                    time.perf_counter() - t0, SOLVED,
                )  # fmt: skip
            if code == NOT_APPLICABLE:
                return self._backend_solve(u_no, G, h, priority, hard, True, t0)
        # the fast path off, or a non-finite input (NOT_FINITE): the violated rows, and
        # where a NaN/inf is, named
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
        return self._backend_solve(u_no, G, h, priority, hard, False, t0)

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
        acc = accept(self._backend.solve(self._W, f, G, h), G, h, n)
        if acc is not None:
            x, worst = acc
            return QPSolution(
                x, self._backend.name, fell_back, False, 0.0, None, max(worst, 0.0),
                time.perf_counter() - t0, SOLVED,
            )  # fmt: skip
        # priorities matter (and are checked) only when the set must be relaxed
        prio = None if priority is None else check_priority(priority, k)
        if hard is not None and np.shape(hard) != (k,):
            raise InvalidInput("hard", np.shape(hard), f"shape ({k},) (one per row)")
        problem = Problem(self._W, self._identity, self._weight_inverse, u_no, G, h, prio, hard)
        return self.relaxation.solve(problem, fell_back, t0)

    def _nominal(self, u_no: Array, t0: float, viol: float = 0.0) -> QPSolution:
        return QPSolution(
            u_no.copy(), "nominal", False, False, 0.0, None, viol,
            time.perf_counter() - t0, SOLVED,
        )  # fmt: skip
