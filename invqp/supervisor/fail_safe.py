"""The fail-safe stop: what the supervisor applies when it cannot keep the arm safe.

Industrial safety controllers stop an arm in a controlled way rather than cut its power
(IEC 60204-1 stop category 1 brakes and then removes power, category 2 brakes and keeps
holding). The supervisor uses the category-2 form, since a torque-controlled arm drops under
gravity without power:

* **brake** — τ* = g(q) − λ M(q) q̇: gravity held, every joint decelerated at the same rate
  λ [1/s] (q̈ ≈ −λ q̇, the inertia-scaled damping of a critically slowed arm; it excites no
  light link more than a heavy one);
* **hold** — once every joint is slower than `hold_speed`, the configuration is latched and
  held by τ* = g(q) + M(q)(λ²/4 (q_hold − q) − λ q̇), critically damped;
* τ* is clipped to the torque limits, and the applied torque moves towards it no faster than
  the torque-rate limit (a drive cannot step its torque), so the stop itself breaks no limit
  that the drive enforces.

The sampled-data loop is stable for λ Δt < 2 (explicit Euler of q̈ = −λ q̇); the default
λ = 10 1/s stops 1 rad/s in about 0.3 s.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from invqp.exceptions import InvalidInput
from invqp.robot.model import RobotModel

Array = NDArray[np.float64]

#: [Nm/s] torque-rate limit of the stop, and of the augmented supervisor's corrections,
#: where no TorqueRateConstraint constraint gives one (20 Nm per cycle at 500 Hz)
DEFAULT_STOP_TORQUE_RATE = 1.0e4


class FailSafeStop:
    """Braking, then holding, within torque and torque-rate limits (category 2 stop).

    Args:
        robot: the robot model.
        dt: control period [s].
        braking_rate: λ [1/s] of the deceleration q̈ = −λ q̇ (λ Δt < 2).
        hold_speed: every joint slower than this [rad/s] → the configuration is held.
        max_torque: (n,) |τ_j| limits [Nm]; inf where none.
        max_rate: (n,) |τ̇_j| limits [Nm/s] of the transition.
    """

    def __init__(
        self,
        robot: RobotModel,
        dt: float,
        braking_rate: float = 10.0,
        hold_speed: float = 0.02,
        max_torque: Array | None = None,
        max_rate: Array | None = None,
    ) -> None:
        if not (np.isfinite(braking_rate) and 0 < braking_rate * dt < 2):
            raise InvalidInput("braking_rate", braking_rate, f"λ > 0 [1/s] with λ Δt < 2 (Δt={dt})")
        if not (np.isfinite(hold_speed) and hold_speed > 0):
            raise InvalidInput("hold_speed", hold_speed, "a speed > 0 [rad/s]")
        n = robot.n
        self.robot = robot
        self.dt = float(dt)
        self.braking_rate = float(braking_rate)
        self.hold_speed = float(hold_speed)
        self.max_torque = np.full(n, np.inf) if max_torque is None else np.asarray(max_torque)
        self.max_rate = (
            np.full(n, DEFAULT_STOP_TORQUE_RATE) if max_rate is None else np.asarray(max_rate)
        )
        if self.max_torque.shape != (n,) or np.any(~(self.max_torque > 0)):
            raise InvalidInput("max_torque", self.max_torque, f"{n} limits > 0 [Nm]")
        if self.max_rate.shape != (n,) or np.any(~(self.max_rate > 0)):
            raise InvalidInput("max_rate", self.max_rate, f"{n} finite rates > 0 [Nm/s]")
        self.reset()

    def reset(self) -> None:
        """Not stopping."""
        self.active = False
        self.reason: str | None = None
        self.started_at: float | None = None
        self.hold: Array | None = None  # the held configuration [rad], once slow

    def trigger(self, t: float, reason: str) -> None:
        """Start the stop at time t [s] (a stop already under way keeps its first reason)."""
        if not self.active:
            self.active = True
            self.reason = reason
            self.started_at = float(t)
            self.hold = None

    def target(self, q: Array, dq: Array, M: Array, gravity: Array) -> Array:
        """τ* [Nm]: the braking (or holding) torque at (q, q̇), clipped to the limits."""
        lam = self.braking_rate
        if self.hold is None and float(np.abs(dq).max()) < self.hold_speed:
            self.hold = q.copy()
        accel = -lam * dq
        if self.hold is not None:
            accel = accel + 0.25 * lam**2 * (self.hold - q)
        tau = gravity + M @ accel
        return np.clip(tau, -self.max_torque, self.max_torque)

    def next_torque(self, tau_now: Array, target: Array) -> Array:
        """The torque one cycle on from `tau_now` [Nm] towards `target`, rate-limited."""
        step = self.max_rate * self.dt
        return tau_now + np.clip(target - tau_now, -step, step)

    def cycle(
        self, tau_now: Array, q: Array, dq: Array, M: Array, gravity: Array, degree: int
    ) -> tuple[Array, Array, Array, Array]:
        """One cycle of the stop from the torque applied now, `tau_now` [Nm]: the torque
        moves, rate-limited, towards the braking (then holding) torque; augmented (degree
        ≥ 1) as a ramp over the cycle, so that it stays continuous. Returns τ_c [Nm], τ̇_c
        [Nm/s], the torque polynomial (degree + 1, n) of the cycle and the torque at its
        end [Nm]."""
        tau_next = self.next_torque(tau_now, self.target(q, dq, M, gravity))
        coefficients = np.zeros((degree + 1, len(tau_now)))
        if degree == 0:
            coefficients[0] = tau_next
            return tau_next, np.zeros(len(tau_now)), coefficients, tau_next
        tau_rate = (tau_next - tau_now) / self.dt
        coefficients[0], coefficients[1] = tau_now, tau_rate
        return tau_now, tau_rate, coefficients, tau_next


class StopRequest(Exception):
    """Inside a cycle: no safe torque; the fail-safe stop takes over (reason: why)."""

    def __init__(self, reason: str) -> None:
        self.reason = reason
        super().__init__(reason)
