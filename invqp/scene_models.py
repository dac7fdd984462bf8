"""The scene file's schema: one pydantic model per section (TOML table).

`SceneFile` is the whole file. Tables with a kind are discriminated unions: robot bodies
and obstacles on `shape`, obstacle motions, controllers and constraints on `type`. Checks
that need the robot (joint counts, frames, joint names, limits) read the `RobotModel` from
the validation context (`invqp.scene_fields.SceneContext`); `invqp.scene.load_scene` loads
the URDF first and passes it. `invqp schema` prints `scene_json_schema()`, and
docs/scenes.md is generated from these models (`python -m invqp.scene_docs`).

Units are SI, in brackets in each key's description.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, Literal, TypeAlias

import numpy as np
from pydantic import (
    BaseModel,
    ConfigDict,
    Discriminator,
    Field,
    PrivateAttr,
    Tag,
    ValidationInfo,
    create_model,
    field_validator,
    model_validator,
)

from invqp.constraints import (
    ApproachSpeedConstraint,
    CartesianSpeedLimit,
    Constraint,
    DistanceConstraint,
    JointPositionLimits,
    JointVelocityLimits,
    TorqueLimits,
)
from invqp.controllers import CartesianImpedance, JointImpedance, NominalController
from invqp.exceptions import InvalidInput
from invqp.geometry import (
    Box,
    Capsule,
    Circular,
    ConvexMesh,
    Cylinder,
    HalfSpace,
    Linear,
    Motion,
    Obstacle,
    RobotBody,
    Shape,
    Sphere,
    Static,
    Waypoints,
    rpy_matrix,
)
from invqp.kinematics import MAX_DEGREE
from invqp.model import RobotModel
from invqp.plugins import load_class, registered
from invqp.qp.registry import available_backends
from invqp.scene_fields import (
    AnyNumbers,
    Bool,
    Choice,
    Count,
    FilePath,
    Frame,
    Int,
    JointVector,
    NaturalInt,
    Negative,
    NonNegative,
    NonZeroVec3,
    PerAxisPositive,
    PerJointNonNegative,
    PerJointPositive,
    Positive,
    PositiveVec3,
    Priority,
    Real,
    ScalarOrListPositive,
    Text,
    Vec3,
    check_existing,
    check_numbers,
    check_scalar_or_list,
    check_string,
    context,
    fail,
    fmt,
)
from invqp.scene_fields import DirPath as DirPath
from invqp.scene_fields import Name as Name
from invqp.scene_fields import Names as Names

SUPERVISOR_TYPES = ("augmented", "plain", "none")
COLLISION_MODES = ("bodies", "urdf")
NOMINAL_RATES = ("model", "measured")
OBSERVERS = ("none", "momentum", "extended_state")
WEIGHTS = ("inverse_inertia", "euclidean")
BODY_SHAPES = ("sphere", "capsule", "box", "cylinder", "mesh")
OBSTACLE_SHAPES = (*BODY_SHAPES, "halfspace")
MOTION_TYPES = ("static", "linear", "waypoints", "circular")
CONTROLLER_TYPES = ("cartesian_impedance", "joint_impedance")
CONSTRAINT_TYPES = (
    "distance",
    "joint_position",
    "joint_velocity",
    "cartesian_speed",
    "approach_speed",
    "torque",
)
#: the type of custom (Python) constraints and controllers
PYTHON = "python"
#: the union tag of entry-point (registered) names
PLUGIN = "registered"

if TYPE_CHECKING:
    SupervisorType: TypeAlias = str
    Collision: TypeAlias = str
    NominalRate: TypeAlias = str
    Observer: TypeAlias = str
    Weight: TypeAlias = str
else:
    SupervisorType = Choice(*SUPERVISOR_TYPES)
    Collision = Choice(*COLLISION_MODES)
    NominalRate = Choice(*NOMINAL_RATES)
    Observer = Choice(*OBSERVERS)
    Weight = Choice(*WEIGHTS)


class SceneModel(BaseModel):
    """A table of a scene file: unknown keys are errors."""

    model_config = ConfigDict(extra="forbid", arbitrary_types_allowed=True)


def _unique(kind: str, name: str, info: ValidationInfo) -> str:
    """`name` not used before by another `kind` in this file (the context remembers)."""
    seen = context(info).seen.setdefault(kind, set())
    if name in seen:
        fail(f"duplicate {kind} name {fmt(name)}")
    seen.add(name)
    return name


# -- shapes ----------------------------------------------------------------------------------

_RADIUS = (Positive, Field(description="radius [m]"))
_LENGTH_CAPSULE = (
    Positive,
    Field(description="length of the segment along the shape's z axis, caps excluded [m]"),
)
_LENGTH_CYLINDER = (Positive, Field(description="length along the shape's z axis [m]"))
#: shape → its keys (annotation, field) in file order
SHAPE_FIELDS: dict[str, dict[str, Any]] = {
    "sphere": {"radius": _RADIUS},
    "capsule": {"radius": _RADIUS, "length": _LENGTH_CAPSULE},
    "box": {"size": (PositiveVec3, Field(description="full side lengths [x, y, z] [m]"))},
    "cylinder": {"radius": _RADIUS, "length": _LENGTH_CYLINDER},
    "mesh": {
        "file": (
            FilePath,
            Field(description="mesh file (STL, OBJ, ...), relative to the scene file"),
        ),
        "scale": (Positive, Field(1.0, description="scale of the mesh's coordinates")),
    },
    "halfspace": {
        "normal": (
            NonZeroVec3,
            Field(description="outward normal [x, y, z] (need not be unit length)"),
        ),
        "offset": (
            Real,
            Field(
                0.0,
                description="the boundary's offset along the unit normal n̂ from the obstacle "
                "frame's origin c: solid where n̂·(x − c) ≤ offset [m]",
            ),
        ),
    },
}


class ShapedModel(SceneModel):
    """A table with a `shape` and its keys (robot body or obstacle)."""

    _mesh: ConvexMesh | None = PrivateAttr(default=None)

    @model_validator(mode="after")
    def _load_mesh(self) -> ShapedModel:
        if getattr(self, "shape", None) == "mesh":
            file: Path = self.file  # type: ignore[attr-defined]
            try:
                self._mesh = ConvexMesh.from_file(file, self.scale)  # type: ignore[attr-defined]
            except InvalidInput as exc:
                fail(f"{exc.expected}, got {fmt(exc.value)}", "file")
            except (ValueError, RuntimeError, OSError) as exc:
                fail(f"cannot load the mesh: {one_line(exc)}", "file")
        return self

    def make_shape(self) -> Shape:
        """The geometry.Shape of this table."""
        d = self.__dict__
        kind = d["shape"]
        if kind == "sphere":
            return Sphere(d["radius"])
        if kind == "capsule":
            return Capsule(d["radius"], d["length"])
        if kind == "cylinder":
            return Cylinder(d["radius"], d["length"])
        if kind == "box":
            return Box(tuple(d["size"]))
        if kind == "mesh":
            assert self._mesh is not None
            return self._mesh
        return HalfSpace(tuple(d["normal"]), d["offset"])

    def rotation(self) -> Any:
        """Rotation matrix of `rpy`."""
        return rpy_matrix(self.__dict__["rpy"])


class BodyModel(ShapedModel):
    """Base of the [[robot.bodies]] tables (one model per shape)."""

    @field_validator("name", check_fields=False)
    @classmethod
    def _unique_name(cls, name: str, info: ValidationInfo) -> str:
        if name in context(info).urdf_body_names:
            fail(f"duplicate body name {fmt(name)} (a URDF collision geometry)")
        return _unique("body", name, info)

    def robot_body(self) -> RobotBody:
        """The geometry.RobotBody."""
        d = self.__dict__
        return RobotBody(
            d["name"],
            d["frame"],
            self.make_shape(),
            offset=np.array(d["offset"]),
            rotation=self.rotation(),
        )


class ObstacleModel(ShapedModel):
    """Base of the [[obstacles]] tables (one model per shape)."""

    @field_validator("name", check_fields=False)
    @classmethod
    def _unique_name(cls, name: str, info: ValidationInfo) -> str:
        return _unique("obstacle", name, info)

    @model_validator(mode="after")
    def _needs_motion(self) -> ObstacleModel:
        if self.__dict__["motion"] is None and self.__dict__["shape"] != "halfspace":
            fail("missing required key ([obstacles.motion] table)", "motion")
        return self

    def obstacle(self) -> Obstacle:
        """The geometry.Obstacle."""
        d = self.__dict__
        motion = d["motion"].build() if d["motion"] is not None else Static(np.zeros(3))
        return Obstacle(d["name"], self.make_shape(), motion, self.rotation())


_ZERO3 = [0.0, 0.0, 0.0]


def _tag(key: str, classify: Callable[[str], str]) -> Callable[[Any], str | None]:
    """A discriminator reading `key` of a table (or model) and mapping it to a union tag."""

    def tag(value: Any) -> str | None:
        raw = value.get(key) if isinstance(value, dict) else getattr(value, key, None)
        return classify(raw) if isinstance(raw, str) else None

    return tag


def _union(members: list[Any], discriminator: Callable[[Any], str | None]) -> Any:
    from typing import Union

    return Annotated[Union[tuple(members)], Discriminator(discriminator)]  # noqa: UP007


def _shape_models(
    base: type[ShapedModel], shapes: tuple[str, ...], head: dict[str, Any], tail: dict[str, Any]
) -> list[Any]:
    members = []
    for kind in shapes:
        fields: dict[str, Any] = {
            **head,
            "shape": (Literal[kind], Field(description="the shape")),  # type: ignore[valid-type]
            **SHAPE_FIELDS[kind],
            **tail,
        }
        title = "".join(p.capitalize() for p in kind.split("_"))
        model = create_model(  # type: ignore[call-overload]
            f"{title}{base.__name__.removesuffix('Model')}",
            __base__=base,
            __doc__=f"{(base.__doc__ or '').split('(')[0].strip()}, shape {kind}.",
            **fields,
        )
        members.append(Annotated[model, Tag(kind)])
    return members


# -- motions ---------------------------------------------------------------------------------


class StaticMotion(SceneModel):
    """[obstacles.motion] type = "static": the obstacle does not move."""

    type: Literal["static"]
    position: Vec3 = Field(description="position [x, y, z] of the obstacle frame [m]")

    def build(self) -> Motion:
        return Static(np.array(self.position))


class LinearMotion(SceneModel):
    """[obstacles.motion] type = "linear": constant velocity from `start` at t = 0."""

    type: Literal["linear"]
    start: Vec3 = Field(description="position at t = 0 [m]")
    velocity: Vec3 = Field(description="constant velocity [m/s]")

    def build(self) -> Motion:
        return Linear(np.array(self.start), np.array(self.velocity))


class WaypointsMotion(SceneModel):
    """[obstacles.motion] type = "waypoints": through `points` at `times`, each segment a
    quintic with zero velocity and acceleration at the waypoints; holds the ends."""

    type: Literal["waypoints"]
    points: list[Vec3] = Field(description="at least 2 points [x, y, z] [m]")
    times: AnyNumbers = Field(description="increasing times, one per point [s]")

    @field_validator("points")
    @classmethod
    def _two(cls, points: list[list[float]]) -> list[list[float]]:
        if len(points) < 2:
            fail(f"must hold at least 2 points, got {len(points)}")
        return points

    @field_validator("times")
    @classmethod
    def _increasing(cls, times: list[float], info: ValidationInfo) -> list[float]:
        points = info.data.get("points")
        if points is not None:
            check_numbers(times, length=len(points), what=" (one per point)")
        for i in range(1, len(times)):
            if times[i] <= times[i - 1]:
                fail(f"must be > times[{i - 1}] = {times[i - 1]:g}, got {times[i]:g}", i)
        return times

    def build(self) -> Motion:
        return Waypoints(np.array(self.points), np.array(self.times))


class CircularMotion(SceneModel):
    """[obstacles.motion] type = "circular": a circle around `center` in the plane
    perpendicular to `axis`, counter-clockwise about it at `angular_velocity`."""

    type: Literal["circular"]
    center: Vec3 = Field(description="centre of the circle [m]")
    radius: Positive = Field(description="radius of the circle [m]")
    angular_velocity: Real = Field(description="angular velocity about `axis` [rad/s]")
    axis: NonZeroVec3 = Field([0.0, 0.0, 1.0], description="axis of the circle's plane")
    phase: Real = Field(0.0, description="angle at t = 0 [rad]")

    def build(self) -> Motion:
        return Circular(
            np.array(self.center),
            self.radius,
            self.angular_velocity,
            np.array(self.axis),
            self.phase,
        )


MotionTable = _union(
    [
        Annotated[StaticMotion, Tag("static")],
        Annotated[LinearMotion, Tag("linear")],
        Annotated[WaypointsMotion, Tag("waypoints")],
        Annotated[CircularMotion, Tag("circular")],
    ],
    _tag("type", lambda v: v),
)

BodyTable = _union(
    _shape_models(
        BodyModel,
        BODY_SHAPES,
        {
            "name": (Name, Field(description="unique name among the robot bodies")),
            "frame": (Frame, Field(description="robot frame the body is attached to")),
        },
        {
            "offset": (Vec3, Field(_ZERO3, description="position of the shape in the frame [m]")),
            "rpy": (
                Vec3,
                Field(_ZERO3, description="orientation in the frame, roll-pitch-yaw [rad]"),
            ),
        },
    ),
    _tag("shape", lambda v: v),
)
ObstacleTable = _union(
    _shape_models(
        ObstacleModel,
        OBSTACLE_SHAPES,
        {"name": (Name, Field(description="unique name among the obstacles"))},
        {
            "rpy": (Vec3, Field(_ZERO3, description="fixed orientation, roll-pitch-yaw [rad]")),
            "motion": (
                MotionTable | None,
                Field(
                    None,
                    description="the obstacle's translation over time (a table; optional for a "
                    "half-space: static at the origin)",
                ),
            ),
        },
    ),
    _tag("shape", lambda v: v),
)


# -- [robot] ---------------------------------------------------------------------------------


class RobotSection(SceneModel):
    """[robot]: the URDF model and the safety geometry attached to it."""

    urdf: FilePath = Field(description="URDF file, relative to the scene file (or absolute)")
    package_dirs: list[DirPath] = Field(
        default_factory=list, description="extra roots for package:// URIs (relative or absolute)"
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


# -- [controller] ----------------------------------------------------------------------------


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


class _CustomPart(BaseModel):
    """A custom class: every key but the ones of the model goes to its constructor."""

    model_config = ConfigDict(extra="allow", arbitrary_types_allowed=True)

    def kwargs(self) -> dict[str, Any]:
        """The constructor's keyword arguments (the table's other keys)."""
        return dict(self.model_extra or {})


def _check_spec(spec: Any, base: type, info: ValidationInfo) -> str:
    text = check_string(spec)
    try:
        load_class(text, base, context(info).base)
    except InvalidInput as exc:
        fail(f"must be {exc.expected}, got {fmt(text)}")
    return text


class PythonController(_CustomPart, ControllerModel):
    """[controller] type = "python": your own invqp.NominalController subclass; the other
    keys of the table are passed to its constructor."""

    model_config = ConfigDict(extra="allow", arbitrary_types_allowed=True)

    type: Literal["python"]
    class_: str = Field(
        alias="class",
        description='"package.module:ClassName" (a module next to the scene file is found too)',
    )

    @field_validator("class_")
    @classmethod
    def _importable(cls, spec: Any, info: ValidationInfo) -> str:
        return _check_spec(spec, NominalController, info)

    def spec(self) -> str:
        return self.class_

    def build(self, robot: RobotModel, q0: Any, search: Path | None = None) -> NominalController:
        cls = load_class(self.spec(), NominalController, search)
        return construct(cls, self.kwargs())  # type: ignore[no-any-return]


class RegisteredController(_CustomPart, ControllerModel):
    """[controller] type = <a name registered by a package> (entry-point group
    "invqp.controllers"); the other keys are passed to the class's constructor."""

    model_config = ConfigDict(extra="allow", arbitrary_types_allowed=True)

    type: str = Field(description="a name of the invqp.controllers entry points")

    def spec(self) -> str:
        return registered("controller")[self.type]

    def build(self, robot: RobotModel, q0: Any, search: Path | None = None) -> NominalController:
        cls = load_class(self.spec(), NominalController, search)
        return construct(cls, self.kwargs())  # type: ignore[no-any-return]


def construct(cls: type, kwargs: dict[str, Any]) -> Any:
    """cls(**kwargs); a wrong keyword is bad input naming the class."""
    try:
        return cls(**kwargs)
    except TypeError as exc:
        raise InvalidInput("class", f"{cls.__module__}:{cls.__qualname__}", str(exc)) from exc


def _classify(builtin: tuple[str, ...], kind: str) -> Callable[[str], str]:
    def classify(value: str) -> str:
        if value in builtin or value == PYTHON:
            return value
        if value in registered(kind):
            return PLUGIN
        return value

    return classify


def controller_types() -> list[str]:
    """Every valid [controller] type here (built-in, "python", registered names)."""
    return [*CONTROLLER_TYPES, PYTHON, *registered("controller")]


def constraint_types() -> list[str]:
    """Every valid [[constraints]] type here (built-in, "python", registered names)."""
    return [*CONSTRAINT_TYPES, PYTHON, *registered("constraint")]


ControllerTable = _union(
    [
        Annotated[CartesianImpedanceController, Tag("cartesian_impedance")],
        Annotated[JointImpedanceController, Tag("joint_impedance")],
        Annotated[PythonController, Tag(PYTHON)],
        Annotated[RegisteredController, Tag(PLUGIN)],
    ],
    _tag("type", _classify(CONTROLLER_TYPES, "controller")),
)


# -- [supervisor] ----------------------------------------------------------------------------


def _default_backend() -> str:
    return "daqp" if "daqp" in available_backends() else "analytic"


class SupervisorSection(SceneModel):
    """[supervisor]: plain or augmented invariance control, its QP and defaults."""

    type: SupervisorType = Field(
        "augmented", description='"augmented", "plain" (v = 0) or "none" (nominal control alone)'
    )
    degree: Count = Field(
        1, description=f"augmentation degree v of the augmented supervisor (1..{MAX_DEGREE})"
    )
    gains: AnyNumbers | None = Field(
        None,
        description="k_0 .. k_{v-1}, one per augmentation degree, > 0 [1/s] (default: 1.0 each)",
    )
    backend: str | None = Field(
        None,
        description='QP backend: "analytic" or a name `invqp backends` lists '
        '(default: "daqp", "analytic" where daqp is missing)',
    )
    gamma: Negative = Field(-1.0, description="default γ < 0 of constraints that set none")
    weight: Weight = Field(
        "inverse_inertia",
        description='norm of the correction: "inverse_inertia" (M⁻¹-weighted) or "euclidean" '
        "(the paper's (7))",
    )
    lookahead: Bool = Field(
        True,
        description="also activate a constraint whose Φ would reach 0 within the cycle under "
        "the nominal input",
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
            check_numbers(
                gains, length=degree, what=" (k_0 .. k_{v-1}, one per augmentation degree)", gt=0
            )
        return check_numbers(gains, gt=0)

    @field_validator("backend")
    @classmethod
    def _usable(cls, backend: Any) -> str:
        name = check_string(backend)
        backends = available_backends()
        if name not in backends:
            fail(f"must be one of the backends usable here: {', '.join(backends)}, got {fmt(name)}")
        return name

    @model_validator(mode="after")
    def _defaults(self) -> SupervisorSection:
        if self.gains is None:
            self.gains = [1.0] * self.degree
        if self.backend is None:
            self.backend = _default_backend()
        return self


# -- [plant] ---------------------------------------------------------------------------------


class PlantSection(SceneModel):
    """[plant]: what the simulated robot adds to the model (all off: an ideal plant).

    The keys are the keyword arguments of invqp.sim.plant.PlantOptions (which also takes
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


# -- [[constraints]] ---------------------------------------------------------------------------


class ConstraintModel(SceneModel):
    """Base of the [[constraints]] tables: the keys every constraint takes."""

    type: str = Field(description="the constraint type (one of the kinds below)")
    name: Name | None = Field(
        None, description="unique name (default: the type; <type>_<index> when it repeats)"
    )
    gamma: Negative | None = Field(
        None, description="γ < 0 of its rows (default: [supervisor].gamma) [unit/sʳ]"
    )
    priority: Priority | None = Field(
        None,
        description="0..5: when the set must be relaxed, rows of a higher priority are "
        "relaxed less (default: torque 3, joint_position 2, distance 1, others 0)",
    )

    @field_validator("name")
    @classmethod
    def _unique_name(cls, name: str, info: ValidationInfo) -> str:
        return _unique("constraint", name, info)

    def common(self) -> dict[str, Any]:
        """name, gamma and priority as keyword arguments."""
        out: dict[str, Any] = {"name": self.name, "gamma": self.gamma}
        if self.priority is not None:
            out["priority"] = self.priority
        return out

    def build(self, bodies: dict[str, RobotBody], search: Path | None = None) -> Constraint:
        """A new (unbound) constraint."""
        raise NotImplementedError


def _existing(names: list[str] | None, valid: list[str], kind: str) -> list[str] | None:
    if names is None:
        return None
    if not names:
        fail(f"must name at least one {kind}")
    check_existing(names, valid, kind)
    return names


class _PairConstraint(ConstraintModel):
    bodies: Names | None = Field(None, description="robot bodies (default: every body)")
    obstacles: Names | None = Field(None, description="obstacles (default: every obstacle)")

    @field_validator("bodies")
    @classmethod
    def _bodies_exist(cls, names: list[str], info: ValidationInfo) -> list[str] | None:
        return _existing(names, context(info).body_names, "body")

    @field_validator("obstacles")
    @classmethod
    def _obstacles_exist(cls, names: list[str], info: ValidationInfo) -> list[str] | None:
        return _existing(names, context(info).obstacle_names, "obstacle")

    @model_validator(mode="after")
    def _something_to_pair(self, info: ValidationInfo) -> _PairConstraint:
        ctx = context(info)
        if not ctx.body_names:
            fail(
                'the scene has no robot bodies (add [[robot.bodies]] or collision = "urdf")',
                "bodies",
            )
        if not ctx.obstacle_names:
            fail("the scene has no obstacles", "obstacles")
        return self

    def chosen(self, bodies: dict[str, RobotBody]) -> list[RobotBody]:
        return [bodies[b] for b in (self.bodies or list(bodies))]


class DistanceConstraintTable(_PairConstraint):
    """[[constraints]] type = "distance": h = r_body + r_obstacle + margin − d ≤ 0 for every
    (body, obstacle) pair (d: distance between the shapes' cores)."""

    type: Literal["distance"]  # type: ignore[assignment]
    margin: NonNegative = Field(0.0, description="safety margin added to the distance [m]")

    def build(self, bodies: dict[str, RobotBody], search: Path | None = None) -> Constraint:
        return DistanceConstraint(
            self.chosen(bodies), self.obstacles, margin=self.margin, **self.common()
        )


class ApproachSpeedConstraintTable(_PairConstraint):
    """[[constraints]] type = "approach_speed": the speed at which each body closes in on
    each obstacle is at most `max_speed`."""

    type: Literal["approach_speed"]  # type: ignore[assignment]
    max_speed: Positive = Field(description="largest approach speed [m/s]")

    def build(self, bodies: dict[str, RobotBody], search: Path | None = None) -> Constraint:
        return ApproachSpeedConstraint(
            self.chosen(bodies), self.max_speed, self.obstacles, **self.common()
        )


class _JointConstraint(ConstraintModel):
    joints: Names | None = Field(None, description="joint names (default: every actuated joint)")

    @field_validator("joints")
    @classmethod
    def _joints_exist(cls, names: list[str], info: ValidationInfo) -> list[str] | None:
        robot = context(info).robot
        if robot is None:
            return names
        return _existing(names, robot.joint_names, "joint")

    def indices(self, robot: RobotModel) -> list[int]:
        return [robot.joint_names.index(j) for j in (self.joints or robot.joint_names)]

    def _per_constraint_joint(
        self, key: str, info: ValidationInfo, gt: float | None = None
    ) -> None:
        """The scalar-or-list `key` has one value per joint of the constraint."""
        robot = context(info).robot
        value = getattr(self, key)
        if robot is None or value is None:
            return
        try:
            check_scalar_or_list(
                value, len(self.indices(robot)), gt=gt, what=" (one per joint of the constraint)"
            )
        except Exception as exc:
            ctx = getattr(exc, "context", None) or {}
            fail(str(ctx.get("message", exc)), key, *ctx.get("sub", ()))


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
        return JointPositionLimits(self.joints, self.lower, self.upper, **self.common())


class JointVelocityConstraintTable(_JointConstraint):
    """[[constraints]] type = "joint_velocity": |q̇| ≤ max_velocity."""

    type: Literal["joint_velocity"]  # type: ignore[assignment]
    max_velocity: ScalarOrListPositive | None = Field(
        None, description="scalar or one per joint of the constraint [rad/s] (default: URDF)"
    )

    @model_validator(mode="after")
    def _count(self, info: ValidationInfo) -> JointVelocityConstraintTable:
        self._per_constraint_joint("max_velocity", info, gt=0)
        return self

    def build(self, bodies: dict[str, RobotBody], search: Path | None = None) -> Constraint:
        return JointVelocityLimits(self.joints, self.max_velocity, **self.common())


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
        self._per_constraint_joint("max_torque", info, gt=0)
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
        return TorqueLimits(self.joints, self.max_torque, **self.common())


class CartesianSpeedConstraintTable(ConstraintModel):
    """[[constraints]] type = "cartesian_speed": the speed of a point of `frame` along each
    of `directions` (world frame) is at most `max_speed`: wᵀṗ ≤ v_max."""

    type: Literal["cartesian_speed"]  # type: ignore[assignment]
    frame: Frame = Field(description="robot frame")
    max_speed: Positive = Field(description="largest speed [m/s]")
    offset: Vec3 = Field(_ZERO3, description="the point in the frame [m]")
    directions: list[NonZeroVec3] | None = Field(
        None,
        description="world directions [x, y, z], normalised (default: ±x, ±y, ±z, a box)",
    )

    @field_validator("directions")
    @classmethod
    def _some(cls, directions: list[list[float]]) -> list[list[float]]:
        if not directions:
            fail("must hold at least one direction [x, y, z]")
        return directions

    def build(self, bodies: dict[str, RobotBody], search: Path | None = None) -> Constraint:
        return CartesianSpeedLimit(
            self.frame, self.max_speed, self.offset, self.directions, **self.common()
        )


class PythonConstraint(_CustomPart, ConstraintModel):
    """[[constraints]] type = "python": your own invqp.Constraint subclass. Its constructor
    gets `name` (and `gamma`, `priority` when set) and the table's other keys."""

    model_config = ConfigDict(extra="allow", arbitrary_types_allowed=True)

    type: Literal["python"]  # type: ignore[assignment]
    class_: str = Field(
        alias="class",
        description='"package.module:ClassName" (a module next to the scene file is found too)',
    )

    @field_validator("class_")
    @classmethod
    def _importable(cls, spec: Any, info: ValidationInfo) -> str:
        return _check_spec(spec, Constraint, info)

    def spec(self) -> str:
        return self.class_

    def common(self) -> dict[str, Any]:
        out: dict[str, Any] = {"name": self.name}
        if self.gamma is not None:
            out["gamma"] = self.gamma
        if self.priority is not None:
            out["priority"] = self.priority
        return out

    def build(self, bodies: dict[str, RobotBody], search: Path | None = None) -> Constraint:
        cls = load_class(self.spec(), Constraint, search)
        return construct(cls, {**self.kwargs(), **self.common()})  # type: ignore[no-any-return]


class RegisteredConstraint(PythonConstraint):
    """[[constraints]] type = <a name registered by a package> (entry-point group
    "invqp.constraints"); like type = "python" without `class`."""

    type: str = Field(description="a name of the invqp.constraints entry points")  # type: ignore[assignment]
    class_: str | None = Field(None, alias="class", exclude=True)  # type: ignore[assignment]

    @field_validator("class_")
    @classmethod
    def _importable(cls, spec: Any, info: ValidationInfo) -> str:
        fail('not a key of a registered constraint (only of type = "python")')

    def spec(self) -> str:
        return registered("constraint")[self.type]


ConstraintTable = _union(
    [
        Annotated[DistanceConstraintTable, Tag("distance")],
        Annotated[JointPositionConstraintTable, Tag("joint_position")],
        Annotated[JointVelocityConstraintTable, Tag("joint_velocity")],
        Annotated[CartesianSpeedConstraintTable, Tag("cartesian_speed")],
        Annotated[ApproachSpeedConstraintTable, Tag("approach_speed")],
        Annotated[TorqueConstraintTable, Tag("torque")],
        Annotated[PythonConstraint, Tag(PYTHON)],
        Annotated[RegisteredConstraint, Tag(PLUGIN)],
    ],
    _tag("type", _classify(CONSTRAINT_TYPES, "constraint")),
)


# -- the file ----------------------------------------------------------------------------------


def default_constraint_names(tables: list[Any]) -> list[str | None]:
    """The default name of each [[constraints]] entry: its type, or <type>_<index> when the
    type repeats (None where the entry has no usable type)."""
    kinds = [t.get("type") if isinstance(t, dict) else None for t in tables]
    out: list[str | None] = []
    for i, kind in enumerate(kinds):
        if not isinstance(kind, str):
            out.append(None)
        else:
            out.append(kind if kinds.count(kind) == 1 else f"{kind}_{i}")
    return out


class SceneFile(SceneModel):
    """A scene file: the robot, its nominal controller, the supervisor, obstacles and
    constraints, and how long and how fast to simulate it."""

    name: Name | None = Field(None, description="scene name (default: the file's stem)")
    description: Text = Field("", description="what the scene shows (first line: `invqp scenes`)")
    duration: Positive = Field(description="simulated time [s]")
    control_rate: Positive = Field(500.0, description="supervisor (control) rate [Hz]")
    physics_substeps: Count = Field(4, description="MuJoCo steps per control cycle")
    robot: RobotSection = Field(description="the robot")
    controller: ControllerTable = Field(description="the nominal controller")  # type: ignore[valid-type]
    supervisor: SupervisorSection = Field(
        default_factory=lambda: SupervisorSection.model_validate({}),
        description="the safety supervisor",
    )
    plant: PlantSection = Field(
        default_factory=lambda: PlantSection.model_validate({}),
        description="the simulated plant (sim only)",
    )
    obstacles: list[ObstacleTable] = Field(  # type: ignore[valid-type]
        default_factory=list, description="obstacles"
    )
    constraints: list[ConstraintTable] = Field(  # type: ignore[valid-type]
        default_factory=list, description="safety constraints"
    )

    @model_validator(mode="before")
    @classmethod
    def _default_names(cls, data: Any) -> Any:
        if not isinstance(data, dict) or not isinstance(data.get("constraints"), list):
            return data
        tables = data["constraints"]
        named = []
        for t, default in zip(tables, default_constraint_names(tables), strict=True):
            if isinstance(t, dict) and "name" not in t and default is not None:
                t = {**t, "name": default}
            named.append(t)
        return {**data, "constraints": named}


def scene_json_schema() -> dict[str, Any]:
    """The JSON Schema of scene files (draft 2020-12), for editors and other tools."""
    schema = SceneFile.model_json_schema(by_alias=True)
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    schema["title"] = "invqp scene file"
    defs = schema["$defs"]
    # registered names are only known here: the schema lists the installed ones
    for model, kind, builtin in (
        ("RegisteredConstraint", "constraint", CONSTRAINT_TYPES),
        ("RegisteredController", "controller", CONTROLLER_TYPES),
    ):
        names = sorted(set(registered(kind)) - {*builtin, PYTHON})
        props = defs[model]["properties"]
        description = props["type"].get("description", "")
        props["type"] = {"enum": names, "description": description} if names else False
        props.pop("class", None)
    return schema


def one_line(exc: BaseException) -> str:
    """A C++ library's (multi-line) error message on one line."""
    text = str(exc)
    if "message:" in text:  # Coal / Pinocchio: "From file: ... message: <what>"
        text = text.split("message:", 1)[1]
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    return "; ".join(lines) or type(exc).__name__
