"""Generalized-momentum observer (De Luca & Mattone 2005; Haddadin et al. 2017, §5)."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from invqp.estimation.chain_kernel import ChainKernel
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

    The update is one compiled call (`momentum_step`: p and β in one pass over the chain,
    Cᵀq̇ = ∂(½ q̇ᵀ M q̇)/∂q from the subtree momenta, no Pinocchio pass); its reference
    `_step_reference` computes p and β with Pinocchio (`momentum_terms`).

    Args:
        robot: the model whose missing torques are estimated (its own Pinocchio data).
        gain: K_O [1/s] > 0 (bandwidth; 100 1/s suits 500 Hz: higher gains pass more
            measurement noise and react to sensing lag).
        order: 1: τ̂_d is r; 2: r once more through the same low-pass
            (r₂ ← r₂ + (1 − e^{−K_O Δt})(r − r₂): less noise, twice the lag).
    """

    def __init__(self, robot: RobotModel, gain: float = 100.0, order: int = 1) -> None:
        if order not in (1, 2) or isinstance(order, bool):
            raise InvalidInput("order", order, "1 (a first-order low-pass of τ_d) or 2")
        self.order = int(order)
        if not isinstance(robot, RobotModel):
            raise InvalidInput("robot", type(robot).__name__, "an invqp.RobotModel")
        if not (isinstance(gain, int | float) and math.isfinite(gain) and gain > 0):
            raise InvalidInput("gain", gain, "an observer bandwidth K_O > 0 [1/s]")
        self.robot = robot
        self.gain = float(gain)
        self.data = robot.data  # shared scratch (see NominalController.bind)
        self._kernel = ChainKernel(robot, "momentum_step")  # the model as the kernel reads it
        self.reset()

    def reset(self) -> None:
        n = self.robot.n
        self._r = np.zeros(n)
        self._raw = np.zeros(n)
        self._rate = np.zeros(n)
        self._terms = np.zeros((2, n))  # (p, β) at the previous measurement
        self._t: float | None = None  # its time [s] (None: no measurement yet)

    @property
    def estimate(self) -> DisturbanceEstimate:
        """The current τ̂_d [Nm] and its rate [Nm/s] (copies)."""
        return DisturbanceEstimate(self._r.copy(), self._rate.copy())

    def momentum_terms(self, q: Array, dq: Array) -> tuple[Array, Array]:
        """p = M q̇ [Nm s] and β = Cᵀq̇ − g − D q̇ [Nm] at (q, q̇), with Pinocchio."""
        m, d, robot = self.robot.model, self.data, self.robot
        M = symmetrised(pin.crba(m, d, q))
        C = pin.computeCoriolisMatrix(m, d, q, dq)
        g = pin.computeGeneralizedGravity(m, d, q)
        beta = C.T @ dq - g - robot.joint_damping * dq
        return M @ dq, beta

    def update(self, t: float, q: Array, dq: Array, tau: Array | None) -> DisturbanceEstimate:
        q, dq = self.robot.check_state(q, dq)
        return self._step(t, q, dq, tau)

    def _update(self, t: float, q: Array, dq: Array, tau: Array | None) -> DisturbanceEstimate:
        """`update` at a state already checked (q [rad], q̇ [rad/s] finite float64 (n,)
        arrays, as `RobotModel.check_state` gives them) under a torque τ̄ [Nm] that is a
        float64 (n,) array or None: the supervisor's cycle."""
        return self._step(t, q, dq, tau, checked=True)

    def _step(
        self, t: float, q: Array, dq: Array, tau: Array | None, checked: bool = False
    ) -> DisturbanceEstimate:
        """The update at a checked state; τ̄ [Nm] checked here (only for finite values
        when `checked`: a float64 (n,) array already)."""
        t = float(t)
        dt = 0.0
        if tau is not None and self._t is not None:
            dt = t - self._t
            if not dt > 0:
                raise InvalidInput("t", t, f"a time after the previous update ({self._t} s)")
            if not (checked and math.isfinite(tau.dot(tau))):
                tau = self.robot.check_configuration(tau, "tau")
        else:
            tau = None  # (re)start: only the terms of this measurement
        kernel = self._kernel.entry()
        if kernel is None:
            self._step_reference(q, dq, tau, dt)
        else:
            kernel(
                self.robot.n, *self._kernel.model_arguments(), self.gain, dt, self.order, q,
                dq, tau, self._terms, self._raw, self._r, self._rate,
            )  # fmt: skip
        self._t = t
        return self.estimate

    def _step_reference(self, q: Array, dq: Array, tau: Array | None, dt: float) -> None:
        """The update of the compiled `momentum_step` with Pinocchio: p and β at the
        measurement (q [rad], q̇ [rad/s]) replace the previous ones (`_terms`); with the
        mean torque τ̄ [Nm] of the dt [s] since the previous measurement (None: none, only
        the terms), the discrete update above of the raw estimate, τ̂_d and its rate (in
        place)."""
        p, beta = self.momentum_terms(q, dq)
        if tau is not None:
            y = (p - self._terms[0]) / dt - tau - 0.5 * (beta + self._terms[1])
            a = -math.expm1(-self.gain * dt)
            self._raw[...] = self._raw + a * (y - self._raw)
            old = self._r.copy()
            self._r[...] = self._raw if self.order == 1 else old + a * (self._raw - old)
            self._rate[...] = (self._r - old) / dt
        self._terms[0], self._terms[1] = p, beta
