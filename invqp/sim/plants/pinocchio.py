"""A plant integrated with Pinocchio alone: tests, benchmarks and examples without MuJoCo.

Its model may differ from the supervisor's (`scaled_masses`, friction the model lacks), and
it measures through the same `JointSensor` as the MuJoCo plant. It satisfies the `Plant`
Protocol (`invqp.sim.plants.base`), so `invqp.sim.runner.simulate(scene, plant="pinocchio")`
runs a scene on it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from invqp.estimation.sensing import substep_torques
from invqp.exceptions import InvalidInput
from invqp.geometry import Obstacle
from invqp.geometry.obstacle_table import ObstacleStates, ObstacleTable
from invqp.robot.checks import gains
from invqp.robot.model import RobotModel, symmetrised
from invqp.sim.plants.base import obstacle_table_for
from invqp.sim.plants.sensors import JointSensor

Array = NDArray[np.float64]


def scaled_masses(
    robot: RobotModel, scale: float, joint_damping: float | ArrayLike | None = None
) -> RobotModel:
    """A copy of `robot` whose link masses and inertias are `scale` times its own [-]
    (and, if given, whose viscous joint damping is `joint_damping` [Nms/rad])."""
    if not (math.isfinite(scale) and scale > 0):
        raise InvalidInput("scale", scale, "a mass scale > 0")
    copy = RobotModel(
        robot.urdf_path,
        robot.package_dirs,
        robot.locked_joints,
        gravity=tuple(robot.model.gravity.linear),
        joint_damping=np.asarray(
            robot.joint_damping if joint_damping is None else joint_damping, dtype=float
        ).tolist(),
    )
    for i, inertia in enumerate(copy.model.inertias):
        copy.model.inertias[i] = pin.Inertia(
            inertia.mass * scale, inertia.lever, inertia.inertia * scale
        )
    copy.data = copy.model.createData()
    return copy


class PinocchioPlant:
    """The arm of `robot` (its own model: the truth) stepped by forward dynamics.

    Each control cycle is `substeps` semi-implicit Euler steps under the mean torque of
    each substep (held, ramped, or a polynomial as `MujocoPlant.apply`). Joint friction
    −F tanh(q̇/v_s) (a smoothed Coulomb law) and the model's viscous damping act on the
    plant; the friction is integrated linearly-implicitly, so light joints stay stable.

    Args:
        robot: the plant's model (e.g. `scaled_masses(supervisor_model, 1.1)`).
        q0: initial joint positions [rad]; dq0 initial velocities [rad/s] (default 0).
        control_rate: [Hz]. substeps: integration steps per control cycle.
        friction: F [Nm] per joint (scalar or n); friction_speed: v_s [rad/s].
        position_noise, velocity_from_positions, velocity_filter, delay_cycles, seed:
            the sensing (`invqp.sim.plants.sensors.JointSensor`).
        obstacles: the obstacles around the arm (they only move: `obstacle_states`).
        obstacle_table: the table evaluating their motions, e.g. the supervisor's
            (`invqp.sim.plants.base.obstacle_table_for`); default: the plant's own.
    """

    def __init__(
        self,
        robot: RobotModel,
        q0: ArrayLike,
        control_rate: float = 500.0,
        substeps: int = 4,
        friction: float | ArrayLike = 0.0,
        friction_speed: float = 0.01,
        dq0: ArrayLike | None = None,
        position_noise: float = 0.0,
        velocity_from_positions: bool = False,
        velocity_filter: float = 0.0,
        delay_cycles: int = 0,
        seed: int = 0,
        obstacles: Sequence[Obstacle] = (),
        obstacle_table: ObstacleTable | None = None,
    ) -> None:
        if not (math.isfinite(control_rate) and control_rate > 0):
            raise InvalidInput("control_rate", control_rate, "a rate > 0 [Hz]")
        if int(substeps) != substeps or substeps < 1:
            raise InvalidInput("substeps", substeps, "an integer >= 1")
        if not (math.isfinite(friction_speed) and friction_speed > 0):
            raise InvalidInput("friction_speed", friction_speed, "a speed > 0 [rad/s]")
        self.robot = robot
        self.n = robot.n
        self.period = 1.0 / control_rate
        self.substeps = int(substeps)
        self.friction = gains(np.asarray(friction, dtype=float), robot.n, "friction", True)
        self.friction_speed = float(friction_speed)
        self._data = robot.model.createData()  # M(q), g(q) queries leave robot.data alone
        self._obstacle_table = obstacle_table_for(obstacles, obstacle_table)
        self._obstacles_at: tuple[int, ObstacleStates] | None = None
        self.sensor = JointSensor(
            robot.n,
            self.period,
            position_noise,
            velocity_from_positions,
            velocity_filter,
            delay_cycles,
            seed,
        )
        self.reset(q0, dq0)

    def reset(self, q0: ArrayLike, dq0: ArrayLike | None = None) -> None:
        """Back to t = 0 at (q0, q̇0)."""
        self.q = self.robot.check_configuration(np.asarray(q0, dtype=float), "q0").copy()
        dq = np.zeros(self.n) if dq0 is None else np.asarray(dq0, dtype=float)
        self.dq = self.robot.check_configuration(dq, "dq0").copy()
        self.cycle = 0
        self._obstacles_at = None
        self.sensor.reset()
        self.sensor.sample(self.q, self.dq)

    @property
    def time(self) -> float:
        """[s], a whole number of control cycles."""
        return self.cycle * self.period

    @property
    def obstacle_states(self) -> ObstacleStates:
        """Every obstacle's state at `time` (evaluated once per cycle)."""
        if self._obstacles_at is None or self._obstacles_at[0] != self.cycle:
            self._obstacles_at = (self.cycle, self._obstacle_table.at(self.time))
        return self._obstacles_at[1]

    def mass_matrix(self, q: ArrayLike) -> Array:
        """The plant's M(q) (n, n) [kg m²]."""
        q = self.robot.check_configuration(np.asarray(q, dtype=float))
        return symmetrised(pin.crba(self.robot.model, self._data, q))

    def gravity(self, q: ArrayLike) -> Array:
        """The plant's g(q) (n,) [Nm]."""
        q = self.robot.check_configuration(np.asarray(q, dtype=float))
        return np.array(pin.computeGeneralizedGravity(self.robot.model, self._data, q))

    def true_state(self) -> tuple[float, Array, Array]:
        """(t, q, q̇) of the plant (copies)."""
        return self.time, self.q.copy(), self.dq.copy()

    def measure(self) -> tuple[float, Array, Array]:
        """(t, q, q̇) as the sensor reads them."""
        q, dq = self.sensor.read()
        return self.time, q, dq

    def apply(
        self,
        tau_c: ArrayLike,
        tau_rate: ArrayLike | None = None,
        coefficients: ArrayLike | None = None,
    ) -> None:
        """One control cycle under τ_c [Nm] (held), its ramp, or the polynomial
        Σ c_j sʲ/j! (`StepReport.torque_coefficients`); then a new reading."""
        torques = substep_torques(tau_c, tau_rate, coefficients, self.n, self.period, self.substeps)
        h = self.period / self.substeps
        robot, F, vs = self.robot, self.friction, self.friction_speed
        for torque in torques:
            th = np.tanh(self.dq / vs)
            ddq = robot.forward_dynamics(self.q, self.dq, torque - F * th)
            if F.any():  # linearly implicit in the friction: (I + h M⁻¹ ∂τ_f/∂q̇) Δv = h q̈
                slope = F * (1.0 - th * th) / vs
                Minv = symmetrised(pin.computeMinverse(robot.model, robot.data, self.q))
                dv = np.linalg.solve(np.eye(self.n) + h * Minv * slope, h * ddq)
            else:
                dv = h * ddq
            self.dq = self.dq + dv
            self.q = self.q + h * self.dq
        self.cycle += 1
        self.sensor.sample(self.q, self.dq)
