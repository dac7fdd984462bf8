"""Checks of user values shared by the model and the controllers, and the check of a
nominal controller's gains against the sampled-data limit (`sampled_data_warnings`)."""

from __future__ import annotations

from typing import Any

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


def finite(value: ArrayLike, what: str, expected: str) -> Array:
    """`value` as a float array, or InvalidInput naming `what` when it is not numbers or
    holds a NaN or an infinity (`expected` says what it should be, with its unit)."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InvalidInput(what, value, expected) from None
    if not np.isfinite(arr).all():
        raise InvalidInput(what, value, f"{expected}, finite (no NaN or inf)")
    return np.array(arr)


#: the explicit-Euler limit of a joint-space damping D held over a cycle: max eig(M⁻¹D) Δt
DAMPING_LIMIT = 2.0
#: the explicit-Euler limit of a joint-space stiffness K held over a cycle: max eig(M⁻¹K) Δt²
STIFFNESS_LIMIT = 4.0


def _generalised_eig(A: Array, M: Array) -> tuple[Array, Array]:
    """Eigenvalues (ascending) and M-orthonormal eigenvectors of M⁻¹ A for A symmetrised
    and M symmetric positive definite (real, through the Cholesky factor of M)."""
    L = np.linalg.cholesky(M)
    Linv = np.linalg.inv(L)
    S = Linv @ (0.5 * (A + A.T)) @ Linv.T
    values, vectors = np.linalg.eigh(0.5 * (S + S.T))
    return values, Linv.T @ vectors


def sampled_data_warnings(
    controller: Any,
    q: ArrayLike,
    dt: float,
    inertia: ArrayLike | None = None,
    armature: float | ArrayLike = 0.0,
) -> list[str]:
    """The nominal controller's gains beyond the sampled-data limit at q, one line each
    (empty: within it).

    A joint-space damping D held over a control period Δt is the explicit-Euler step
    q̇⁺ = (I − Δt M⁻¹D) q̇: it diverges when max eig(M⁻¹D) Δt ≥ 2 (`DAMPING_LIMIT`); a
    stiffness K likewise when max eig(M⁻¹K) Δt² ≥ 4 (`STIFFNESS_LIMIT`; with the torque
    held over the cycle, K Δt < 2 D is needed too, which no check here asks for). For each
    joint j the same limits with its effective inertia I_j = 1/(M⁻¹)_jj (the inertia it
    moves with the other joints free) are D_jj < 2 I_j/Δt and K_jj < 4 I_j/Δt²: a joint
    beyond them is named with its limit; a mode beyond the limit that no single joint
    explains is named by the joint that leads it.

    Args:
        controller: a bound nominal controller with `joint_space_gains(q)` (JointImpedance,
            CartesianImpedance; one that returns None is not checked).
        q: the configuration [rad] (the run's q0).
        dt: control period Δt [s].
        inertia: M(q) (n, n) [kg m²] of the plant, armature included (None: the model's
            M(q) plus `armature` on its diagonal).
        armature: rotor inertias added to the model's diagonal [kg m²], scalar or per joint
            (only when `inertia` is None).
    """
    if not (np.isfinite(dt) and dt > 0):
        raise InvalidInput("dt", dt, "a control period > 0 [s]")
    robot = controller.robot
    q_arr = np.asarray(q, dtype=float)
    found = controller.joint_space_gains(q_arr)
    if found is None:
        return []
    K, D = found
    n = robot.n
    if inertia is None:
        M = robot.inertia(q_arr) + np.diag(gains(armature, n, "armature", allow_zero=True))
    else:
        M = np.asarray(inertia, dtype=float)
        if M.shape != (n, n) or not np.isfinite(M).all():
            raise InvalidInput("inertia", M.shape, f"a finite ({n}, {n}) inertia matrix [kg m²]")
    effective = 1.0 / np.diag(np.linalg.inv(M))
    names = list(robot.joint_names)
    who = type(controller).__name__
    out: list[str] = []
    for what, sym, G, unit, limit, power in (
        ("damping", "D", D, "Nms/rad", DAMPING_LIMIT, 1),
        ("stiffness", "K", K, "Nm/rad", STIFFNESS_LIMIT, 2),
    ):
        values, vectors = _generalised_eig(G, M)
        worst = float(values[-1]) * dt**power
        if worst < limit:
            continue
        step = "Δt" if power == 1 else "Δt²"
        bound = limit * effective / dt**power
        ratio = np.diag(G) / bound
        joints = [int(j) for j in np.argsort(-ratio) if ratio[j] >= 1.0]
        head = (
            f"nominal {what} beyond the sampled-data limit at q0 ({who}, Δt = {dt:.4g} s): "
            f"max eig(M⁻¹{sym})·{step} = {worst:.3g} >= {limit:g}, so the torque held over "
            f"a cycle makes the loop unstable"
        )
        if joints:
            parts = [
                f"joint {names[j]}: {sym} = {G[j, j]:.3g} {unit} >= {limit:g}I/{step} = "
                f"{bound[j]:.3g} {unit} (I = {effective[j]:.3g} kg m², armature included)"
                for j in joints[:3]
            ]
            more = f"; {len(joints) - 3} more joint(s)" if len(joints) > 3 else ""
            out.append(f"{head}; {'; '.join(parts)}{more}")
        else:
            lead = int(np.argmax(np.abs(vectors[:, -1]) * np.sqrt(np.diag(M))))
            out.append(
                f"{head}; the mode led by joint {names[lead]}: scale the {what} by less than "
                f"{limit / worst:.3g}"
            )
    return out


class SampledDataWarning(UserWarning):
    """The nominal controller's gains are beyond the sampled-data limit (see
    `sampled_data_warnings`): the loop is unstable whatever the supervisor does."""
