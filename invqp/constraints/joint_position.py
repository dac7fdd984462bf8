"""Joint position limits: q_j − q_max ≤ 0 and q_min − q_j ≤ 0 (relative degree 2)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from invqp.constraints.constraint import Constraint, ConstraintTerms, CycleContext
from invqp.exceptions import InvalidInput, UnknownName
from invqp.geometry import Obstacle
from invqp.model import RobotModel


class JointPositionLimits(Constraint):
    """Both position limits of the chosen joints.

    Args:
        joints: joint names; None → every joint.
        lower, upper: limits [rad or m]; None → the URDF's.
        name, gamma, priority: see Constraint; γ in [rad/sʳ].
    """

    base_degree = 2

    def __init__(
        self,
        joints: Sequence[str] | None = None,
        lower: Sequence[float] | None = None,
        upper: Sequence[float] | None = None,
        name: str = "joint_position",
        gamma: float | None = None,
        priority: int = 2,
    ) -> None:
        super().__init__(name, gamma, priority)
        self.joints = None if joints is None else list(joints)
        self._lower = lower
        self._upper = upper

    def bind(self, robot: RobotModel, obstacles: Mapping[str, Obstacle]) -> None:
        names = robot.joint_names if self.joints is None else self.joints
        for j in names:
            if j not in robot.joint_names:
                raise UnknownName("joint", j, robot.joint_names)
        self.index = np.array([robot.joint_names.index(j) for j in names], dtype=int)
        lo = robot.lower[self.index] if self._lower is None else np.asarray(self._lower, float)
        hi = robot.upper[self.index] if self._upper is None else np.asarray(self._upper, float)
        if lo.shape != self.index.shape or hi.shape != self.index.shape:
            raise InvalidInput(f"{self.name}.limits", (lo, hi), f"{len(names)} values each")
        if not (np.isfinite(lo).all() and np.isfinite(hi).all()) or np.any(lo >= hi):
            raise InvalidInput(f"{self.name}.limits", (lo, hi), "finite lower < upper")
        # rows: +q_j − hi (upper) then −q_j + lo (lower)
        self.sign = np.concatenate((np.ones(len(names)), -np.ones(len(names))))
        self.offset = np.concatenate((-hi, lo))
        self.rows_index = np.concatenate((self.index, self.index))
        self.row_names = [f"{self.name}:{j}:upper" for j in names] + [
            f"{self.name}:{j}:lower" for j in names
        ]

    def terms(self, ctx: CycleContext) -> ConstraintTerms:
        r = ctx.degree + 2
        jet = ctx.joints
        derivs = (jet.lower[:r, self.rows_index] * self.sign).T.copy()
        derivs[:, 0] += self.offset
        rows = jet.input_map[self.rows_index] * self.sign[:, None]
        return ConstraintTerms(derivs, rows, jet.top_drift[self.rows_index] * self.sign)
