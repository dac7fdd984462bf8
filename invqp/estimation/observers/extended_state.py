"""Extended-state observer: joint velocity and unmodelled torque from encoder positions."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from invqp.estimation.chain_kernel import ChainKernel
from invqp.estimation.observers.estimator import Array, DisturbanceEstimate, DisturbanceEstimator
from invqp.exceptions import InvalidInput
from invqp.robot.model import RobotModel, symmetrised


class ExtendedStateObserver(DisturbanceEstimator):
    """Estimates (q, q̇) and τ_d from measured positions alone, with the model and the
    applied torques: for an arm whose q̇ is a (noisy) difference of encoder positions.

    Per joint, in acceleration coordinates, the state x = (q, v, w) follows
    q̈ = a + w with a = M⁻¹(τ̄ − C q̇ − g − D q̇) the model's acceleration under the mean
    torque τ̄ of the cycle and w the acceleration the model lacks (held constant):

        predict  q⁻ = q + Δt v + Δt²/2 (a + w),  v⁻ = v + Δt (a + w),  w⁻ = w,
        correct  x = x⁻ + L (q_measured − q⁻),

    with L placing the three poles of the error dynamics at e^{−ω Δt} (bandwidth ω). The
    estimate is τ̂_d = M w, so that M⁻¹(τ_c + τ̂_d − n) is the observed acceleration. A
    constant τ_d is estimated without bias; encoder noise σ [rad] reaches v̂ as ~σ√(ω³Δt)
    and w as ~σ√(ω⁵Δt), far below a filtered backward difference of the same lag, and v̂
    has no lag for a correct model: the measured q̇ is not used.

    Args:
        robot: the supervisor's model (own Pinocchio data).
        bandwidth: ω [rad/s] > 0 of the error dynamics (also how fast τ̂_d follows).
        dt: sampling period [s] of the measurements (the control period).
    """

    estimates_state = True

    def __init__(self, robot: RobotModel, bandwidth: float = 60.0, dt: float = 0.002) -> None:
        if not isinstance(robot, RobotModel):
            raise InvalidInput("robot", type(robot).__name__, "an invqp.RobotModel")
        for what, value in (("bandwidth", bandwidth), ("dt", dt)):
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise InvalidInput(what, value, "a value > 0 ([rad/s] and [s])")
        if bandwidth * dt >= 1.0:
            raise InvalidInput("bandwidth", bandwidth, f"ω Δt < 1 (ω < {1.0 / dt:.0f} rad/s)")
        self.robot = robot
        self.bandwidth = float(bandwidth)
        self.dt = float(dt)
        self.data = robot.data  # shared scratch (see NominalController.bind)
        h = self.dt
        self._A = np.array([[1.0, h, h * h / 2], [0.0, 1.0, h], [0.0, 0.0, 1.0]])
        self._B = np.array([h * h / 2, h, 0.0])
        self.gains = self._place(math.exp(-self.bandwidth * h))
        # the model as the compiled step reads it (ABA, CRBA)
        self._kernel = ChainKernel(robot, "extended_state_step")
        self.reset()

    def _place(self, pole: float) -> Array:
        """L such that A − L C A has the triple eigenvalue `pole` (C = [1, 0, 0]).

        The characteristic polynomial is affine in L (a rank-one update): solved exactly."""
        A, CA = self._A, self._A[0]
        base = np.poly(A)
        cols = [np.poly(A - np.outer(e, CA)) - base for e in np.eye(3)]
        target = np.poly([pole, pole, pole])
        return np.linalg.solve(np.array(cols).T[1:], (target - base)[1:])

    def reset(self) -> None:
        self._x: Array | None = None  # (3, n): q, v, w
        self._rate = np.zeros(self.robot.n)
        self._torque = np.zeros(self.robot.n)
        self._M: Array | None = None

    @property
    def state(self) -> tuple[Array, Array]:
        """(q̂ [rad], q̇̂ [rad/s]) at the time of the last measurement."""
        if self._x is None:
            raise InvalidInput("state", None, "an update() before")
        return self._x[0].copy(), self._x[1].copy()

    def update(self, t: float, q: Array, dq: Array, tau: Array | None) -> DisturbanceEstimate:
        if self._x is None or tau is None:  # (re)start: at rest or with the measured q̇
            q = self.robot.check_configuration(q, "q")
            if self._x is None:
                dq = self.robot.check_configuration(dq, "dq")
            return self._restart(q, dq)
        q, tau = _checked(self.robot, q, tau)
        return self._advance(q, tau)

    def _update(self, t: float, q: Array, dq: Array, tau: Array | None) -> DisturbanceEstimate:
        """`update` at a state already checked (q [rad], q̇ [rad/s] finite float64 (n,)
        arrays, as `RobotModel.check_state` gives them) under a torque τ̄ [Nm] that is a
        float64 (n,) array or None: the supervisor's cycle."""
        if self._x is None or tau is None:
            return self._restart(q, dq)
        if not math.isfinite(tau.dot(tau)):  # refused, named by check_configuration
            tau = self.robot.check_configuration(tau, "tau")
        return self._advance(q, tau)

    def _restart(self, q: Array, dq: Array) -> DisturbanceEstimate:
        """(Re)start at the measured q [rad] (and, the first time, q̇ [rad/s], w = 0)."""
        if self._x is None:
            self._x = np.array((q, dq, np.zeros(self.robot.n)))
        else:
            self._x[0] = q
        return DisturbanceEstimate(self._torque.copy(), self._rate.copy())

    def _advance(self, q: Array, tau: Array) -> DisturbanceEstimate:
        """One predict and correct from the checked measurement q [rad] under τ̄ [Nm]."""
        kernel = self._kernel.entry()
        if kernel is None:
            self._step_reference(q, tau)
        else:
            kernel(
                self.robot.n, *self._kernel.model_arguments(), self.gains, self.dt, q, tau,
                self._x, self._torque, self._rate,
            )  # fmt: skip
        return DisturbanceEstimate(self._torque.copy(), self._rate.copy())

    def _step_reference(self, q: Array, tau: Array) -> None:
        """The step of the compiled `extended_state_step` with Pinocchio: predict and
        correct x = (q, v, w) in place from the measured q [rad] under the mean torque τ̄
        [Nm], then τ̂_d = M(q̂) w and its rate (in place)."""
        m, d, robot = self.robot.model, self.data, self.robot
        x = self._x
        assert x is not None
        qh, vh, wh = x
        a = pin.aba(m, d, qh, vh, tau - robot.joint_damping * vh)  # M⁻¹(τ − n)
        pred = self._A @ x + np.outer(self._B, a)
        x[...] = pred + np.outer(self.gains, q - pred[0])
        torque = symmetrised(pin.crba(m, d, x[0])) @ x[2]
        self._rate[...] = (torque - self._torque) / self.dt
        self._torque[...] = torque


def _checked(robot: RobotModel, q: Array, tau: Array) -> tuple[Array, Array]:
    """(q [rad], τ̄ [Nm]) as float arrays of length n, finite (one check for both; the bad
    one named by `RobotModel.check_configuration`)."""
    q_arr = np.ascontiguousarray(q, dtype=np.float64)
    tau_arr = np.ascontiguousarray(tau, dtype=np.float64)
    n = robot.n
    if (
        q_arr.shape != (n,)
        or tau_arr.shape != (n,)
        or not math.isfinite(q_arr.dot(q_arr) + tau_arr.dot(tau_arr))
    ):
        return robot.check_configuration(q, "q"), robot.check_configuration(tau, "tau")
    return q_arr, tau_arr
