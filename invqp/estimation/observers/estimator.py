"""The disturbance-estimator interface: τ̂_d and its rate from measured states and torques.

Convention: the plant follows M q̈ + C q̇ + g + D q̇ = τ_c + τ_d, where τ_d (n,) [Nm] is
every joint torque the model lacks (mass and inertia errors, friction, contact, payload).
An estimate τ̂_d of it enters the supervisor's prediction q̈ = M⁻¹(τ_c + τ̂_d − C q̇ − g − D q̇).
An arm's own "external torque" estimate that is reported with the opposite sign (the torque
the robot exerts on its environment) must be negated before it is given here.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


class DisturbanceEstimate(NamedTuple):
    """One estimate of the unmodelled joint torque.

    Attributes:
        torque: τ̂_d (n,) [Nm].
        rate: dτ̂_d/dt (n,) [Nm/s].
    """

    torque: Array
    rate: Array


class DisturbanceEstimator(ABC):
    """Estimates τ_d each control cycle from the measured state and the applied torque.

    Attributes:
        estimates_state: the estimator also gives (q, q̇) (`state`), which the supervisor
            then uses in place of the measured state; it is given the raw mean torque of
            the cycle (not shaped like a filtered velocity).
    """

    estimates_state: bool = False

    @abstractmethod
    def update(self, t: float, q: Array, dq: Array, tau: Array | None) -> DisturbanceEstimate:
        """The estimate after the measurement (t, q, q̇) [s, rad, rad/s].

        Args:
            tau: the mean joint torque [Nm] the plant received between the previous
                measurement and this one (None: unknown, e.g. before the first cycle: the
                estimator then only (re)starts its reference).
        """

    @abstractmethod
    def reset(self) -> None:
        """Forget every past measurement; the estimate becomes 0."""
