"""What the runner needs of a simulated plant: the `Plant` Protocol.

A plant is the "real robot" a supervisor acts on, stepped one control cycle at a time:
`invqp.sim.plants.mujoco.MujocoPlant` (MuJoCo) and `invqp.sim.plants.pinocchio.PinocchioPlant`
(Pinocchio alone) both satisfy it, and `invqp.sim.runner.simulate(scene, plant=...)` takes
either, or any object with these members. All joint arrays are in ``robot.joint_names``
order; the Protocol is `runtime_checkable`, so ``isinstance(obj, Plant)`` checks that the
members exist (not their signatures).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from invqp.exceptions import InvalidInput
from invqp.geometry import Obstacle
from invqp.geometry.obstacle_table import ObstacleStates, ObstacleTable

Array = NDArray[np.float64]


@runtime_checkable
class Plant(Protocol):
    """A torque-driven arm simulated cycle by cycle, with the obstacles around it."""

    #: number of actuated joints
    n: int

    @property
    def time(self) -> float:
        """Current simulated time [s] (a whole number of control cycles)."""
        ...

    @property
    def obstacle_states(self) -> ObstacleStates:
        """Every obstacle's state at `time`: positions [m] and their derivatives."""
        ...

    def reset(self, q0: NDArray, dq0: NDArray | None = None) -> None:
        """Back to t = 0 at (q0 [rad], q̇0 [rad/s], default 0)."""
        ...

    def true_state(self) -> tuple[float, Array, Array]:
        """(t [s], q [rad], q̇ [rad/s]) of the plant, exact and current (copies)."""
        ...

    def measure(self) -> tuple[float, Array, Array]:
        """(t [s], q [rad], q̇ [rad/s]) as the controller reads them (noise, delay, ...)."""
        ...

    def apply(
        self,
        tau_c: NDArray,
        tau_rate: NDArray | None = None,
        coefficients: NDArray | None = None,
    ) -> None:
        """Run one control cycle under τ_c [Nm] held, the ramp τ_c + s τ̇_c [Nm/s], or the
        polynomial Σ_j c_j sʲ/j! (`StepReport.torque_coefficients`, (m, n) [Nm/sʲ]),
        s [s] the time since the cycle's start; then take a new measurement."""
        ...

    def mass_matrix(self, q: NDArray) -> Array:
        """The plant's M(q) (n, n) [kg m²] (does not touch the simulation)."""
        ...

    def gravity(self, q: NDArray) -> Array:
        """The plant's g(q) (n,) [Nm] (does not touch the simulation)."""
        ...


def obstacle_table_for(obstacles: Sequence[Obstacle], table: ObstacleTable | None) -> ObstacleTable:
    """The table a plant evaluates its obstacles with: `table` when it holds these very
    obstacles in this order (e.g. the supervisor's, `Supervisor.table.obstacle_table`: one
    evaluation per cycle then serves both, `ObstacleTable.at` keeping its last), a new
    table of them when `table` is None.

    Raises:
        InvalidInput: `table` holds other obstacles."""
    if table is None:
        return ObstacleTable(list(obstacles))
    if [id(o) for o in table.obstacles] != [id(o) for o in obstacles]:
        names = [o.name for o in obstacles]
        raise InvalidInput("obstacle_table", table.names, f"a table of the obstacles {names}")
    return table
