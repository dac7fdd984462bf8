"""What the supervisor knows about how its state is measured, and how it makes up for it.

A real arm's controller sees q with encoder noise, q̇ as a filtered backward difference of
q, both some cycles late. The supervisor knows this pipeline (the user configured it) and
knows every torque it applied, so it can

* pair the momentum observer with torques of the same age and filtering as the measured
  state (`observer_torque`): the observer then sees no false residual when the torque
  changes (a plain supervisor's torque jumps, an augmented one's ramps);
* predict the state at the current time (`predict`): the velocity lag of the filter and the
  backward difference is undone with the accelerations the model predicted, and the delay is
  bridged by integrating the model, with the disturbance estimate, over the torques that were
  applied meanwhile.
"""

from __future__ import annotations

import functools
import math
from collections import deque
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from invqp.estimation.chain_kernel import ChainKernel
from invqp.exceptions import InvalidInput
from invqp.robot.model import RobotModel

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Sensing:
    """The measurement pipeline the supervisor's (q, q̇) come through.

    Attributes:
        delay_cycles: measurements are this many control cycles old.
        velocity_filter: time constant τ_f [s] of the first-order low-pass on q̇ (0: none),
            discretised as q̇_f ← q̇_f + (1 − e^{−Δt/τ_f})(q̇_raw − q̇_f) once per cycle.
        velocity_from_positions: q̇_raw is (q_k − q_{k−1})/Δt (the mean velocity of the last
            cycle) rather than a velocity measurement.
    """

    delay_cycles: int = 0
    velocity_filter: float = 0.0
    velocity_from_positions: bool = False

    def __post_init__(self) -> None:
        if not isinstance(self.delay_cycles, int) or self.delay_cycles < 0:
            raise InvalidInput("sensing.delay_cycles", self.delay_cycles, "an integer >= 0")
        tau = self.velocity_filter
        if not (isinstance(tau, int | float) and math.isfinite(tau) and tau >= 0):
            raise InvalidInput("sensing.velocity_filter", tau, "a time constant >= 0 [s]")
        if not isinstance(self.velocity_from_positions, bool):
            raise InvalidInput(
                "sensing.velocity_from_positions", self.velocity_from_positions, "True or False"
            )

    @property
    def ideal(self) -> bool:
        """The measured state is the current, true one."""
        return not (self.delay_cycles or self.velocity_filter or self.velocity_from_positions)


def ramp_mean(coefficients: Array, duration: float) -> Array:
    """Mean over [0, T] of τ(s) = Σ_j c_j s^j / j! (c: (m, n) Taylor coefficients)."""
    c = np.asarray(coefficients, dtype=float)
    if len(c) == 1:  # a torque held over the cycle (the plain supervisor's): its value
        return np.array(c[0])
    mean: Array = np.dot(mean_weights(len(c), float(duration)), c)
    return mean


@functools.lru_cache(maxsize=64)
def mean_weights(m: int, duration: float) -> Array:
    """(m,) T^j / (j + 1)!: the mean of s^j / j! over [0, T] (read-only, cached)."""
    w = np.array([duration**j / math.factorial(j + 1) for j in range(m)])
    w.setflags(write=False)
    return w


def ramp_value(coefficients: Array, s: float) -> Array:
    """τ(s) = Σ_j c_j s^j / j! [Nm]."""
    return sum(c * s**j / math.factorial(j) for j, c in enumerate(coefficients))  # type: ignore[return-value]


def substep_torques(
    tau_c: ArrayLike,
    tau_rate: ArrayLike | None,
    coefficients: ArrayLike | None,
    n: int,
    period: float,
    substeps: int,
) -> Array:
    """(substeps, n) the exact mean torque [Nm] over each of `substeps` equal parts of a
    cycle of `period` [s], for τ_c held, its ramp τ_c + s τ̇_c, or the polynomial
    Σ_j c_j s^j/j! (`StepReport.torque_coefficients`, which then replaces both).

    Raises:
        InvalidInput: non-finite or wrongly shaped torques."""
    tau = np.asarray(tau_c, dtype=float)
    if tau.shape != (n,) or not np.isfinite(tau).all():
        raise InvalidInput("tau_c", tau, f"{n} finite torques [Nm]")
    if coefficients is not None:
        c = np.atleast_2d(np.asarray(coefficients, dtype=float))
        if c.ndim != 2 or c.shape[1] != n or not np.isfinite(c).all():
            raise InvalidInput("coefficients", c, f"finite (m, {n}) torque coefficients")
    elif tau_rate is None:
        c = tau[None]
    else:
        rate = np.asarray(tau_rate, dtype=float)
        if rate.shape != (n,) or not np.isfinite(rate).all():
            raise InvalidInput("tau_rate", rate, f"{n} finite torque rates [Nm/s]")
        c = np.array((tau, rate))
    return _substep_weights(c.shape[0], float(period), int(substeps)) @ c


@functools.lru_cache(maxsize=64)
def _substep_weights(m: int, period: float, substeps: int) -> Array:
    """(substeps, m) mean of s^j/j! over [i h, (i + 1) h], h = period / substeps:
    ((i+1)^(j+1) − i^(j+1)) h^j / (j+1)! (read-only, cached)."""
    h = period / substeps
    j = np.arange(m)
    fact = np.array([math.factorial(k + 1) for k in j], dtype=float)
    i = np.arange(substeps, dtype=float)[:, None]
    weights = ((i + 1.0) ** (j + 1) - i ** (j + 1)) * h**j / fact
    weights.setflags(write=False)
    return weights


class SensingCompensator:
    """Torque and acceleration history of the last cycles, for `Sensing`'s two uses.

    Each cycle: `observer_torque` and `predict` for the new measurement, then `push` of the
    torque decided in that cycle (its Taylor coefficients over the cycle) and the mean joint
    acceleration the model predicts for it.

    Args:
        robot: the supervisor's model (integrates the delay).
        sensing: the measurement pipeline.
        dt: control period [s].
    """

    def __init__(self, robot: RobotModel, sensing: Sensing, dt: float) -> None:
        self.robot = robot
        self.sensing = sensing
        self.dt = float(dt)
        tau_f = sensing.velocity_filter
        self._alpha = 1.0 if tau_f == 0 else -math.expm1(-self.dt / tau_f)
        self._half = 0.5 * self.dt if sensing.velocity_from_positions else 0.0
        self._kernel = ChainKernel(robot, "sensing_predict")  # the delay bridge's model (ABA)
        self._ideal = sensing.ideal  # (a frozen dataclass)
        # the acceleration kept for ideal sensing, which never reads it (read-only)
        self._zero = np.zeros(robot.n)
        self._zero.setflags(write=False)
        self.reset()

    def reset(self) -> None:
        keep = self.sensing.delay_cycles + 2
        self._torques: deque[Array] = deque(maxlen=keep)  # Taylor coefficients per cycle
        self._means: deque[Array] = deque(maxlen=keep)
        self._accels: deque[Array] = deque(maxlen=keep)
        self._tau_filtered: Array | None = None
        self._lag = np.zeros(self.robot.n)  # true − measured velocity at the sample
        self._pending = False

    @property
    def needs_acceleration(self) -> bool:
        """Whether `push` must be given the model's acceleration (non-ideal sensing only)."""
        return not self.sensing.ideal

    def push(
        self, coefficients: Array, acceleration: Array | None, mean: Array | None = None
    ) -> None:
        """The torque τ(s) = Σ c_j s^j/j! [Nm] applied over the cycle just decided (and its
        mean over the cycle, when known), and the mean joint acceleration [rad/s²] the model
        predicts over it (None: not needed, ideal sensing)."""
        self._torques.append(np.array(coefficients, dtype=float))
        self._means.append(ramp_mean(coefficients, self.dt) if mean is None else mean)
        if acceleration is None:
            if not self._ideal:
                raise InvalidInput("acceleration", None, "the model's mean joint acceleration")
            self._accels.append(self._zero)
        else:
            self._accels.append(np.array(acceleration, float))
        self._pending = True

    def replace_last(self, coefficients: Array, acceleration: Array | None) -> None:
        """Correct the newest `push` (the plant received another torque)."""
        if not self._torques:
            raise InvalidInput("replace_last", None, "a torque pushed before")
        self._torques.pop()
        self._means.pop()
        self._accels.pop()
        self.push(coefficients, acceleration)

    def _back(self, queue: deque[Array], age: int) -> Array | None:
        """The entry `age` cycles before the newest (age 0: the newest), if kept."""
        return queue[-1 - age] if len(queue) > age else None

    def observer_torque(self) -> Array | None:
        """The torque paired with the newest measurement: the mean torque over the interval
        its momentum change spans, shaped by the same filter as q̇ (None: not known yet)."""
        D = self.sensing.delay_cycles
        tau = self._back(self._means, D)
        if tau is not None and self.sensing.velocity_from_positions:
            older = self._back(self._means, D + 1)
            tau = None if older is None else 0.5 * (tau + older)
        if tau is None:
            return None
        if self._alpha == 1.0 or self._tau_filtered is None:
            self._tau_filtered = tau
        else:
            self._tau_filtered = self._tau_filtered + self._alpha * (tau - self._tau_filtered)
        return self._tau_filtered

    def applied_torque(self) -> Array | None:
        """The mean torque over the cycle that ended at the newest measurement's time."""
        return self._back(self._means, self.sensing.delay_cycles)

    def predict(
        self,
        q: Array,
        dq: Array,
        disturbance: Array | None,
        velocity_lag: bool = True,
        owned: bool = False,
    ) -> tuple[Array, Array]:
        """(q, q̇) at the current time from a measurement `delay_cycles` old.

        The velocity lag e = q̇ − q̇_measured follows, per sample and exactly for an
        acceleration a held over each cycle, e ← (1 − α)(e + Δt a) + α c a with α the
        filter's factor and c = Δt/2 for a backward difference (else 0); velocity_lag=False
        skips it (a q̇ that has no lag, e.g. an observer's). The delay is then bridged by two
        midpoint steps per cycle of the model under the applied torques. `owned`: q and q̇
        are float64 arrays of the caller's that the prediction may overwrite (no copy)."""
        if self._ideal:
            return q, dq
        D = self.sensing.delay_cycles
        # one new sample since the last call: the acceleration that moves the lag
        accel = self._back(self._accels, D) if self._pending else None
        self._pending = False
        # the cycles applied since the measurement (none before the first cycle), oldest first
        applied = [self._torques[-1 - age] for age in range(min(D, len(self._torques)) - 1, -1, -1)]
        kernel = self._kernel.entry()
        if kernel is None:
            return self._predict_reference(q, dq, disturbance, applied, accel, velocity_lag)
        coefficients = _stacked(applied, self.robot.n)
        if not owned:
            q, dq = np.array(q, dtype=np.float64), np.array(dq, dtype=np.float64)
        n = self.robot.n
        tau_d = None if disturbance is None else np.ascontiguousarray(disturbance, np.float64)
        kernel(
            n, *coefficients.shape[:2], *self._kernel.model_arguments(), coefficients, tau_d,
            self.dt, self._alpha, self._half, accel, velocity_lag, self._lag, q, dq,
        )  # fmt: skip
        return q, dq

    def _predict_reference(
        self,
        q: Array,
        dq: Array,
        disturbance: Array | None,
        applied: list[Array],
        acceleration: Array | None,
        velocity_lag: bool,
    ) -> tuple[Array, Array]:
        """The prediction of the compiled `sensing_predict` with NumPy and Pinocchio's ABA:
        the lag advanced by the new sample's `acceleration` [rad/s²] (None: none) and added
        to q̇ (`velocity_lag`), then from (q, q̇) [rad, rad/s], for each cycle's torque
        polynomial of `applied` (oldest first), two midpoint steps of Δt/2 of the model
        under it plus the disturbance estimate [Nm] (None: 0)."""
        if acceleration is not None:
            a, alpha = acceleration, self._alpha
            self._lag[...] = (1.0 - alpha) * (self._lag + self.dt * a) + alpha * self._half * a
        if velocity_lag:
            dq = dq + self._lag
        tau_d = np.zeros(self.robot.n) if disturbance is None else disturbance
        h = 0.5 * self.dt
        for coeffs in applied:
            for i in range(2):
                s = i * h
                a1 = self.robot.forward_dynamics(q, dq, ramp_value(coeffs, s) + tau_d)
                qm, dqm = q + 0.5 * h * dq, dq + 0.5 * h * a1
                a2 = self.robot.forward_dynamics(qm, dqm, ramp_value(coeffs, s + 0.5 * h) + tau_d)
                q, dq = q + h * dqm, dq + h * a2
        return q, dq


def _stacked(applied: list[Array], n: int) -> Array:
    """(k, m, n) the torque polynomials of `applied` (each (m_i, n)), the shorter ones
    padded with zero rows (a zero coefficient adds nothing to Σ c_j s^j/j!)."""
    if not applied:
        return np.zeros((0, 1, n))
    if len(applied) == 1:
        return np.ascontiguousarray(applied[0][None], dtype=np.float64)
    m = max(len(c) for c in applied)
    out = np.zeros((len(applied), m, n))
    for i, c in enumerate(applied):
        out[i, : len(c)] = c
    return out


#: how far Coulomb friction of bound F can swing between two instants: from +F to −F
COULOMB_SWING = 2.0


def friction_margin(friction: float | ArrayLike, n: int) -> Array:
    """The bound |τ_d − τ̂_d| ≤ 2F [Nm] per joint that Coulomb friction F [Nm] leaves on any
    disturbance estimate.

    A joint's Coulomb friction takes any value in [−F, F]: while the joint sticks it holds
    whatever torque is needed, and at a reversal or a breakaway it jumps across that
    interval faster than an estimator can follow (an observer sees it within its bandwidth,
    1/ω ≈ 17 ms at ω = 60 rad/s, longer than a plain supervisor's braking). Whatever the
    estimate, it lies within the same interval once it has settled, so the error stays
    within the interval's width 2F.

    Args:
        friction: F [Nm] ≥ 0, one value for every joint or one per joint.
        n: number of joints.

    Raises:
        InvalidInput: negative, non-finite or wrongly sized friction.
    """
    arr = np.asarray(friction, dtype=float)
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.shape != (n,) or not np.isfinite(arr).all() or (arr < 0).any():
        raise InvalidInput("joint_friction", friction, f"a value >= 0 [Nm] or {n} of them")
    margin: Array = COULOMB_SWING * arr
    return margin
