"""Every obstacle's translation and its derivatives in one (O, 4, 3) array per cycle.

The supervisor evaluates its obstacles' motion models once per cycle, batched by motion
type (static and constant-velocity obstacles in one NumPy operation each, other motions one
call each), and hands constraints both the array (`CycleContext.obstacle_jets`, rows in
`CycleContext.obstacle_rows`) and a read-only name → ObstacleState mapping over it.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence

import numpy as np
from numpy.typing import NDArray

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
        self._motions = [o.motion for o in obstacles]
        self._base = np.zeros((len(obstacles), 4, 3))  # the parts that do not change
        # exact types only: a subclass may move otherwise
        linear = [i for i, o in enumerate(obstacles) if type(o.motion) is Linear]
        self._linear = np.array(linear, dtype=int)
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

    def at(self, t: float) -> ObstacleStates:
        """Every obstacle's state at t [s] from its motion model (an obstacle given a new
        motion object since the last call is read anew).

        The last evaluation is kept: asked again for the same t (a plant and the supervisor
        sharing the table in one control cycle), the table returns the same read-only states
        without evaluating the motions again."""
        for o, m in zip(self.obstacles, self._motions, strict=True):
            if o.motion is not m:
                self._compile()
                break
        if self._last is not None and self._last[0] == t:
            return self._last[1]
        jets = self._base.copy()
        if len(self._linear):
            jets[self._linear, 0] = self._start + t * self._velocity
        for i, motion in self._other:
            st = motion.state(t)
            jets[i, 0], jets[i, 1], jets[i, 2], jets[i, 3] = st
        states = ObstacleStates(self, jets)
        self._last = (t, states)
        return states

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
