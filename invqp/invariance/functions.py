"""Invariance functions (23)-(25) and the switching policy (26).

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
from typing import NamedTuple, overload

import numpy as np
from numpy.typing import ArrayLike, NDArray

from invqp.exceptions import InvalidInput

__all__ = [
    "PolicyResult",
    "invariance_function",
    "invariance_functions",
    "invariance_functions_general",
    "lookahead_policy",
    "policy",
    "shift_rows",
    "validate_gamma",
]

_GAMMA_EXPECTED = "must be < 0 (a maximal relative deceleration)"
_FINITE_EXPECTED = "must be finite (no NaN or inf)"

FloatArray = NDArray[np.float64]


class PolicyResult(NamedTuple):
    """Result of the switching policy (26).

    Attributes:
        active: ``(k,)`` bool, ``Phi_i >= 0`` (for r = 0: ``z_no,i >= 0``); active rows
            enter the corrective QP (7) as ``a_i^T u + b_i <= z_c,i``.
        z_c: ``(k,)`` corrective value of ``h^(r)`` [unit/s^r]; equals ``z_no`` on
            inactive rows (which need no QP row).
    """

    active: NDArray[np.bool_]
    z_c: FloatArray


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


def _as_derivative_matrix(derivatives: ArrayLike, min_r: int) -> FloatArray:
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
        raise InvalidInput("derivatives", derivatives, _FINITE_EXPECTED)
    return d


def _as_row_vector(name: str, value: ArrayLike, k: int) -> FloatArray:
    """Return ``value`` as a finite float64 ``(k,)`` array."""
    try:
        v = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidInput(name, value, f"a ({k},) array of numbers") from exc
    if v.shape != (k,):
        raise InvalidInput(name, value, f"shape ({k},) matching derivatives")
    if not np.isfinite(v).all():
        raise InvalidInput(name, value, _FINITE_EXPECTED)
    return v


def _gamma_rows(gamma: ArrayLike, k: int) -> float | FloatArray:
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
        raise InvalidInput("derivatives", derivatives, _FINITE_EXPECTED)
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
    d = _as_derivative_matrix(derivatives, 1)
    return phi_rows(d, _gamma_rows(gamma, d.shape[0]))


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
    d = _as_derivative_matrix(derivatives, 1)
    g = _gamma_rows(gamma, d.shape[0])
    return _phi_general(d, g)


# --------------------------------------------------------------------------- policy (26)


def policy(
    derivatives: ArrayLike,
    phi: ArrayLike | None,
    z_no: ArrayLike,
    gamma: ArrayLike,
) -> PolicyResult:
    """Switching policy (26), generalised to any relative degree r.

    Args:
        derivatives: ``(k, r)`` array ``[h, h^(1), ..., h^(r-1)]`` [unit/s^k]; r may be 0
            (shape ``(k, 0)``: an input constraint ``h = a^T u + b <= 0``).
        phi: ``(k,)`` invariance functions [unit] (ignored, may be None, when r = 0).
        z_no: ``(k,)`` nominal ``h^(r) = a^T u_no + b`` [unit/s^r].
        gamma: float or ``(k,)``, ``gamma < 0`` [unit/s^r] (validated even for r = 0).

    Returns:
        :class:`PolicyResult`.  r >= 1: active iff ``Phi >= 0`` (complement of (III));
        active rows in (IV) = ``[Phi >= 0 and some h^(1..r-1) > 0] or
        [Phi > 0 and all h^(1..r-1) == 0]`` get ``min(z_no, gamma)``, other active rows
        ``min(z_no, 0)``; inactive rows keep ``z_no``.  For r = 1, (IV) = ``{h > 0}``.
        r = 0: Phi := z_no, active iff ``z_no >= 0``, ``z_c = min(z_no, 0)``.

    Raises:
        InvalidInput: wrong shapes, non-finite values or bad gamma.
    """
    d = _as_derivative_matrix(derivatives, 0)
    k, r = d.shape
    z = _as_row_vector("z_no", z_no, k)
    g = _gamma_rows(gamma, k)
    if r == 0:
        return PolicyResult(z >= 0.0, np.minimum(z, 0.0))
    if phi is None:
        raise InvalidInput("phi", phi, f"a ({k},) array when r >= 1")
    return policy_rows(d, _as_row_vector("phi", phi, k), z, g)


def policy_rows(
    d: FloatArray, ph: FloatArray, z: FloatArray, g: float | FloatArray
) -> PolicyResult:
    """:func:`policy` without validation (see :func:`phi_rows`); r = d.shape[1] ≥ 0."""
    if d.shape[1] == 0:
        return PolicyResult(z >= 0.0, np.minimum(z, 0.0))
    active = ph >= 0.0
    lower = d[:, 1:]
    some_pos = (lower > 0.0).any(axis=1)
    all_zero = ~(lower != 0.0).any(axis=1)
    in_iv = (active & some_pos) | ((ph > 0.0) & all_zero)
    z_c = np.where(active, np.minimum(z, np.where(in_iv, g, 0.0)), z)
    return PolicyResult(active, z_c)


# --------------------------------------------------------------------------- lookahead


def shift_rows(d: FloatArray, z: FloatArray, taylor: FloatArray) -> FloatArray:
    """Derivatives one period Δt ahead under a constant top derivative h^(r) = z (exact).

    Args:
        d: ``(k, r)`` derivatives ``[h, …, h^(r-1)]`` [unit/s^j].
        z: ``(k,)`` h^(r) held over the period [unit/s^r].
        taylor: ``(≥ r + 1,)`` Δt^i / i! [s^i].

    Returns:
        ``(k, r)``: ``h^(j)(t + Δt) = Σ_{i ≥ j} h^(i) Δt^(i-j) / (i-j)!`` with h^(r) = z.
    """
    k, r = d.shape
    out = np.empty((k, r))
    for j in range(r):  # the compiled kernel sums in the same order
        acc = d[:, j] * taylor[0]
        for i in range(j + 1, r):
            acc = acc + d[:, i] * taylor[i - j]
        out[:, j] = acc + z * taylor[r - j]
    return out


def lookahead_policy(
    d: FloatArray,
    d_policy: FloatArray,
    z: FloatArray,
    g: float | FloatArray,
    taylor: FloatArray | None,
    margin: FloatArray | None = None,
) -> tuple[FloatArray, PolicyResult]:
    """Φ(t) and the policy of rows of degree r ≥ 1 with the one-period lookahead (the NumPy
    reference of the compiled ``invariance_rows``).

    Args:
        d: ``(k, r)`` derivatives Φ is computed from [unit/s^j] (possibly a worst case).
        d_policy: ``(k, r)`` derivatives the sets of (26) are read from.
        z: ``(k,)`` nominal h^(r) [unit/s^r].
        g: γ < 0, float or ``(k,)`` [unit/s^r].
        taylor: Δt^i / i! (``≥ r + 1`` entries), or None: no lookahead, (26) as printed.
        margin: ``(k,)`` ε ≥ 0 by which the applied h^(r) may exceed the computed one
            [unit/s^r] (the plain supervisor's disturbance margin), or None: the bound γ
            of (26) and the one-period bound of r = 1 are lowered by it.

    Returns:
        ``(phi, result)``. Without lookahead: (26), a row active when Φ(t) ≥ 0. With it,
        a row is active when ``max(Φ(t), Φ(t + Δt)) ≥ 0``, Φ(t + Δt) of the derivatives
        shifted under z, and its bound is:

        * r ≥ 2: ``min(z, B)`` with B (26) read at t (γ in set (IV), else 0);
        * r = 1 (joint and Cartesian speeds plain, torques augmented): B itself, not
          ``min(z, B)`` (an active row the nominal meets is not pinned at its nominal
          value: the two speed rows of one joint, active at once, would contradict each
          other whenever one is corrected), with B = −h/Δt, the
          largest ḣ that ends the period on the boundary, where h < 0, and
          ``max(B₂₆, −h/Δt)`` where h ≥ 0. (26) would ask ḣ ≤ 0 of a row the lookahead
          activates far inside its set (a joint at −0.99 rad/s that the nominal
          accelerates by 1000 rad/s² may not slow down; at −1.01 its lower bound asks
          q̈ ≥ −γ and the pair contradicts). With −h/Δt both bounds of a joint hold
          together whenever its limits are apart, and B is continuous in h and equals z
          at activation (where z ≥ B: an activated row is always corrected or on its
          bound).

        For r ≥ 2 the same one-period bound is a dead-beat law on h of gain ~1/Δt^r: on a
        sliding contact the model's one-cycle error makes it chatter (1 µm, 1.2 Nm every
        cycle on the LWR4+ plain distance row), so it is not used there.
    """
    phi = phi_rows(d, g)
    if taylor is None:
        res = policy_rows(d_policy, phi, z, g)
        if margin is not None:
            bound = policy_rows(d_policy, phi, np.full(len(z), np.inf), g).z_c
            res = res._replace(z_c=np.where(bound == g, np.minimum(z, g - margin), res.z_c))
        return phi, res
    switch = np.maximum(phi, phi_rows(shift_rows(d, z, taylor), g))
    b = policy_rows(d_policy, switch, np.full(len(z), np.inf), g).z_c  # γ, 0; inf: inactive
    active = switch >= 0.0
    if margin is not None:
        b = np.where(b == g, g - margin, b)
    if d.shape[1] > 1:
        return phi, PolicyResult(active, np.where(active, np.minimum(z, b), z))
    ahead = -d[:, 0] / taylor[1] - (0.0 if margin is None else margin)  # on the boundary
    b = np.where(phi < 0.0, ahead, np.maximum(b, ahead))  # by the end of the period
    return phi, PolicyResult(active, np.where(active, b, z))
