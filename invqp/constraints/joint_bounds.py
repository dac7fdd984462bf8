"""The rows shared by joint-wise bounds (position, velocity, torque): +x_j − upper_j ≤ 0 and
lower_j − x_j ≤ 0 for the chosen joints."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from invqp.constraints.base import Constraint, ConstraintTerms, CycleContext
from invqp.exceptions import InvalidInput, UnknownName
from invqp.robot.model import RobotModel


class JointBounds(Constraint):
    """Base of constraints bounding one joint quantity x_j from above and below.

    Subclasses call `_bind_bounds` in `bind`; `rows_index`, `sign` and `offset` then give
    the rows h = sign · x[rows_index] + offset.

    Args:
        joints: joint names; None → every joint.
        name, gamma, priority: see Constraint.
    """

    def __init__(
        self,
        joints: Sequence[str] | None,
        name: str,
        gamma: float | None,
        priority: int,
    ) -> None:
        super().__init__(name, gamma, priority)
        self.joints = None if joints is None else list(joints)

    def _joint_index(self, robot: RobotModel) -> tuple[list[str], NDArray[np.int_]]:
        names = robot.joint_names if self.joints is None else self.joints
        for j in names:
            if j not in robot.joint_names:
                raise UnknownName("joint", j, robot.joint_names)
        return names, np.array([robot.joint_names.index(j) for j in names], dtype=int)

    @staticmethod
    def _per_joint(value: float | Sequence[float] | None, default: NDArray, what: str) -> NDArray:
        """A limit vector from a scalar, one value per joint, or None (the default)."""
        if value is None:
            return np.array(default, dtype=float)
        arr = np.asarray(value, dtype=float)
        arr = np.full(default.shape, float(arr)) if arr.ndim == 0 else arr
        if arr.shape != default.shape:
            raise InvalidInput(what, value, f"a value or {default.size} values")
        return arr

    def _bind_bounds(
        self, names: list[str], index: NDArray, lower: NDArray, upper: NDArray
    ) -> None:
        """Rows +x − upper (":upper") then −x + lower (":lower")."""
        if not (np.isfinite(lower).all() and np.isfinite(upper).all()) or np.any(lower >= upper):
            raise InvalidInput(f"{self.name}.limits", (lower, upper), "finite lower < upper")
        k = len(names)
        self.rows_index = np.concatenate((index, index))
        self.sign = np.concatenate((np.ones(k), -np.ones(k)))
        self._sign_column = self.sign[:, None]  # (2k, 1), formed once
        self.offset = np.concatenate((-upper, lower))
        self.row_names = [f"{self.name}:{j}:upper" for j in names] + [
            f"{self.name}:{j}:lower" for j in names
        ]

    def _joint_terms(self, ctx: CycleContext) -> ConstraintTerms:
        """Terms of a bound on q⁽²⁻ᵇ⁾ (b = base_degree: 2 position, 1 velocity) from the
        joint jet: h⁽ᵏ⁾ = ±q⁽ᵏ⁺²⁻ᵇ⁾, the top one ±(M⁻¹u + drift)."""
        start, r = 2 - self.base_degree, ctx.degree + self.base_degree
        jet = ctx.joints
        idx, column = self.rows_index, self._sign_column  # take: the same values, fewer µs
        derivs = jet.lower[start : start + r].T.take(idx, axis=0)  # (2k, r), C-contiguous
        derivs *= column
        derivs[:, 0] += self.offset
        rows = jet.input_map.take(idx, axis=0)
        rows *= column
        drifts = jet.top_drift.take(idx)
        drifts *= self.sign
        return ConstraintTerms(derivs, rows, drifts)
