"""[robot]: the URDF, the start configuration and the robot bodies."""

from __future__ import annotations

import numpy as np
from pydantic import ConfigDict, Field, ValidationInfo, field_validator

from invqp.scene.models.base import Collision, SceneModel
from invqp.scene.models.context import context, fail
from invqp.scene.models.fields import DirPath, FilePath, JointVector, PerJointNonNegative, Real
from invqp.scene.models.shapes import BodyTable


class RobotSection(SceneModel):
    """[robot]: the URDF model and the safety geometry attached to it."""

    urdf: FilePath = Field(
        description="URDF file, relative to the scene file (or absolute), or the package:// URI "
        "of an installed robot description (example-robot-data's, e.g. "
        "package://panda_description/urdf/panda.urdf)"
    )
    package_dirs: list[DirPath] = Field(
        default_factory=list,
        description="extra roots for the package:// URIs inside the URDF (its meshes), "
        "relative or absolute",
    )
    q0: JointVector = Field(description="start configuration, one per actuated joint [rad or m]")
    locked_joints: dict[str, Real] = Field(
        default_factory=dict,
        description="joints frozen out of the model: name = value [rad or m]",
    )
    collision: Collision = Field(
        "bodies",
        description='"bodies": only [[robot.bodies]]; "urdf": also the URDF\'s collision '
        "geometry (spheres, capsules, cylinders, boxes), named after it",
    )
    joint_damping: PerJointNonNegative = Field(
        0.0, description="viscous joint damping known to the model, scalar or per joint [Nms/rad]"
    )
    bodies: list[BodyTable] = Field(  # type: ignore[valid-type]
        default_factory=list, description="safety geometry attached to robot frames"
    )

    @field_validator("q0")
    @classmethod
    def _within_limits(cls, q0: list[float], info: ValidationInfo) -> list[float]:
        robot = context(info).robot
        if robot is None:
            return q0
        for i in range(robot.n):
            lo, hi = robot.lower[i], robot.upper[i]
            if (
                np.isfinite(lo)
                and np.isfinite(hi)
                and lo < hi
                and not lo - 1e-9 <= q0[i] <= hi + 1e-9
            ):
                fail(
                    f"must be within the limits [{lo:g}, {hi:g}] of {robot.joint_names[i]} "
                    f"(radians), got {q0[i]:g}",
                    i,
                )
        return q0


class RobotSource(SceneModel):
    """The keys of [robot] that load the URDF (checked before the rest of the file)."""

    model_config = ConfigDict(extra="ignore")
    urdf: FilePath
    package_dirs: list[DirPath] = Field(default_factory=list)
    locked_joints: dict[str, Real] = Field(default_factory=dict)
    collision: Collision = "bodies"
