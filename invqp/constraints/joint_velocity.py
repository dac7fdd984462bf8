"""Joint speed limits: |q̇_j| − q̇_max ≤ 0 (relative degree 1)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from invqp.constraints.base import ConstraintTerms, CycleContext
from invqp.constraints.joint_bounds import JointBounds
from invqp.exceptions import InvalidInput
from invqp.geometry import Obstacle
from invqp.robot.model import RobotModel


class JointVelocityConstraint(JointBounds):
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
        priority: int = 1,
    ) -> None:
        super().__init__(joints, name, gamma, priority)
        self._max = max_velocity

    def bind(self, robot: RobotModel, obstacles: Mapping[str, Obstacle]) -> None:
        names, index = self._joint_index(robot)
        vmax = self._per_joint(self._max, robot.velocity_limit[index], f"{self.name}.max_velocity")
        if np.any(vmax <= 0):
            raise InvalidInput(f"{self.name}.max_velocity", vmax, "values > 0")
        self._bind_bounds(names, index, -vmax, vmax)

    def terms(self, ctx: CycleContext) -> ConstraintTerms:
        return self._joint_terms(ctx)
