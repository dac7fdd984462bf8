"""The scene file's schema: one pydantic model per section (TOML table).

`SceneFile` is the whole file. Tables with a kind are discriminated unions: robot bodies
and obstacles on `shape` (`shapes`), obstacle motions (`motions`), controllers
(`controllers`) and constraints (`constraints`) on `type`. Checks that need the robot
(joint counts, frames, joint names, limits) read the `RobotModel` from the validation
context (`invqp.scene.fields.SceneContext`); `invqp.scene.build.load_scene` loads the URDF first
and passes it. `invqp schema` prints `scene_json_schema()`, and docs/scenes.md is generated
from these models (`python -m tools.scene_docs`).

Units are SI, in brackets in each key's description.
"""

from invqp.scene.models.base import (
    BODY_SHAPES,
    COLLISION_MODES,
    CONSTRAINT_TYPES,
    CONTROLLER_TYPES,
    MOTION_TYPES,
    NOMINAL_RATES,
    OBSERVERS,
    OBSTACLE_SHAPES,
    PLUGIN,
    PYTHON,
    SUPERVISOR_TYPES,
    WEIGHTS,
    SceneModel,
    constraint_types,
    controller_types,
    one_line,
)
from invqp.scene.models.constraints import (
    ApproachSpeedConstraintTable,
    CartesianSpeedConstraintTable,
    ConstraintModel,
    ConstraintTable,
    DistanceConstraintTable,
    JointPositionConstraintTable,
    JointVelocityConstraintTable,
    PythonConstraint,
    RegisteredConstraint,
    SceneWarning,
    SelfCollisionConstraintTable,
    TorqueConstraintTable,
    TorqueRateConstraintTable,
)
from invqp.scene.models.controllers import (
    CartesianImpedanceController,
    ControllerModel,
    ControllerTable,
    JointImpedanceController,
    PythonController,
    RegisteredController,
)
from invqp.scene.models.motions import (
    CircularMotion,
    LinearMotion,
    MotionTable,
    StaticMotion,
    WaypointsMotion,
)
from invqp.scene.models.plant import PLANT_DEFAULTS, PlantSection
from invqp.scene.models.robot import RobotSection, RobotSource
from invqp.scene.models.scene_file import SceneFile, default_constraint_names, scene_json_schema
from invqp.scene.models.shapes import (
    SHAPE_FIELDS,
    BodyModel,
    BodyTable,
    ObstacleModel,
    ObstacleTable,
    ShapedModel,
)
from invqp.scene.models.supervisor import SupervisorSection

__all__ = [
    "BODY_SHAPES",
    "COLLISION_MODES",
    "CONSTRAINT_TYPES",
    "CONTROLLER_TYPES",
    "MOTION_TYPES",
    "NOMINAL_RATES",
    "OBSERVERS",
    "OBSTACLE_SHAPES",
    "PLANT_DEFAULTS",
    "PLUGIN",
    "PYTHON",
    "SHAPE_FIELDS",
    "SUPERVISOR_TYPES",
    "WEIGHTS",
    "ApproachSpeedConstraintTable",
    "BodyModel",
    "BodyTable",
    "CartesianImpedanceController",
    "CartesianSpeedConstraintTable",
    "CircularMotion",
    "ConstraintModel",
    "ConstraintTable",
    "ControllerModel",
    "ControllerTable",
    "DistanceConstraintTable",
    "JointImpedanceController",
    "JointPositionConstraintTable",
    "JointVelocityConstraintTable",
    "LinearMotion",
    "MotionTable",
    "ObstacleModel",
    "ObstacleTable",
    "PlantSection",
    "PythonConstraint",
    "PythonController",
    "RegisteredConstraint",
    "RegisteredController",
    "RobotSection",
    "RobotSource",
    "SceneFile",
    "SceneModel",
    "SceneWarning",
    "SelfCollisionConstraintTable",
    "ShapedModel",
    "StaticMotion",
    "SupervisorSection",
    "TorqueConstraintTable",
    "TorqueRateConstraintTable",
    "WaypointsMotion",
    "constraint_types",
    "controller_types",
    "default_constraint_names",
    "one_line",
    "scene_json_schema",
]
