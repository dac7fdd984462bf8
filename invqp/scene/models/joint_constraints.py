"""[[constraints]] on joints: joint_position, joint_velocity, torque and torque_rate."""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Literal

import numpy as np
from pydantic import Field, ValidationInfo, field_validator, model_validator
from pydantic_core import PydanticCustomError

from invqp.constraints import (
    Constraint,
    JointPositionConstraint,
    JointVelocityConstraint,
    TorqueConstraint,
    TorqueRateConstraint,
)
from invqp.geometry import RobotBody
from invqp.robot.model import RobotModel
from invqp.scene.models.constraint_model import ConstraintModel, existing
from invqp.scene.models.context import check_length, context, fail
from invqp.scene.models.fields import AnyNumbers, Names, ScalarOrListPositive


class _JointConstraint(ConstraintModel):
    joints: Names | None = Field(None, description="joint names (default: every actuated joint)")

    @field_validator("joints")
    @classmethod
    def _joints_exist(cls, names: list[str], info: ValidationInfo) -> list[str] | None:
        robot = context(info).robot
        if robot is None:
            return names
        return existing(names, robot.joint_names, "joint")

    def indices(self, robot: RobotModel) -> list[int]:
        return [robot.joint_names.index(j) for j in (self.joints or robot.joint_names)]

    def _per_constraint_joint(self, key: str, info: ValidationInfo) -> None:
        """The scalar-or-list `key` has one value per joint of the constraint."""
        robot = context(info).robot
        value = getattr(self, key)
        if robot is None or not isinstance(value, list):
            return
        try:
            check_length(value, len(self.indices(robot)), " (one per joint of the constraint)")
        except PydanticCustomError as exc:
            fail(str((exc.context or {})["message"]), key)


class JointPositionConstraintTable(_JointConstraint):
    """[[constraints]] type = "joint_position": lower ≤ q ≤ upper."""

    type: Literal["joint_position"]  # type: ignore[assignment]
    lower: AnyNumbers | None = Field(
        None, description="lower bounds, one per joint of the constraint [rad] (default: URDF)"
    )
    upper: AnyNumbers | None = Field(
        None, description="upper bounds, one per joint of the constraint [rad] (default: URDF)"
    )

    @model_validator(mode="after")
    def _ordered(self, info: ValidationInfo) -> JointPositionConstraintTable:
        robot = context(info).robot
        if robot is None:
            return self
        self._per_constraint_joint("lower", info)
        self._per_constraint_joint("upper", info)
        idx = self.indices(robot)
        lower = robot.lower[idx] if self.lower is None else np.array(self.lower)
        upper = robot.upper[idx] if self.upper is None else np.array(self.upper)
        for k in range(len(idx)):
            if not lower[k] < upper[k]:
                key = "upper" if self.upper is not None else "lower"
                fail(
                    f"must give lower < upper for {robot.joint_names[idx[k]]}, "
                    f"got lower = {lower[k]:g}, upper = {upper[k]:g}",
                    key,
                    k,
                )
        return self

    def build(self, bodies: dict[str, RobotBody], search: Path | None = None) -> Constraint:
        return JointPositionConstraint(self.joints, self.lower, self.upper, **self.common())


class JointVelocityConstraintTable(_JointConstraint):
    """[[constraints]] type = "joint_velocity": |q̇| ≤ max_velocity."""

    type: Literal["joint_velocity"]  # type: ignore[assignment]
    max_velocity: ScalarOrListPositive | None = Field(
        None, description="scalar or one per joint of the constraint [rad/s] (default: URDF)"
    )

    @model_validator(mode="after")
    def _count(self, info: ValidationInfo) -> JointVelocityConstraintTable:
        self._per_constraint_joint("max_velocity", info)
        return self

    def build(self, bodies: dict[str, RobotBody], search: Path | None = None) -> Constraint:
        return JointVelocityConstraint(self.joints, self.max_velocity, **self.common())


class SceneWarning(UserWarning):
    """A scene value that is allowed but probably not meant."""


class TorqueConstraintTable(_JointConstraint):
    """[[constraints]] type = "torque": |τ_c| ≤ max_torque."""

    type: Literal["torque"]  # type: ignore[assignment]
    max_torque: ScalarOrListPositive | None = Field(
        None, description="scalar or one per joint of the constraint [Nm] (default: URDF effort)"
    )

    @model_validator(mode="after")
    def _count(self, info: ValidationInfo) -> TorqueConstraintTable:
        self._per_constraint_joint("max_torque", info)
        robot = context(info).robot
        if robot is None or self.max_torque is None:
            return self
        idx = self.indices(robot)
        limits = np.broadcast_to(np.asarray(self.max_torque, float), (len(idx),))
        over = [
            f"{robot.joint_names[j]} ({limits[k]:g} > {robot.effort_limit[j]:g} Nm)"
            for k, j in enumerate(idx)
            if 0 < robot.effort_limit[j] < limits[k]
        ]
        if over:
            warnings.warn(
                f"{context(info).file}: constraint {self.name!r}: max_torque is above the "
                f"URDF's effort limit: {', '.join(over)}; the robot cannot deliver it",
                SceneWarning,
                stacklevel=2,
            )
        return self

    def build(self, bodies: dict[str, RobotBody], search: Path | None = None) -> Constraint:
        return TorqueConstraint(self.joints, self.max_torque, **self.common())


class TorqueRateConstraintTable(_JointConstraint):
    """[[constraints]] type = "torque_rate": |τ̇_c| ≤ max_rate, how fast the commanded torque
    may change (plain: a bound on the step of each cycle, |Δτ_c| ≤ max_rate Δt)."""

    type: Literal["torque_rate"]  # type: ignore[assignment]
    max_rate: ScalarOrListPositive = Field(
        description="scalar or one per joint of the constraint [Nm/s]"
    )

    @model_validator(mode="after")
    def _count(self, info: ValidationInfo) -> TorqueRateConstraintTable:
        self._per_constraint_joint("max_rate", info)
        return self

    def build(self, bodies: dict[str, RobotBody], search: Path | None = None) -> Constraint:
        return TorqueRateConstraint(self.max_rate, self.joints, **self.common())
