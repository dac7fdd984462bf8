"""invqp: plain and augmented invariance control for torque-controlled robot arms.

The supervisor core (model, constraints, invariance functions, QP, controllers,
supervisor) depends on Pinocchio, Coal and the QP solvers only; MuJoCo is imported by
`invqp.sim` alone.
"""

from typing import TYPE_CHECKING

from invqp.constraints import (
    ApproachSpeedConstraint,
    CartesianSpeedConstraint,
    Constraint,
    ConstraintTerms,
    CycleContext,
    DistanceConstraint,
    JointPositionConstraint,
    JointVelocityConstraint,
    SelfCollisionConstraint,
    TorqueConstraint,
    TorqueRateConstraint,
)
from invqp.controllers import CartesianImpedance, JointImpedance, NominalController
from invqp.estimation.observers import (
    DisturbanceEstimate,
    DisturbanceEstimator,
    ExtendedStateObserver,
    ExternalEstimate,
    MomentumObserver,
)
from invqp.estimation.sensing import Sensing
from invqp.exceptions import (
    BackendUnavailable,
    InvalidInput,
    InvqpError,
    NumericalFailure,
    UnknownName,
)
from invqp.geometry.shapes import (
    Box,
    Capsule,
    Circular,
    ConvexMesh,
    Cylinder,
    HalfSpace,
    Linear,
    Mesh,
    Obstacle,
    ObstacleState,
    RobotBody,
    Sphere,
    Static,
    Waypoints,
)
from invqp.invariance.functions import invariance_function, invariance_functions
from invqp.qp import CorrectiveQP, available_backends, get_backend
from invqp.robot.model import RobotModel
from invqp.supervisor.supervisor import (
    AugmentedInvarianceControl,
    PlainInvarianceControl,
    StepReport,
    Supervisor,
)

__version__ = "0.1.0"

if TYPE_CHECKING:
    from pathlib import Path

    from invqp.scene.build import Scene
    from invqp.sim.result import Result


def load_scene(path: "str | Path") -> "Scene":
    """Load and validate a scene file (TOML); see docs/scenes.md."""
    from invqp.scene import load_scene as _load

    return _load(path)


def simulate(scene: "Scene", supervisor: str | None = None, **kwargs: object) -> "Result":
    """Simulate a scene with MuJoCo ("augmented", "plain" or "none"): a Result with
    .metrics and .log. Imports MuJoCo (the supervisor core does not)."""
    from invqp.sim.runner import simulate as _simulate

    return _simulate(scene, supervisor, **kwargs)  # type: ignore[arg-type]


__all__ = [
    "ApproachSpeedConstraint",
    "AugmentedInvarianceControl",
    "BackendUnavailable",
    "Box",
    "Capsule",
    "CartesianImpedance",
    "CartesianSpeedConstraint",
    "Circular",
    "Constraint",
    "ConstraintTerms",
    "ConvexMesh",
    "CorrectiveQP",
    "CycleContext",
    "Cylinder",
    "DistanceConstraint",
    "DisturbanceEstimate",
    "DisturbanceEstimator",
    "ExtendedStateObserver",
    "ExternalEstimate",
    "HalfSpace",
    "InvalidInput",
    "NumericalFailure",
    "InvqpError",
    "JointImpedance",
    "JointPositionConstraint",
    "JointVelocityConstraint",
    "Linear",
    "Mesh",
    "MomentumObserver",
    "NominalController",
    "Obstacle",
    "ObstacleState",
    "PlainInvarianceControl",
    "RobotBody",
    "RobotModel",
    "SelfCollisionConstraint",
    "Sensing",
    "Sphere",
    "StepReport",
    "Static",
    "Supervisor",
    "TorqueConstraint",
    "TorqueRateConstraint",
    "UnknownName",
    "Waypoints",
    "__version__",
    "available_backends",
    "get_backend",
    "invariance_function",
    "invariance_functions",
    "load_scene",
    "simulate",
]


def __getattr__(name: str) -> object:
    """The old constraint names (`invqp.constraints.RENAMED`), with a DeprecationWarning."""
    from invqp.constraints import renamed

    return renamed(name, "invqp")
