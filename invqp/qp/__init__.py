"""The corrective QP (7)/(8) of invariance control and its pluggable backends.

problem.py (CorrectiveQP: the weight, the checks, the order of the solves), fast_path.py
(the analytic solution (8), compiled or its NumPy reference), relaxation.py (the relaxed
problem: slack priced by priority, the priority ladder, softened conflicts, the relaxed
box), solution.py (QPSolution), registry.py and backends/ (the solvers by name).
"""

from .backend import BackendResult, QPBackend
from .problem import CorrectiveQP, QPSolution
from .registry import available_backends, get_backend

__all__ = [
    "BackendResult",
    "CorrectiveQP",
    "QPBackend",
    "QPSolution",
    "available_backends",
    "get_backend",
]
