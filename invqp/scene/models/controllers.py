"""[controller]: one model per nominal controller type."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any, ClassVar, Literal

from pydantic import ConfigDict, Field, Tag

from invqp.controllers import CartesianImpedance, JointImpedance, NominalController
from invqp.robot.model import RobotModel
from invqp.scene.models.base import (
    CONTROLLER_TYPES,
    PLUGIN,
    PYTHON,
    AnyClass,
    SceneModel,
    _classify,
    _ClassSpec,
    _CustomPart,
    _tag,
    _union,
)
from invqp.scene.models.fields import (
    Frame,
    JointVector,
    NonNegative,
    PerAxisPositive,
    PerJointNonNegative,
    PerJointPositive,
    Vec3,
)
from invqp.scene.plugins import registered


class ControllerModel(SceneModel):
    """Base of the [controller] tables."""

    def build(self, robot: RobotModel, q0: Any, search: Path | None = None) -> NominalController:
        """A new (unbound) nominal controller; targets default to the state at q0."""
        raise NotImplementedError


class CartesianImpedanceController(ControllerModel):
    """[controller] type = "cartesian_impedance": (28) of the paper, a spring-damper on the
    position of `frame`, with optional joint, inertial and null-space terms."""

    type: Literal["cartesian_impedance"]
    frame: Frame = Field(description="controlled frame")
    stiffness: PerAxisPositive = Field(description="K_C, scalar or [x, y, z] [N/m]")
    damping: PerAxisPositive = Field(description="D_C, scalar or [x, y, z] [Ns/m]")
    target: Vec3 | None = Field(
        None, description="set point [x, y, z] [m] (default: the frame's position at q0)"
    )
    joint_damping: PerJointNonNegative = Field(
        0.0, description="joint damping D_q, scalar or per joint [Nms/rad]"
    )
    inertial_damping: NonNegative = Field(0.0, description="d_M of the damping −d_M M(q) q̇ [1/s]")
    nullspace_stiffness: PerJointNonNegative = Field(
        0.0, description="posture stiffness K_n in the null space, scalar or per joint [Nm/rad]"
    )
    nullspace_damping: PerJointNonNegative = Field(
        0.0, description="posture damping D_n in the null space, scalar or per joint [Nms/rad]"
    )
    posture: JointVector | None = Field(
        None, description="null-space posture, one per joint [rad] (default: q0)"
    )

    def build(self, robot: RobotModel, q0: Any, search: Path | None = None) -> NominalController:
        if self.target is None:
            position, _ = robot.frame_placement(q0, self.frame)
            target = [float(x) for x in position]
        else:
            target = self.target
        return CartesianImpedance(
            self.frame,
            self.stiffness,
            self.damping,
            target=target,
            joint_damping=self.joint_damping,
            inertial_damping=self.inertial_damping,
            nullspace_stiffness=self.nullspace_stiffness,
            nullspace_damping=self.nullspace_damping,
            posture=list(map(float, q0 if self.posture is None else self.posture)),
        )


class JointImpedanceController(ControllerModel):
    """[controller] type = "joint_impedance": (3) of the paper, a spring-damper per joint."""

    type: Literal["joint_impedance"]
    stiffness: PerJointPositive = Field(description="K, scalar or per joint [Nm/rad]")
    damping: PerJointPositive = Field(description="D, scalar or per joint [Nms/rad]")
    target: JointVector | None = Field(
        None, description="set point, one per joint [rad] (default: q0)"
    )

    def build(self, robot: RobotModel, q0: Any, search: Path | None = None) -> NominalController:
        target = q0 if self.target is None else self.target
        return JointImpedance(self.stiffness, self.damping, target=list(map(float, target)))


class PythonController(_ClassSpec, ControllerModel):
    """[controller] type = "python": your own invqp.NominalController subclass; the other
    keys of the table are passed to its constructor."""

    model_config = ConfigDict(extra="allow", arbitrary_types_allowed=True)

    type: Literal["python"]

    base_class: ClassVar[AnyClass] = NominalController

    def build(self, robot: RobotModel, q0: Any, search: Path | None = None) -> NominalController:
        return self.make(search)  # type: ignore[no-any-return]


class RegisteredController(_CustomPart, ControllerModel):
    """[controller] type = <a name registered by a package> (entry-point group
    "invqp.controllers"); the other keys are passed to the class's constructor."""

    model_config = ConfigDict(extra="allow", arbitrary_types_allowed=True)

    type: str = Field(description="a name of the invqp.controllers entry points")

    base_class: ClassVar[AnyClass] = NominalController
    own_keys: ClassVar[tuple[str, ...]] = ("type",)

    def spec(self) -> str:
        return registered("controller")[self.type]

    def build(self, robot: RobotModel, q0: Any, search: Path | None = None) -> NominalController:
        return self.make(search)  # type: ignore[no-any-return]


ControllerTable = _union(
    [
        Annotated[CartesianImpedanceController, Tag("cartesian_impedance")],
        Annotated[JointImpedanceController, Tag("joint_impedance")],
        Annotated[PythonController, Tag(PYTHON)],
        Annotated[RegisteredController, Tag(PLUGIN)],
    ],
    _tag("type", _classify(CONTROLLER_TYPES, "controller")),
)
