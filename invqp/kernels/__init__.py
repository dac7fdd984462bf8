"""Which implementation runs the cycle kernels: the compiled one (invqp/kernels/_kernel.c, built by
`pip install`) or its NumPy reference.

The kernels carry most of a cycle's arithmetic: the frame jets and frame motion
(`kinematics.py`), the distance jets of robot spheres and capsules against balls
(`constraints/pairs.py`), the invariance functions with lookahead and policy and the
implicit nominal step (`supervisor.py`), the Cartesian impedance law
(`controllers/cartesian_impedance.py`) and the QP's fast path (`qp/problem.py`). Each has
a NumPy reference next to the code that calls it (docs/kernel.md lists them); the tests
compare both on random inputs. The
compiled kernels are the default; `use("numpy")` (or the environment variable
``INVQP_KERNEL=numpy``) runs the references, e.g. to debug a change to the equations.
A missing build is not silent: importing invqp then warns once and runs the references.
"""

from __future__ import annotations

import importlib
import os
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from types import ModuleType

from invqp.exceptions import UnknownName

IMPLEMENTATIONS = ("compiled", "numpy")

compiled: ModuleType | None
try:
    compiled = importlib.import_module("invqp.kernels._kernel")
except ImportError as exc:  # a source tree without `pip install -e .`
    compiled = None
    _why = str(exc)
else:
    _why = ""

_current = os.environ.get("INVQP_KERNEL", "compiled")
if _current not in IMPLEMENTATIONS:
    raise UnknownName("INVQP_KERNEL implementation", _current, list(IMPLEMENTATIONS))
if _current == "compiled" and compiled is None:
    warnings.warn(
        f"invqp's compiled kernels are not built ({_why}); running the NumPy references "
        "(same results, several times slower): run `pip install -e .` to build them",
        RuntimeWarning,
        stacklevel=2,
    )
    _current = "numpy"


def current() -> str:
    """The implementation in use: "compiled" or "numpy"."""
    return _current


def fast() -> ModuleType | None:
    """The compiled module when it is in use, else None (callers take the reference)."""
    return compiled if _current == "compiled" else None


def use(name: str) -> None:
    """Select the implementation by name ("compiled" or "numpy")."""
    global _current
    if name not in IMPLEMENTATIONS:
        raise UnknownName("kernel implementation", name, list(IMPLEMENTATIONS))
    if name == "compiled" and compiled is None:
        raise UnknownName("kernel implementation (not built)", name, ["numpy"])
    _current = name


@contextmanager
def using(name: str) -> Iterator[None]:
    """Run a block with the named implementation, then restore the previous one."""
    before = _current
    use(name)
    try:
        yield
    finally:
        use(before)
