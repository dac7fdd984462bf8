"""The switching policy (26) over every row of a cycle: lookahead, margin and recovery.

A row of relative degree r ≥ 1 is active when its invariance function Φ (23)-(25,
`invqp.invariance.functions`) is ≥ 0, and then gets the bound of (26) on h⁽ʳ⁾ = aᵀu + b.
Beyond the paper: the **lookahead** (sampled data) also activates a row whose Φ reaches 0
by the end of the period under the nominal input (`shift_rows`, `lookahead_policy`); the
**disturbance margin** ε_i = |a_i|ᵀ margin lowers the bound γ (plain) or raises h⁽ᵇ⁾ to
its worst case (augmented, b = r − v); the **recovery** law at λ [1/s] drives a row inside
(h > 0) back out, (s + λ)^r h̃ = 0 with h̃ = h + RECOVERY_DEPTH. `InvariancePolicy.evaluate`
(`invqp.invariance.cycle_policy`) does all of it for every row of a cycle.

The rows' policy as functions of arrays: (26) (`policy`, `policy_rows`), the lookahead
(`shift_rows`, `lookahead_policy`) and `invariance_rows_reference`, the NumPy reference of
the compiled ``invariance_rows``. `invqp.invariance.cycle_policy` applies them to every
constraint of a cycle (`InvariancePolicy`).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from invqp.exceptions import InvalidInput
from invqp.invariance.functions import (
    as_derivative_matrix,
    as_row_vector,
    gamma_rows,
    phi_rows,
)

__all__ = [
    "PolicyResult",
    "invariance_rows_reference",
    "lookahead_policy",
    "policy",
    "policy_rows",
    "shift_rows",
]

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
    d = as_derivative_matrix(derivatives, 0)
    k, r = d.shape
    z = as_row_vector("z_no", z_no, k)
    g = gamma_rows(gamma, k)
    if r == 0:
        return PolicyResult(z >= 0.0, np.minimum(z, 0.0))
    if phi is None:
        raise InvalidInput("phi", phi, f"a ({k},) array when r >= 1")
    return policy_rows(d, as_row_vector("phi", phi, k), z, g)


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


def invariance_rows_reference(
    k: int,
    r: int,
    lookahead: bool,
    d_phi: FloatArray,
    d_policy: FloatArray,
    z_no: FloatArray,
    gamma: float | FloatArray,
    taylor: FloatArray,
    phi: FloatArray,
    active: NDArray[np.bool_],
    z_c: FloatArray,
    margin: FloatArray | None = None,
) -> int:
    """The NumPy reference of the compiled ``invariance_rows``, with its arguments: k rows
    of degree r ≥ 1 (the kernel: r ≤ 3), the lookahead on or off, the derivatives Φ is
    computed from and those (26) reads its sets from ((k, r) [unit/sʲ]), z_no (k,) [unit/sʳ],
    γ < 0 [unit/sʳ], Δtⁱ/i! (r + 1) [sⁱ]; it writes Φ(t) [unit], the active rows and their
    bound on h⁽ʳ⁾ [unit/sʳ] into phi, active, z_c (`lookahead_policy`). `margin`, not in the
    kernel: the plain supervisor's disturbance margin (see `lookahead_policy`).

    Returns the number of rows with h = d_policy[:, 0] > 0, or −1 without writing anything
    when an entry of d_phi, d_policy or z_no is not finite.
    """
    if d_phi.shape != (k, r) or d_policy.shape != (k, r) or r < 1:
        raise InvalidInput("invariance_rows derivatives", d_phi.shape, f"({k}, {r}), r ≥ 1")
    if not (np.isfinite(d_phi).all() and np.isfinite(d_policy).all() and np.isfinite(z_no).all()):
        return -1
    ahead = taylor if lookahead else None
    phi[:], res = lookahead_policy(d_phi, d_policy, z_no, gamma, ahead, margin)
    active[:] = res.active
    z_c[:] = res.z_c
    return int((d_policy[:, 0] > 0.0).sum())
