"""The whole scene file and its JSON Schema."""

from __future__ import annotations

from typing import Any

from pydantic import Field, model_validator

from invqp.scene.models.base import CONSTRAINT_TYPES, CONTROLLER_TYPES, PYTHON, SceneModel
from invqp.scene.models.constraints import ConstraintTable
from invqp.scene.models.controllers import ControllerTable
from invqp.scene.models.fields import Count, Name, Positive, Text
from invqp.scene.models.plant import PlantSection
from invqp.scene.models.robot import RobotSection
from invqp.scene.models.shapes import ObstacleTable
from invqp.scene.models.supervisor import SupervisorSection
from invqp.scene.plugins import registered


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
