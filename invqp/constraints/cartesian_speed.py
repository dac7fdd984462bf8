"""Cartesian speed of a point of a frame along directions: wᵀṗ − v_max ≤ 0 (degree 1)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from invqp.constraints.base import Constraint, ConstraintTerms, CycleContext
from invqp.exceptions import InvalidInput
from invqp.geometry import Obstacle, positive, vector3
from invqp.robot.kinematics import point_jets
from invqp.robot.model import RobotModel


class CartesianSpeedConstraint(Constraint):
    """Limit the speed of a point along each of `directions` (world frame).

    The default directions ±x, ±y, ±z bound the speed in a box; add more directions to
    approach a ball (‖ṗ‖ ≤ v_max is the intersection over all unit directions).

    Args:
        frame: Pinocchio frame carrying the point.
        max_speed: largest speed along each direction [m/s], > 0.
        offset: (3,) the point in the frame [m].
        directions: (k, 3) world directions (normalised here).
        name, gamma, priority: see Constraint; γ in [m/s^(r+1)].
    """

    base_degree = 1

    def __init__(
        self,
        frame: str,
        max_speed: float,
        offset: Sequence[float] = (0.0, 0.0, 0.0),
        directions: Sequence[Sequence[float]] | None = None,
        name: str = "cartesian_speed",
        gamma: float | None = None,
        priority: int = 1,
    ) -> None:
        super().__init__(name, gamma, priority)
        self.frame = frame
        self.max_speed = positive(max_speed, f"{name}.max_speed")
        self.offset = vector3(offset, f"{name}.offset")
        dirs = np.vstack((np.eye(3), -np.eye(3))) if directions is None else directions
        w = np.asarray(dirs, float)
        norms = np.linalg.norm(w, axis=1) if w.ndim == 2 else np.zeros(0)
        if w.ndim != 2 or w.shape[1] != 3 or not np.all(norms > 1e-12):
            raise InvalidInput(f"{name}.directions", dirs, "non-zero 3-D directions")
        self.directions = w / norms[:, None]

    def bind(self, robot: RobotModel, obstacles: Mapping[str, Obstacle]) -> None:
        self.frame_id = robot.frame_id(self.frame)
        self.frames = [self.frame_id]
        self.row_names = [f"{self.name}:{self.frame}:{i}" for i in range(len(self.directions))]

    def terms(self, ctx: CycleContext) -> ConstraintTerms:
        row = ctx.frame_rows[self.frame_id]
        R = ctx.frames.rotation[row]
        pj = point_jets(ctx.frames, np.array([row]), (R @ self.offset)[None])
        r = ctx.degree + 1
        w = self.directions
        derivs = (w @ pj.derivs[0, 1 : r + 1].T).copy()
        derivs[:, 0] -= self.max_speed
        return ConstraintTerms(derivs, w @ pj.input_map[0], w @ pj.derivs[0, r + 1])
