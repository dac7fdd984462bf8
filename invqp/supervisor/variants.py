"""The two supervisors of the paper as classes: `PlainInvarianceControl` (Fig. 1, v = 0)
and `AugmentedInvarianceControl` (Fig. 2, v ≥ 1), both a `Supervisor`."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from invqp.constraints.base import Constraint
from invqp.controllers.controller import NominalController
from invqp.exceptions import InvalidInput
from invqp.geometry import Obstacle
from invqp.robot.model import RobotModel
from invqp.supervisor.supervisor import Supervisor


class PlainInvarianceControl(Supervisor):
    """The non-augmented supervisor (Fig. 1): u = τ_c, degree v = 0.

    The arguments are those of `Supervisor` (robot, controller, constraints, obstacles and
    the keywords), without `degree`: a plain supervisor has none (InvalidInput if given;
    use `AugmentedInvarianceControl` for v ≥ 1).
    """

    def __init__(
        self,
        robot: RobotModel,
        controller: NominalController,
        constraints: Sequence[Constraint],
        obstacles: Sequence[Obstacle] = (),
        **kwargs: object,
    ) -> None:
        if "degree" in kwargs:
            raise InvalidInput(
                "degree",
                kwargs["degree"],
                "no degree: PlainInvarianceControl is degree 0 (AugmentedInvarianceControl "
                "takes degree ≥ 1)",
            )
        super().__init__(robot, controller, constraints, obstacles, degree=0, **kwargs)  # type: ignore[arg-type]


class AugmentedInvarianceControl(Supervisor):
    """The augmented supervisor (Fig. 2) of degree v ≥ 1 (default 1): u = τ_c⁽ᵛ⁾, nominal
    input (12), augmentation gains k_j > 0 [1/s] (None: all 1). Other arguments:
    `Supervisor`'s. Degree 0 is refused (InvalidInput): that is `PlainInvarianceControl`."""

    def __init__(
        self,
        robot: RobotModel,
        controller: NominalController,
        constraints: Sequence[Constraint],
        obstacles: Sequence[Obstacle] = (),
        degree: int = 1,
        gains: Sequence[float] | None = None,
        **kwargs: object,
    ) -> None:
        if isinstance(degree, int | np.integer) and degree == 0:
            raise InvalidInput(
                "degree", degree, "an augmentation degree ≥ 1 (degree 0: PlainInvarianceControl)"
            )
        super().__init__(
            robot,
            controller,
            constraints,
            obstacles,
            degree=degree,
            gains=gains,
            **kwargs,  # type: ignore[arg-type]
        )
