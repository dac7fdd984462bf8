"""Any qpsolvers solver behind the QPBackend interface.

One class, ``QpsolversBackend(solver, settings=None)``. Per-solver default settings are
chosen so that answers are correct to the tolerances the tests check (DESIGN §9):

* proxqp: eps_abs = 1e-10 with check_duality_gap=True (default ProxQP can report SOLVED
  with a wrong answer on dense problems with many rows) and
  primal_infeasibility_solving=True (near-infeasible problems); dense backend.
* osqp: eps_abs = eps_rel = 1e-10, polish=True, max_iter = 200000 (default 1e-3 is far
  too loose for a safety constraint). Polishing recovers the exact active set on most
  problems; the tests allow osqp a looser tolerance (see tests/test_qp.py).
* piqp, clarabel: tightened eps_abs/eps_rel (interior point: ~1e-9 agreement).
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
        "eps_abs": 1e-10,
        "eps_rel": 0.0,
        "check_duality_gap": True,
        "primal_infeasibility_solving": True,
        "max_iter": 100000,
    },
    "osqp": {
        "eps_abs": 1e-10,
        "eps_rel": 1e-10,
        "polish": True,
        "max_iter": 200000,
        "verbose": False,
    },
    "piqp": {"eps_abs": 1e-10, "eps_rel": 1e-10},
    "clarabel": {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10},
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
