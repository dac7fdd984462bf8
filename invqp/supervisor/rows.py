"""The constraints of a supervisor as one table of K rows: bound to the robot and the
obstacles, with each row's γ, priority and relative degree, and their terms at a state."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from numpy.typing import NDArray

from invqp.constraints.base import Constraint, ConstraintTerms, CycleContext
from invqp.constraints.pairs import PairConstraint
from invqp.exceptions import InvalidInput
from invqp.geometry import Obstacle, ObstacleState
from invqp.geometry.obstacle_table import ObstacleStates, ObstacleTable
from invqp.invariance.cycle_policy import RowBlock
from invqp.robot.dynamics import Dynamics
from invqp.robot.kinematics import frame_jets, joint_jet
from invqp.robot.model import RobotModel

Array = NDArray[np.float64]


def shifted_states(states: Mapping[str, ObstacleState], s: float) -> dict[str, ObstacleState]:
    """Obstacle states s [s] later by their Taylor series (jerk held)."""
    out = {}
    for name, st in states.items():
        p, v, a, j = st
        out[name] = ObstacleState(
            p + s * v + s**2 / 2 * a + s**3 / 6 * j, v + s * a + s**2 / 2 * j, a + s * j, j
        )
    return out


class ConstraintRows:
    """Every constraint's rows, in order (K in all).

    Args:
        robot: the robot model; dt: control period [s].
        constraints: the constraint groups (bound here to the robot and the obstacles).
        obstacles: the obstacles they refer to (unique names).
        degree: augmentation degree v (the relative degree each row has for u).
        gamma: γ < 0 of every constraint that sets none [unit/sʳ].
    """

    def __init__(
        self,
        robot: RobotModel,
        dt: float,
        constraints: Sequence[Constraint],
        obstacles: Sequence[Obstacle],
        degree: int,
        gamma: float,
    ) -> None:
        names = [o.name for o in obstacles]
        if len(set(names)) != len(names):
            raise InvalidInput("obstacles", names, "unique obstacle names")
        self.robot, self.dt = robot, dt
        self.obstacles = {o.name: o for o in obstacles}
        self.obstacle_table = ObstacleTable(list(self.obstacles.values()))
        self.constraints = list(constraints)
        for c in self.constraints:
            c.bind(robot, self.obstacles)
        # constraints over the same pairs (a distance and an approach-speed constraint on
        # the same bodies and obstacles) compute their distance jets once per cycle
        memos: dict[object, list[object]] = {}
        for c in self.constraints:
            if isinstance(c, PairConstraint):
                c.pairs.memo = memos.setdefault(c.pairs.memo_key(), c.pairs.memo)
        self.frame_ids = sorted({f for c in self.constraints for f in c.frames})
        self.frame_rows = {f: i for i, f in enumerate(self.frame_ids)}
        self.frame_table = robot.frame_table(self.frame_ids)
        self.row_names = [nm for c in self.constraints for nm in c.row_names]
        self.slices = np.cumsum([0, *(c.size for c in self.constraints)])
        self.gamma = np.concatenate(
            [np.full(c.size, gamma if c.gamma is None else c.gamma) for c in self.constraints]
            or [np.zeros(0)]
        )
        self.priority = np.concatenate(
            [np.full(c.size, c.priority, dtype=int) for c in self.constraints] or [np.zeros(0, int)]
        )
        #: each constraint's rows: its name, relative degree seen by u, its slice
        self.blocks = [
            RowBlock(c.name, c.relative_degree(degree), self.rows_of(i))
            for i, c in enumerate(self.constraints)
        ]
        self.degrees = [b.degree for b in self.blocks]

    def __len__(self) -> int:
        return len(self.row_names)

    def rows_of(self, i: int) -> slice:
        """The rows of constraint i."""
        return slice(int(self.slices[i]), int(self.slices[i + 1]))

    def obstacle_states(self, t: float) -> ObstacleStates:
        """Every obstacle's state at t from its motion model (batched by motion type)."""
        return self.obstacle_table.at(t)

    def states_later(
        self, t: float, s: float, states: Mapping[str, ObstacleState], from_models: bool
    ) -> Mapping[str, ObstacleState]:
        """The obstacles s [s] after t: `states` itself at s = 0, else from the motion models
        when they gave `states` (every derivative exact), else by the states' Taylor
        series with the jerk held."""
        if s == 0.0:
            return states
        if from_models:
            return self.obstacle_states(t + s)
        return shifted_states(states, s)

    def check_states(self, states: Mapping[str, ObstacleState]) -> Mapping[str, ObstacleState]:
        """`states` when it gives a finite state for every obstacle (else InvalidInput)."""
        missing = [nm for nm in self.obstacles if nm not in states]
        if missing:
            raise InvalidInput("obstacles", sorted(states), f"a state for each of {missing}")
        for nm in self.obstacles:
            s = states[nm]
            if not all(np.isfinite(np.asarray(x)).all() for x in s):
                raise InvalidInput(f"obstacles.{nm}", s, "finite position and derivatives")
        return states

    def terms(
        self,
        t: float,
        q: Array,
        dq: Array,
        dyn: Dynamics,
        chain: Array,
        states: Mapping[str, ObstacleState],
        degree: int,
        previous_torque: Array | None = None,
    ) -> list[ConstraintTerms]:
        """Every constraint's terms at augmentation degree 0 or 1 (exact); `previous_torque`:
        the torque applied over the last cycle (plain torque-rate rows)."""
        jet = joint_jet(q, dq, dyn, degree)
        frames = frame_jets(self.robot, self.frame_table, jet, degree)
        table = self.obstacle_table.of(states)
        ctx = CycleContext(
            t,
            degree,
            self.robot,
            jet,
            chain[:degree],
            table,
            frames,
            self.frame_rows,
            self.dt,
            previous_torque,
            table.jets,
            self.obstacle_table.rows,
        )
        return [c.terms(ctx) for c in self.constraints]

    def values(
        self,
        t: float,
        q: Array,
        dq: Array,
        states: Mapping[str, ObstacleState],
        tau: Array | None,
        previous_tau: Array | None,
    ) -> Array:
        """h of every row [unit] at (t, q [rad], q̇ [rad/s]) from its degree-0 terms; rows
        on the torque itself at `tau` [Nm] (NaN without it), torque-rate rows against
        `previous_tau` [Nm]."""
        dyn = self.robot.dynamics(q, dq)
        terms = self.terms(t, q, dq, dyn, np.zeros((0, self.robot.n)), states, 0, previous_tau)
        out = []
        for tm in terms:
            if tm.derivatives.shape[1]:
                out.append(tm.derivatives[:, 0])
            elif tau is not None:
                out.append(tm.rows @ tau + tm.drifts)
            else:
                out.append(np.full(len(tm.drifts), np.nan))
        return np.concatenate(out) if out else np.zeros(0)
