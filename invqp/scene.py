"""Scene files (TOML): parse, validate everything before anything runs, build the parts.

`load_scene` reads a scene file (schema: /work/shared/INTERFACE.md, "Scene files", plus the
additions below), checks every key, type, unit and name — the URDF is loaded once for the
names, joint counts and frames — and returns a `Scene` whose `build_*` methods make the
robot model, nominal controller, constraints and supervisor. Every problem is a
`SceneError` whose text names the file, the key path and what was expected:

    scenes/x.toml: obstacles[1].radius: must be > 0, got -0.2

Array indices in key paths count from 0 (``obstacles[1]`` is the second ``[[obstacles]]``).

Schema (``*`` = required; defaults after ``=``)::

    name = <file stem>           description = ""      duration* [s] > 0
    control_rate = 500.0 [Hz] > 0                      physics_substeps = 4 (int >= 1)

    [robot]      urdf* (relative to the scene file), package_dirs = [], q0* (one per
                 actuated joint), locked_joints = {}, collision = "bodies" | "urdf",
                 joint_damping = 0.0 [Nms/rad] (scalar or one per joint, >= 0)
    [[robot.bodies]]  name*, frame*, shape* (sphere | capsule | box | cylinder | mesh),
                 shape keys, offset = [0, 0, 0], rpy = [0, 0, 0]
    [controller] type* = "cartesian_impedance" | "joint_impedance", stiffness*, damping*,
                 target (default: the frame's position at q0 / q0);
                 cartesian only: frame*, joint_damping = 0.0, inertial_damping = 0.0 [1/s],
                 nullspace_stiffness = 0.0, nullspace_damping = 0.0, posture (default q0)
    [supervisor] type = "augmented" | "plain" | "none", degree = 1, gains = [1.0]*degree,
                 backend = "daqp" (or "analytic" without daqp), gamma = -1.0,
                 weight = "inverse_inertia" | "euclidean"
    [plant]      joint_damping = 0.0, joint_friction = 0.0, armature = 0.0 (scalars or one
                 per joint, >= 0),
                 position_noise = 0.0, velocity_from_positions = false,
                 velocity_filter = 0.0, delay_cycles = 0, mass_scale = 1.0, seed = 0
    [[obstacles]] name*, shape* (... | halfspace), shape keys, rpy = [0, 0, 0],
                 motion (a table; optional for a half-space: static at the origin)
    [obstacles.motion] type*: static (position*) | linear (start*, velocity*) |
                 waypoints (points*, times*) |
                 circular (center*, radius*, angular_velocity*, axis = [0, 0, 1], phase = 0)
    [[constraints]] type*, name = <type> (<type>_<index> when the type repeats),
                 gamma (< 0), priority (int) and per type:
                 distance (bodies, obstacles, margin = 0.0), approach_speed (bodies,
                 obstacles, max_speed*), joint_position (joints, lower, upper),
                 joint_velocity (joints, max_velocity), torque (joints, max_torque),
                 cartesian_speed (frame*, max_speed*, offset, directions)

Shape keys: sphere (radius), capsule and cylinder (radius, length), box (size = [x, y, z]),
mesh (file, relative to the scene file; scale = 1.0), halfspace (normal, offset = 0.0).
"""

from __future__ import annotations

import json
import math
import re
import tomllib
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import coal
import numpy as np
from numpy.typing import NDArray

from invqp.constraints import (
    ApproachSpeedConstraint,
    CartesianSpeedLimit,
    Constraint,
    DistanceConstraint,
    JointPositionLimits,
    JointVelocityLimits,
    TorqueLimits,
    TorqueRateLimit,
)
from invqp.controllers import CartesianImpedance, JointImpedance, NominalController
from invqp.exceptions import InvalidInput, InvqpError, UnknownName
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
from invqp.observers import DisturbanceEstimator, ExtendedStateObserver, MomentumObserver
from invqp.qp.registry import available_backends
from invqp.sensing import Sensing
from invqp.supervisor import Supervisor

Array = NDArray[np.float64]

SUPERVISOR_TYPES = ("augmented", "plain", "none")
CONTROLLER_TYPES = ("cartesian_impedance", "joint_impedance")
COLLISION_MODES = ("bodies", "urdf")
NOMINAL_RATES = ("model", "measured")
OBSERVERS = ("none", "momentum", "extended_state")
WEIGHTS = ("inverse_inertia", "euclidean")
BODY_SHAPES = ("sphere", "capsule", "box", "cylinder", "mesh")
OBSTACLE_SHAPES = (*BODY_SHAPES, "halfspace")
MOTION_TYPES = ("static", "linear", "waypoints", "circular")
CONSTRAINT_TYPES = (
    "distance",
    "joint_position",
    "joint_velocity",
    "cartesian_speed",
    "approach_speed",
    "torque",
    "torque_rate",
)

_TOP_KEYS = (
    "name",
    "description",
    "duration",
    "control_rate",
    "physics_substeps",
    "robot",
    "controller",
    "supervisor",
    "plant",
    "obstacles",
    "constraints",
)
_ROBOT_KEYS = ("urdf", "package_dirs", "q0", "locked_joints", "collision", "joint_damping")
_ROBOT_KEYS_ALL = (*_ROBOT_KEYS, "bodies")
_SHAPE_KEYS: dict[str, tuple[str, ...]] = {
    "sphere": ("radius",),
    "capsule": ("radius", "length"),
    "box": ("size",),
    "cylinder": ("radius", "length"),
    "mesh": ("file", "scale"),
    "halfspace": ("normal", "offset"),
}
_MOTION_KEYS: dict[str, tuple[str, ...]] = {
    "static": ("position",),
    "linear": ("start", "velocity"),
    "waypoints": ("points", "times"),
    "circular": ("center", "radius", "angular_velocity", "axis", "phase"),
}
_CONTROLLER_KEYS: dict[str, tuple[str, ...]] = {
    "cartesian_impedance": (
        "frame",
        "stiffness",
        "damping",
        "target",
        "joint_damping",
        "inertial_damping",
        "nullspace_stiffness",
        "nullspace_damping",
        "posture",
    ),
    "joint_impedance": ("stiffness", "damping", "target"),
}
_SUPERVISOR_KEYS = (
    "type",
    "degree",
    "gains",
    "backend",
    "gamma",
    "weight",
    "lookahead",
    "nominal_rate",
    "observer",
    "observer_gain",
    "disturbance_rate",
    "compensate_sensing",
    "disturbance_margin",
)
_CONSTRAINT_KEYS: dict[str, tuple[str, ...]] = {
    "distance": ("bodies", "obstacles", "margin"),
    "approach_speed": ("bodies", "obstacles", "max_speed"),
    "joint_position": ("joints", "lower", "upper"),
    "joint_velocity": ("joints", "max_velocity"),
    "torque": ("joints", "max_torque"),
    "torque_rate": ("joints", "max_rate"),
    "cartesian_speed": ("frame", "max_speed", "offset", "directions"),
}
_CONSTRAINT_COMMON = ("type", "name", "gamma", "priority")

#: [plant] keys and defaults: keyword arguments of invqp.sim.plant.PlantOptions (which also
#: takes physics_substeps, a top-level key here)
PLANT_DEFAULTS: dict[str, float | int | bool] = {
    "joint_damping": 0.0,
    "joint_friction": 0.0,
    "armature": 0.0,
    "position_noise": 0.0,
    "velocity_from_positions": False,
    "velocity_filter": 0.0,
    "delay_cycles": 0,
    "mass_scale": 1.0,
    "seed": 0,
}

_MISSING: Any = object()


# -- the error ---------------------------------------------------------------------------


class SceneError(InvalidInput):
    """A scene file that cannot be right.

    Attributes:
        file: the scene file, as given to `load_scene`.
        key: key path of the offending value, e.g. "obstacles[1].radius" ("" for the file).
        message: what is wrong and what was expected.
    """

    def __init__(self, file: str | Path, key: str, message: str) -> None:
        self.file = str(file)
        self.key = key
        self.message = message
        self.what = key
        self.value = None
        self.expected = message
        text = f"{self.file}: {key}: {message}" if key else f"{self.file}: {message}"
        Exception.__init__(self, text)

    def __str__(self) -> str:
        return str(self.args[0])

    def __reduce__(self) -> tuple[Any, ...]:
        return (type(self), (self.file, self.key, self.message))


def _fmt(value: Any, limit: int = 80) -> str:
    """A value as TOML would spell it (bounded length), for messages."""
    if isinstance(value, bool):
        text = "true" if value else "false"
    elif isinstance(value, str):
        text = json.dumps(value)
    elif isinstance(value, dict):
        text = "{" + ", ".join(f"{k} = {_fmt(v, limit)}" for k, v in value.items()) + "}"
    elif isinstance(value, np.ndarray):
        text = _fmt(value.tolist(), limit)
    elif isinstance(value, list | tuple):
        text = "[" + ", ".join(_fmt(v, limit) for v in value) + "]"
    else:
        text = str(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _one_line(exc: BaseException) -> str:
    """A C++ library's (multi-line) error message on one line."""
    text = str(exc)
    if "message:" in text:  # Coal / Pinocchio: "From file: ... message: <what>"
        text = text.split("message:", 1)[1]
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    return "; ".join(lines) or type(exc).__name__


def _join(prefix: str, key: str | int) -> str:
    if isinstance(key, int):
        return f"{prefix}[{key}]"
    return f"{prefix}.{key}" if prefix else key


# -- typed reading with key paths -----------------------------------------------------------


class _Reader:
    """Typed getters that raise SceneError naming the file and the key path."""

    def __init__(self, file: str) -> None:
        self.file = file

    def error(self, key: str, message: str) -> SceneError:
        return SceneError(self.file, key, message)

    @contextmanager
    def at(self, key: str) -> Iterator[None]:
        """Re-raise errors of deeper constructors as SceneError at `key`."""
        try:
            yield
        except SceneError:
            raise
        except UnknownName as exc:
            raise self.error(key, str(exc)) from exc
        except InvalidInput as exc:
            raise self.error(key, f"{exc.what}: {exc.expected}, got {_fmt(exc.value)}") from exc
        except InvqpError as exc:
            raise self.error(key, str(exc)) from exc
        except (ValueError, RuntimeError, OSError) as exc:  # Pinocchio, Coal, file system
            raise self.error(key, _one_line(exc)) from exc

    # tables
    def table(self, value: Any, key: str) -> dict[str, Any]:
        if not isinstance(value, dict):
            raise self.error(key, f"must be a table, got {_fmt(value)}")
        return value

    def tables(self, value: Any, key: str) -> list[dict[str, Any]]:
        if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
            raise self.error(key, f"must be an array of tables ([[{key}]]), got {_fmt(value)}")
        return value

    def keys(self, table: dict[str, Any], prefix: str, allowed: Sequence[str]) -> None:
        for k in table:
            if k not in allowed:
                raise self.error(
                    _join(prefix, k), f"unknown key; allowed keys: {', '.join(allowed)}"
                )

    def get(self, table: dict[str, Any], prefix: str, key: str, default: Any = _MISSING) -> Any:
        if key in table:
            return table[key]
        if default is _MISSING:
            raise self.error(_join(prefix, key), "missing required key")
        return default

    # scalars
    def number(
        self,
        value: Any,
        key: str,
        *,
        gt: float | None = None,
        ge: float | None = None,
        lt: float | None = None,
    ) -> float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.error(key, f"must be a number, got {_fmt(value)}")
        x = float(value)
        if not math.isfinite(x):
            raise self.error(key, f"must be a finite number, got {_fmt(value)}")
        if gt is not None and not x > gt:
            raise self.error(key, f"must be > {gt:g}, got {_fmt(value)}")
        if ge is not None and not x >= ge:
            raise self.error(key, f"must be >= {ge:g}, got {_fmt(value)}")
        if lt is not None and not x < lt:
            raise self.error(key, f"must be < {lt:g}, got {_fmt(value)}")
        return x

    def integer(self, value: Any, key: str, *, ge: int | None = None) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(key, f"must be an integer, got {_fmt(value)}")
        if ge is not None and value < ge:
            raise self.error(key, f"must be >= {ge}, got {_fmt(value)}")
        return int(value)

    def string(self, value: Any, key: str) -> str:
        if not isinstance(value, str):
            raise self.error(key, f"must be a string, got {_fmt(value)}")
        return value

    def name(self, value: Any, key: str) -> str:
        text = self.string(value, key)
        if not text.strip():
            raise self.error(key, "must be a non-empty name")
        return text

    def boolean(self, value: Any, key: str) -> bool:
        if not isinstance(value, bool):
            raise self.error(key, f"must be true or false, got {_fmt(value)}")
        return value

    def choice(self, value: Any, key: str, options: Sequence[str]) -> str:
        text = self.string(value, key)
        if text not in options:
            raise self.error(key, f"must be one of {', '.join(options)}, got {_fmt(value)}")
        return text

    # arrays
    def array(self, value: Any, key: str) -> list[Any]:
        if not isinstance(value, list):
            raise self.error(key, f"must be an array, got {_fmt(value)}")
        return value

    def numbers(
        self,
        value: Any,
        key: str,
        *,
        length: int | None = None,
        what: str = "",
        gt: float | None = None,
        ge: float | None = None,
    ) -> list[float]:
        items = self.array(value, key)
        if length is not None and len(items) != length:
            raise self.error(
                key, f"must have {length} values{what}, got {len(items)}: {_fmt(value)}"
            )
        return [self.number(v, _join(key, i), gt=gt, ge=ge) for i, v in enumerate(items)]

    def vector3(self, value: Any, key: str, *, nonzero: bool = False) -> list[float]:
        vec = self.numbers(value, key, length=3, what=" [x, y, z]")
        if nonzero and not any(vec):
            raise self.error(key, f"must be a non-zero vector, got {_fmt(value)}")
        return vec

    def scalar_or_list(
        self,
        value: Any,
        key: str,
        length: int,
        *,
        gt: float | None = None,
        ge: float | None = None,
        what: str = "",
    ) -> float | list[float]:
        if isinstance(value, list):
            return self.numbers(value, key, length=length, what=what, gt=gt, ge=ge)
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.error(
                key, f"must be a number or an array of {length} numbers, got {_fmt(value)}"
            )
        return self.number(value, key, gt=gt, ge=ge)

    def names(self, value: Any, key: str) -> list[str]:
        items = self.array(value, key)
        out = [self.name(v, _join(key, i)) for i, v in enumerate(items)]
        for i, v in enumerate(out):
            if v in out[:i]:
                raise self.error(_join(key, i), f"duplicate name {_fmt(v)}")
        return out

    def existing(self, names: Sequence[str], valid: Sequence[str], key: str, kind: str) -> None:
        for i, nm in enumerate(names):
            if nm not in valid:
                raise self.error(
                    _join(key, i),
                    f"unknown {kind} {_fmt(nm)}; valid {kind}s: {', '.join(valid) or '(none)'}",
                )

    def frame(self, value: Any, key: str, model: RobotModel) -> str:
        """An existing frame name of the robot."""
        name = self.name(value, key)
        if not model.model.existFrame(name):
            raise self.error(
                key, f"unknown frame {_fmt(name)}; valid frames: {', '.join(model.frame_names)}"
            )
        return name

    def path(self, value: Any, key: str, base: Path, *, directory: bool = False) -> Path:
        text = self.name(value, key)
        p = Path(text).expanduser()
        p = (p if p.is_absolute() else base / p).resolve()
        if directory and not p.is_dir():
            raise self.error(key, f"must be an existing directory, got {_fmt(text)} ({p})")
        if not directory and not p.is_file():
            raise self.error(key, f"file not found: {_fmt(text)} ({p})")
        return p


# -- settings ------------------------------------------------------------------------------


@dataclass
class RobotSettings:
    """[robot]: the URDF model and the safety geometry attached to it.

    Attributes:
        urdf: absolute path of the URDF.
        package_dirs: absolute roots for package:// URIs.
        q0: start configuration (n,) [rad] of the actuated joints.
        locked_joints: joints frozen out of the model, name → value [rad or m].
        collision: "bodies" or "urdf" (bodies also holds the URDF collision geometry).
        joint_damping: viscous joint damping known to the model [Nms/rad].
        bodies: every robot body (from [[robot.bodies]], then the URDF's).
    """

    urdf: Path
    package_dirs: list[Path]
    q0: Array
    locked_joints: dict[str, float]
    collision: str
    joint_damping: float | list[float]
    bodies: list[RobotBody]


@dataclass
class ControllerSettings:
    """[controller]: the nominal controller.

    Attributes:
        type: "cartesian_impedance" or "joint_impedance".
        stiffness, damping: gains (scalar or one per axis / joint).
        frame: controlled frame (cartesian only, else None).
        target: [x, y, z] or joint target; None → the frame's position at q0 / q0.
        joint_damping: D_q [Nms/rad] of the cartesian controller.
        inertial_damping: d_M [1/s] of the cartesian controller (−d_M M q̇).
    """

    type: str
    stiffness: float | list[float]
    damping: float | list[float]
    frame: str | None = None
    target: list[float] | None = None
    joint_damping: float | list[float] = 0.0
    inertial_damping: float = 0.0
    nullspace_stiffness: float | list[float] = 0.0
    nullspace_damping: float | list[float] = 0.0
    posture: list[float] | None = None


@dataclass
class SupervisorSettings:
    """[supervisor]: type, augmentation, QP backend, default γ and QP weight."""

    type: str = "augmented"
    degree: int = 1
    gains: list[float] = field(default_factory=lambda: [1.0])
    backend: str = "daqp"
    gamma: float = -1.0
    weight: str = "inverse_inertia"
    lookahead: bool = True
    nominal_rate: str = "model"
    observer: str = "none"
    observer_gain: float = 100.0
    disturbance_rate: bool = True
    compensate_sensing: bool = True
    disturbance_margin: float | list[float] = 0.0


@dataclass
class ConstraintSpec:
    """One [[constraints]] entry, validated.

    Attributes:
        type: constraint type; name: its (unique) name; key: its key path
        ("constraints[2]"); options: the remaining keys, validated and normalised.
    """

    type: str
    name: str
    key: str
    options: dict[str, Any]


@dataclass
class Scene:
    """A parsed, validated scene. Build the parts with the `build_*` methods."""

    path: Path
    name: str
    description: str
    duration: float
    control_rate: float
    physics_substeps: int
    robot: RobotSettings
    controller: ControllerSettings
    supervisor: SupervisorSettings
    obstacles: list[Obstacle]
    constraints: list[ConstraintSpec]
    plant: dict[str, Any]
    _model: RobotModel | None = field(default=None, repr=False, compare=False)

    # -- conveniences ---------------------------------------------------------------------
    @property
    def dt(self) -> float:
        """Control period 1 / control_rate [s]."""
        return 1.0 / self.control_rate

    @property
    def q0(self) -> Array:
        """Start configuration [rad]."""
        return self.robot.q0.copy()

    @property
    def bodies(self) -> list[RobotBody]:
        """Every robot body."""
        return list(self.robot.bodies)

    @property
    def cycles(self) -> int:
        """Number of control cycles in `duration`."""
        return int(round(self.duration * self.control_rate))

    # -- builders -------------------------------------------------------------------------
    def build_robot(self, fresh: bool = False) -> RobotModel:
        """The robot model; the same instance each call unless `fresh` (built once).

        The model's Pinocchio data is scratch space: share one instance only between
        supervisors stepped from one thread.
        """
        if self._model is None or fresh:
            model = RobotModel(
                self.robot.urdf,
                package_dirs=self.robot.package_dirs,
                locked_joints=self.robot.locked_joints,
                collision=self.robot.collision == "urdf",
                joint_damping=self.robot.joint_damping,
            )
            if fresh and self._model is not None:
                return model
            self._model = model
        return self._model

    def build_controller(self) -> NominalController:
        """A new (unbound) nominal controller; its target defaults to the state at q0."""
        c = self.controller
        if c.type == "joint_impedance":
            target = self.robot.q0 if c.target is None else c.target
            return JointImpedance(c.stiffness, c.damping, target=list(map(float, target)))
        assert c.frame is not None
        if c.target is None:
            position, _ = self.build_robot().frame_placement(self.robot.q0, c.frame)
            target = [float(x) for x in position]
        else:
            target = c.target
        return CartesianImpedance(
            c.frame,
            c.stiffness,
            c.damping,
            target=target,
            joint_damping=c.joint_damping,
            inertial_damping=c.inertial_damping,
            nullspace_stiffness=c.nullspace_stiffness,
            nullspace_damping=c.nullspace_damping,
            posture=list(map(float, self.robot.q0 if c.posture is None else c.posture)),
        )

    def build_constraints(self, robot: RobotModel | None = None) -> list[Constraint]:
        """New (unbound) constraint objects; `robot` is accepted for symmetry (unused)."""
        reader = _Reader(str(self.path))
        bodies = {b.name: b for b in self.robot.bodies}
        out: list[Constraint] = []
        for spec in self.constraints:
            with reader.at(spec.key):
                out.append(_make_constraint(spec, bodies))
        return out

    def _observer(self, robot: RobotModel) -> DisturbanceEstimator | None:
        """[supervisor].observer: none, a momentum observer or an extended-state observer
        (gain K_O [1/s] or bandwidth ω [rad/s] = observer_gain)."""
        s = self.supervisor
        if s.observer == "momentum":
            return MomentumObserver(robot, s.observer_gain)
        if s.observer == "extended_state":
            return ExtendedStateObserver(robot, s.observer_gain, self.dt)
        return None

    def build_supervisor(
        self,
        kind: str | None = None,
        backend: str | None = None,
        plant: Mapping[str, Any] | None = None,
    ) -> Supervisor | None:
        """The supervisor of `kind` (default [supervisor].type); None for "none".

        Args:
            kind: "augmented", "plain" or "none" (the nominal controller alone).
            backend: QP backend name overriding [supervisor].backend.
            plant: the plant switches in effect (default [plant]); their sensing part
                (delay_cycles, velocity_filter, velocity_from_positions) is what the
                supervisor is told about its measurements: a user knows their own pipeline.

        Raises:
            InvalidInput: unknown kind. UnknownName: backend not usable here.
        """
        s = self.supervisor
        kind = s.type if kind is None else kind
        if kind not in SUPERVISOR_TYPES:
            raise InvalidInput("supervisor", kind, f"one of {', '.join(SUPERVISOR_TYPES)}")
        if kind == "none":
            return None
        backend = s.backend if backend is None else backend
        if backend not in available_backends():
            raise UnknownName("backend", backend, available_backends())
        robot = self.build_robot()
        augmented = kind == "augmented"
        sensed = {**PLANT_DEFAULTS, **self.plant, **(plant or {})}
        return Supervisor(
            robot,
            self.build_controller(),
            self.build_constraints(robot),
            self.obstacles,
            degree=s.degree if augmented else 0,
            gains=s.gains if augmented else None,
            dt=self.dt,
            gamma=s.gamma,
            backend=backend,
            weight=None if s.weight == "euclidean" else s.weight,
            lookahead=s.lookahead,
            nominal_rate=s.nominal_rate,
            observer=self._observer(robot),
            disturbance_rate=s.disturbance_rate,
            sensing=Sensing(
                delay_cycles=int(sensed["delay_cycles"]),
                velocity_filter=float(sensed["velocity_filter"]),
                velocity_from_positions=bool(sensed["velocity_from_positions"]),
            ),
            compensate_sensing=s.compensate_sensing,
            disturbance_margin=s.disturbance_margin,
        )


# -- building pieces -------------------------------------------------------------------------


def _make_constraint(spec: ConstraintSpec, bodies: dict[str, RobotBody]) -> Constraint:
    o = spec.options
    common: dict[str, Any] = {"name": spec.name, "gamma": o.get("gamma")}
    if "priority" in o:
        common["priority"] = o["priority"]
    t = spec.type
    if t in ("distance", "approach_speed"):
        chosen = [bodies[b] for b in (o["bodies"] or list(bodies))]
        if t == "distance":
            return DistanceConstraint(chosen, o["obstacles"], margin=o["margin"], **common)
        return ApproachSpeedConstraint(chosen, o["max_speed"], o["obstacles"], **common)
    if t == "joint_position":
        return JointPositionLimits(o["joints"], o["lower"], o["upper"], **common)
    if t == "joint_velocity":
        return JointVelocityLimits(o["joints"], o["max_velocity"], **common)
    if t == "torque":
        return TorqueLimits(o["joints"], o["max_torque"], **common)
    if t == "torque_rate":
        return TorqueRateLimit(o["max_rate"], o["joints"], **common)
    return CartesianSpeedLimit(o["frame"], o["max_speed"], o["offset"], o["directions"], **common)


def _read_shape(r: _Reader, t: dict[str, Any], prefix: str, kind: str, base: Path) -> Shape:
    """The shape of a body/obstacle table whose `shape` is `kind` (keys already checked)."""
    if kind == "sphere":
        return Sphere(r.number(r.get(t, prefix, "radius"), _join(prefix, "radius"), gt=0))
    if kind in ("capsule", "cylinder"):
        radius = r.number(r.get(t, prefix, "radius"), _join(prefix, "radius"), gt=0)
        length = r.number(r.get(t, prefix, "length"), _join(prefix, "length"), gt=0)
        return Capsule(radius, length) if kind == "capsule" else Cylinder(radius, length)
    if kind == "box":
        size = r.numbers(
            r.get(t, prefix, "size"), _join(prefix, "size"), length=3, what=" [x, y, z]", gt=0
        )
        return Box((size[0], size[1], size[2]))
    if kind == "mesh":
        key = _join(prefix, "file")
        file = r.path(r.get(t, prefix, "file"), key, base)
        scale = r.number(t.get("scale", 1.0), _join(prefix, "scale"), gt=0)
        try:
            return ConvexMesh.from_file(file, scale)
        except InvalidInput as exc:
            raise r.error(key, f"{exc.expected}, got {_fmt(exc.value)}") from exc
        except (ValueError, RuntimeError, OSError) as exc:
            raise r.error(key, f"cannot load the mesh: {_one_line(exc)}") from exc
    normal = r.vector3(r.get(t, prefix, "normal"), _join(prefix, "normal"), nonzero=True)
    offset = r.number(t.get("offset", 0.0), _join(prefix, "offset"))
    return HalfSpace((normal[0], normal[1], normal[2]), offset)


def _read_motion(r: _Reader, value: Any, prefix: str) -> Motion:
    t = r.table(value, prefix)
    kind = r.choice(r.get(t, prefix, "type"), _join(prefix, "type"), MOTION_TYPES)
    r.keys(t, prefix, ("type", *_MOTION_KEYS[kind]))

    def vec(key: str, default: Any = _MISSING, nonzero: bool = False) -> Array:
        return np.array(
            r.vector3(r.get(t, prefix, key, default), _join(prefix, key), nonzero=nonzero)
        )

    if kind == "static":
        return Static(vec("position"))
    if kind == "linear":
        return Linear(vec("start"), vec("velocity"))
    if kind == "circular":
        radius = r.number(r.get(t, prefix, "radius"), _join(prefix, "radius"), gt=0)
        omega = r.number(r.get(t, prefix, "angular_velocity"), _join(prefix, "angular_velocity"))
        phase = r.number(t.get("phase", 0.0), _join(prefix, "phase"))
        return Circular(vec("center"), radius, omega, vec("axis", [0.0, 0.0, 1.0], True), phase)
    pkey, tkey = _join(prefix, "points"), _join(prefix, "times")
    raw = r.array(r.get(t, prefix, "points"), pkey)
    if len(raw) < 2:
        raise r.error(pkey, f"must hold at least 2 points, got {len(raw)}")
    points = np.array([r.vector3(p, _join(pkey, i)) for i, p in enumerate(raw)])
    times = r.numbers(r.get(t, prefix, "times"), tkey, length=len(raw), what=" (one per point)")
    for i in range(1, len(times)):
        if times[i] <= times[i - 1]:
            raise r.error(
                _join(tkey, i), f"must be > times[{i - 1}] = {times[i - 1]:g}, got {times[i]:g}"
            )
    return Waypoints(points, np.array(times))


def _rotation(r: _Reader, t: dict[str, Any], prefix: str) -> Array:
    if "rpy" not in t:
        return np.eye(3)
    return rpy_matrix(r.vector3(t["rpy"], _join(prefix, "rpy")))


def _urdf_bodies(r: _Reader, robot: RobotModel) -> list[RobotBody]:
    """One RobotBody per URDF collision geometry, attached to its parent frame."""
    assert robot.geometry is not None
    model = robot.model
    out = []
    for g in robot.geometry.geometryObjects:
        geom = g.geometry
        shape: Shape
        if isinstance(geom, coal.Sphere):
            shape = Sphere(float(geom.radius))
        elif isinstance(geom, coal.Capsule):
            shape = Capsule(float(geom.radius), 2.0 * float(geom.halfLength))
        elif isinstance(geom, coal.Cylinder):
            shape = Cylinder(float(geom.radius), 2.0 * float(geom.halfLength))
        elif isinstance(geom, coal.Box):
            half = 2.0 * np.asarray(geom.halfSide, dtype=float)
            shape = Box((float(half[0]), float(half[1]), float(half[2])))
        else:
            raise r.error(
                "robot.collision",
                f'collision = "urdf" supports sphere, capsule, cylinder and box geometry only; '
                f"{g.name!r} is a {type(geom).__name__}: describe it in [[robot.bodies]]",
            )
        frame = model.frames[g.parentFrame]
        if frame.parentJoint == g.parentJoint:
            placement = frame.placement.inverse() * g.placement
            frame_name = frame.name
        else:  # attach to the joint itself
            placement = g.placement
            frame_name = model.names[g.parentJoint]
        out.append(
            RobotBody(
                g.name,
                frame_name,
                shape,
                offset=np.array(placement.translation),
                rotation=np.array(placement.rotation),
            )
        )
    return out


# -- sections ---------------------------------------------------------------------------------


def _read_robot(r: _Reader, value: Any, base: Path) -> tuple[RobotSettings, RobotModel]:
    t = r.table(value, "robot")
    r.keys(t, "robot", _ROBOT_KEYS_ALL)
    urdf = r.path(r.get(t, "robot", "urdf"), "robot.urdf", base)
    dirs_raw = r.array(t.get("package_dirs", []), "robot.package_dirs")
    package_dirs = [
        r.path(d, f"robot.package_dirs[{i}]", base, directory=True) for i, d in enumerate(dirs_raw)
    ]
    locked_raw = r.table(t.get("locked_joints", {}), "robot.locked_joints")
    locked = {k: r.number(v, f"robot.locked_joints.{k}") for k, v in locked_raw.items()}
    collision = r.choice(t.get("collision", "bodies"), "robot.collision", COLLISION_MODES)
    q0_raw = r.array(r.get(t, "robot", "q0"), "robot.q0")
    damping_raw = t.get("joint_damping", 0.0)
    if isinstance(damping_raw, list):
        r.numbers(damping_raw, "robot.joint_damping", ge=0)
    else:
        r.number(damping_raw, "robot.joint_damping", ge=0)

    # the URDF, once: names, joint count, frames
    try:
        model = RobotModel(urdf, package_dirs, locked_joints=locked, collision=collision == "urdf")
    except UnknownName as exc:
        raise r.error(f"robot.locked_joints.{exc.name}", str(exc)) from exc
    except InvalidInput as exc:
        key = f"robot.{exc.what}" if exc.what.startswith("locked_joints") else "robot.urdf"
        raise r.error(key, f"{exc.expected}, got {_fmt(exc.value)}") from exc
    except (ValueError, RuntimeError, OSError) as exc:
        raise r.error("robot.urdf", f"cannot load the URDF: {_one_line(exc)}") from exc
    n = model.n
    per_joint = f" (one per actuated joint: {', '.join(model.joint_names)})"
    q0 = np.array(r.numbers(q0_raw, "robot.q0", length=n, what=per_joint))
    for i in range(n):
        lo, hi = model.lower[i], model.upper[i]
        if np.isfinite(lo) and np.isfinite(hi) and lo < hi and not lo - 1e-9 <= q0[i] <= hi + 1e-9:
            raise r.error(
                f"robot.q0[{i}]",
                f"must be within the limits [{lo:g}, {hi:g}] of {model.joint_names[i]} "
                f"(radians), got {q0[i]:g}",
            )
    joint_damping = r.scalar_or_list(damping_raw, "robot.joint_damping", n, ge=0, what=per_joint)
    with r.at("robot.joint_damping"):
        model.joint_damping = np.broadcast_to(np.asarray(joint_damping, float), (n,)).copy()

    bodies: list[RobotBody] = []
    for i, b in enumerate(r.tables(t.get("bodies", []), "robot.bodies")):
        prefix = f"robot.bodies[{i}]"
        kind = r.choice(r.get(b, prefix, "shape"), f"{prefix}.shape", BODY_SHAPES)
        r.keys(b, prefix, ("name", "frame", "shape", *_SHAPE_KEYS[kind], "offset", "rpy"))
        name = r.name(r.get(b, prefix, "name"), f"{prefix}.name")
        if any(x.name == name for x in bodies):
            raise r.error(f"{prefix}.name", f"duplicate body name {_fmt(name)}")
        frame = r.frame(r.get(b, prefix, "frame"), f"{prefix}.frame", model)
        shape = _read_shape(r, b, prefix, kind, base)
        offset = np.array(r.vector3(b.get("offset", [0.0, 0.0, 0.0]), f"{prefix}.offset"))
        rotation = _rotation(r, b, prefix)
        with r.at(prefix):
            bodies.append(RobotBody(name, frame, shape, offset=offset, rotation=rotation))
    if collision == "urdf":
        for body in _urdf_bodies(r, model):
            if any(x.name == body.name for x in bodies):
                i = next(k for k, x in enumerate(bodies) if x.name == body.name)
                raise r.error(
                    f"robot.bodies[{i}].name",
                    f"duplicate body name {_fmt(body.name)} (a URDF collision geometry)",
                )
            bodies.append(body)
    settings = RobotSettings(urdf, package_dirs, q0, locked, collision, joint_damping, bodies)
    return settings, model


def _read_controller(r: _Reader, value: Any, model: RobotModel) -> ControllerSettings:
    t = r.table(value, "controller")
    kind = r.choice(r.get(t, "controller", "type"), "controller.type", CONTROLLER_TYPES)
    r.keys(t, "controller", ("type", *_CONTROLLER_KEYS[kind]))
    n = model.n
    if kind == "joint_impedance":
        size, what = n, " (one per joint)"
    else:
        size, what = 3, " (one per axis x, y, z)"
    stiffness = r.scalar_or_list(
        r.get(t, "controller", "stiffness"), "controller.stiffness", size, gt=0, what=what
    )
    damping = r.scalar_or_list(
        r.get(t, "controller", "damping"), "controller.damping", size, gt=0, what=what
    )
    target = None
    if kind == "joint_impedance":
        if "target" in t:
            target = r.numbers(t["target"], "controller.target", length=n, what=what)
        return ControllerSettings(kind, stiffness, damping, target=target)
    frame = r.frame(r.get(t, "controller", "frame"), "controller.frame", model)
    if "target" in t:
        target = r.vector3(t["target"], "controller.target")
    joint_damping = r.scalar_or_list(
        t.get("joint_damping", 0.0), "controller.joint_damping", n, ge=0, what=" (one per joint)"
    )
    inertial = r.number(t.get("inertial_damping", 0.0), "controller.inertial_damping", ge=0)
    per_joint = " (one per joint)"
    ns_k = r.scalar_or_list(
        t.get("nullspace_stiffness", 0.0),
        "controller.nullspace_stiffness",
        n,
        ge=0,
        what=per_joint,
    )
    ns_d = r.scalar_or_list(
        t.get("nullspace_damping", 0.0), "controller.nullspace_damping", n, ge=0, what=per_joint
    )
    posture = None
    if "posture" in t:
        posture = r.numbers(t["posture"], "controller.posture", length=n, what=per_joint)
    return ControllerSettings(
        kind, stiffness, damping, frame, target, joint_damping, inertial, ns_k, ns_d, posture
    )


def _read_supervisor(r: _Reader, value: Any) -> SupervisorSettings:
    t = r.table(value, "supervisor")
    r.keys(t, "supervisor", _SUPERVISOR_KEYS)
    kind = r.choice(t.get("type", "augmented"), "supervisor.type", SUPERVISOR_TYPES)
    degree = r.integer(t.get("degree", 1), "supervisor.degree", ge=1)
    if degree > MAX_DEGREE:
        raise r.error(
            "supervisor.degree",
            f"must be <= {MAX_DEGREE} (the largest augmentation degree supported), got {degree}",
        )
    gains = r.numbers(
        t.get("gains", [1.0] * degree),
        "supervisor.gains",
        length=degree,
        what=" (k_0 .. k_{v-1}, one per augmentation degree)",
        gt=0,
    )
    backends = available_backends()
    default = "daqp" if "daqp" in backends else "analytic"
    backend = r.string(t.get("backend", default), "supervisor.backend")
    if backend not in backends:
        raise r.error(
            "supervisor.backend",
            f"must be one of the backends usable here: {', '.join(backends)}, got {_fmt(backend)}",
        )
    gamma = r.number(t.get("gamma", -1.0), "supervisor.gamma", lt=0)
    weight = r.choice(t.get("weight", "inverse_inertia"), "supervisor.weight", WEIGHTS)
    lookahead = r.boolean(t.get("lookahead", True), "supervisor.lookahead")
    rate = r.choice(t.get("nominal_rate", "model"), "supervisor.nominal_rate", NOMINAL_RATES)
    observer = r.choice(t.get("observer", "none"), "supervisor.observer", OBSERVERS)
    observer_gain = r.number(t.get("observer_gain", 100.0), "supervisor.observer_gain", gt=0)
    feed_rate = r.boolean(t.get("disturbance_rate", True), "supervisor.disturbance_rate")
    compensate = r.boolean(t.get("compensate_sensing", True), "supervisor.compensate_sensing")
    margin: Any = t.get("disturbance_margin", 0.0)  # its length is checked with the robot
    if not isinstance(margin, list):
        margin = r.number(margin, "supervisor.disturbance_margin", ge=0)
    return SupervisorSettings(
        kind,
        degree,
        gains,
        backend,
        gamma,
        weight,
        lookahead,
        rate,
        observer,
        observer_gain,
        feed_rate,
        compensate,
        margin,
    )


def _read_plant(r: _Reader, value: Any, n: int) -> dict[str, Any]:
    t = r.table(value, "plant")
    r.keys(t, "plant", tuple(PLANT_DEFAULTS))
    out: dict[str, Any] = dict(PLANT_DEFAULTS)
    for key in ("joint_damping", "joint_friction", "armature"):
        if key in t:
            out[key] = r.scalar_or_list(t[key], f"plant.{key}", n, ge=0, what=" (one per joint)")
    for key in ("position_noise", "velocity_filter"):
        if key in t:
            out[key] = r.number(t[key], f"plant.{key}", ge=0)
    if "velocity_from_positions" in t:
        out["velocity_from_positions"] = r.boolean(
            t["velocity_from_positions"], "plant.velocity_from_positions"
        )
    if "delay_cycles" in t:
        out["delay_cycles"] = r.integer(t["delay_cycles"], "plant.delay_cycles", ge=0)
    if "mass_scale" in t:
        out["mass_scale"] = r.number(t["mass_scale"], "plant.mass_scale", gt=0)
    if "seed" in t:
        out["seed"] = r.integer(t["seed"], "plant.seed")
    return out


def _read_obstacles(r: _Reader, value: Any, base: Path) -> list[Obstacle]:
    out: list[Obstacle] = []
    for i, t in enumerate(r.tables(value, "obstacles")):
        prefix = f"obstacles[{i}]"
        kind = r.choice(r.get(t, prefix, "shape"), f"{prefix}.shape", OBSTACLE_SHAPES)
        r.keys(t, prefix, ("name", "shape", *_SHAPE_KEYS[kind], "rpy", "motion"))
        name = r.name(r.get(t, prefix, "name"), f"{prefix}.name")
        if any(o.name == name for o in out):
            raise r.error(f"{prefix}.name", f"duplicate obstacle name {_fmt(name)}")
        shape = _read_shape(r, t, prefix, kind, base)
        rotation = _rotation(r, t, prefix)
        if "motion" in t:
            motion = _read_motion(r, t["motion"], f"{prefix}.motion")
        elif kind == "halfspace":
            motion = Static(np.zeros(3))
        else:
            raise r.error(f"{prefix}.motion", "missing required key ([obstacles.motion] table)")
        with r.at(prefix):
            out.append(Obstacle(name, shape, motion, rotation))
    return out


def _opt_names(
    r: _Reader, t: dict[str, Any], prefix: str, key: str, valid: list[str], what: str
) -> list[str] | None:
    """Optional list of existing names at prefix.key (None when absent)."""
    if key not in t:
        return None
    names = r.names(t[key], f"{prefix}.{key}")
    if not names:
        raise r.error(f"{prefix}.{key}", f"must name at least one {what}")
    r.existing(names, valid, f"{prefix}.{key}", what)
    return names


def _read_constraints(
    r: _Reader,
    value: Any,
    model: RobotModel,
    bodies: list[RobotBody],
    obstacles: list[Obstacle],
) -> list[ConstraintSpec]:
    entries = r.tables(value, "constraints")
    kinds = []
    for i, t in enumerate(entries):
        prefix = f"constraints[{i}]"
        kinds.append(r.choice(r.get(t, prefix, "type"), f"{prefix}.type", CONSTRAINT_TYPES))
    body_names = [b.name for b in bodies]
    obstacle_names = [o.name for o in obstacles]
    specs: list[ConstraintSpec] = []
    for i, (t, kind) in enumerate(zip(entries, kinds, strict=True)):
        prefix = f"constraints[{i}]"
        r.keys(t, prefix, (*_CONSTRAINT_COMMON, *_CONSTRAINT_KEYS[kind]))
        default_name = kind if kinds.count(kind) == 1 else f"{kind}_{i}"
        name = r.name(t.get("name", default_name), f"{prefix}.name")
        if any(s.name == name for s in specs):
            raise r.error(f"{prefix}.name", f"duplicate constraint name {_fmt(name)}")
        o: dict[str, Any] = {}
        if "gamma" in t:
            o["gamma"] = r.number(t["gamma"], f"{prefix}.gamma", lt=0)
        if "priority" in t:
            o["priority"] = r.integer(t["priority"], f"{prefix}.priority")

        if kind in ("distance", "approach_speed"):
            o["bodies"] = _opt_names(r, t, prefix, "bodies", body_names, "body")
            o["obstacles"] = _opt_names(r, t, prefix, "obstacles", obstacle_names, "obstacle")
            if not bodies:
                raise r.error(
                    f"{prefix}.bodies",
                    'the scene has no robot bodies (add [[robot.bodies]] or collision = "urdf")',
                )
            if not obstacles:
                raise r.error(f"{prefix}.obstacles", "the scene has no obstacles")
            if kind == "distance":
                o["margin"] = r.number(t.get("margin", 0.0), f"{prefix}.margin", ge=0)
            else:
                o["max_speed"] = r.number(
                    r.get(t, prefix, "max_speed"), f"{prefix}.max_speed", gt=0
                )
        elif kind in ("joint_position", "joint_velocity", "torque", "torque_rate"):
            joints = _opt_names(r, t, prefix, "joints", model.joint_names, "joint")
            o["joints"] = joints
            idx = [model.joint_names.index(j) for j in (joints or model.joint_names)]
            count, what = len(idx), " (one per joint of the constraint)"
            if kind == "joint_position":
                limits = {"lower": model.lower[idx], "upper": model.upper[idx]}
                for key in ("lower", "upper"):
                    o[key] = None
                    if key in t:
                        vals = r.numbers(t[key], f"{prefix}.{key}", length=count, what=what)
                        o[key] = vals
                        limits[key] = np.array(vals)
                for k in range(count):
                    lo, hi = limits["lower"][k], limits["upper"][k]
                    if not lo < hi:
                        key = "upper" if "upper" in t else "lower"
                        raise r.error(
                            f"{prefix}.{key}[{k}]",
                            f"must give lower < upper for {model.joint_names[idx[k]]}, "
                            f"got lower = {lo:g}, upper = {hi:g}",
                        )
            elif kind == "torque_rate":
                o["max_rate"] = r.scalar_or_list(
                    r.get(t, prefix, "max_rate"), f"{prefix}.max_rate", count, gt=0, what=what
                )
            else:
                key = "max_velocity" if kind == "joint_velocity" else "max_torque"
                o[key] = None
                if key in t:
                    o[key] = r.scalar_or_list(t[key], f"{prefix}.{key}", count, gt=0, what=what)
        else:  # cartesian_speed
            frame = r.frame(r.get(t, prefix, "frame"), f"{prefix}.frame", model)
            o["frame"] = frame
            o["max_speed"] = r.number(r.get(t, prefix, "max_speed"), f"{prefix}.max_speed", gt=0)
            o["offset"] = r.vector3(t.get("offset", [0.0, 0.0, 0.0]), f"{prefix}.offset")
            o["directions"] = None
            if "directions" in t:
                dkey = f"{prefix}.directions"
                raw = r.array(t["directions"], dkey)
                if not raw:
                    raise r.error(dkey, "must hold at least one direction [x, y, z]")
                o["directions"] = [
                    r.vector3(d, f"{dkey}[{k}]", nonzero=True) for k, d in enumerate(raw)
                ]
        specs.append(ConstraintSpec(kind, name, prefix, o))
    return specs


# -- entry points -----------------------------------------------------------------------------


def _parse(path: Path, file: str) -> dict[str, Any]:
    try:
        raw = path.read_bytes()
    except FileNotFoundError as exc:
        raise SceneError(file, "", "no such scene file") from exc
    except OSError as exc:
        raise SceneError(file, "", f"cannot read the scene file: {exc.strerror}") from exc
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise SceneError(file, "", f"not UTF-8 text: {exc}") from exc
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        msg = str(exc)
        m = re.search(r"\(at line (\d+), column (\d+)\)", msg)
        if m:
            line = m.group(1)
            msg = msg[: m.start()].rstrip() + f" (column {m.group(2)})"
        else:
            line = str(max(1, text.count("\n") + (0 if text.endswith("\n") else 1)))
            msg = re.sub(r"\s*\(at end of document\)", " (at the end of the file)", msg)
        raise SceneError(file, f"line {line}", f"invalid TOML: {msg}") from exc


def load_scene(path: str | Path) -> Scene:
    """Parse and validate a scene file (see the module docstring for the schema).

    Relative paths inside the file (urdf, package_dirs, mesh files) are relative to the
    scene file. The URDF is loaded once here; `Scene.build_robot` reuses it.

    Raises:
        SceneError: any problem, with the file, the key path and what was expected.
    """
    file = str(path)
    p = Path(path)
    data = _parse(p, file)
    r = _Reader(file)
    base = p.resolve().parent
    r.keys(data, "", _TOP_KEYS)
    name = r.name(data.get("name", p.stem), "name")
    description = r.string(data.get("description", ""), "description")
    duration = r.number(r.get(data, "", "duration"), "duration", gt=0)
    control_rate = r.number(data.get("control_rate", 500.0), "control_rate", gt=0)
    substeps = r.integer(data.get("physics_substeps", 4), "physics_substeps", ge=1)
    # independent of the URDF: checked first
    supervisor = _read_supervisor(r, data.get("supervisor", {}))
    robot, model = _read_robot(r, r.get(data, "", "robot"), base)
    if isinstance(supervisor.disturbance_margin, list):
        supervisor.disturbance_margin = r.numbers(
            supervisor.disturbance_margin,
            "supervisor.disturbance_margin",
            length=model.n,
            what=" (one per joint)",
            ge=0,
        )
    plant = _read_plant(r, data.get("plant", {}), model.n)
    controller = _read_controller(r, r.get(data, "", "controller"), model)
    obstacles = _read_obstacles(r, data.get("obstacles", []), base)
    constraints = _read_constraints(r, data.get("constraints", []), model, robot.bodies, obstacles)
    scene = Scene(
        path=p,
        name=name,
        description=description,
        duration=duration,
        control_rate=control_rate,
        physics_substeps=substeps,
        robot=robot,
        controller=controller,
        supervisor=supervisor,
        obstacles=obstacles,
        constraints=constraints,
        plant=plant,
        _model=model,
    )
    _trial_build(r, scene, model)
    return scene


def _trial_build(r: _Reader, scene: Scene, model: RobotModel) -> None:
    """Bind the controller and every constraint once, so that nothing fails later."""
    obstacles = {o.name: o for o in scene.obstacles}
    with r.at("controller"):
        scene.build_controller().bind(model)
    bodies = {b.name: b for b in scene.robot.bodies}
    for spec in scene.constraints:
        with r.at(spec.key):
            constraint = _make_constraint(spec, bodies)
            constraint.bind(model, obstacles)


def list_scenes(directory: str | Path) -> list[tuple[str, str]]:
    """(name, one-line description) of every *.toml in `directory`, sorted by file name.

    Only the TOML is read (no validation): a file that does not parse is listed with the
    parse error as its description. The name is the file's `name` key (default: stem).
    """
    folder = Path(directory)
    if not folder.is_dir():
        raise InvalidInput("--dir", str(folder), "an existing folder of scene files")
    out = []
    for f in sorted(folder.glob("*.toml")):
        try:
            data = tomllib.loads(f.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
            out.append((f.stem, f"(unreadable: {exc})"))
            continue
        name = data.get("name", f.stem)
        name = name if isinstance(name, str) and name.strip() else f.stem
        desc = data.get("description", "")
        lines = (
            [ln.strip() for ln in desc.splitlines() if ln.strip()] if isinstance(desc, str) else []
        )
        out.append((name, lines[0] if lines else ""))
    return out


__all__ = [
    "ConstraintSpec",
    "ControllerSettings",
    "RobotSettings",
    "Scene",
    "SceneError",
    "SupervisorSettings",
    "list_scenes",
    "load_scene",
]
