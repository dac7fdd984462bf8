"""Backend names → factories, filled by try-imports (done once, on first use).

Names: "analytic" (numpy, always), "daqp" (direct, warm-started daqp.Model), and the
qpsolvers adapters "quadprog", "proxqp", "osqp", "piqp", "clarabel", "qpsolvers-daqp".
"""

from __future__ import annotations

import functools
import importlib
from collections.abc import Callable

from ..exceptions import BackendUnavailable, UnknownName
from .backend import QPBackend

#: every known name, in the order available_backends() reports them ("analytic" first)
KNOWN_BACKENDS: tuple[str, ...] = (
    "analytic",
    "daqp",
    "quadprog",
    "proxqp",
    "osqp",
    "piqp",
    "clarabel",
    "qpsolvers-daqp",
)

#: modules each backend needs (beyond numpy)
_REQUIRES: dict[str, tuple[str, ...]] = {
    "analytic": (),
    "daqp": ("daqp",),
    "quadprog": ("qpsolvers", "quadprog"),
    "proxqp": ("qpsolvers", "proxsuite"),
    "osqp": ("qpsolvers", "osqp"),
    "piqp": ("qpsolvers", "piqp"),
    "clarabel": ("qpsolvers", "clarabel"),
    "qpsolvers-daqp": ("qpsolvers", "daqp"),
}

#: name as qpsolvers spells it
_QPSOLVERS_NAME = {
    "quadprog": "quadprog",
    "proxqp": "proxqp",
    "osqp": "osqp",
    "piqp": "piqp",
    "clarabel": "clarabel",
    "qpsolvers-daqp": "daqp",
}


def _factory(name: str) -> Callable[[], QPBackend]:
    if name == "analytic":
        from .backends.analytic import AnalyticBackend

        return AnalyticBackend
    if name == "daqp":
        from .backends.daqp_direct import DaqpBackend

        return DaqpBackend
    from .backends.qpsolvers_backend import QpsolversBackend

    solver = _QPSOLVERS_NAME[name]
    return functools.partial(QpsolversBackend, solver)


@functools.cache
def _probe() -> tuple[dict[str, Callable[[], QPBackend]], dict[str, str]]:
    """Try the imports once: (factories of available names, import error of the others)."""
    factories: dict[str, Callable[[], QPBackend]] = {}
    errors: dict[str, str] = {}
    for name in KNOWN_BACKENDS:
        try:
            for module in _REQUIRES[name]:
                importlib.import_module(module)
        except ImportError as exc:
            errors[name] = f"{type(exc).__name__}: {exc}"
            continue
        if name in _QPSOLVERS_NAME:
            import qpsolvers

            if _QPSOLVERS_NAME[name] not in qpsolvers.available_solvers:
                errors[name] = (
                    f"qpsolvers does not list {_QPSOLVERS_NAME[name]!r} among "
                    f"available_solvers {qpsolvers.available_solvers}"
                )
                continue
        factories[name] = _factory(name)
    return factories, errors


def available_backends() -> list[str]:
    """Names of the backends whose libraries import here, "analytic" first."""
    factories, _ = _probe()
    return [name for name in KNOWN_BACKENDS if name in factories]


def get_backend(name: str) -> QPBackend:
    """A new instance of the named backend.

    Raises:
        UnknownName: the name is not one of KNOWN_BACKENDS.
        BackendUnavailable: a known backend whose library does not import (with the error).
    """
    if name not in KNOWN_BACKENDS:
        raise UnknownName("backend", name, KNOWN_BACKENDS)
    factories, errors = _probe()
    if name not in factories:
        raise BackendUnavailable(name, errors[name])
    return factories[name]()
