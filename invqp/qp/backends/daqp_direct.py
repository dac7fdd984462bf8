"""DAQP through its own ``daqp.Model`` (no qpsolvers layer), warm-started.

The model is set up once per problem size (n, k) and then only updated: DAQP keeps the
working set of the previous solve, so a new solve starts from the previous active set.
A change of row count (or of n) re-runs setup. Arrays are copied by DAQP.
"""

from __future__ import annotations

from typing import Any

import daqp
import numpy as np
from numpy.typing import NDArray

from ..backend import FAILED, INFEASIBLE, SOLVED, BackendResult, QPBackend

Array = NDArray[np.float64]

#: DAQP's default primal_tol (1e-6) would accept rows violated by up to 1e-6; the
#: supervisor needs the exact active set (1e-8 agreement with the analytic solution).
DEFAULT_SETTINGS: dict[str, Any] = {"primal_tol": 1e-10, "iter_limit": 2000}

_EXIT_INFEASIBLE = -1


class DaqpBackend(QPBackend):
    """Direct, warm-started DAQP."""

    name = "daqp"

    def __init__(self, settings: dict[str, Any] | None = None) -> None:
        self.settings = dict(DEFAULT_SETTINGS)
        if settings:
            self.settings.update(settings)
        self._model: Any = None
        self._shape: tuple[int, int] | None = None
        self._H: Array | None = None

    def reset(self) -> None:
        self._model = None
        self._shape = None
        self._H = None

    def _setup(self, H: Array, f: Array, G: Array, h: Array) -> int:
        model = daqp.Model()
        model.settings = self.settings
        exitflag, _ = model.setup(H, f, G, h)
        self._model = model
        self._shape = G.shape
        self._H = H.copy()
        return int(exitflag)

    def solve(self, H: Array, f: Array, G: Array, h: Array) -> BackendResult:
        warm = self._model is not None and self._shape == G.shape
        if warm:
            assert self._H is not None
            if np.array_equal(self._H, H):
                flag = self._model.update(f=f, A=G, bupper=h)
            else:
                flag = self._model.update(H=H, f=f, A=G, bupper=h)
                self._H = H.copy()
        else:
            flag = self._setup(H, f, G, h)
        if flag < 0:
            self.reset()
            return BackendResult(None, FAILED, 0)
        x, _fval, exitflag, info = self._model.solve()
        if exitflag < 0 and exitflag != _EXIT_INFEASIBLE and warm:
            # a stale working set can trip DAQP (cycling, overdetermined start): go cold
            if self._setup(H, f, G, h) < 0:
                self.reset()
                return BackendResult(None, FAILED, 0)
            x, _fval, exitflag, info = self._model.solve()
        iterations = int(info["iterations"])
        if exitflag == _EXIT_INFEASIBLE:
            self.reset()  # do not warm-start the next problem from an infeasible set
            return BackendResult(None, INFEASIBLE, iterations)
        if exitflag < 0:
            self.reset()
            return BackendResult(None, FAILED, iterations)
        return BackendResult(np.asarray(x, dtype=np.float64), SOLVED, iterations)
