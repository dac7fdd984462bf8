"""An estimate of τ_d supplied from outside (the arm's own external-torque estimate)."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from invqp.estimation.observers.estimator import Array, DisturbanceEstimate, DisturbanceEstimator
from invqp.exceptions import InvalidInput


class ExternalEstimate(DisturbanceEstimator):
    """τ̂_d set by the user each cycle (e.g. a Franka's or a KUKA's torque-sensor estimate).

    Call `set` before `Supervisor.step` (or pass ``disturbance=`` to `step`): the supervisor
    then uses exactly that value; the rate is the backward difference of the values set,
    or the one given.

    Args:
        n: number of joints.
    """

    def __init__(self, n: int) -> None:
        if not isinstance(n, int) or n < 1:
            raise InvalidInput("n", n, "a number of joints >= 1")
        self.n = n
        self.reset()

    def reset(self) -> None:
        self._torque = np.zeros(self.n)
        self._rate = np.zeros(self.n)
        self._last: tuple[float, Array] | None = None
        self._pending: tuple[Array, Array | None] | None = None

    def set(self, torque: ArrayLike, rate: ArrayLike | None = None) -> None:
        """The estimate τ̂_d [Nm] (and optionally dτ̂_d/dt [Nm/s]) for the next update."""
        tau = _vector(torque, self.n, "torque")
        self._pending = (tau, None if rate is None else _vector(rate, self.n, "rate"))

    def update(self, t: float, q: Array, dq: Array, tau: Array | None) -> DisturbanceEstimate:
        if self._pending is not None:
            value, rate = self._pending
            self._pending = None
            if rate is None:
                last = self._last
                dt = t - last[0] if last is not None else 0.0
                rate = (value - last[1]) / dt if last is not None and dt > 0 else np.zeros(self.n)
            self._torque, self._rate = value, rate
            self._last = (t, value)
        return DisturbanceEstimate(self._torque.copy(), self._rate.copy())


def _vector(value: ArrayLike, n: int, what: str) -> Array:
    arr = np.asarray(value, dtype=float)
    if arr.shape != (n,) or not np.isfinite(arr).all():
        raise InvalidInput(what, value, f"{n} finite joint values")
    return np.array(arr)
