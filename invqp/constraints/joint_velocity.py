"""Joint speed limits: |q̇_j| − q̇_max ≤ 0 (relative degree 1)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from invqp.constraints.constraint import Constraint, ConstraintTerms, CycleContext
from invqp.exceptions import InvalidInput, UnknownName
from invqp.geometry import Obstacle
from invqp.model import RobotModel


class JointVelocityLimits(Constraint):
    """±q̇_j ≤ q̇_max of the chosen joints.

    Args:
        joints: joint names; None → every joint.
        max_velocity: limits [rad/s or m/s], scalar or one per joint; None → the URDF's.
        name, gamma, priority: see Constraint; γ in [rad/s^(r+1)].
    """

    base_degree = 1

    def __init__(
        self,
        joints: Sequence[str] | None = None,
        max_velocity: float | Sequence[float] | None = None,
        name: str = "joint_velocity",
        gamma: float | None = None,
        priority: int = 0,
    ) -> None:
        super().__init__(name, gamma, priority)
        self.joints = None if joints is None else list(joints)
        self._max = max_velocity

    def bind(self, robot: RobotModel, obstacles: Mapping[str, Obstacle]) -> None:
        names = robot.joint_names if self.joints is None else self.joints
        for j in names:
            if j not in robot.joint_names:
                raise UnknownName("joint", j, robot.joint_names)
        index = np.array([robot.joint_names.index(j) for j in names], dtype=int)
        vmax = (
            robot.velocity_limit[index]
            if self._max is None
            else np.broadcast_to(np.asarray(self._max, float), index.shape).copy()
        )
        if not np.isfinite(vmax).all() or np.any(vmax <= 0):
            raise InvalidInput(f"{self.name}.max_velocity", vmax, "values > 0")
        self.rows_index = np.concatenate((index, index))
        self.sign = np.concatenate((np.ones(len(names)), -np.ones(len(names))))
        self.offset = -np.concatenate((vmax, vmax))
        self.row_names = [f"{self.name}:{j}:+" for j in names] + [
            f"{self.name}:{j}:-" for j in names
        ]

    def terms(self, ctx: CycleContext) -> ConstraintTerms:
        r = ctx.degree + 1
        jet = ctx.joints
        derivs = (jet.lower[1 : r + 1, self.rows_index] * self.sign).T.copy()
        derivs[:, 0] += self.offset
        rows = jet.input_map[self.rows_index] * self.sign[:, None]
        return ConstraintTerms(derivs, rows, jet.top_drift[self.rows_index] * self.sign)
