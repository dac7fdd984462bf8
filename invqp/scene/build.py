"""Building the parts of a validated scene: robot model, controller, constraints, supervisor.

`invqp.scene.loader.load_scene` reads and validates a scene file and returns a `Scene`; its
`build_*` methods make the robot model, the nominal controller, the constraints and the
supervisor (plain or augmented invariance control) from the validated models of
`invqp.scene.models`. A builder's error is re-raised as a `SceneError` at the key of the
table it came from.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import coal
import numpy as np
from numpy.typing import NDArray

from invqp.constraints import Constraint
from invqp.controllers import NominalController
from invqp.estimation.observers import DisturbanceEstimator, ExtendedStateObserver, MomentumObserver
from invqp.estimation.sensing import Sensing, friction_margin
from invqp.exceptions import InvalidInput, UnknownName
from invqp.geometry import Box, Capsule, Cylinder, Obstacle, RobotBody, Shape, Sphere
from invqp.qp.registry import available_backends, is_available
from invqp.robot.model import RobotModel
from invqp.scene.errors import SceneError, at
from invqp.scene.models import (
    PLANT_DEFAULTS,
    SUPERVISOR_TYPES,
    ConstraintModel,
    ControllerModel,
    SupervisorSection,
)
from invqp.supervisor import (
    AugmentedInvarianceControl,
    PlainInvarianceControl,
    Supervisor,
)

Array = NDArray[np.float64]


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
        with at(str(self.path), "controller"):
            return self.controller.build(self.build_robot(), self.robot.q0, self.folder)

    def build_constraints(self, robot: RobotModel | None = None) -> list[Constraint]:
        """New (unbound) constraint objects; `robot` is accepted for symmetry (unused)."""
        bodies = {b.name: b for b in self.robot.bodies}
        out: list[Constraint] = []
        for i, spec in enumerate(self.constraints):
            with at(str(self.path), f"constraints[{i}]"):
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
        if not is_available(backend):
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


def trial_build(scene: Scene, model: RobotModel) -> None:
    """Bind the controller and every constraint once, so that nothing fails later; every
    failure is reported."""
    file = str(scene.path)
    obstacles = {o.name: o for o in scene.obstacles}
    bodies = {b.name: b for b in scene.robot.bodies}
    problems: list[tuple[str, str]] = []
    try:
        with at(file, "controller"):
            scene.build_controller().bind(model)
    except SceneError as exc:
        problems.append((exc.key, exc.message))
    for i, spec in enumerate(scene.constraints):
        try:
            with at(file, f"constraints[{i}]"):
                spec.build(bodies, scene.folder).bind(model, obstacles)
        except SceneError as exc:
            problems.append((exc.key, exc.message))
    if problems:
        raise SceneError.many(file, problems)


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


__all__ = [
    "PLANT_DEFAULTS",
    "RobotSettings",
    "Scene",
    "plain_margin",
    "supervisor_options",
    "trial_build",
    "urdf_bodies",
]
