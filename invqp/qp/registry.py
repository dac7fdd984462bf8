"""Backend names → factories, filled by try-imports (once per name, on its first use).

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
def _probe_one(name: str) -> Callable[[], QPBackend] | str:
    """Try the imports of one backend, once: its factory, or why it is not available."""
    try:
        for module in _REQUIRES[name]:
            importlib.import_module(module)
    except ImportError as exc:
        return f"{type(exc).__name__}: {exc}"
    if name in _QPSOLVERS_NAME:
        import qpsolvers

        if _QPSOLVERS_NAME[name] not in qpsolvers.available_solvers:
            return (
                f"qpsolvers does not list {_QPSOLVERS_NAME[name]!r} among "
                f"available_solvers {qpsolvers.available_solvers}"
            )
    return _factory(name)


def is_available(name: str) -> bool:
    """The named backend's libraries import here (only its own are tried: a scene that
    names one backend does not import the others)."""
    return name in KNOWN_BACKENDS and not isinstance(_probe_one(name), str)


def available_backends() -> list[str]:
    """Names of the backends whose libraries import here, "analytic" first."""
    return [name for name in KNOWN_BACKENDS if is_available(name)]


def get_backend(name: str) -> QPBackend:
    """A new instance of the named backend.

    Raises:
        UnknownName: the name is not one of KNOWN_BACKENDS.
        BackendUnavailable: a known backend whose library does not import (with the error).
    """
    if name not in KNOWN_BACKENDS:
        raise UnknownName("backend", name, KNOWN_BACKENDS)
    factory = _probe_one(name)
    if isinstance(factory, str):
        raise BackendUnavailable(name, factory)
    return factory()
