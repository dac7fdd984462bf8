"""Checks of user values shared by the model and the controllers."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from invqp.exceptions import InvalidInput

Array = NDArray[np.float64]


def gains(value: ArrayLike, size: int, what: str, allow_zero: bool = False) -> Array:
    """A gain vector of `size` (> 0, or ≥ 0 with allow_zero) from a scalar or a sequence of
    exactly `size` values, or InvalidInput."""
    raw = np.asarray(value, dtype=float)
    arr = np.full(size, float(raw)) if raw.ndim == 0 else raw
    bad = np.any(arr < 0) if allow_zero else np.any(arr <= 0)
    if arr.shape != (size,) or not np.isfinite(arr).all() or bad:
        sign = ">= 0" if allow_zero else "> 0"
        raise InvalidInput(what, value, f"a value {sign} or {size} values {sign}")
    return np.array(arr)
