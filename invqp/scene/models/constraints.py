"""[[constraints]]: one model per constraint type, and their union `ConstraintTable`.

The joint constraints are in `joint_constraints`, the keys every type takes in
`constraint_model`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any, ClassVar, Literal

from pydantic import ConfigDict, Field, Tag, ValidationInfo, field_validator, model_validator

from invqp.constraints import (
    ApproachSpeedConstraint,
    CartesianSpeedConstraint,
    Constraint,
    DistanceConstraint,
    SelfCollisionConstraint,
)
from invqp.geometry import RobotBody
from invqp.scene.models.base import (
    CONSTRAINT_TYPES,
    PLUGIN,
    PYTHON,
    AnyClass,
    _classify,
    _ClassSpec,
    _tag,
    _union,
)
from invqp.scene.models.constraint_model import ConstraintModel, existing
from invqp.scene.models.context import context, fail
from invqp.scene.models.fields import Frame, Name, Names, NonNegative, NonZeroVec3, Positive, Vec3
from invqp.scene.models.joint_constraints import (
    JointPositionConstraintTable,
    JointVelocityConstraintTable,
    SceneWarning,
    TorqueConstraintTable,
    TorqueRateConstraintTable,
)
from invqp.scene.models.shapes import ZERO3
from invqp.scene.plugins import registered


class _PairConstraint(ConstraintModel):
    bodies: Names | None = Field(None, description="robot bodies (default: every body)")
    obstacles: Names | None = Field(None, description="obstacles (default: every obstacle)")

    @field_validator("bodies")
    @classmethod
    def _bodies_exist(cls, names: list[str], info: ValidationInfo) -> list[str] | None:
        return existing(names, context(info).body_names, "body")

    @field_validator("obstacles")
    @classmethod
    def _obstacles_exist(cls, names: list[str], info: ValidationInfo) -> list[str] | None:
        return existing(names, context(info).obstacle_names, "obstacle")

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

    switch_safe: bool = Field(
        True,
        description="fade the curvature term of d̈ out near a change of the nearest feature "
        "(box face/edge/vertex...), so that ḧ stays continuous (docs/geometry.md)",
    )
    switch_band: Positive = Field(
        0.03, description="width of that band around each feature boundary [m]"
    )

    def chosen(self, bodies: dict[str, RobotBody]) -> list[RobotBody]:
        return [bodies[b] for b in (self.bodies or list(bodies))]

    def switch(self) -> dict[str, Any]:
        return {"switch_safe": self.switch_safe, "switch_band": self.switch_band}


class DistanceConstraintTable(_PairConstraint):
    """[[constraints]] type = "distance": h = r_body + r_obstacle + margin − d ≤ 0 for every
    (body, obstacle) pair (d: distance between the shapes' cores)."""

    type: Literal["distance"]  # type: ignore[assignment]
    margin: NonNegative = Field(0.0, description="safety margin added to the distance [m]")

    def build(self, bodies: dict[str, RobotBody], search: Path | None = None) -> Constraint:
        return DistanceConstraint(
            self.chosen(bodies),
            self.obstacles,
            margin=self.margin,
            **self.common(),
            **self.switch(),
        )


class ApproachSpeedConstraintTable(_PairConstraint):
    """[[constraints]] type = "approach_speed": the speed at which each body closes in on
    each obstacle is at most `max_speed`."""

    type: Literal["approach_speed"]  # type: ignore[assignment]
    max_speed: Positive = Field(description="largest approach speed [m/s]")

    def build(self, bodies: dict[str, RobotBody], search: Path | None = None) -> Constraint:
        return ApproachSpeedConstraint(
            self.chosen(bodies), self.max_speed, self.obstacles, **self.common(), **self.switch()
        )


class SelfCollisionConstraintTable(ConstraintModel):
    """[[constraints]] type = "self_collision": h = r_a + r_b + margin − d ≤ 0 between
    robot bodies on different links (both move: the rows use both Jacobians)."""

    type: Literal["self_collision"]  # type: ignore[assignment]
    bodies: Names | None = Field(None, description="robot bodies (default: every body)")
    pairs: list[list[Name]] | None = Field(
        None,
        description="[[body_a, body_b], …] (default: every pair of the bodies on links that "
        "are neither the same nor parent and child)",
    )
    margin: NonNegative = Field(0.0, description="safety margin added to the distance [m]")

    @field_validator("bodies")
    @classmethod
    def _bodies_exist(cls, names: list[str], info: ValidationInfo) -> list[str] | None:
        return existing(names, context(info).body_names, "body")

    @field_validator("pairs")
    @classmethod
    def _pairs_exist(cls, pairs: list[list[str]], info: ValidationInfo) -> list[list[str]]:
        valid = context(info).body_names
        for i, pair in enumerate(pairs):
            if len(pair) != 2 or pair[0] == pair[1]:
                fail(f"must name two different bodies, got {pair}", i)
            for j, name in enumerate(pair):
                if valid and name not in valid:
                    fail(f"unknown body {name!r}; valid bodies: {', '.join(valid)}", i, j)
        return pairs

    def build(self, bodies: dict[str, RobotBody], search: Path | None = None) -> Constraint:
        chosen = [bodies[b] for b in (self.bodies or list(bodies))]
        if self.pairs is not None:  # the bodies of the pairs, even if `bodies` omits them
            names = {n for pair in self.pairs for n in pair}
            chosen += [bodies[n] for n in sorted(names) if bodies[n] not in chosen]
        pairs = None if self.pairs is None else [(a, b) for a, b in self.pairs]
        return SelfCollisionConstraint(chosen, pairs, margin=self.margin, **self.common())


class CartesianSpeedConstraintTable(ConstraintModel):
    """[[constraints]] type = "cartesian_speed": the speed of a point of `frame` along each
    of `directions` (world frame) is at most `max_speed`: wᵀṗ ≤ v_max."""

    type: Literal["cartesian_speed"]  # type: ignore[assignment]
    frame: Frame = Field(description="robot frame")
    max_speed: Positive = Field(description="largest speed [m/s]")
    offset: Vec3 = Field(ZERO3, description="the point in the frame [m]")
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
        return CartesianSpeedConstraint(
            self.frame, self.max_speed, self.offset, self.directions, **self.common()
        )


class PythonConstraint(_ClassSpec, ConstraintModel):
    """[[constraints]] type = "python": your own invqp.Constraint subclass. Its constructor
    gets `name` (and `gamma`, `priority` when set) and the table's other keys."""

    model_config = ConfigDict(extra="allow", arbitrary_types_allowed=True)

    type: Literal["python"]  # type: ignore[assignment]

    base_class: ClassVar[AnyClass] = Constraint
    own_keys: ClassVar[tuple[str, ...]] = ("type", "class")

    def implicit(self) -> dict[str, Any]:
        out: dict[str, Any] = {"name": self.name}
        if self.gamma is not None:
            out["gamma"] = self.gamma
        if self.priority is not None:
            out["priority"] = self.priority
        return out

    def build(self, bodies: dict[str, RobotBody], search: Path | None = None) -> Constraint:
        return self.make(search)  # type: ignore[no-any-return]


class RegisteredConstraint(PythonConstraint):
    """[[constraints]] type = <a name registered by a package> (entry-point group
    "invqp.constraints"); like type = "python" without `class`."""

    type: str = Field(description="a name of the invqp.constraints entry points")  # type: ignore[assignment]
    class_: str | None = Field(None, alias="class", exclude=True)  # type: ignore[assignment]

    @field_validator("class_")
    @classmethod
    def _importable(cls, spec: Any, info: ValidationInfo) -> str:
        fail('not a key of a registered constraint (only of type = "python")')

    own_keys: ClassVar[tuple[str, ...]] = ("type",)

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
        Annotated[TorqueRateConstraintTable, Tag("torque_rate")],
        Annotated[SelfCollisionConstraintTable, Tag("self_collision")],
        Annotated[PythonConstraint, Tag(PYTHON)],
        Annotated[RegisteredConstraint, Tag(PLUGIN)],
    ],
    _tag("type", _classify(CONSTRAINT_TYPES, "constraint")),
)


__all__ = [
    "ApproachSpeedConstraintTable",
    "CartesianSpeedConstraintTable",
    "ConstraintModel",
    "ConstraintTable",
    "DistanceConstraintTable",
    "JointPositionConstraintTable",
    "JointVelocityConstraintTable",
    "PythonConstraint",
    "RegisteredConstraint",
    "SceneWarning",
    "SelfCollisionConstraintTable",
    "TorqueConstraintTable",
    "TorqueRateConstraintTable",
]
