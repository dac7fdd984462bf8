"""The switching policy (26) over every row of a cycle: lookahead, margin and recovery.

A row of relative degree r ≥ 1 is active when its invariance function Φ (23)-(25,
`invqp.invariance.functions`) is ≥ 0, and then gets the bound of (26) on h⁽ʳ⁾ = aᵀu + b.
Beyond the paper: the **lookahead** (sampled data) also activates a row whose Φ reaches 0
by the end of the period under the nominal input (`shift_rows`, `lookahead_policy`); the
**disturbance margin** ε_i = |a_i|ᵀ margin lowers the bound γ (plain) or raises h⁽ᵇ⁾ to
its worst case (augmented, b = r − v); the **recovery** law at λ [1/s] drives a row inside
(h > 0) back out, (s + λ)^r h̃ = 0 with h̃ = h + RECOVERY_DEPTH. `InvariancePolicy.evaluate`
does all of it for every row of a cycle.

Rows of degree r ≤ 3 run the compiled kernel ``invariance_rows`` (invqp/kernels/_kernel.c)
when it is in use, others `invariance_rows_reference`, its NumPy reference with the same
arguments and outputs; either way a non-finite derivative or nominal value raises
:class:`~invqp.exceptions.NumericalFailure` naming the constraint, in one place.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from invqp import kernels
from invqp.exceptions import InvalidInput, NumericalFailure
from invqp.invariance.functions import (
    as_derivative_matrix,
    as_row_vector,
    gamma_rows,
    phi_rows,
)

if TYPE_CHECKING:  # for annotations only: the constraints import invqp.invariance
    from invqp.constraints.base import ConstraintTerms

__all__ = [
    "InvariancePolicy",
    "PolicyResult",
    "PolicyRows",
    "RowBlock",
    "invariance_rows_reference",
    "policy_blocks_reference",
    "lookahead_policy",
    "policy",
    "policy_rows",
    "shift_rows",
]

FloatArray = NDArray[np.float64]

RECOVERY_DEPTH = 1e-3  # [unit of h] the recovery law aims this far back inside the set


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


@dataclass(frozen=True)
class RowBlock:
    """The rows of one constraint: its name, the relative degree r the input u sees, and
    its slice of the supervisor's rows."""

    name: str
    degree: int
    rows: slice


@dataclass
class PolicyRows:
    """What the policy decided for the K rows of one cycle.

    Attributes:
        A: (K, n) the rows a_iᵀ of h⁽ʳ⁾ = aᵀu + b; z_nom: (K,) their nominal value
            aᵀu_no + b [unit/sʳ].
        h, phi: (K,) constraint values and Φ(t) [unit] (input rows: z_nom).
        active: (K,) rows in the corrective QP; z_pol: (K,) their bound (26) on h⁽ʳ⁾,
            z_c: (K,) the same as a bound on aᵀu.
        recovering: (K,) rows inside the set the recovery law drives out.
        input_rows: (K,) bounds on u itself (r = 0): always in the QP, hard.
        pushable: rows of degree 1 a correction may push across
            (`invqp.supervisor.correction.pushed_rows`): (rows, h, plain margin, terms).
    """

    A: FloatArray
    z_nom: FloatArray
    h: FloatArray
    phi: FloatArray
    active: NDArray[np.bool_]
    z_c: FloatArray
    z_pol: FloatArray
    recovering: NDArray[np.bool_]
    input_rows: NDArray[np.bool_]
    pushable: list[tuple[slice, FloatArray, FloatArray | None, ConstraintTerms]] = field(
        default_factory=list
    )


_NO_ROWS = np.zeros(0, bool)  # the input-row mask of a supervisor without input rows
_NO_ROWS.setflags(write=False)


class InvariancePolicy:
    """(26) with lookahead, disturbance margin and recovery over every row of a supervisor.

    Args:
        blocks: each constraint's rows, in the order of its terms.
        gamma: (K,) γ < 0 of every row [unit/sʳ].
        degree: augmentation degree v of the supervisor.
        dt: control period [s] (the lookahead's period).
        lookahead: activate rows whose Φ reaches 0 within the period.
        margin: (n,) bound on the disturbance estimate's error [Nm], or None.
        recovery_rate: λ [1/s] of the return from inside (0: off).
    """

    def __init__(
        self,
        blocks: Sequence[RowBlock],
        gamma: FloatArray,
        degree: int,
        dt: float,
        lookahead: bool,
        margin: FloatArray | None,
        recovery_rate: float,
    ) -> None:
        self.blocks = list(blocks)
        self.gamma = gamma
        self.degree = degree
        self.lookahead = lookahead
        self.margin = margin
        self.recovery_rate = recovery_rate
        self.has_input_rows = any(b.degree == 0 for b in self.blocks)
        self._max_degree = max((b.degree for b in self.blocks), default=0)
        #: (nb, 3) each block's (r, start, stop), the compiled policy's block table
        self._table = np.array(
            [(b.degree, b.rows.start, b.rows.stop) for b in self.blocks], dtype=np.int64
        ).reshape(-1, 3)
        self.taylor = np.array([dt**i / math.factorial(i) for i in range(8)])  # Δtⁱ/i!
        lam = recovery_rate
        # (s + λ)^r = Σ_k C(r, k) λ^(r−k) s^k: coefficients of h, …, h^(r−1) per degree r
        self.recovery = {
            r: np.array([math.comb(r, j) * lam ** (r - j) for j in range(r)]) for r in range(1, 8)
        }

    def evaluate(self, terms: Sequence[ConstraintTerms], u_no: FloatArray) -> PolicyRows:
        """Φ, the active rows and their bounds under the nominal input u_no: every block in
        one compiled call (``policy_blocks``) where it applies, else `policy_blocks_reference`
        with the compiled ``invariance_rows`` per block where that applies.

        Raises:
            NumericalFailure: a constraint's derivatives or nominal h⁽ʳ⁾ are not finite.
        """
        K, n, v, margin = len(self.gamma), len(u_no), self.degree, self.margin
        out = PolicyRows(
            *(np.empty((K, n)), np.empty(K), np.empty(K), np.empty(K), np.empty(K, bool)),
            *(np.empty(K), np.empty(K), np.zeros(K, bool), np.zeros(K, bool)),
        )
        inside = np.empty(len(self.blocks), dtype=np.int64)
        args = (
            terms, self._table, n, v, self.lookahead, _as_doubles(u_no), self.gamma,
            self.taylor, margin, out.A, out.z_nom, out.h, out.phi, out.active, out.z_c,
            out.z_pol, out.input_rows, inside,
        )  # fmt: skip
        kernel = kernels.compiled_for("policy_blocks", max_degree=self._max_degree)
        code = kernel(*args) if kernel is not None else -1
        if code == -1:  # a term the kernel does not read (e.g. float32), or a plain margin
            code = _policy_blocks(*args, compiled=kernel is not None)
        if code <= -2:
            b = -2 - code
            raise NumericalFailure(self.blocks[b].name, terms[b].derivatives, "finite terms")
        if not self.has_input_rows:
            out.input_rows = _NO_ROWS
        for b, (block, tm) in enumerate(zip(self.blocks, terms, strict=True)):
            r, sl = block.degree, block.rows
            if r == 0:
                continue
            if self.recovery_rate and inside[b]:
                self._recover(tm.derivatives, r, out.z_pol[sl], out.recovering[sl])
                out.z_c[sl] = out.z_pol[sl] - tm.drifts  # the bound on a_iᵀu
            if r == 1 and self.lookahead:  # h of Φ, plain margin, terms
                plain_margin = (
                    np.dot(np.abs(tm.rows), margin) if margin is not None and not v else None
                )
                out.pushable.append((sl, tm.derivatives[:, 0], plain_margin, tm))
        return out

    def _recover(
        self, d: FloatArray, r: int, z_pol: FloatArray, recovering: NDArray[np.bool_]
    ) -> None:
        """Lower the bounds `z_pol` of rows inside (h > 0) to the recovery law (in place)."""
        inside = d[:, 0] > 0.0
        if inside.any():  # (s + λ)^r h̃ = 0 with h̃ = h + RECOVERY_DEPTH
            shifted = d.copy()
            shifted[:, 0] += RECOVERY_DEPTH
            ret = -(shifted @ self.recovery[r])
            z_pol[:] = np.where(inside, np.minimum(z_pol, ret), z_pol)
            recovering[:] = inside


def _as_doubles(x: FloatArray) -> FloatArray:
    """x itself when it is a C-contiguous float64 array (the kernels' input), else a copy
    that is (a user's constraint may return float32 or integer terms)."""
    if x.dtype == np.float64 and x.flags.c_contiguous:
        return x
    return np.ascontiguousarray(x, dtype=np.float64)


def policy_blocks_reference(
    terms: Sequence[ConstraintTerms],
    blocks: NDArray[np.int64],
    n: int,
    v: int,
    lookahead: bool,
    u_no: FloatArray,
    gamma: FloatArray,
    taylor: FloatArray,
    margin: FloatArray | None,
    A: FloatArray,
    z_nom: FloatArray,
    h: FloatArray,
    phi: FloatArray,
    active: NDArray[np.bool_],
    z_c: FloatArray,
    z_pol: FloatArray,
    input_rows: NDArray[np.bool_],
    inside: NDArray[np.int64],
) -> int:
    """The NumPy reference of the compiled ``policy_blocks`` (its arguments): the policy
    over every constraint of a cycle, block by block. terms: each constraint's
    ConstraintTerms; blocks (nb, 3): its (r, start, stop) among the K rows; n joints,
    augmentation degree v, the lookahead on or off, u_no (n,), γ (K,) < 0, Δtⁱ/i! (8,),
    the disturbance margin (n,) [Nm] or None. Writes, per row, A = a_i, z_nom = a_iᵀu_no +
    b_i, h, Φ, active, z_c (the bound on a_iᵀu), z_pol (on h⁽ʳ⁾) and input_rows (r = 0);
    inside (nb,): each block's rows with h > 0 (r ≥ 1). Returns 0, or −2 − b when block b
    has a non-finite derivative or nominal value."""
    return _policy_blocks(
        terms, blocks, n, v, lookahead, u_no, gamma, taylor, margin, A, z_nom, h, phi,
        active, z_c, z_pol, input_rows, inside, compiled=False,
    )  # fmt: skip


def _policy_blocks(
    terms: Sequence[ConstraintTerms],
    blocks: NDArray[np.int64],
    n: int,
    v: int,
    lookahead: bool,
    u_no: FloatArray,
    gamma: FloatArray,
    taylor: FloatArray,
    margin: FloatArray | None,
    A: FloatArray,
    z_nom: FloatArray,
    h: FloatArray,
    phi: FloatArray,
    active: NDArray[np.bool_],
    z_c: FloatArray,
    z_pol: FloatArray,
    input_rows: NDArray[np.bool_],
    inside: NDArray[np.int64],
    compiled: bool,
) -> int:
    """`policy_blocks_reference`, with the compiled ``invariance_rows`` per block where it
    applies when `compiled`."""
    for b, ((r, start, stop), tm) in enumerate(zip(blocks.tolist(), terms, strict=True)):
        sl, g = slice(start, stop), gamma[start:stop]
        A[sl] = tm.rows
        z_no = z_nom[sl] = np.dot(tm.rows, u_no) + tm.drifts
        inside[b] = 0
        if r == 0:  # a bound on the input itself holds whatever the other rows do
            h[sl] = phi[sl] = z_no
            res = policy_rows(tm.derivatives, phi[sl], z_no, g)
            active[sl], z_pol[sl] = res.active, res.z_c
            z_c[sl] = -tm.drifts  # h = aᵀu + b ≤ 0
            input_rows[sl] = True
            continue
        d = tm.derivatives
        h[sl] = d[:, 0]
        # worst effect of a τ_d error within ±margin on h^(b), b = r − v (b = 0: torque
        # rows, which no disturbance reaches); the torque enters h^(b) through a_i
        eps = np.dot(np.abs(tm.rows), margin) if margin is not None and r > v else None
        if eps is not None and v:
            d = d.copy()
            d[:, r - v] += eps  # augmented: Φ of the worst case of h^(b)
        plain_margin = eps if eps is not None and not v else None
        row_args = (len(g), r, lookahead, _as_doubles(d), _as_doubles(tm.derivatives))
        outputs = (phi[sl], active[sl], z_pol[sl])
        kernel = (
            kernels.compiled_for(
                "invariance_rows", relative_degree=r, plain_margin=plain_margin is not None
            )
            if compiled
            else None
        )
        if kernel is not None:
            count = kernel(*row_args, _as_doubles(z_no), g, taylor[: r + 1], *outputs)
        else:  # plain: the deceleration γ and the lookahead bound are asked with margin
            count = invariance_rows_reference(
                *row_args, z_no, g, taylor[: r + 1], *outputs, margin=plain_margin
            )
        if count < 0:
            return -2 - b
        inside[b] = count
        z_c[sl] = z_pol[sl] - tm.drifts  # the bound on a_iᵀu
    return 0
