"""Torque-rate limits |τ̇_c,j| ≤ τ̇_max: how fast the commanded torque may change.

Plain, τ_c jumps each cycle: the bound is on the step, |τ_c − τ_prev| ≤ τ̇_max Δt, a bound on
the input itself (r = 0; none at the first cycle). Augmented of degree v, τ̇_c is u itself
(v = 1, r = 0) or a state of the chain of relative degree v − 1 on u = τ_c⁽ᵛ⁾.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from invqp.constraints.base import ConstraintTerms, CycleContext
from invqp.constraints.joint_bounds import JointBounds
from invqp.exceptions import InvalidInput
from invqp.geometry import Obstacle
from invqp.robot.model import RobotModel

#: the bound of the first plain cycle (nothing applied before): never active
_NO_BOUND = -1e12


class TorqueRateConstraint(JointBounds):
    """±τ̇_c,j ≤ τ̇_max of the chosen joints.

    Args:
        max_rate: limits [Nm/s], scalar or one per joint (> 0).
        joints: joint names; None → every joint.
        name, gamma, priority: see Constraint; γ in [Nm/s^(1+r)].
    """

    base_degree = 0

    def __init__(
        self,
        max_rate: float | Sequence[float],
        joints: Sequence[str] | None = None,
        name: str = "torque_rate",
        gamma: float | None = None,
        priority: int = 5,
    ) -> None:
        super().__init__(joints, name, gamma, priority)
        self._max = max_rate

    def relative_degree(self, degree: int) -> int:
        return max(0, degree - 1)

    def bind(self, robot: RobotModel, obstacles: Mapping[str, Obstacle]) -> None:
        names, index = self._joint_index(robot)
        rate = self._per_joint(self._max, np.zeros(len(index)), f"{self.name}.max_rate")
        if not np.isfinite(rate).all() or np.any(rate <= 0):
            raise InvalidInput(f"{self.name}.max_rate", rate, "values > 0 [Nm/s]")
        self._bind_bounds(names, index, -rate, rate)
        self.rows = np.eye(robot.n)[self.rows_index] * self.sign[:, None]
        self._input_terms: ConstraintTerms | None = None  # v = 1 (bind rebuilds them)

    def terms(self, ctx: CycleContext) -> ConstraintTerms:
        v = ctx.degree
        k = len(self.rows_index)
        if v == 0:  # (±(u − τ_prev))/Δt − τ̇_max ≤ 0
            if ctx.previous_torque is None or ctx.dt <= 0:
                return ConstraintTerms(np.zeros((k, 0)), self.rows, np.full(k, _NO_BOUND))
            prev = ctx.previous_torque[self.rows_index] * self.sign
            return ConstraintTerms(
                np.zeros((k, 0)), self.rows / ctx.dt, self.offset - prev / ctx.dt
            )
        if v == 1:  # u = τ̇_c: the same (read-only) terms every cycle, built once
            if self._input_terms is None:
                terms = ConstraintTerms(np.zeros((k, 0)), self.rows.copy(), self.offset.copy())
                for a in terms:
                    a.setflags(write=False)
                self._input_terms = terms
            return self._input_terms
        derivs = (ctx.torque[1:v, self.rows_index] * self.sign).T.copy()
        derivs[:, 0] += self.offset
        return ConstraintTerms(derivs, self.rows, np.zeros(k))
