"""Any qpsolvers solver behind the QPBackend interface.

One class, ``QpsolversBackend(solver, settings=None)``. Per-solver default settings are
chosen so that answers are correct to the tolerances the tests check (tests/test_qp.py):

* proxqp: check_duality_gap=True (default ProxQP can report SOLVED with a wrong answer on
  dense problems with many rows) with eps_abs = eps_duality_gap_abs = 1e-12 (at 1e-10 the
  answers were off by ~1e-6; the gap tolerance defaults loose), dense backend.
  primal_infeasibility_solving is OFF: with it ProxQP took ~30 s to give up on a plainly
  infeasible pair of rows (u0 ≤ −1, −u0 ≤ −1); without it it reports infeasibility in
  ~0.1 ms and CorrectiveQP relaxes the problem itself.
* osqp: eps_abs = eps_rel = 1e-11, polish=True, polish_refine_iter=10, max_iter=200000
  (the default 1e-3 is far too loose for a safety constraint; 1e-10 with 3 refinement
  steps left errors up to 5.6e-8, 1e-12 made some solves fail). Measured: ≤ 5e-10.
* piqp: eps_abs = 1e-12, eps_rel = 0 and check_duality_gap with gap tolerance 1e-12
  (1e-10/1e-10 without the gap check gave errors ~2e-7). Measured: ≤ 2e-11.
* clarabel: tol_gap_abs = tol_gap_rel = tol_feas = 1e-11 (1e-10 gave errors up to 8e-8;
  1e-12 made ~1% of solves end "AlmostSolved", which counts as failure). Measured: ≤ 1e-9
  on the fast-path problems, ≤ 3e-8 on degenerate vertices with 50–200 rows.
* quadprog, daqp: exact active-set solvers, defaults (daqp: primal_tol 1e-10).

Only qpsolvers' own exceptions (QPError: the solver refused the problem) are turned into
status "failed"; anything else propagates.
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np
import qpsolvers
from numpy.typing import NDArray
from qpsolvers.exceptions import QPError

from ..backend import FAILED, INFEASIBLE, SOLVED, BackendResult, QPBackend

Array = NDArray[np.float64]

SOLVER_SETTINGS: dict[str, dict[str, Any]] = {
    "quadprog": {},
    "proxqp": {
        "backend": "dense",
        "eps_abs": 1e-12,
        "eps_rel": 0.0,
        "check_duality_gap": True,
        "eps_duality_gap_abs": 1e-12,
        "eps_duality_gap_rel": 0.0,
        "primal_infeasibility_solving": False,
        "max_iter": 10000,
    },
    "osqp": {
        "eps_abs": 1e-11,
        "eps_rel": 1e-11,
        "polish": True,
        "polish_refine_iter": 10,
        "max_iter": 200000,
        "verbose": False,
    },
    "piqp": {
        "eps_abs": 1e-12,
        "eps_rel": 0.0,
        "check_duality_gap": True,
        "eps_duality_gap_abs": 1e-12,
        "eps_duality_gap_rel": 0.0,
    },
    "clarabel": {"tol_gap_abs": 1e-11, "tol_gap_rel": 1e-11, "tol_feas": 1e-11},
    "daqp": {"primal_tol": 1e-10},
}

#: solvers whose qpsolvers wrapper uses ``initvals`` (the others warn and ignore it)
_WARM_STARTABLE = {"proxqp", "osqp"}


def _status_text(solution: qpsolvers.Solution) -> str:
    extras = solution.extras or {}
    parts = [str(extras.get("status", ""))]
    info = extras.get("info")
    if info is not None:
        parts.append(str(getattr(info, "status", "")))
    return " ".join(parts).lower()


class QpsolversBackend(QPBackend):
    """Solve through ``qpsolvers.solve_problem`` with a named solver."""

    def __init__(self, solver: str, settings: dict[str, Any] | None = None) -> None:
        self.solver = solver
        self.name = "qpsolvers-daqp" if solver == "daqp" else solver
        self.settings = dict(SOLVER_SETTINGS.get(solver, {}))
        if settings:
            self.settings.update(settings)
        self._x_prev: Array | None = None

    def reset(self) -> None:
        self._x_prev = None

    def solve(self, H: Array, f: Array, G: Array, h: Array) -> BackendResult:
        has_rows = G.shape[0] > 0
        problem = qpsolvers.Problem(H, f, G if has_rows else None, h if has_rows else None)
        initvals = None
        if (
            self.solver in _WARM_STARTABLE
            and self._x_prev is not None
            and self._x_prev.shape == f.shape
        ):
            initvals = self._x_prev
        try:
            with warnings.catch_warnings():
                # qpsolvers warns on every non-optimal exit; we return that as a status
                warnings.simplefilter("ignore")
                solution = qpsolvers.solve_problem(
                    problem, solver=self.solver, initvals=initvals, **self.settings
                )
        except QPError:
            self._x_prev = None
            return BackendResult(None, FAILED, 0)
        x = solution.x
        if not solution.found or x is None:
            self._x_prev = None
            text = _status_text(solution)
            infeasible = "infeas" in text or self.solver == "quadprog"
            return BackendResult(None, INFEASIBLE if infeasible else FAILED, 0)
        x = np.asarray(x, dtype=np.float64)
        self._x_prev = x.copy()
        return BackendResult(x, SOLVED, _iterations(solution))


def _iterations(solution: qpsolvers.Solution) -> int:
    extras = solution.extras or {}
    it = extras.get("iterations")
    info = extras.get("info")
    if it is None and info is not None:
        it = getattr(info, "iter", None) or getattr(info, "iterations", None)
    try:
        return int(it) if it is not None else 0
    except (TypeError, ValueError):
        return 0
