"""The corrective QP (7)/(8) of invariance control and its pluggable backends."""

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
