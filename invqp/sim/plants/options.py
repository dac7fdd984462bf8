"""The physics and sensing options of the MuJoCo plant (`PlantOptions`) and their checks.

The keys of a scene's ``[plant]`` table are the fields of `PlantOptions` (besides
``physics_substeps``, a top-level key of the scene).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from invqp.exceptions import InvalidInput

Array = NDArray[np.float64]


@dataclass
class PlantOptions:
    """Physics and sensing of the plant (defaults: an ideal, matched plant).

    Attributes:
        physics_substeps: MuJoCo steps per control cycle.
        joint_damping: physical viscous joint damping [Nms/rad], scalar or one per joint
            (MuJoCo joint damping, integrated implicitly).
        joint_friction: Coulomb joint friction [Nm], scalar or per joint (MuJoCo frictionloss).
        armature: rotor inertia added to the diagonal of M [kg m²], scalar or per joint.
        position_noise: standard deviation of Gaussian noise on the measured q [rad].
        velocity_from_positions: q̇ is estimated as the finite difference of consecutive
            measured q (noise included) instead of the true q̇.
        velocity_filter: time constant of a first-order low-pass on the estimated q̇ [s]
            (0: no filter); discretised exactly for a signal held over the cycle.
        delay_cycles: measurements are returned this many control cycles late.
        mass_scale: plant link masses and inertias are scaled by this factor (a model
            mismatch against the supervisor's RobotModel: M and g scale by it exactly).
        seed: seed of the measurement noise (re-applied at each reset).
        gravity: gravity vector of the plant [m/s²].
    """

    physics_substeps: int = 4
    joint_damping: float | Sequence[float] = 0.0
    joint_friction: float | Sequence[float] = 0.0
    armature: float | Sequence[float] = 0.0
    position_noise: float = 0.0
    velocity_from_positions: bool = False
    velocity_filter: float = 0.0
    delay_cycles: int = 0
    mass_scale: float = 1.0
    seed: int = 0
    gravity: Sequence[float] = (0.0, 0.0, -9.81)


def per_joint(value: float | Sequence[float], n: int, what: str) -> Array:
    """A value >= 0 per joint from a scalar or a sequence of n, or InvalidInput."""
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.shape != (n,) or not np.isfinite(arr).all() or np.any(arr < 0):
        raise InvalidInput(what, value, f"a value >= 0 or {n} of them")
    return arr


def check_options(o: PlantOptions) -> None:
    """Refuse options out of range (InvalidInput naming the option and what it takes)."""
    if int(o.physics_substeps) != o.physics_substeps or o.physics_substeps < 1:
        raise InvalidInput("physics_substeps", o.physics_substeps, "an integer >= 1")
    if int(o.delay_cycles) != o.delay_cycles or o.delay_cycles < 0:
        raise InvalidInput("delay_cycles", o.delay_cycles, "an integer >= 0")
    for name in ("position_noise", "velocity_filter"):
        v = float(getattr(o, name))
        if not np.isfinite(v) or v < 0:
            raise InvalidInput(name, v, "a finite value >= 0")
    if not np.isfinite(o.mass_scale) or o.mass_scale <= 0:
        raise InvalidInput("mass_scale", o.mass_scale, "a finite value > 0")
    g = np.asarray(o.gravity, dtype=float)
    if g.shape != (3,) or not np.isfinite(g).all():
        raise InvalidInput("gravity", o.gravity, "three finite numbers")
