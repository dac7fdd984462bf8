"""Torque limits |τ_c,j| ≤ τ_max (relative degree 0 w.r.t. τ_c).

Non-augmented, a torque limit is a bound on the input itself (r = 0: always enforced when
the nominal torque would break it). With augmentation of degree v, τ_c is a state and the
limit an ordinary constraint of relative degree v on u = τ_c⁽ᵛ⁾, with invariance function.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from invqp.constraints.base import ConstraintTerms, CycleContext
from invqp.constraints.joint_bounds import JointBounds
from invqp.exceptions import InvalidInput
from invqp.geometry import Obstacle
from invqp.robot.model import RobotModel


class TorqueConstraint(JointBounds):
    """±τ_c,j ≤ τ_max of the chosen joints.

    Args:
        joints: joint names; None → every joint.
        max_torque: limits [Nm or N], scalar or one per joint; None → the URDF's efforts.
        name, gamma, priority: see Constraint; γ in [Nm/sᵛ].
    """

    base_degree = 0

    def __init__(
        self,
        joints: Sequence[str] | None = None,
        max_torque: float | Sequence[float] | None = None,
        name: str = "torque",
        gamma: float | None = None,
        priority: int = 5,
    ) -> None:
        super().__init__(joints, name, gamma, priority)
        self._max = max_torque

    def bind(self, robot: RobotModel, obstacles: Mapping[str, Obstacle]) -> None:
        names, index = self._joint_index(robot)
        tmax = self._per_joint(self._max, robot.effort_limit[index], f"{self.name}.max_torque")
        if np.any(tmax <= 0):
            raise InvalidInput(f"{self.name}.max_torque", tmax, "values > 0")
        self._bind_bounds(names, index, -tmax, tmax)
        self.rows = np.eye(robot.n)[self.rows_index] * self.sign[:, None]
        self._no_drift = np.zeros(len(self.rows_index))  # b = 0 (v ≥ 1), read-only
        self._no_drift.setflags(write=False)

    def terms(self, ctx: CycleContext) -> ConstraintTerms:
        v = ctx.degree
        k = len(self.rows_index)
        if v == 0:  # h = aᵀu + b itself: the offset is the drift
            return ConstraintTerms(np.zeros((k, 0)), self.rows, self.offset.copy())
        if v == 1:  # h = ±τ_c,j + offset: one column, the same operations as below
            h = ctx.torque[0].take(self.rows_index)
            h *= self.sign
            h += self.offset
            return ConstraintTerms(h[:, None], self.rows, self._no_drift)
        derivs = (ctx.torque[:v, self.rows_index] * self.sign).T.copy()
        derivs[:, 0] += self.offset
        return ConstraintTerms(derivs, self.rows, np.zeros(k))
