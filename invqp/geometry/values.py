"""Checked values of the geometry: numbers, 3-vectors and rotations, each rejected with
InvalidInput naming what is wrong and what was expected."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from invqp.exceptions import InvalidInput

Array = NDArray[np.float64]


def numeric_array(value: object, what: str, expected: str) -> Array:
    """`value` as a float array if it holds numbers only (no strings, booleans, None),
    or InvalidInput naming `what` and `expected`."""
    try:
        raw = np.asarray(value)
    except (ValueError, TypeError):  # ragged nesting
        raise InvalidInput(what, value, expected) from None
    if raw.dtype.kind not in "iuf":
        raise InvalidInput(what, value, expected)
    return raw.astype(float)


def vector3(value: Sequence[float] | Array, what: str) -> Array:
    """A finite 3-vector, or InvalidInput naming `what`."""
    arr = numeric_array(value, what, "three finite numbers")
    if arr.shape != (3,) or not np.isfinite(arr).all():
        raise InvalidInput(what, value, "three finite numbers")
    return arr


def real(value: object, what: str) -> float:
    """A finite number (an int or float, not a string or a boolean), or InvalidInput."""
    if isinstance(value, bool | np.bool_) or not isinstance(value, int | float | np.number):
        raise InvalidInput(what, value, "a finite number")
    x = float(value)
    if not np.isfinite(x):
        raise InvalidInput(what, value, "a finite number")
    return x


def positive(value: float, what: str) -> float:
    """A finite number > 0, or InvalidInput naming `what`."""
    if isinstance(value, bool | np.bool_) or not isinstance(value, int | float | np.number):
        raise InvalidInput(what, value, "a number > 0")
    x = float(value)
    if not np.isfinite(x) or x <= 0.0:
        raise InvalidInput(what, value, "must be > 0")
    return x


def rpy_matrix(rpy: Sequence[float]) -> Array:
    """Rotation matrix of roll-pitch-yaw angles [rad] (URDF convention, R = Rz Ry Rx)."""
    r, p, y = vector3(rpy, "rpy")
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )
