"""franky's torque pipeline as the Franka driver models it (measured on franky-sim).

Each cycle libfranka's control loop applies y ← y + a·clip(x − y, ±Δ) to the command x
that `SimpleTorqueMotion.set_torque` published: y is the torque applied the cycle before
(the state's τ_J_d), Δ franky's `max_delta_tau` (its rate limit, applied first) and a the
gain of libfranka's first-order low-pass at `cutoff_frequency`, a = Δt/(Δt + 1/(2π f_c))
(0.386 at 100 Hz: a 5 Nm step takes about 14 cycles). `FrankaPipeline` predicts y, inverts
the low-pass and gives the supervisor the bound under which nothing is clipped.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from invqp.constraints import TorqueRateConstraint
from invqp.exceptions import InvalidInput

Array = NDArray[np.float64]

DT = 0.001  # [s] the Franka's control period (libfranka's 1 kHz loop)
MAX_CUTOFF = 1000.0  # [Hz] libfranka's kMaxCutoffFrequency: no low-pass at or above it


@dataclass(frozen=True)
class FrankaPipeline:
    """What lies between the driver and the joints, and how the driver uses franky.

    Attributes:
        delay_cycles: the state is this many cycles old when the torque computed from it
            starts acting (1 on franky-sim and libfranka: the torque set after reading the
            state of robot time k is sent in the next cycle and acts over [k+1, k+2] ms).
        cutoff_frequency: libfranka's low-pass on the commanded torque [Hz]
            (`Robot.move(..., cutoff_frequency)`; ≥ 1000: off). Default franky's 100.
        max_delta_tau: franky's torque-rate limit per cycle [Nm] (`max_delta_tau`).
        compensate_lowpass: send the command that makes the low-pass output the desired
            torque (the low-pass then adds no lag); False sends the desired torque.
        rate_margin: the `TorqueRateConstraint` row asks this fraction (0, 1] of what the
            shaping lets through unclipped, a Δ/Δt [Nm/s] (the rest covers gravity's change).
        signal_timeout: franky's torque watchdog [s] (None: off; ≥ 0.5 s on a loaded
            machine: franky's 50 ms default trips under load).
        realtime: `RealtimeConfig.Enforce` (a real-time kernel) rather than `Ignore`.
    """

    delay_cycles: int = 1
    cutoff_frequency: float = 100.0
    max_delta_tau: float = 1.0
    compensate_lowpass: bool = True
    rate_margin: float = 0.9
    signal_timeout: float | None = 0.5
    realtime: bool = False

    def __post_init__(self) -> None:
        if not isinstance(self.delay_cycles, int) or self.delay_cycles < 0:
            raise InvalidInput("delay_cycles", self.delay_cycles, "an integer >= 0 [cycles]")
        if not (math.isfinite(self.cutoff_frequency) and self.cutoff_frequency > 0):
            raise InvalidInput("cutoff_frequency", self.cutoff_frequency, "a frequency > 0 [Hz]")
        if not (math.isfinite(self.max_delta_tau) and self.max_delta_tau > 0):
            raise InvalidInput("max_delta_tau", self.max_delta_tau, "a torque step > 0 [Nm]")
        if not (math.isfinite(self.rate_margin) and 0 < self.rate_margin <= 1):
            raise InvalidInput("rate_margin", self.rate_margin, "a fraction in (0, 1]")
        timeout = self.signal_timeout
        if timeout is not None and not (math.isfinite(timeout) and timeout > 0):
            raise InvalidInput("signal_timeout", timeout, "None or a timeout > 0 [s]")

    @property
    def gain(self) -> float:
        """a of libfranka's low-pass y ← y + a (x − y): Δt / (Δt + 1/(2π f_c)) (1: off)."""
        if self.cutoff_frequency >= MAX_CUTOFF:
            return 1.0
        return DT / (DT + 1.0 / (2.0 * math.pi * self.cutoff_frequency))

    @property
    def max_step(self) -> float:
        """The largest change of the applied torque per cycle that is not clipped [Nm]: a·Δ
        (0.386 Nm at franky's defaults)."""
        return self.gain * self.max_delta_tau

    def rate_limit(self) -> TorqueRateConstraint:
        """The supervisor's row for the shaping: |τ̇_c| ≤ margin · a·Δ / Δt [Nm/s]."""
        return TorqueRateConstraint(self.rate_margin * self.max_step / DT, name="franky_rate_limit")

    def shape(self, command: Array, previous: Array) -> Array:
        """The torque the robot applies [Nm] for `command`, after `previous` was applied."""
        step = np.clip(command - previous, -self.max_delta_tau, self.max_delta_tau)
        return previous + self.gain * step

    def step(self, last: Array, echo: Array, desired: Array) -> tuple[Array, Array, Array]:
        """One cycle of `shape` and `command` at once (the driver's loop): the torque applied
        over the cycle under way (`last` command after the `echo`ed one), the command for
        `desired`, and the torque the robot will apply for it [Nm] (new arrays)."""
        d, a = self.max_delta_tau, self.gain
        previous = last - echo
        np.minimum(np.maximum(previous, -d, out=previous), d, out=previous)
        previous *= a
        previous += echo
        step = desired - previous
        if self.compensate_lowpass:
            step *= 1.0 / a
        np.minimum(np.maximum(step, -d, out=step), d, out=step)
        command = previous + step if self.compensate_lowpass else desired.copy()
        step *= a
        return previous, command, previous + step

    def command(self, desired: Array, previous: Array) -> tuple[Array, Array]:
        """(the command to send, the torque the robot will apply) [Nm] for `desired`."""
        if not self.compensate_lowpass:
            return desired, self.shape(desired, previous)
        step = np.clip((desired - previous) / self.gain, -self.max_delta_tau, self.max_delta_tau)
        command = previous + step
        return command, previous + self.gain * step
