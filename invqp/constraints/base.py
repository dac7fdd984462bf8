"""The constraint interface: values, derivatives, rows a_i and drifts b_i of (5).

A constraint group returns arrays for all its rows at once (no Python loop per row in the
cycle). Its relative degree w.r.t. the supervisor's input u is r = base_degree + v, where
base_degree is the relative degree w.r.t. τ_c and v the augmentation degree (0 = plain).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from invqp.exceptions import InvalidInput
from invqp.geometry import Obstacle, ObstacleState
from invqp.invariance.functions import validate_gamma
from invqp.robot.kinematics import FrameJets, JointJet
from invqp.robot.model import RobotModel

Array = NDArray[np.float64]


class ConstraintTerms(NamedTuple):
    """Terms of k constraint rows of relative degree r.

    Attributes:
        derivatives: (k, r) h, ḣ, …, h⁽ʳ⁻¹⁾ of each row [unit/sᵏ].
        rows: (k, n) a_i of h⁽ʳ⁾ = a_iᵀu + b_i.
        drifts: (k,) b_i [unit/sʳ].
    """

    derivatives: Array
    rows: Array
    drifts: Array


@dataclass
class CycleContext:
    """Everything a constraint may read in one control cycle.

    Attributes:
        t: time [s].
        degree: augmentation degree v.
        robot: the robot model.
        joints: joint jet (q, q̇, …, and the top derivative's drift and input map).
        torque: (v, n) τ_c, τ̇_c, …, τ_c⁽ᵛ⁻¹⁾ [Nm/sᵏ] (empty for the plain supervisor).
        obstacles: obstacle name → state at t.
        frames: jets of every frame a constraint asked for.
        frame_rows: Pinocchio frame id → row in `frames`.
        dt: control period [s].
        previous_torque: the torque applied over the last cycle [Nm] (plain; None at the
            first cycle and after a reset).
        obstacle_jets: (O, 4, 3) every obstacle's position [m], velocity, acceleration and
            jerk, the same states as `obstacles` (None: read `obstacles`).
        obstacle_rows: obstacle name → row of `obstacle_jets`.
    """

    t: float
    degree: int
    robot: RobotModel
    joints: JointJet
    torque: Array
    obstacles: Mapping[str, ObstacleState]
    frames: FrameJets
    frame_rows: Mapping[int, int]
    dt: float = 0.0
    previous_torque: Array | None = None
    obstacle_jets: Array | None = None
    obstacle_rows: Mapping[str, int] | None = None


class Constraint(ABC):
    """A group of constraint rows h_i ≤ 0 of one kind.

    Subclasses set `base_degree`, fill `row_names` (and `frames`, the Pinocchio frame ids
    they need) in `bind`, and implement `terms`.

    Args:
        name: name of the group (row names are derived from it).
        gamma: γ < 0 of every row [unit/sʳ]; None → the supervisor's default.
        priority: 0..5; rows with a higher priority are relaxed less when the set is
            infeasible (each level weighs 1000× the one below). Defaults by kind: torque and
            torque-rate limits 5, distances (collision) 4, joint position limits 3, approach
            speed 2, joint and Cartesian speed limits 1.
    """

    base_degree: int = 2

    def __init__(self, name: str, gamma: float | None = None, priority: int = 0) -> None:
        if gamma is not None:
            try:
                gamma = validate_gamma(gamma)
            except InvalidInput as exc:
                raise InvalidInput(f"{name}.gamma", gamma, exc.expected) from None
        if isinstance(priority, bool) or int(priority) != priority or not 0 <= priority <= 5:
            raise InvalidInput(f"{name}.priority", priority, "an integer in 0..5")
        self.name = name
        self.gamma = gamma
        self.priority = int(priority)
        self.row_names: list[str] = []
        self.frames: list[int] = []

    @property
    def size(self) -> int:
        """Number of rows."""
        return len(self.row_names)

    def relative_degree(self, degree: int) -> int:
        """Relative degree seen by the input of a supervisor of augmentation degree v."""
        return self.base_degree + degree

    @abstractmethod
    def bind(self, robot: RobotModel, obstacles: Mapping[str, Obstacle]) -> None:
        """Resolve names against the robot and obstacles; fill row_names and frames."""

    @abstractmethod
    def terms(self, ctx: CycleContext) -> ConstraintTerms:
        """h and its derivatives, a_i and b_i of every row at this cycle."""
