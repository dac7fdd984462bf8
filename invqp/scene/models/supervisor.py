"""[supervisor]: plain or augmented invariance control."""

from __future__ import annotations

import inspect
from typing import Any

from pydantic import Field, ValidationInfo, field_validator, model_validator

from invqp.qp.registry import available_backends, is_available
from invqp.robot.kinematics import MAX_DEGREE
from invqp.scene.models.base import NominalRate, Observer, SceneModel, SupervisorType, Weight
from invqp.scene.models.context import check_length, fail, fmt
from invqp.scene.models.fields import (
    Bool,
    Count,
    Negative,
    NonNegative,
    PerJointNonNegative,
    Positive,
    PositiveNumbers,
    Text,
)
from invqp.supervisor.supervisor import Supervisor


def _supervisor_default(name: str) -> Any:
    """The default of a keyword argument of invqp.Supervisor (one source of truth)."""
    return inspect.signature(Supervisor.__init__).parameters[name].default


def _default_backend() -> str:
    return "daqp" if is_available("daqp") else "analytic"


class SupervisorSection(SceneModel):
    """[supervisor]: plain or augmented invariance control, its QP and defaults."""

    type: SupervisorType = Field(
        "augmented", description='"augmented", "plain" (v = 0) or "none" (nominal control alone)'
    )
    degree: Count = Field(
        1, description=f"augmentation degree v of the augmented supervisor (1..{MAX_DEGREE})"
    )
    gains: PositiveNumbers | None = Field(
        None,
        description="k_0 .. k_{v-1}, one per augmentation degree, > 0 [1/s] (default: 1.0 each)",
    )
    backend: Text | None = Field(
        None,
        description='QP backend: "analytic" or a name `invqp backends` lists '
        '(default: "daqp", "analytic" where daqp is missing)',
    )
    gamma: Negative = Field(-1.0, description="default γ < 0 of constraints that set none")
    weight: Weight = Field(
        _supervisor_default("weight"),
        description='norm of the correction: "inverse_inertia" (M⁻¹-weighted) or "euclidean" '
        "(the paper's (7))",
    )
    lookahead: Bool = Field(
        True,
        description="also activate a constraint whose Φ would reach 0 within the cycle under "
        "the nominal input, and brake one found outside its set (Φ > 0 ≥ h) beyond γ in "
        "proportion to Φ, up to 2γ",
    )
    nominal_rate: NominalRate = Field(
        "model",
        description='τ̇_no of the augmented supervisor from the model ("model") or by '
        'differencing the measured nominal torque ("measured")',
    )
    implicit_nominal: Bool = Field(
        True,
        description="implicit-Euler step of the augmented nominal input (27) (without it the "
        "damping terms of τ̇_no can make the loop unstable at 500 Hz)",
    )
    observer: Observer = Field(
        "none",
        description='disturbance estimate τ̂_d fed into every prediction of q̈: "none", '
        '"momentum" (momentum observer, gain K_O) or "extended_state" (velocity and '
        "disturbance from encoder positions, bandwidth ω)",
    )
    observer_gain: Positive = Field(
        100.0,
        description="the observer's K_O [1/s] (momentum) or bandwidth ω [rad/s] (extended_state)",
    )
    disturbance_rate: Bool = Field(
        True, description="also feed dτ̂_d/dt forward into the joint jerk (augmented)"
    )
    compensate_sensing: Bool = Field(
        True,
        description="pair the observer with torques of the measurements' age and filtering "
        "and predict the state to the current time ([plant] delay_cycles, velocity_filter, "
        "velocity_from_positions); false: use each measurement as the current state",
    )
    disturbance_margin: PerJointNonNegative = Field(
        0.0,
        description="bound on the disturbance estimate's error |τ_d − τ̂_d|, scalar or per "
        "joint [Nm] (0: none): tightens the plain supervisor's bounds and worsens the "
        "augmented Φ by |a_i|ᵀ margin",
    )
    recovery_rate: NonNegative = Field(
        _supervisor_default("recovery_rate"),
        description="λ of the return from inside a constraint (h > 0): such a row also gets "
        "the critically damped return (s + λ)^r h̃ = 0, beyond (26) which only stops h from "
        "growing (0: off) [1/s]",
    )

    @field_validator("degree")
    @classmethod
    def _max_degree(cls, degree: int) -> int:
        if degree > MAX_DEGREE:
            fail(
                f"must be <= {MAX_DEGREE} (the largest augmentation degree supported), got {degree}"
            )
        return degree

    @field_validator("gains")
    @classmethod
    def _one_per_degree(cls, gains: list[float], info: ValidationInfo) -> list[float]:
        degree = info.data.get("degree")
        if degree is not None:
            check_length(gains, degree, " (k_0 .. k_{v-1}, one per augmentation degree)")
        return gains

    @field_validator("backend")
    @classmethod
    def _usable(cls, name: str) -> str:
        if not is_available(name):
            backends = available_backends()
            fail(f"must be one of the backends usable here: {', '.join(backends)}, got {fmt(name)}")
        return name

    @model_validator(mode="after")
    def _defaults(self) -> SupervisorSection:
        if self.gains is None:
            self.gains = [1.0] * self.degree
        if self.backend is None:
            self.backend = _default_backend()
        return self
