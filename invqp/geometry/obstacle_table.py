"""Every obstacle's translation and its derivatives in one (O, 4, 3) array per cycle.

The supervisor evaluates its obstacles' motion models once per cycle, batched by motion
type (static and constant-velocity obstacles in one NumPy operation each, other motions one
call each), and hands constraints both the array (`CycleContext.obstacle_jets`, rows in
`CycleContext.obstacle_rows`) and a read-only name → ObstacleState mapping over it.

A caller that knows the times ahead (`invqp.simulate`: the cycles t_k = k Δt) has the
table evaluate them in one batch (`ObstacleTable.plan`): each motion over all the times at
once, as NumPy operations on arrays where the motion's own `state` applies them to one
time (the same IEEE operations in the same order: the same bits, tests/test_obstacle_plan.py);
`at` then returns a planned time's states without evaluating anything (multi_obstacle_lwr4:
~40 µs of each cycle before).
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from invqp.exceptions import InvalidInput
from invqp.geometry.bodies import Obstacle
from invqp.geometry.motions import Linear, ObstacleState, Static

Array = NDArray[np.float64]


class ObstacleTable:
    """The obstacles of a supervisor, compiled at bind time.

    Args:
        obstacles: the obstacles, in the order of the rows of the arrays it returns.
    """

    def __init__(self, obstacles: Sequence[Obstacle]) -> None:
        self.obstacles = list(obstacles)
        self.names = [o.name for o in self.obstacles]
        self.rows: dict[str, int] = {nm: i for i, nm in enumerate(self.names)}
        self._compile()

    def _compile(self) -> None:
        """Group the motions by type; remembers which motion objects it read."""
        obstacles = self.obstacles
        self._last: tuple[float, ObstacleStates] | None = None  # the last `at`, (t, states)
        self._planned: dict[float, int] = {}  # a planned time → its row of `_plan_jets`
        self._plan_jets = np.zeros((0, len(obstacles), 4, 3))
        self._motions = [o.motion for o in obstacles]
        self._base = np.zeros((len(obstacles), 4, 3))  # the parts that do not change
        # exact types only: a subclass may move otherwise
        linear = [i for i, o in enumerate(obstacles) if type(o.motion) is Linear]
        self._linear = np.array(linear, dtype=int)
        # the same rows as a slice when they are one run (a slice assigns in half the time)
        run = linear == list(range(linear[0], linear[0] + len(linear))) if linear else False
        self._linear_rows: slice | NDArray[np.int_] = (
            slice(linear[0], linear[0] + len(linear)) if run else self._linear
        )
        starts, velocities = [], []
        for i in linear:
            motion = obstacles[i].motion
            assert isinstance(motion, Linear)
            starts.append(np.asarray(motion.start, dtype=np.float64))
            velocities.append(np.asarray(motion.velocity, dtype=np.float64))
        self._start = np.array(starts).reshape(-1, 3)
        self._velocity = np.array(velocities).reshape(-1, 3)
        self._base[self._linear, 1] = self._velocity
        for i, o in enumerate(obstacles):
            if type(o.motion) is Static:
                assert isinstance(o.motion, Static)
                self._base[i, 0] = np.asarray(o.motion.position, dtype=np.float64)
        self._other = [
            (i, o.motion)
            for i, o in enumerate(obstacles)
            if type(o.motion) is not Linear and type(o.motion) is not Static
        ]

    def _follow_motions(self) -> None:
        """Compile again when an obstacle was given a new motion object since the last."""
        for o, m in zip(self.obstacles, self._motions, strict=True):
            if o.motion is not m:
                self._compile()
                return

    def at(self, t: float) -> ObstacleStates:
        """Every obstacle's state at t [s] from its motion model (an obstacle given a new
        motion object since the last call is read anew).

        The last evaluation is kept: asked again for the same t (a plant and the supervisor
        sharing the table in one control cycle), the table returns the same read-only states
        without evaluating the motions again."""
        self._follow_motions()
        if self._last is not None and self._last[0] == t:
            return self._last[1]
        row = self._planned.get(t)
        if row is not None:
            states = ObstacleStates(self, self._plan_jets[row])
            self._last = (t, states)
            return states
        jets = self._base.copy()
        if len(self._linear):
            jets[self._linear_rows, 0] = self._start + t * self._velocity
        for i, motion in self._other:
            jets[i] = motion.jet(t)
        states = ObstacleStates(self, jets)
        self._last = (t, states)
        return states

    def plan(self, times: ArrayLike) -> None:
        """Evaluate every obstacle at each of `times` (M,) [s] now, for `at` to return
        (the same values, bit for bit, as `at` evaluating one time); replaces the last plan.
        Linear and Static motions (exact types) are evaluated as arrays over the times,
        the others by their `Motion.jets` (a batch form for Circular and Waypoints).

        Raises:
            InvalidInput: times that are not a 1-D array of finite numbers."""
        ts = np.asarray(times, dtype=np.float64)
        if ts.ndim != 1 or not np.isfinite(ts).all():
            raise InvalidInput("times", np.shape(times), "a 1-D array of finite times [s]")
        self._follow_motions()
        jets = np.broadcast_to(self._base, (ts.size, *self._base.shape)).copy()
        # the times already evaluated (the last plan's, the last `at`'s) are copied, so that
        # a motion is evaluated once per time (its `state`, where it is called, too)
        listed: list[float] = ts.tolist()
        fresh = np.ones(ts.size, dtype=bool)
        last = self._last
        for k, t in enumerate(listed):
            row = self._planned.get(t)
            if row is not None:
                jets[k], fresh[k] = self._plan_jets[row], False
            elif last is not None and last[0] == t:
                jets[k], fresh[k] = last[1].jets, False
        new = ts[fresh]
        if len(self._linear) and new.size:
            # (M, L, 3): the `start + t * velocity` of `at`, one row per time
            block = jets[fresh]
            block[:, self._linear, 0] = self._start + new[:, None, None] * self._velocity
            jets[fresh] = block
        for i, motion in self._other:
            if new.size:
                jets[fresh, i] = motion.jets(new)
        jets.setflags(write=False)
        self._plan_jets = jets
        self._planned = {t: k for k, t in enumerate(listed)}

    def of(self, states: Mapping[str, ObstacleState]) -> ObstacleStates:
        """The table of given states (one per obstacle, checked by the caller)."""
        if isinstance(states, ObstacleStates) and states.table is self:
            return states
        jets = np.empty((len(self.names), 4, 3))
        for i, nm in enumerate(self.names):
            jets[i, 0], jets[i, 1], jets[i, 2], jets[i, 3] = states[nm]
        return ObstacleStates(self, jets)


class ObstacleStates(Mapping[str, ObstacleState]):
    """Read-only name → ObstacleState view of an (O, 4, 3) array of positions [m],
    velocities [m/s], accelerations [m/s²] and jerks [m/s³]."""

    def __init__(self, table: ObstacleTable, jets: Array) -> None:
        self.table = table
        self.jets = jets
        jets.setflags(write=False)

    def __getitem__(self, name: str) -> ObstacleState:
        j = self.jets[self.table.rows[name]]
        return ObstacleState(j[0], j[1], j[2], j[3])

    def __iter__(self) -> Iterator[str]:
        return iter(self.table.names)

    def __len__(self) -> int:
        return len(self.table.names)
