"""Generalized-momentum observer (De Luca & Mattone 2005; Haddadin et al. 2017, §5)."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from invqp.estimation.observers.estimator import Array, DisturbanceEstimate, DisturbanceEstimator
from invqp.exceptions import InvalidInput
from invqp.robot.model import RobotModel, symmetrised


class MomentumObserver(DisturbanceEstimator):
    """Estimates the unmodelled joint torque τ_d from the generalized momentum p = M(q) q̇.

    With Ṁ = C + Cᵀ the plant gives ṗ = τ + Cᵀq̇ − g − D q̇ + τ_d, so τ_d is what the measured
    change of p has beyond the model's. The continuous observer
    r = K_O (p − p₀ − ∫(τ + Cᵀq̇ − g − D q̇ + r) dt) obeys ṙ = K_O(τ_d − r): a first-order
    low-pass of τ_d with bandwidth K_O, needing no acceleration. Discrete form, between two
    measurements Δt [s] apart, with τ̄ the mean torque the plant received in between (for the
    augmented supervisor the mean of its ramp, not the value at the start):

        y = (p_k − p_{k−1})/Δt − τ̄ − (β_k + β_{k−1})/2,   β = Cᵀq̇ − g − D q̇,
        r_k = r_{k−1} + (1 − e^{−K_O Δt}) (y − r_{k−1}),

    exact for a constant τ_d (r converges to it as e^{−K_O t}); the rate reported is
    (r_k − r_{k−1})/Δt. An error δ = τ_d − r obeys δ̇ = −K_O δ + τ̇_d: a torque step Δ is
    seen within |Δ| e^{−K_O t}, a ramp at ρ [Nm/s] with a lag ρ/K_O.

    Args:
        robot: the model whose missing torques are estimated (its own Pinocchio data).
        gain: K_O [1/s] > 0 (bandwidth; 100 1/s suits 500 Hz: higher gains pass more
            measurement noise and react to sensing lag).
    """

    def __init__(self, robot: RobotModel, gain: float = 100.0, order: int = 1) -> None:
        self.order = order
        if not isinstance(robot, RobotModel):
            raise InvalidInput("robot", type(robot).__name__, "an invqp.RobotModel")
        if not (isinstance(gain, int | float) and math.isfinite(gain) and gain > 0):
            raise InvalidInput("gain", gain, "an observer bandwidth K_O > 0 [1/s]")
        self.robot = robot
        self.gain = float(gain)
        self.data = robot.data  # shared scratch (see NominalController.bind)
        self.reset()

    def reset(self) -> None:
        n = self.robot.n
        self._r = np.zeros(n)
        self._raw = np.zeros(n)
        self._rate = np.zeros(n)
        self._prev: tuple[float, Array, Array] | None = None  # (t, p, β)

    @property
    def estimate(self) -> DisturbanceEstimate:
        """The current τ̂_d [Nm] and its rate [Nm/s] (copies)."""
        return DisturbanceEstimate(self._r.copy(), self._rate.copy())

    def momentum_terms(self, q: Array, dq: Array) -> tuple[Array, Array]:
        """p = M q̇ [Nm s] and β = Cᵀq̇ − g − D q̇ [Nm] at (q, q̇)."""
        m, d, robot = self.robot.model, self.data, self.robot
        M = symmetrised(pin.crba(m, d, q))
        C = pin.computeCoriolisMatrix(m, d, q, dq)
        g = pin.computeGeneralizedGravity(m, d, q)
        beta = C.T @ dq - g - robot.joint_damping * dq
        return M @ dq, beta

    def update(self, t: float, q: Array, dq: Array, tau: Array | None) -> DisturbanceEstimate:
        q = self.robot.check_configuration(q, "q")
        dq = self.robot.check_configuration(dq, "dq")
        p, beta = self.momentum_terms(q, dq)
        prev, self._prev = self._prev, (float(t), p, beta)
        if tau is None or prev is None:
            return self.estimate
        dt = float(t) - prev[0]
        if not dt > 0:
            raise InvalidInput("t", t, f"a time after the previous update ({prev[0]} s)")
        tau = self.robot.check_configuration(tau, "tau")
        y = (p - prev[1]) / dt - tau - 0.5 * (beta + prev[2])
        a = -math.expm1(-self.gain * dt)
        self._raw = self._raw + a * (y - self._raw)
        old = self._r
        self._r = self._raw if self.order == 1 else old + a * (self._raw - old)
        self._rate = (self._r - old) / dt
        return self.estimate
