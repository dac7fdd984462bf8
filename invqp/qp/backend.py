"""The interface every QP backend implements.

A backend solves the strictly convex inequality-constrained QP

    min_x ½ xᵀ H x + fᵀ x   s.t.   G x ≤ h

with H symmetric positive definite (n, n), f (n,), G (k, n), h (k,). k may be 0.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

SOLVED = "solved"
INFEASIBLE = "infeasible"
FAILED = "failed"


class BackendResult(NamedTuple):
    """What a backend returns.

    Attributes:
        x: the solution, or None when the solver found none.
        status: "solved", "infeasible" (the solver proved/declared G x ≤ h empty) or
            "failed" (anything else: iteration limit, numerical trouble, ...).
        iterations: solver iterations (0 when the solver does not report them).
    """

    x: NDArray[np.float64] | None
    status: str
    iterations: int


class QPBackend(ABC):
    """A QP solver behind one method. Instances may keep warm-start state."""

    name: str = "abstract"

    @abstractmethod
    def solve(
        self,
        H: NDArray[np.float64],
        f: NDArray[np.float64],
        G: NDArray[np.float64],
        h: NDArray[np.float64],
    ) -> BackendResult:
        """Solve min ½xᵀHx + fᵀx s.t. Gx ≤ h (H SPD). Must not keep references to inputs."""

    def reset(self) -> None:  # noqa: B027 - optional hook, default: no state
        """Forget any warm-start state (the next solve starts cold)."""
