"""Shapes of [[robot.bodies]] and [[obstacles]]: one model per shape and role."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import (
    Field,
    PrivateAttr,
    Tag,
    ValidationInfo,
    create_model,
    field_validator,
    model_validator,
)

from invqp.exceptions import InvalidInput
from invqp.geometry import (
    Box,
    Capsule,
    ConvexMesh,
    Cylinder,
    HalfSpace,
    Mesh,
    Obstacle,
    RobotBody,
    Shape,
    Sphere,
    Static,
    rpy_matrix,
)
from invqp.scene.models.base import (
    BODY_SHAPES,
    OBSTACLE_SHAPES,
    SceneModel,
    _tag,
    _union,
    _unique,
    one_line,
)
from invqp.scene.models.context import context, fail, fmt
from invqp.scene.models.fields import (
    FilePath,
    Frame,
    Name,
    NonZeroVec3,
    Positive,
    PositiveVec3,
    Real,
    Vec3,
)
from invqp.scene.models.motions import MotionTable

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
            Field(
                description="mesh file (STL, OBJ, ...), relative to the scene file, absolute "
                "or a package:// URI"
            ),
        ),
        "scale": (Positive, Field(1.0, description="scale of the mesh's coordinates")),
    },
    "trimesh": {
        "file": (
            FilePath,
            Field(
                description="triangle mesh file (STL, OBJ, ...), relative to the scene file, "
                "absolute or a package:// URI"
            ),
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

    _mesh: ConvexMesh | Mesh | None = PrivateAttr(default=None)

    @model_validator(mode="after")
    def _load_mesh(self) -> ShapedModel:
        kind = getattr(self, "shape", None)
        if kind in ("mesh", "trimesh"):
            file: Path = self.file  # type: ignore[attr-defined]
            loader = ConvexMesh if kind == "mesh" else Mesh
            try:
                self._mesh = loader.from_file(file, self.scale)  # type: ignore[attr-defined]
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
        if kind in ("mesh", "trimesh"):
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


ZERO3 = [0.0, 0.0, 0.0]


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


BodyTable = _union(
    _shape_models(
        BodyModel,
        BODY_SHAPES,
        {
            "name": (Name, Field(description="unique name among the robot bodies")),
            "frame": (Frame, Field(description="robot frame the body is attached to")),
        },
        {
            "offset": (Vec3, Field(ZERO3, description="position of the shape in the frame [m]")),
            "rpy": (
                Vec3,
                Field(ZERO3, description="orientation in the frame, roll-pitch-yaw [rad]"),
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
            "rpy": (Vec3, Field(ZERO3, description="fixed orientation, roll-pitch-yaw [rad]")),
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
