"""The state a cycle is computed at: the disturbance estimate τ̂_d and the measured state,
predicted to the current time (`invqp.estimation`), and the torque history they read."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from invqp.estimation.observers import (
    DisturbanceEstimate,
    DisturbanceEstimator,
    ExtendedStateObserver,
    MomentumObserver,
)
from invqp.estimation.sensing import Sensing, SensingCompensator, ramp_mean
from invqp.exceptions import InvalidInput, NumericalFailure
from invqp.robot.dynamics import Dynamics
from invqp.robot.model import RobotModel

Array = NDArray[np.float64]
#: an observer's update: (t [s], q [rad], q̇ [rad/s], mean torque [Nm] or None) → τ̂_d
Update = Callable[[float, Array, Array, Array | None], DisturbanceEstimate]


class Estimate(NamedTuple):
    """The state a cycle is computed at [rad, rad/s], τ̂_d, and the time it took [s]."""

    q: Array
    dq: Array
    est: DisturbanceEstimate | None
    time_s: float


class CycleEstimator:
    """τ̂_d from the caller or the observer, and the state prediction of `Sensing`.

    Args:
        robot: the robot model; dt: control period [s].
        observer, disturbance_rate, sensing, compensate_sensing: the supervisor's options
            of the same names.
    """

    def __init__(
        self,
        robot: RobotModel,
        dt: float,
        observer: DisturbanceEstimator | None,
        disturbance_rate: bool,
        sensing: Sensing | None,
        compensate_sensing: bool,
    ) -> None:
        if observer is not None and not isinstance(observer, DisturbanceEstimator):
            raise InvalidInput(
                "observer", type(observer).__name__, "None or an invqp DisturbanceEstimator"
            )
        sensing = Sensing() if sensing is None else sensing
        if not isinstance(sensing, Sensing):
            raise InvalidInput("sensing", type(sensing).__name__, "None or an invqp.Sensing")
        self.robot, self.dt, self.observer, self.sensing = robot, dt, observer, sensing
        self.disturbance_rate = bool(disturbance_rate)
        self.compensate_sensing = bool(compensate_sensing)
        self.compensator = SensingCompensator(
            robot, sensing if self.compensate_sensing else Sensing(), dt
        )
        self.tau_d: Array | None = None  # this cycle's τ̂_d and dτ̂_d/dt (None: none)
        self.tau_d_rate: Array | None = None
        # what the cycle asks of the observer, decided once: its state replaces the
        # measurement; it is the extended-state observer, whose state is a copy the
        # prediction may overwrite; its update at the supervisor's checked state (the
        # observers of invqp, not subclasses: a subclass may override `update`)
        self._observed = observer is not None and observer.estimates_state
        self._ideal = self.compensator.sensing.ideal  # (a frozen dataclass)
        self._owned = isinstance(observer, ExtendedStateObserver)
        self._update: Update | None = None if observer is None else observer.update
        ours = (MomentumObserver, ExtendedStateObserver)
        if isinstance(observer, ours) and type(observer) in ours:
            self._update = observer._update

    @property
    def keeps_history(self) -> bool:
        """The torque history is read by an observer or a non-ideal sensing compensation."""
        return self.observer is not None or not self.compensator.sensing.ideal

    def reset(self) -> None:
        """Forget the torque history and the observer's state."""
        self.compensator.reset()
        if self.observer is not None:
            self.observer.reset()

    def estimate(
        self, t: float, q: Array, dq: Array, given: Array | DisturbanceEstimate | None
    ) -> Estimate:
        """τ̂_d and the state the cycle is computed at (observer state, sensing prediction)
        from the measured (q [rad], q̇ [rad/s]) at t [s], checked by the caller
        (`RobotModel.check_state`)."""
        t_est = time.perf_counter()
        est = self._disturbance(t, q, dq, given)
        tau_d = None if est is None else est.torque
        self.tau_d = tau_d
        self.tau_d_rate = None if est is None or not self.disturbance_rate else est.rate
        observed = self._observed
        if observed:
            q, dq = self.observer.state  # type: ignore[union-attr]
        if not self._ideal:  # (the prediction of ideal sensing is the measurement)
            q, dq = self.compensator.predict(
                q, dq, tau_d, velocity_lag=not observed, owned=self._owned
            )
        return Estimate(q, dq, est, time.perf_counter() - t_est)

    def _disturbance(
        self, t: float, q: Array, dq: Array, given: Array | DisturbanceEstimate | None
    ) -> DisturbanceEstimate | None:
        """τ̂_d from the caller (this cycle), else from the observer, else None."""
        if given is not None:
            if isinstance(given, DisturbanceEstimate):
                tau_d, rate = given
            else:
                tau_d, rate = given, np.zeros(self.robot.n)
            tau_d = self.robot.check_configuration(tau_d, "disturbance")
            rate = self.robot.check_configuration(rate, "disturbance rate")
            return DisturbanceEstimate(tau_d, rate)
        if self._update is None:
            return None
        comp = self.compensator
        tau = comp.applied_torque() if self._observed else comp.observer_torque()
        est = self._update(t, q, dq, tau)
        if not math.isfinite(est.torque.dot(est.torque) + est.rate.dot(est.rate)):
            raise NumericalFailure("observer", est, "a finite disturbance estimate")
        return est

    def dynamics_at(self, s: float, q: Array, dq: Array, tau_c: Array) -> Dynamics:
        """The dynamics with derivatives at (q, q̇) under τ_c [Nm], with this cycle's τ̂_d
        held s [s] ahead along its rate."""
        tau_d, rate = self.tau_d, self.tau_d_rate
        if tau_d is not None and s != 0.0:
            tau_d = tau_d + s * (np.zeros(self.robot.n) if rate is None else rate)
        return self.robot.dynamics(q, dq, tau_c, True, disturbance=tau_d, disturbance_rate=rate)

    def push_applied(self, dyn: Dynamics, coefficients: Array) -> None:
        """Record the torque polynomial of this cycle for the observer and the sensing
        compensation; the mean torque is computed once, the acceleration only if read."""
        comp = self.compensator
        mean = ramp_mean(coefficients, self.dt)
        accel = None if self._ideal else _acceleration(dyn, mean)
        comp.push(coefficients, accel, mean)

    def replace_applied(self, dyn: Dynamics, coefficients: Array) -> None:
        """The plant received `coefficients` (m, n) over the last cycle instead."""
        mean = ramp_mean(coefficients, self.dt)
        self.compensator.replace_last(coefficients, _acceleration(dyn, mean))


def _acceleration(dyn: Dynamics, mean_torque: Array) -> Array:
    """Mean joint acceleration [rad/s²] the model predicts under a torque polynomial of
    mean `mean_torque` [Nm] over the cycle (q̈ is affine in τ)."""
    accel: Array = np.dot(dyn.Minv, mean_torque - dyn.nle)
    return accel
