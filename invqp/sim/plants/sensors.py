"""Joint sensing of a simulated plant: encoder noise, q̇ from positions, a filter, a delay.

Plant-agnostic (the MuJoCo and the Pinocchio plants share it); the supervisor is told the
same pipeline through `invqp.Sensing` and makes up for it (`invqp.estimation.sensing`).
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


class JointSensor:
    """Turns the true (q, q̇) sampled once per control cycle into what a controller reads.

    Args:
        n: number of joints.
        period: control period [s] (the sampling period).
        position_noise: standard deviation of Gaussian noise on q [rad].
        velocity_from_positions: q̇ = (q_k − q_{k−1})/period of the noisy q (the true q̇ at
            the first sample).
        velocity_filter: time constant [s] of a first-order low-pass on q̇ (0: none),
            q̇_f ← q̇_f + (1 − e^{−period/τ})(q̇ − q̇_f).
        delay_cycles: readings are this many samples old (the first one is repeated until
            enough have been taken).
        seed: seed of the noise (re-applied at each reset).
    """

    def __init__(
        self,
        n: int,
        period: float,
        position_noise: float = 0.0,
        velocity_from_positions: bool = False,
        velocity_filter: float = 0.0,
        delay_cycles: int = 0,
        seed: int = 0,
    ) -> None:
        self.n, self.period = n, float(period)
        self.position_noise = float(position_noise)
        self.velocity_from_positions = bool(velocity_from_positions)
        self._alpha = 1.0 if velocity_filter <= 0 else -math.expm1(-period / velocity_filter)
        self.delay_cycles = int(delay_cycles)
        self.seed = seed
        self.reset()

    @property
    def exact(self) -> bool:
        """Readings are the true current state."""
        return not (
            self.position_noise
            or self.velocity_from_positions
            or self._alpha != 1.0
            or self.delay_cycles
        )

    def reset(self) -> None:
        """Forget every sample; noise re-seeded."""
        self._rng = np.random.default_rng(self.seed)
        self._q_prev: Array | None = None
        self._dq_filt: Array | None = None
        self._buffer: deque[tuple[Array, Array]] = deque(maxlen=self.delay_cycles + 1)

    def sample(self, q: Array, dq: Array) -> None:
        """Take the reading of the true state (q [rad], q̇ [rad/s]) at a sampling instant."""
        q = np.array(q, dtype=float)
        if self.position_noise > 0:
            q += self._rng.normal(0.0, self.position_noise, self.n)
        if self.velocity_from_positions and self._q_prev is not None:
            v = (q - self._q_prev) / self.period
        else:
            v = np.array(dq, dtype=float)
        self._q_prev = q
        if self._dq_filt is not None and self._alpha != 1.0:
            v = self._dq_filt + self._alpha * (v - self._dq_filt)
        self._dq_filt = v
        self._buffer.append((q, v.copy()))
        while len(self._buffer) < self.delay_cycles + 1:
            self._buffer.appendleft(self._buffer[0])

    def read(self) -> tuple[Array, Array]:
        """The reading (q, q̇) `delay_cycles` samples old (copies)."""
        q, dq = self._buffer[0]
        return q.copy(), dq.copy()
