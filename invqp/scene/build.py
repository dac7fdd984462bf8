"""Scene files (TOML): load, validate everything before anything runs, build the parts.

`load_scene` reads a scene file, validates it against the models of `invqp.scene.models`
(the schema: docs/scenes.md, `invqp schema`) — the URDF is loaded once, first, for the
joint counts, frames and names — and returns a `Scene` whose `build_*` methods make the
robot model, nominal controller, constraints and supervisor. Every problem of the file is
reported at once in one `SceneError`, one line each, naming the file, the key path and what
was expected:

    scenes/x.toml: obstacles[1].radius: must be > 0, got -0.2

Array indices in key paths count from 0 (``obstacles[1]`` is the second ``[[obstacles]]``).
"""

from __future__ import annotations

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
from pydantic import ValidationError

from invqp.constraints import Constraint
from invqp.controllers import NominalController
from invqp.estimation.observers import DisturbanceEstimator, ExtendedStateObserver, MomentumObserver
from invqp.estimation.sensing import Sensing, friction_margin
from invqp.exceptions import InvalidInput, InvqpError, UnknownName
from invqp.geometry.shapes import Box, Capsule, Cylinder, Obstacle, RobotBody, Shape, Sphere
from invqp.qp.registry import available_backends
from invqp.robot.model import RobotModel
from invqp.scene.errors import located_errors
from invqp.scene.fields import SceneContext, fmt
from invqp.scene.models import (
    PLANT_DEFAULTS,
    SUPERVISOR_TYPES,
    ConstraintModel,
    ControllerModel,
    RobotSource,
    SceneFile,
    SupervisorSection,
    one_line,
)
from invqp.supervisor.supervisor import (
    AugmentedInvarianceControl,
    PlainInvarianceControl,
    Supervisor,
)

Array = NDArray[np.float64]

#: the bundled scenes and robots (next to the package in a source checkout / editable install)
BUNDLED_SCENES = Path(__file__).resolve().parents[2] / "scenes"
BUNDLED_ROBOTS = Path(__file__).resolve().parents[2] / "robots"


# -- the error ---------------------------------------------------------------------------


class SceneError(InvalidInput):
    """A scene file that cannot be right: every problem found in it.

    Attributes:
        file: the scene file, as given to `load_scene`.
        key: key path of the (first) offending value, e.g. "obstacles[1].radius" ("" for
            the file itself).
        message: what is wrong and what was expected.
        errors: every problem of the file (this one first), each a SceneError.
    """

    def __init__(
        self,
        file: str | Path,
        key: str,
        message: str,
        others: Sequence[tuple[str, str]] = (),
    ) -> None:
        self.file = str(file)
        self.key = key
        self.message = message
        self.what = key
        self.value = None
        self.expected = message
        self._others = [(k, m) for k, m in others]
        text = f"{self.file}: {key}: {message}" if key else f"{self.file}: {message}"
        Exception.__init__(self, text)

    @property
    def errors(self) -> list[SceneError]:
        """Every problem of the file, one SceneError each (this one first)."""
        return [SceneError(self.file, self.key, self.message)] + [
            SceneError(self.file, k, m) for k, m in self._others
        ]

    @classmethod
    def many(cls, file: str | Path, problems: Sequence[tuple[str, str]]) -> SceneError:
        """One SceneError for (key, message) problems, in file order."""
        (key, message), *others = problems
        return cls(file, key, message, others)

    def __str__(self) -> str:
        return "\n".join(str(e.args[0]) for e in self.errors) if self._others else self.args[0]

    def __reduce__(self) -> tuple[Any, ...]:
        return (type(self), (self.file, self.key, self.message, self._others))


# -- settings ------------------------------------------------------------------------------


@dataclass
class RobotSettings:
    """[robot], resolved: the URDF model and the safety geometry attached to it.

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
class Scene:
    """A parsed, validated scene. Build the parts with the `build_*` methods.

    `controller`, `supervisor` and each of `constraints` are the validated tables
    (models of invqp.scene.models); `robot` and `obstacles` are resolved.
    """

    path: Path
    name: str
    description: str
    duration: float
    control_rate: float
    physics_substeps: int
    robot: RobotSettings
    controller: ControllerModel
    supervisor: SupervisorSection
    obstacles: list[Obstacle]
    constraints: list[ConstraintModel]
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

    @property
    def folder(self) -> Path:
        """The scene file's folder (relative paths and custom modules start here)."""
        return self.path.resolve().parent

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
        with _at(str(self.path), "controller"):
            return self.controller.build(self.build_robot(), self.robot.q0, self.folder)

    def build_constraints(self, robot: RobotModel | None = None) -> list[Constraint]:
        """New (unbound) constraint objects; `robot` is accepted for symmetry (unused)."""
        bodies = {b.name: b for b in self.robot.bodies}
        out: list[Constraint] = []
        for i, spec in enumerate(self.constraints):
            with _at(str(self.path), f"constraints[{i}]"):
                out.append(spec.build(bodies, self.folder))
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
        extra_constraints: Sequence[Constraint] = (),
    ) -> Supervisor | None:
        """The supervisor of `kind` (default [supervisor].type): an
        `AugmentedInvarianceControl` or a `PlainInvarianceControl`; None for "none".

        Args:
            kind: "augmented", "plain" or "none" (the nominal controller alone).
            backend: QP backend name overriding [supervisor].backend.
            plant: the plant switches in effect (default [plant]); their sensing part
                (delay_cycles, velocity_filter, velocity_from_positions) is what the
                supervisor is told about its measurements: a user knows their own pipeline.
            extra_constraints: constraint objects enforced besides the scene's.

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
        assert backend is not None
        if backend not in available_backends():
            raise UnknownName("backend", backend, available_backends())
        robot = self.build_robot()
        augmented = kind == "augmented"
        sensed = {**PLANT_DEFAULTS, **self.plant, **(plant or {})}
        options = supervisor_options(s)
        if not augmented:
            options["disturbance_margin"] = plain_margin(
                s.disturbance_margin, sensed["joint_friction"], robot.n
            )
        if augmented:
            options.update(degree=s.degree, gains=s.gains)
        kind_class = AugmentedInvarianceControl if augmented else PlainInvarianceControl
        return kind_class(
            robot,
            self.build_controller(),
            [*self.build_constraints(robot), *extra_constraints],
            self.obstacles,
            dt=self.dt,
            backend=backend,
            observer=self._observer(robot),
            sensing=Sensing(
                delay_cycles=int(sensed["delay_cycles"]),
                velocity_filter=float(sensed["velocity_filter"]),
                velocity_from_positions=bool(sensed["velocity_from_positions"]),
            ),
            **options,
        )


def plain_margin(margin: float | Sequence[float], friction: Any, n: int) -> Any:
    """The plain supervisor's disturbance margin [Nm]: [supervisor] disturbance_margin, at
    least the swing 2F of the Coulomb friction F [Nm] the plant states (`friction_margin`),
    per joint. The plain margin only tightens the deceleration asked while braking (Φ is
    unchanged), so it costs torque only then; the augmented supervisor, whose Φ the margin
    worsens, keeps the stated value (docs/estimation.md §3)."""
    floor = friction_margin(friction, n)
    if not floor.any():
        return margin
    return np.maximum(np.broadcast_to(np.asarray(margin, dtype=float), (n,)), floor).tolist()


def supervisor_options(s: SupervisorSection) -> dict[str, Any]:
    """The keyword arguments of `Supervisor` given by [supervisor] besides type, degree,
    gains and backend."""
    return {
        "gamma": s.gamma,
        "weight": s.weight,  # "inverse_inertia" or "euclidean", as Supervisor takes them
        "lookahead": s.lookahead,
        "nominal_rate": s.nominal_rate,
        "implicit_nominal": s.implicit_nominal,
        "disturbance_rate": s.disturbance_rate,
        "compensate_sensing": s.compensate_sensing,
        "disturbance_margin": s.disturbance_margin,
        "recovery_rate": s.recovery_rate,
    }


# -- loading -------------------------------------------------------------------------------


@contextmanager
def _at(file: str, key: str) -> Iterator[None]:
    """Re-raise errors of the builders as a SceneError at `key`."""
    try:
        yield
    except SceneError:
        raise
    except UnknownName as exc:
        raise SceneError(file, key, str(exc)) from exc
    except InvalidInput as exc:
        raise SceneError(file, key, f"{exc.what}: {exc.expected}, got {fmt(exc.value)}") from exc
    except InvqpError as exc:
        raise SceneError(file, key, str(exc)) from exc
    except (ValueError, RuntimeError, OSError) as exc:  # Pinocchio, Coal, file system
        raise SceneError(file, key, one_line(exc)) from exc


def _parse(path: Path, file: str) -> dict[str, Any]:
    try:
        raw = path.read_bytes()
    except FileNotFoundError as exc:
        hint = ""
        if BUNDLED_SCENES.is_dir() and len(Path(file).parts) == 1:
            hint = f" (bundled scenes: {', '.join(bundled_scene_names())})"
        raise SceneError(file, "", f"no such scene file{hint}") from exc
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


def _load_robot(
    raw: Any, ctx: SceneContext
) -> tuple[RobotModel | None, list[RobotBody], list[tuple[str, str]]]:
    """The URDF of [robot], first (the rest of the file is checked against it)."""
    if not isinstance(raw, dict):
        return None, [], []  # reported by the full validation
    try:
        src = RobotSource.model_validate(raw, context=ctx)
    except ValidationError as exc:
        return None, [], located_errors(exc, RobotSource, ("robot",))
    try:
        model = RobotModel(
            src.urdf,
            src.package_dirs,
            locked_joints=src.locked_joints,
            collision=src.collision == "urdf",
        )
    except UnknownName as exc:
        return None, [], [(f"robot.locked_joints.{exc.name}", str(exc))]
    except InvalidInput as exc:
        key = f"robot.{exc.what}" if exc.what.startswith("locked_joints") else "robot.urdf"
        return None, [], [(key, f"{exc.expected}, got {fmt(exc.value)}")]
    except (ValueError, RuntimeError, OSError) as exc:
        return None, [], [("robot.urdf", f"cannot load the URDF: {one_line(exc)}")]
    if src.collision != "urdf":
        return model, [], []
    try:
        return model, urdf_bodies(model), []
    except InvalidInput as exc:
        return model, [], [("robot.collision", exc.expected)]


def urdf_bodies(robot: RobotModel) -> list[RobotBody]:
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
            raise InvalidInput(
                "collision",
                g.name,
                'collision = "urdf" supports sphere, capsule, cylinder and box geometry only; '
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


def _names(tables: Any, key: str = "name") -> list[str]:
    """The string names of an array of tables (what the file declares, before checks)."""
    if not isinstance(tables, list):
        return []
    return [t[key] for t in tables if isinstance(t, dict) and isinstance(t.get(key), str)]


def _missing_urdf_hint(data: dict[str, Any], message: str) -> str:
    """How to fix a relative URDF path a copied bundled scene lost."""
    robot = data.get("robot")
    urdf = robot.get("urdf") if isinstance(robot, dict) else None
    if not isinstance(urdf, str) or Path(urdf).is_absolute() or not BUNDLED_ROBOTS.is_dir():
        return message
    matches = sorted(BUNDLED_ROBOTS.rglob(Path(urdf).name))
    if not matches:
        return message
    return (
        f"{message}; paths are relative to the scene file: for the bundled robot set "
        f'urdf = "{matches[0].as_posix()}", or run a bundled scene by name '
        f"(`invqp run {data.get('name', 'NAME')}`)"
    )


def _top_index(key: str) -> int:
    """Position of a key path's section in the file's schema (to sort problems)."""
    head = re.split(r"[.\[]", key, maxsplit=1)[0]
    keys = list(SceneFile.model_fields)
    return keys.index(head) if head in keys else -1


def load_scene(path: str | Path, data: dict[str, Any] | None = None) -> Scene:
    """Parse and validate a scene file (schema: docs/scenes.md).

    Relative paths inside the file (urdf, package_dirs, mesh files) are relative to the
    scene file. The URDF is loaded once here; `Scene.build_robot` reuses it.

    Args:
        path: the scene file.
        data: the file's TOML tables, already parsed and possibly modified (e.g. by a
            sweep): validated instead of reading `path`, whose folder still anchors the
            relative paths and whose name is used in the messages.

    Raises:
        SceneError: every problem of the file, each with the key path and what was expected.
    """
    file = str(path)
    p = Path(path)
    data = _parse(p, file) if data is None else data
    base = p.resolve().parent
    ctx = SceneContext(file=file, base=base)
    model, extra_bodies, problems = _load_robot(data.get("robot"), ctx)
    ctx.robot = model
    robot_raw = data.get("robot")
    declared = _names(robot_raw.get("bodies") if isinstance(robot_raw, dict) else None)
    ctx.urdf_body_names = [b.name for b in extra_bodies]
    ctx.body_names = [*declared, *ctx.urdf_body_names]
    ctx.obstacle_names = _names(data.get("obstacles"))
    parsed: SceneFile | None = None
    try:
        parsed = SceneFile.model_validate(data, context=ctx)
    except ValidationError as exc:
        problems = problems + located_errors(exc, SceneFile)
    unique: list[tuple[str, str]] = []
    for key, message in problems:
        if key == "robot.urdf" and message.startswith("file not found"):
            message = _missing_urdf_hint(data, message)
        if (key, message) not in unique:
            unique.append((key, message))
    if unique:
        unique.sort(key=lambda km: _top_index(km[0]))
        raise SceneError.many(file, unique)
    assert parsed is not None and model is not None
    r = parsed.robot
    model.joint_damping = np.broadcast_to(np.asarray(r.joint_damping, float), (model.n,)).copy()
    bodies = [b.robot_body() for b in r.bodies] + extra_bodies  # type: ignore[attr-defined]
    scene = Scene(
        path=p,
        name=parsed.name or p.stem,
        description=parsed.description,
        duration=parsed.duration,
        control_rate=parsed.control_rate,
        physics_substeps=parsed.physics_substeps,
        robot=RobotSettings(
            r.urdf,
            r.package_dirs,
            np.array(r.q0, dtype=float),
            dict(r.locked_joints),
            r.collision,
            r.joint_damping,
            bodies,
        ),
        controller=parsed.controller,
        supervisor=parsed.supervisor,
        obstacles=[o.obstacle() for o in parsed.obstacles],  # type: ignore[attr-defined]
        constraints=list(parsed.constraints),
        plant=parsed.plant.model_dump(),
        _model=model,
    )
    _trial_build(scene, model)
    return scene


def _trial_build(scene: Scene, model: RobotModel) -> None:
    """Bind the controller and every constraint once, so that nothing fails later; every
    failure is reported."""
    file = str(scene.path)
    obstacles = {o.name: o for o in scene.obstacles}
    bodies = {b.name: b for b in scene.robot.bodies}
    problems: list[tuple[str, str]] = []
    try:
        with _at(file, "controller"):
            scene.build_controller().bind(model)
    except SceneError as exc:
        problems.append((exc.key, exc.message))
    for i, spec in enumerate(scene.constraints):
        try:
            with _at(file, f"constraints[{i}]"):
                spec.build(bodies, scene.folder).bind(model, obstacles)
        except SceneError as exc:
            problems.append((exc.key, exc.message))
    if problems:
        raise SceneError.many(file, problems)


# -- finding scenes ----------------------------------------------------------------------------


def list_scenes(directory: str | Path = BUNDLED_SCENES) -> list[tuple[str, str]]:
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


def bundled_scene_names() -> list[str]:
    """The names of the bundled scenes (`invqp scenes`)."""
    return [name for name, _ in list_scenes(BUNDLED_SCENES)] if BUNDLED_SCENES.is_dir() else []


def find_scene(scene: str | Path) -> Path:
    """A scene file from a path or the name of a bundled scene.

    An existing file wins. Otherwise a bare name (no folder) is looked up among the
    bundled scenes: "paper_lwr4" (file stem or `name` key) or "paper_lwr4.toml". Anything
    else is returned as given, so that `load_scene` reports it.
    """
    p = Path(scene)
    if p.is_file() or len(p.parts) != 1 or not BUNDLED_SCENES.is_dir():
        return p
    direct = BUNDLED_SCENES / (p.name if p.suffix == ".toml" else f"{p.name}.toml")
    if direct.is_file():
        return direct
    for f in sorted(BUNDLED_SCENES.glob("*.toml")):
        try:
            data = tomllib.loads(f.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
            continue
        if data.get("name") == p.name:
            return f
    return p


__all__ = [
    "BUNDLED_ROBOTS",
    "BUNDLED_SCENES",
    "PLANT_DEFAULTS",
    "RobotSettings",
    "Scene",
    "SceneError",
    "bundled_scene_names",
    "find_scene",
    "list_scenes",
    "load_scene",
    "urdf_bodies",
]
