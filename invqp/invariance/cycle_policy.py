"""The policy over every row of a cycle (`InvariancePolicy`): each constraint's block of
rows (`RowBlock`), its nominal values, Φ with the disturbance margin, the lookahead and
(26) (`invqp.invariance.policy`), and the recovery law at λ [1/s], which drives a row
inside (h > 0) back out, (s + λ)^r h̃ = 0 with h̃ = h + RECOVERY_DEPTH.

Every block runs in one call of the compiled kernel ``policy_blocks`` (invqp/kernels/_kernel.c)
where it applies, else `policy_blocks_reference`, its NumPy reference with the same
arguments and outputs (block by block, with the compiled ``invariance_rows`` per block in
compiled mode); either way a non-finite derivative or nominal value raises
:class:`~invqp.exceptions.NumericalFailure` naming the constraint, in one place.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from invqp import kernels
from invqp.exceptions import NumericalFailure
from invqp.invariance.policy import invariance_rows_reference, policy_rows

if TYPE_CHECKING:  # for annotations only: the constraints import invqp.invariance
    from invqp.constraints.base import ConstraintTerms

__all__ = ["InvariancePolicy", "PolicyRows", "RowBlock", "one_run", "policy_blocks_reference"]

FloatArray = NDArray[np.float64]

RECOVERY_DEPTH = 1e-3  # [unit of h] the recovery law aims this far back inside the set
#: a row found outside its augmented safe set (Φ > 0 ≥ h, with the lookahead) brakes at
#: γ (1 + (RESTORE_BRAKING − 1) min(1, Φ / RESTORE_SCALE)): up to twice γ, from Φ = 1e-3
#: [unit of h] on (`restoring_gamma`)
RESTORE_BRAKING = 2.0
RESTORE_SCALE = 1e-3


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
        inputs: what indexes the input rows (a slice when they are one run, else the
            mask), None without any.
        any_recovering: some row is recovering.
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
    inputs: slice | NDArray[np.bool_] | None = None
    any_recovering: bool = False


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
        self._inputs = _input_index(self.blocks, len(gamma))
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
        z_nom, h, phi, z_c, z_pol = np.empty((5, K))  # rows of one block: fewer allocations
        active, recovering, input_rows = np.zeros((3, K), bool)
        out = PolicyRows(
            np.empty((K, n)), z_nom, h, phi, active, z_c, z_pol, recovering, input_rows
        )
        inside = np.empty(len(self.blocks), dtype=np.int64)
        args = (
            terms, self._table, n, v, self.lookahead, _as_doubles(u_no), self.gamma,
            self.taylor, margin, out.A, out.z_nom, out.h, out.phi, out.active, out.z_c,
            out.z_pol, out.input_rows, inside, RESTORE_BRAKING, RESTORE_SCALE,
        )  # fmt: skip
        kernel = kernels.compiled_for("policy_blocks", max_degree=self._max_degree)
        code = kernel(*args) if kernel is not None else -1
        if code == -1:  # a term the kernel does not read (e.g. float32)
            code = policy_blocks_reference(*args, compiled=kernel is not None)
        if code <= -2:
            b = -2 - code
            raise NumericalFailure(self.blocks[b].name, terms[b].derivatives, "finite terms")
        if not self.has_input_rows:
            out.input_rows = _NO_ROWS
        out.inputs = self._inputs
        for b, (block, tm) in enumerate(zip(self.blocks, terms, strict=True)):
            r, sl = block.degree, block.rows
            if r == 0:
                continue
            if self.recovery_rate and inside[b]:
                self._recover(tm.derivatives, r, out.z_pol[sl], out.recovering[sl])
                out.any_recovering = out.any_recovering or bool(out.recovering[sl].any())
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


def one_run(mask: NDArray[np.bool_]) -> slice | None:
    """The slice of the rows of `mask` when they are one contiguous, non-empty run (it
    indexes the same rows as the mask, as a view), else None."""
    idx = np.flatnonzero(mask)
    if len(idx) and int(idx[-1]) - int(idx[0]) + 1 == len(idx):
        return slice(int(idx[0]), int(idx[-1]) + 1)
    return None


def _input_index(blocks: Sequence[RowBlock], K: int) -> slice | NDArray[np.bool_] | None:
    """The index of the rows on the input itself (r = 0) among K: a slice when they are
    one run, else their mask; None without any."""
    mask = np.zeros(K, dtype=bool)
    for b in blocks:
        if b.degree == 0:
            mask[b.rows] = True
    if not mask.any():
        return None
    run = one_run(mask)
    if run is not None:
        return run
    mask.setflags(write=False)
    return mask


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
    braking: float = RESTORE_BRAKING,
    restore_scale: float = RESTORE_SCALE,
    *,
    compiled: bool = False,
) -> int:
    """The NumPy reference of the compiled ``policy_blocks`` (its arguments): the policy
    over every constraint of a cycle, block by block. terms: each constraint's
    ConstraintTerms; blocks (nb, 3): its (r, start, stop) among the K rows; n joints,
    augmentation degree v, the lookahead on or off, u_no (n,), γ (K,) < 0, Δtⁱ/i! (8,),
    the disturbance margin (n,) [Nm] or None. Writes, per row, A = a_i, z_nom = a_iᵀu_no +
    b_i, h, Φ, active, z_c (the bound on a_iᵀu), z_pol (on h⁽ʳ⁾) and input_rows (r = 0);
    inside (nb,): each block's rows with h > 0 (r ≥ 1). Returns 0, or −2 − b when block b
    has a non-finite derivative or nominal value. `compiled`: run the compiled
    ``invariance_rows`` per block where it applies (`InvariancePolicy.evaluate`'s fallback).
    """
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
        if r >= 2 and lookahead:
            restore_rows(
                tm.derivatives, tm.rows, tm.drifts, g, None if v else margin, phi[sl],
                z_pol[sl], z_c[sl], braking, restore_scale,
            )  # fmt: skip
    return 0


def restore_rows(
    d: FloatArray,
    rows: FloatArray,
    drifts: FloatArray,
    gamma: FloatArray,
    margin: FloatArray | None,
    phi: FloatArray,
    z_pol: FloatArray,
    z_c: FloatArray,
    braking: float = RESTORE_BRAKING,
    restore_scale: float = RESTORE_SCALE,
) -> None:
    """Rows outside their augmented safe set but not inside the constraint (Φ > 0 ≥ h:
    sampled data, or a correction for another row, let Φ cross 0 within a cycle), one
    block's (derivatives d, rows, drifts, γ, Φ; z_pol and z_c written in place): (26)'s bound
    γ only holds Φ there, so h would end Φ inside; braking harder than γ lowers Φ (the worst
    case at γ), so the bound is lowered to `restoring_gamma` (`braking`, `restore_scale`),
    in proportion to Φ; `margin`: the plain supervisor's (n,) [Nm], which lowers γ by ε_i,
    else None. Measured:
    multi_obstacle_lwr4 (augmented) came 1.19 mm inside when its rounding changed by 1e-16
    (the box's row crossed at 320 mm and was held at Φ = 1.2 mm); docs/reliability.md §8.
    The compiled ``policy_blocks`` does the same in its loop."""
    above = phi > 0.0
    if not np.count_nonzero(above):  # (the usual cycle: one comparison)
        return
    outside = np.flatnonzero(above & (d[:, 0] <= 0.0))
    if not len(outside):
        return
    g = restoring_gamma(phi[outside], gamma[outside], braking, restore_scale)
    if margin is not None:  # the plain margin lowers γ by ε_i
        g = g - np.dot(np.abs(rows[outside]), margin)
    z_pol[outside] = np.minimum(z_pol[outside], g)
    z_c[outside] = z_pol[outside] - drifts[outside]


def restoring_gamma(
    phi: FloatArray,
    gamma: FloatArray,
    braking: float = RESTORE_BRAKING,
    restore_scale: float = RESTORE_SCALE,
) -> FloatArray:
    """(k,) γ (1 + (RESTORE_BRAKING − 1) min(1, Φ / RESTORE_SCALE)) [unit/sʳ]: the bound on
    h⁽ʳ⁾ of rows outside their set (Φ > 0 [unit of h], γ < 0). Any γ' < γ lowers Φ (Φ is
    the final h when braking at γ, and grows with γ); in proportion to Φ the bound is
    continuous at Φ = 0 and its gain |γ| / RESTORE_SCALE small, where the γ' that would
    bring Φ back to 0 within the tangency time t grows as Φ/t³ (its rounding, 1e-15,
    became 1e-10 and failed the closed-loop test's 1e-8 in 750 cycles)."""
    scale = np.minimum(1.0, phi / restore_scale)
    return np.asarray(gamma * (1.0 + (braking - 1.0) * scale))
