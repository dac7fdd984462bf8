"""Joint position limits: q_j − q_max ≤ 0 and q_min − q_j ≤ 0 (relative degree 2)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from invqp.constraints.base import ConstraintTerms, CycleContext
from invqp.constraints.joint_bounds import JointBounds
from invqp.geometry import Obstacle
from invqp.robot.model import RobotModel


class JointPositionConstraint(JointBounds):
    """Both position limits of the chosen joints.

    Args:
        joints: joint names; None → every joint.
        lower, upper: limits [rad or m], one per joint; None → the URDF's.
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
        priority: int = 3,
    ) -> None:
        super().__init__(joints, name, gamma, priority)
        self._lower = lower
        self._upper = upper

    def bind(self, robot: RobotModel, obstacles: Mapping[str, Obstacle]) -> None:
        names, index = self._joint_index(robot)
        lo = self._per_joint(self._lower, robot.lower[index], f"{self.name}.lower")
        hi = self._per_joint(self._upper, robot.upper[index], f"{self.name}.upper")
        self._bind_bounds(names, index, lo, hi)

    def terms(self, ctx: CycleContext) -> ConstraintTerms:
        return self._joint_terms(ctx)
