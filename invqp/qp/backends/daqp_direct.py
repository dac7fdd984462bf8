"""DAQP through its own ``daqp.Model`` (no qpsolvers layer), warm-started.

The model is set up once per problem size (n, k) and then only updated: DAQP keeps the
working set of the previous solve, so a new solve starts from the previous active set.
A change of row count (or of n) re-runs setup. Arrays are copied by DAQP. After an
infeasible problem the next one starts cold, from an empty working set, by an update
with every row's sense set to inactive: the same iterations and answers bit for bit as a
fresh setup (checked on 6000 random problems), in about 8 µs instead of 35.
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
        #: the next solve starts from an empty working set (None: from the last one)
        self._cold_sense: NDArray[np.int32] | None = None

    def reset(self) -> None:
        self._model = None
        self._shape = None
        self._H = None
        self._cold_sense = None

    def _start_cold(self, k: int) -> None:
        """Keep the model, but start its next solve from no active row (as a setup)."""
        self._cold_sense = np.zeros(k, dtype=np.int32)

    def _setup(self, H: Array, f: Array, G: Array, h: Array) -> int:
        model = daqp.Model()
        model.settings = self.settings
        exitflag, _ = model.setup(H, f, G, h)
        self._model = model
        self._shape = G.shape
        self._H = H.copy()
        self._cold_sense = None
        return int(exitflag)

    def solve(self, H: Array, f: Array, G: Array, h: Array) -> BackendResult:
        reuse = self._model is not None and self._shape == G.shape
        warm = reuse and self._cold_sense is None
        if reuse:
            assert self._H is not None
            sense, self._cold_sense = self._cold_sense, None
            if np.array_equal(self._H, H):
                flag = self._model.update(f=f, A=G, bupper=h, sense=sense)
            else:
                flag = self._model.update(H=H, f=f, A=G, bupper=h, sense=sense)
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
            self._start_cold(G.shape[0])  # no warm start from an infeasible set
            return BackendResult(None, INFEASIBLE, iterations)
        if exitflag < 0:
            self.reset()
            return BackendResult(None, FAILED, iterations)
        return BackendResult(np.asarray(x, dtype=np.float64), SOLVED, iterations)
