"""What a solve of the corrective QP returns, and the test a backend's answer must pass."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .backend import SOLVED, BackendResult

Array = NDArray[np.float64]

#: a backend solution violating a row by more than this is rejected (→ relaxation)
#: [unit of h]
ACCEPT_TOL = 1e-6


@dataclass(slots=True)
class QPSolution:
    """Result of CorrectiveQP.solve.

    Attributes:
        u: the corrected input (always finite).
        backend: "nominal" (no row violated), "fast_path", "relaxed_newton" (the relaxed
            problem solved in u alone, `invqp.qp.relaxation`), or the name of the backend
            that produced u ("analytic" when the analytic solver rescued a failed backend).
        fell_back: the fast path was enabled and rows were violated, but (8) was not
            applicable or its answer was rejected, so a backend was used.
        relaxed: the constraints had to be relaxed (infeasible set or failing backend).
        relaxation: max slack used, max(G u − h, 0) [unit of h]; 0 when not relaxed.
        slack: per-row slack max(G u − h, 0) when relaxed, else None.
        max_violation: max(G u − h, 0) of u w.r.t. the original h.
        solve_time_s: wall time of solve() [s] (time.perf_counter).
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


def accept(res: BackendResult, G: Array, h: Array, n: int) -> tuple[Array, float] | None:
    """(x, max(G x − h)) when the backend's answer is usable (solved, finite, of n entries,
    within ACCEPT_TOL of every row), else None."""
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
