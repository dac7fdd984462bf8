"""The joint-space dynamics of one state (`Dynamics`) and the full symmetric M, M⁻¹ from
Pinocchio's (`symmetrised`)."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

Array = NDArray[np.float64]


class Dynamics(NamedTuple):
    """Joint-space dynamics at one state (all arrays are copies owned by the caller).

    Attributes:
        M: mass matrix (n, n) [kg m²].
        Minv: its inverse (n, n).
        nle: every torque but the input, C q̇ + g + D q̇ − τ̂_d (n,) [Nm] (τ̂_d: the
            disturbance estimate, 0 without one), so that q̈ = M⁻¹(τ_c − nle).
        ddq: joint acceleration at the given torque (n,) [rad/s²], or q̈₀ = −M⁻¹ nle.
        ddq_dq: ∂q̈/∂q (n, n) [1/s²], only with derivatives=True.
        ddq_dv: ∂q̈/∂q̇ (n, n) [1/s], only with derivatives=True.
        disturbance_rate: dτ̂_d/dt (n,) [Nm/s]: it enters the joint jerk as M⁻¹ dτ̂_d/dt.
    """

    M: Array
    Minv: Array
    nle: Array
    ddq: Array
    ddq_dq: Array | None
    ddq_dv: Array | None
    disturbance_rate: Array | None = None


_MASKS: dict[int, tuple[Array, Array]] = {}


def _fills_full_matrices() -> bool:
    """Whether this Pinocchio fills M (crba) and M⁻¹ (computeMinverse, ABA derivatives)
    completely, checked once on a 3-link chain at a generic configuration."""
    model = pin.buildSampleModelManipulator()
    data = model.createData()
    q = np.linspace(0.3, 1.1, model.nq)
    v = np.linspace(-0.5, 0.7, model.nv)
    matrices = [np.array(pin.crba(model, data, q)), np.array(pin.computeMinverse(model, data, q))]
    pin.computeABADerivatives(model, data, q, v, v)
    matrices.append(np.array(data.Minv))
    return all(
        np.tril(M, -1).any() and np.abs(M - M.T).max() < 1e-9 * (1.0 + np.abs(M).max())
        for M in matrices
    )


FULL_MATRICES = _fills_full_matrices()


def symmetrised(upper: Array) -> Array:
    """Full symmetric matrix (a copy) from one whose upper triangle is valid. Pinocchio 4.1
    returns M and M⁻¹ already full (`FULL_MATRICES`, checked at import: then a plain
    copy), older releases only their upper triangle. Cached triangle masks: np.triu costs
    ~10 µs per call, this ~2 µs."""
    if FULL_MATRICES:
        return upper.copy()
    n = upper.shape[0]
    if n not in _MASKS:
        _MASKS[n] = (np.triu(np.ones((n, n))), np.triu(np.ones((n, n)), 1))
    tri, strict = _MASKS[n]
    return upper * tri + (upper * strict).T
