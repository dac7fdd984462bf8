"""[plant]: the simulated plant."""

from __future__ import annotations

from typing import Any

from pydantic import Field

from invqp.scene.models.base import SceneModel
from invqp.scene.models.fields import (
    Bool,
    Int,
    NaturalInt,
    NonNegative,
    PerJointNonNegative,
    Positive,
)


class PlantSection(SceneModel):
    """[plant]: what the simulated robot adds to the model (all off: an ideal plant).

    The keys are the keyword arguments of invqp.sim.plants.mujoco.PlantOptions (which also takes
    physics_substeps, a top-level key).
    """

    joint_damping: PerJointNonNegative = Field(
        0.0, description="physical viscous joint damping, scalar or per joint [Nms/rad]"
    )
    joint_friction: PerJointNonNegative = Field(
        0.0, description="Coulomb joint friction (MuJoCo frictionloss), scalar or per joint [Nm]"
    )
    armature: PerJointNonNegative = Field(
        0.0, description="rotor inertia added to the diagonal of M, scalar or per joint [kg m²]"
    )
    position_noise: NonNegative = Field(
        0.0, description="standard deviation of Gaussian noise on the measured q [rad]"
    )
    velocity_from_positions: Bool = Field(
        False, description="q̇ is the finite difference of consecutive measured positions"
    )
    velocity_filter: NonNegative = Field(
        0.0, description="time constant of a first-order low-pass on the estimated q̇ (0: none) [s]"
    )
    delay_cycles: NaturalInt = Field(
        0, description="measurements arrive this many control cycles late"
    )
    mass_scale: Positive = Field(
        1.0, description="plant link masses and inertias scaled by this factor (model mismatch)"
    )
    seed: Int = Field(0, description="seed of the measurement noise")


#: [plant] keys and defaults
PLANT_DEFAULTS: dict[str, Any] = {k: f.default for k, f in PlantSection.model_fields.items()}
