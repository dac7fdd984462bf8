"""Approach speed toward obstacles (speed and separation): h = −ḋ − v_max ≤ 0."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from invqp.constraints.base import ConstraintTerms, CycleContext
from invqp.constraints.pairs import PairConstraint
from invqp.geometry import RobotBody, positive


class ApproachSpeedConstraint(PairConstraint):
    """Limit the speed at which each body approaches each obstacle (relative degree 1).

    Args:
        bodies: robot bodies.
        max_speed: largest closing speed −ḋ [m/s], > 0.
        obstacles: names of the obstacles; None → every obstacle.
        name, gamma, priority: see Constraint; γ in [m/s^(r+1)].
        switch_safe, switch_band: as in DistanceConstraint (the augmented ḣ = −d̈′).
    """

    base_degree = 1

    def __init__(
        self,
        bodies: Sequence[RobotBody],
        max_speed: float,
        obstacles: Sequence[str] | None = None,
        name: str = "approach_speed",
        gamma: float | None = None,
        priority: int = 2,
        switch_safe: bool = True,
        switch_band: float = 0.03,
    ) -> None:
        super().__init__(bodies, obstacles, name, gamma, priority, switch_safe, switch_band)
        self.max_speed = positive(max_speed, f"{name}.max_speed")

    def terms(self, ctx: CycleContext) -> ConstraintTerms:
        jets = self.pairs.jets(ctx)
        r = ctx.degree + 1
        derivs = -jets.derivs[:, 1 : r + 1]
        derivs[:, 0] -= self.max_speed
        return ConstraintTerms(np.ascontiguousarray(derivs), -jets.rows, -jets.derivs[:, r + 1])
