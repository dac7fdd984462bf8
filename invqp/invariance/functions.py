"""Invariance functions Φ (23)-(25); the switching policy (26) is in `invqp.invariance.policy`.

A constraint ``h <= 0`` of relative degree ``r`` with respect to the input ``u`` is
described by its *derivatives* ``[h, h^(1), ..., h^(r-1)]`` (``h^(k)`` in [unit/s^k])
and by ``h^(r) = a^T u + b``.  The invariance function Phi is the worst-case maximum of
``h`` if, from now on, the robot reacts with the constant maximal relative
"deceleration" ``h^(r) = gamma < 0`` (``gamma`` in [unit/s^r])::

    Phi = max_{s >= 0} p(s),   p(s) = sum_{k<r} h^(k) s^k / k!  +  gamma s^r / r!   (23)

Closed forms are used for ``r <= 3`` (r = 3: the paper's (24)/(25) with the corrected set
(II), see docs/paper.md); for ``r >= 4`` the real non-negative roots of ``p'`` are
found as eigenvalues of stacked companion matrices.  Everything is vectorised over rows.

A safety layer fails safe: non-finite inputs and ``gamma >= 0`` raise
:class:`~invqp.exceptions.InvalidInput`, so Phi is never NaN.
"""

from __future__ import annotations

import math
from typing import overload

import numpy as np
from numpy.typing import ArrayLike, NDArray

from invqp.exceptions import InvalidInput

__all__ = [
    "invariance_function",
    "invariance_functions",
    "invariance_functions_general",
    "phi_rows",
    "validate_gamma",
]

_GAMMA_EXPECTED = "must be < 0 (a maximal relative deceleration)"
FINITE_EXPECTED = "must be finite (no NaN or inf)"

FloatArray = NDArray[np.float64]

# --------------------------------------------------------------------------- validation


@overload
def validate_gamma(gamma: float) -> float: ...
@overload
def validate_gamma(gamma: NDArray[np.floating]) -> FloatArray: ...
@overload
def validate_gamma(gamma: ArrayLike) -> float | FloatArray: ...


def validate_gamma(gamma: ArrayLike) -> float | FloatArray:
    """Check that gamma (scalar or array, [unit/s^r]) is finite and strictly negative.

    Returns a Python ``float`` for a scalar input and a float64 array otherwise.

    Raises:
        InvalidInput: ``InvalidInput("gamma", value, "must be < 0 (...)")`` when any
            element is ``>= 0``, NaN or infinite (or not a number at all).
    """
    if isinstance(gamma, float | int) and not isinstance(gamma, bool):
        g = float(gamma)
        if not (-math.inf < g < 0.0):  # False for NaN too
            raise InvalidInput("gamma", gamma, _GAMMA_EXPECTED)
        return g
    try:
        arr = np.asarray(gamma, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidInput("gamma", gamma, _GAMMA_EXPECTED) from exc
    if not ((arr < 0.0) & (arr > -np.inf)).all():  # NaN fails both comparisons
        raise InvalidInput("gamma", gamma, _GAMMA_EXPECTED)
    if arr.ndim == 0:
        return float(arr)
    return arr


def as_derivative_matrix(derivatives: ArrayLike, min_r: int) -> FloatArray:
    """Return ``derivatives`` as a finite float64 ``(k, r)`` array with ``r >= min_r``."""
    try:
        d = np.asarray(derivatives, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidInput("derivatives", derivatives, "a (k, r) array of numbers") from exc
    if d.ndim != 2 or d.shape[1] < min_r:
        raise InvalidInput(
            "derivatives",
            derivatives,
            f"a 2-D (k, r) array with relative degree r >= {min_r}",
        )
    if not np.isfinite(d).all():
        raise InvalidInput("derivatives", derivatives, FINITE_EXPECTED)
    return d


def as_row_vector(name: str, value: ArrayLike, k: int) -> FloatArray:
    """Return ``value`` as a finite float64 ``(k,)`` array."""
    try:
        v = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidInput(name, value, f"a ({k},) array of numbers") from exc
    if v.shape != (k,):
        raise InvalidInput(name, value, f"shape ({k},) matching derivatives")
    if not np.isfinite(v).all():
        raise InvalidInput(name, value, FINITE_EXPECTED)
    return v


def gamma_rows(gamma: ArrayLike, k: int) -> float | FloatArray:
    """Validated gamma: a float, or a ``(k,)`` array."""
    g = validate_gamma(gamma)
    if isinstance(g, np.ndarray) and g.shape != (k,):
        raise InvalidInput("gamma", gamma, f"a float or shape ({k},) matching derivatives")
    return g


# --------------------------------------------------------------------------- scalar Phi


def _phi3_scalar(h: float, hd: float, hdd: float, g: float) -> float:
    """Closed form (24)/(25) for r = 3 with the corrected set (II), scalar floats."""
    disc = hdd * hdd - 2.0 * g * hd  # discriminant of p'(s) = hd + hdd s + g s^2 / 2
    if (hd <= 0.0 and hdd <= 0.0) or disc < 0.0:  # (I) or (II): p is decreasing on s >= 0
        return h
    sq = math.sqrt(disc)
    # larger root of p' (24); the hdd < 0 form avoids cancellation of hdd + sq.
    t = 2.0 * hd / (sq - hdd) if hdd < 0.0 else (hdd + sq) / (-g)
    t = max(t, 0.0)
    p_t = h + t * (hd + t * (0.5 * hdd + t * g / 6.0))
    # hd <= 0 < hdd: both roots >= 0, s = 0 may still be the maximum.
    return max(h, p_t)


def invariance_function(derivatives: ArrayLike, gamma: float) -> float:
    """Invariance function Phi (eqs. (23)-(25)) of one constraint.

    Args:
        derivatives: ``[h, h^(1), ..., h^(r-1)]``, ``h^(k)`` in [unit/s^k]; its length
            is the relative degree ``r >= 1``.
        gamma: maximal relative deceleration ``h^(r) = gamma < 0`` [unit/s^r].

    Returns:
        ``Phi = max_{s >= 0} p(s)`` [unit]: r = 1: ``h``; r = 2: ``h`` if ``h' <= 0``
        else ``h - h'^2 / (2 gamma)``; r = 3: (24)/(25) with the corrected (II)
        ``h''^2 - 2 gamma h' < 0``; r >= 4: maximum of p over s = 0 and the real
        non-negative roots of p'.

    Raises:
        InvalidInput: gamma not finite and negative, derivatives empty, not 1-D or
            not finite.
    """
    g = validate_gamma(gamma)
    try:
        d = np.asarray(derivatives, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidInput("derivatives", derivatives, "a 1-D sequence of numbers") from exc
    if d.ndim != 1 or d.shape[0] < 1:
        raise InvalidInput("derivatives", derivatives, "a 1-D sequence of length r >= 1")
    if not np.isfinite(d).all():
        raise InvalidInput("derivatives", derivatives, FINITE_EXPECTED)
    r = d.shape[0]
    if r == 1:
        return float(d[0])
    if r == 2:
        h, hd = float(d[0]), float(d[1])
        return h if hd <= 0.0 else h - hd * hd / (2.0 * g)
    if r == 3:
        return _phi3_scalar(float(d[0]), float(d[1]), float(d[2]), g)
    return float(_phi_general(d[np.newaxis, :], g)[0])


# --------------------------------------------------------------------------- batched Phi


_SCALAR_ROWS = 4


def _phi3_batched(d: FloatArray, g: float | FloatArray) -> FloatArray:
    """Vectorised closed form (24)/(25), corrected (II), for a ``(k, 3)`` array."""
    h, hd, hdd = d[:, 0], d[:, 1], d[:, 2]
    disc = hdd * hdd - 2.0 * g * hd
    flat = ((hd <= 0.0) & (hdd <= 0.0)) | (disc < 0.0)  # (I) or (II)
    sq = np.sqrt(np.maximum(disc, 0.0))
    neg = hdd < 0.0
    # t_max (24) without cancellation: for hdd < 0, (hdd + sq)/(-g) == 2 hd / (sq - hdd)
    t = np.where(neg, 2.0 * hd / np.where(neg, sq - hdd, 1.0), (hdd + sq) / (-g))
    np.maximum(t, 0.0, out=t)
    p_t = h + t * (hd + t * (0.5 * hdd + t * (g / 6.0)))
    return np.where(flat, h, np.maximum(h, p_t))


def _poly_p(d: FloatArray, g: float | FloatArray, s: FloatArray) -> FloatArray:
    """Evaluate p(s) (23) by Horner; ``d`` is ``(k, r)``, ``s`` is ``(k, m)``."""
    r = d.shape[1]
    gg = np.asarray(g, dtype=np.float64).reshape(-1, 1) if np.ndim(g) else g
    acc = gg / math.factorial(r) * np.ones_like(s)
    for j in range(r - 1, -1, -1):
        acc = acc * s + (d[:, j : j + 1] / math.factorial(j))
    return acc


def _phi_general(d: FloatArray, g: float | FloatArray) -> FloatArray:
    """Phi for any r >= 1: max of p over s = 0 and the real parts (clipped to >= 0) of
    the roots of p', found as eigenvalues of stacked companion matrices.

    Every candidate is a point ``s >= 0``, so the result never exceeds the true maximum
    except by rounding; it reaches it because the maximiser is 0 or a real root of p'.
    """
    k, r = d.shape
    h = d[:, 0]
    if r == 1 or k == 0:
        return h.copy()
    n = r - 1  # degree of p'(s) = sum_{j<n} d_{j+1} s^j / j! + g s^n / n!
    gcol = np.asarray(g, dtype=np.float64).reshape(-1, 1) if np.ndim(g) else g
    inv_fact = np.array([1.0 / math.factorial(j) for j in range(n)])
    # monic coefficients c_j of s^n + sum_j c_j s^j
    c = d[:, 1:] * (inv_fact * math.factorial(n)) / gcol
    if n == 1:
        roots = -c  # (k, 1)
    else:
        comp = np.zeros((k, n, n))
        idx = np.arange(n - 1)
        comp[:, idx + 1, idx] = 1.0
        comp[:, :, -1] = -c
        roots = np.linalg.eigvals(comp)
    s = np.maximum(np.real(roots), 0.0)
    # one guarded Newton polish of p'(s) = 0; both points are admissible candidates
    dp = _poly_p(d[:, 1:], g, s)  # p'(s): same structure with derivatives shifted
    ddp = _poly_p(d[:, 2:], g, s) if r >= 3 else np.broadcast_to(gcol, s.shape)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        s_pol = s - dp / ddp
        s_pol = np.where(np.isfinite(s_pol) & (s_pol >= 0.0), s_pol, s)
        cand = _poly_p(d, g, np.concatenate((s, s_pol), axis=1))
    cand = np.where(np.isfinite(cand), cand, -np.inf)
    return np.maximum(h, cand.max(axis=1))


def invariance_functions(derivatives: ArrayLike, gamma: ArrayLike) -> FloatArray:
    """Batched invariance functions Phi (eqs. (23)-(25)) of k constraints of one degree r.

    Args:
        derivatives: ``(k, r)`` array, row i = ``[h_i, h_i^(1), ..., h_i^(r-1)]``
            (``h^(k)`` in [unit/s^k]), ``r >= 1``.
        gamma: float or ``(k,)`` array, ``gamma_i < 0`` [unit/s^r].

    Returns:
        ``(k,)`` float64 array of Phi_i [unit].  Closed forms, fully vectorised, for
        r <= 3; batched companion-matrix eigenvalues (``np.linalg.eigvals`` on a
        ``(k, r-1, r-1)`` stack) for r >= 4.  No Python loop over rows.

    Raises:
        InvalidInput: bad gamma (>= 0, NaN, inf, wrong shape) or bad derivatives
            (not 2-D, r < 1, non-finite).
    """
    d = as_derivative_matrix(derivatives, 1)
    return phi_rows(d, gamma_rows(gamma, d.shape[0]))


def phi_rows(d: FloatArray, g: float | FloatArray) -> FloatArray:
    """Φ of :func:`invariance_functions` without validation: for callers (the supervisor)
    that have already checked d (finite, (k, r ≥ 1)) and γ (< 0) once."""
    k, r = d.shape
    if r == 3 and k <= _SCALAR_ROWS:  # a few rows: plain floats beat numpy's overhead
        gs = [float(g)] * k if np.ndim(g) == 0 else np.asarray(g, dtype=float).tolist()
        rows = d.tolist()
        return np.array([_phi3_scalar(a, b, c, gi) for (a, b, c), gi in zip(rows, gs, strict=True)])
    if r == 1:
        return d[:, 0].copy()
    if r == 2:
        h, hd = d[:, 0], d[:, 1]
        return np.where(hd > 0.0, h - hd * hd / (2.0 * g), h)
    if r == 3:
        return _phi3_batched(d, g)
    return _phi_general(d, g)


def invariance_functions_general(derivatives: ArrayLike, gamma: ArrayLike) -> FloatArray:
    """Reference Phi (23) for any r >= 1 by the general root method (no closed forms).

    Same arguments, units and errors as :func:`invariance_functions`; used to check the
    closed forms for r = 1, 2, 3.
    """
    d = as_derivative_matrix(derivatives, 1)
    g = gamma_rows(gamma, d.shape[0])
    return _phi_general(d, g)
