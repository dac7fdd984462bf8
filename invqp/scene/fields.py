"""Value types of scene files: one checker per kind of value, as pydantic annotated types.

Every checker raises `fail(message, *sub)`: a pydantic error whose message keeps the wording
of invqp's scene errors ("must be > 0, got -0.2") and whose `sub` extends the key path
(an index inside an array, ``gains[0]``). Values that depend on the robot (joint counts,
frames, joint names) read the `RobotModel` from the validation context (`SceneContext`);
without one (the URDF could not be loaded) only what does not depend on it is checked.
"""

from __future__ import annotations

import difflib
import json
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, NoReturn, TypeAlias

import numpy as np
from pydantic import PlainValidator, ValidationInfo, WithJsonSchema
from pydantic_core import PydanticCustomError

from invqp.robot.model import RobotModel

#: error type of every check of this module (its context holds "message" and "sub")
ERROR_TYPE = "invqp"


@dataclass
class SceneContext:
    """What validators may look up while a scene file is validated.

    Attributes:
        file: the scene file as given (for warnings).
        base: folder of the scene file: relative paths start here.
        robot: the robot model of [robot] (None when the URDF could not be loaded).
        body_names: every robot body's name ([[robot.bodies]], then the URDF's).
        urdf_body_names: the names of the URDF's collision geometries (collision = "urdf").
        obstacle_names: every obstacle's name.
        seen: names met so far, per kind ("body", "obstacle", "constraint"): duplicates.
    """

    file: str = ""
    base: Path = field(default_factory=Path.cwd)
    robot: RobotModel | None = None
    body_names: list[str] = field(default_factory=list)
    urdf_body_names: list[str] = field(default_factory=list)
    obstacle_names: list[str] = field(default_factory=list)
    seen: dict[str, set[str]] = field(default_factory=dict)


def context(info: ValidationInfo | None) -> SceneContext:
    """The SceneContext of a validation (an empty one outside `load_scene`)."""
    ctx = info.context if info is not None else None
    if isinstance(ctx, SceneContext):
        return ctx
    return SceneContext()


def fail(message: str, *sub: str | int) -> NoReturn:
    """Reject a value: `message` says what is wrong and what was expected; `sub` continues
    the key path below the value (``fail("must be > 0", 1)`` → ``key[1]``)."""
    raise PydanticCustomError(ERROR_TYPE, "{message}", {"message": message, "sub": tuple(sub)})


def fmt(value: Any, limit: int = 80) -> str:
    """A value as TOML would spell it (bounded length), for messages."""
    if isinstance(value, bool):
        text = "true" if value else "false"
    elif isinstance(value, str):
        text = json.dumps(value)
    elif isinstance(value, dict):
        text = "{" + ", ".join(f"{k} = {fmt(v, limit)}" for k, v in value.items()) + "}"
    elif isinstance(value, np.ndarray):
        text = fmt(value.tolist(), limit)
    elif isinstance(value, list | tuple):
        text = "[" + ", ".join(fmt(v, limit) for v in value) + "]"
    else:
        text = str(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def did_you_mean(value: Any, options: Sequence[str]) -> str:
    """' (did you mean "x"?)' for a close option, else ''."""
    if not isinstance(value, str):
        return ""
    close = difflib.get_close_matches(value, list(options), n=1, cutoff=0.6)
    return f" (did you mean {fmt(close[0])}?)" if close else ""


# -- checks ---------------------------------------------------------------------------------


def check_number(
    value: Any, *, gt: float | None = None, ge: float | None = None, lt: float | None = None
) -> float:
    """A finite number within the bounds."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        fail(f"must be a number, got {fmt(value)}")
    x = float(value)
    if not math.isfinite(x):
        fail(f"must be a finite number, got {fmt(value)}")
    if gt is not None and not x > gt:
        fail(f"must be > {gt:g}, got {fmt(value)}")
    if ge is not None and not x >= ge:
        fail(f"must be >= {ge:g}, got {fmt(value)}")
    if lt is not None and not x < lt:
        fail(f"must be < {lt:g}, got {fmt(value)}")
    return x


def check_integer(value: Any, *, ge: int | None = None, le: int | None = None) -> int:
    """An integer within the bounds."""
    if isinstance(value, bool) or not isinstance(value, int):
        fail(f"must be an integer, got {fmt(value)}")
    if ge is not None and value < ge:
        fail(f"must be >= {ge}, got {fmt(value)}")
    if le is not None and value > le:
        fail(f"must be <= {le}, got {fmt(value)}")
    return int(value)


def check_string(value: Any) -> str:
    if not isinstance(value, str):
        fail(f"must be a string, got {fmt(value)}")
    return value


def check_name(value: Any) -> str:
    """A non-empty string."""
    text = check_string(value)
    if not text.strip():
        fail("must be a non-empty name")
    return text


def check_bool(value: Any) -> bool:
    if not isinstance(value, bool):
        fail(f"must be true or false, got {fmt(value)}")
    return value


def check_choice(value: Any, options: Sequence[str]) -> str:
    text = check_string(value)
    if text not in options:
        fail(f"must be one of {', '.join(options)}, got {fmt(value)}{did_you_mean(text, options)}")
    return text


def check_array(value: Any) -> list[Any]:
    if not isinstance(value, list):
        fail(f"must be an array, got {fmt(value)}")
    return value


def check_numbers(
    value: Any,
    *,
    length: int | None = None,
    what: str = "",
    gt: float | None = None,
    ge: float | None = None,
) -> list[float]:
    """An array of numbers (of `length` when given; `what` says what one value is for)."""
    items = check_array(value)
    if length is not None and len(items) != length:
        fail(f"must have {length} values{what}, got {len(items)}: {fmt(value)}")
    out = []
    for i, v in enumerate(items):
        try:
            out.append(check_number(v, gt=gt, ge=ge))
        except PydanticCustomError as exc:
            fail(str(exc.context["message"]) if exc.context else str(exc), i)
    return out


def check_vector3(value: Any, *, nonzero: bool = False, gt: float | None = None) -> list[float]:
    """Three numbers [x, y, z] (not all zero with `nonzero`)."""
    vec = check_numbers(value, length=3, what=" [x, y, z]", gt=gt)
    if nonzero and not any(vec):
        fail(f"must be a non-zero vector, got {fmt(value)}")
    return vec


def check_scalar_or_list(
    value: Any,
    length: int | None,
    *,
    gt: float | None = None,
    ge: float | None = None,
    what: str = "",
) -> float | list[float]:
    """One number for every entry, or an array of `length` numbers (any length when None).

    The one check behind every "scalar or one per joint / axis" key.
    """
    if isinstance(value, list):
        return check_numbers(value, length=length, what=what, gt=gt, ge=ge)
    if isinstance(value, bool) or not isinstance(value, int | float):
        count = f"{length} " if length is not None else ""
        fail(f"must be a number or an array of {count}numbers, got {fmt(value)}")
    return check_number(value, gt=gt, ge=ge)


def per_joint(robot: RobotModel) -> str:
    """The `what` of a per-joint array: " (one per actuated joint: names)"."""
    return f" (one per actuated joint: {', '.join(robot.joint_names)})"


def check_names(value: Any) -> list[str]:
    """A list of distinct, non-empty names."""
    items = check_array(value)
    out: list[str] = []
    for i, v in enumerate(items):
        try:
            out.append(check_name(v))
        except PydanticCustomError as exc:
            fail(str(exc.context["message"]) if exc.context else str(exc), i)
        if out[-1] in out[:-1]:
            fail(f"duplicate name {fmt(out[-1])}", i)
    return out


def check_existing(names: Sequence[str], valid: Sequence[str], kind: str) -> None:
    """Every name is one of `valid` (the message lists them)."""
    plural = f"{kind[:-1]}ies" if kind.endswith("y") else f"{kind}s"
    listed = ", ".join(dict.fromkeys(valid)) or "(none)"
    for i, nm in enumerate(names):
        if nm not in valid:
            hint = did_you_mean(nm, valid)
            fail(f"unknown {kind} {fmt(nm)}; valid {plural}: {listed}{hint}", i)


def check_frame(value: Any, robot: RobotModel | None) -> str:
    """A frame of the robot."""
    name = check_name(value)
    if robot is not None and not robot.model.existFrame(name):
        hint = did_you_mean(name, robot.frame_names)
        fail(f"unknown frame {fmt(name)}; valid frames: {', '.join(robot.frame_names)}{hint}")
    return name


def check_path(value: Any, base: Path, *, directory: bool = False) -> Path:
    """An existing file (folder) given absolute or relative to `base`; the absolute path."""
    text = check_name(value)
    if text.startswith("package://") and not directory:
        from invqp.robot.packages import package_roots, resolve_package_uri

        found = resolve_package_uri(text)
        if found is None:
            roots = (
                ", ".join(map(str, package_roots())) or "none (is example-robot-data installed?)"
            )
            fail(f"file not found: {fmt(text)} (looked up under: {roots})")
        return found
    p = Path(text).expanduser()
    p = (p if p.is_absolute() else base / p).resolve()
    if directory and not p.is_dir():
        fail(f"must be an existing directory, got {fmt(text)} ({p})")
    if not directory and not p.is_file():
        fail(f"file not found: {fmt(text)} ({p})")
    return p


# -- annotated types --------------------------------------------------------------------------

_NUMBER = {"type": "number"}


def _bounds(gt: float | None, ge: float | None, lt: float | None) -> dict[str, Any]:
    out: dict[str, Any] = {}
    if gt is not None:
        out["exclusiveMinimum"] = gt
    if ge is not None:
        out["minimum"] = ge
    if lt is not None:
        out["exclusiveMaximum"] = lt
    return out


def _plain(func: Callable[..., Any], schema: dict[str, Any]) -> tuple[Any, Any]:
    return PlainValidator(func), WithJsonSchema(schema)


def Number(gt: float | None = None, ge: float | None = None, lt: float | None = None) -> Any:
    """A finite float within the bounds."""
    return Annotated[
        float,
        *_plain(lambda v: check_number(v, gt=gt, ge=ge, lt=lt), {**_NUMBER, **_bounds(gt, ge, lt)}),
    ]


def Integer(ge: int | None = None, le: int | None = None) -> Any:
    """An integer within the bounds."""
    schema: dict[str, Any] = {"type": "integer"}
    if ge is not None:
        schema["minimum"] = ge
    if le is not None:
        schema["maximum"] = le
    return Annotated[int, *_plain(lambda v: check_integer(v, ge=ge, le=le), schema)]


_Bool = Annotated[bool, *_plain(check_bool, {"type": "boolean"})]
_Text = Annotated[str, *_plain(check_string, {"type": "string"})]
_Name = Annotated[str, *_plain(check_name, {"type": "string", "minLength": 1})]


def Choice(*options: str) -> Any:
    """One of `options`."""
    return Annotated[str, *_plain(lambda v: check_choice(v, options), {"enum": list(options)})]


def Vector3(nonzero: bool = False, gt: float | None = None) -> Any:
    """[x, y, z]."""
    item = {**_NUMBER, **_bounds(gt, None, None)}
    schema = {"type": "array", "items": item, "minItems": 3, "maxItems": 3}
    return Annotated[
        list[float], *_plain(lambda v: check_vector3(v, nonzero=nonzero, gt=gt), schema)
    ]


def Numbers(gt: float | None = None, ge: float | None = None) -> Any:
    """An array of numbers (its length is checked by the model)."""
    schema = {"type": "array", "items": {**_NUMBER, **_bounds(gt, ge, None)}}
    return Annotated[list[float], *_plain(lambda v: check_numbers(v, gt=gt, ge=ge), schema)]


def _joint_vector(value: Any, info: ValidationInfo) -> list[float]:
    robot = context(info).robot
    if robot is None:
        return check_numbers(value)
    return check_numbers(value, length=robot.n, what=per_joint(robot))


#: one value per actuated joint of the robot [rad or m]
_JointVector = Annotated[
    list[float],
    *_plain(_joint_vector, {"type": "array", "items": _NUMBER, "description": "one per joint"}),
]


def PerJoint(gt: float | None = None, ge: float | None = None) -> Any:
    """A number for every joint, or one per actuated joint."""

    def check(value: Any, info: ValidationInfo) -> float | list[float]:
        robot = context(info).robot
        if robot is None:
            return check_scalar_or_list(value, None, gt=gt, ge=ge)
        return check_scalar_or_list(value, robot.n, gt=gt, ge=ge, what=per_joint(robot))

    item = {**_NUMBER, **_bounds(gt, ge, None)}
    schema = {"oneOf": [item, {"type": "array", "items": item}]}
    return Annotated[float | list[float], *_plain(check, schema)]


def PerAxis(gt: float | None = None, ge: float | None = None) -> Any:
    """A number for every axis, or one per axis x, y, z."""
    item = {**_NUMBER, **_bounds(gt, ge, None)}
    schema = {"oneOf": [item, {"type": "array", "items": item, "minItems": 3, "maxItems": 3}]}

    def check(value: Any) -> float | list[float]:
        return check_scalar_or_list(value, 3, gt=gt, ge=ge, what=" (one per axis x, y, z)")

    return Annotated[float | list[float], *_plain(check, schema)]


def ScalarOrList(gt: float | None = None, ge: float | None = None) -> Any:
    """A number for every entry or an array (its length is checked by the model)."""
    item = {**_NUMBER, **_bounds(gt, ge, None)}
    schema = {"oneOf": [item, {"type": "array", "items": item}]}
    return Annotated[
        float | list[float], *_plain(lambda v: check_scalar_or_list(v, None, gt=gt, ge=ge), schema)
    ]


def _frame(value: Any, info: ValidationInfo) -> str:
    return check_frame(value, context(info).robot)


#: a frame of the robot (a Pinocchio frame: links, joints, fixed frames of the URDF)
_Frame = Annotated[str, *_plain(_frame, {"type": "string", "minLength": 1})]

_Names = Annotated[
    list[str],
    *_plain(check_names, {"type": "array", "items": {"type": "string"}, "uniqueItems": True}),
]


def _file(value: Any, info: ValidationInfo) -> Path:
    return check_path(value, context(info).base)


def _folder(value: Any, info: ValidationInfo) -> Path:
    return check_path(value, context(info).base, directory=True)


#: a file, relative to the scene file or absolute
_FilePath = Annotated[Path, *_plain(_file, {"type": "string", "minLength": 1})]
#: a folder, relative to the scene file or absolute
_DirPath = Annotated[Path, *_plain(_folder, {"type": "string", "minLength": 1})]


# -- the aliases the models use (plain types for mypy, checked types at run time) -----------

if TYPE_CHECKING:
    Positive: TypeAlias = float
    NonNegative: TypeAlias = float
    Negative: TypeAlias = float
    Real: TypeAlias = float
    Count: TypeAlias = int
    Priority: TypeAlias = int
    NaturalInt: TypeAlias = int
    Int: TypeAlias = int
    Vec3: TypeAlias = list[float]
    NonZeroVec3: TypeAlias = list[float]
    PositiveVec3: TypeAlias = list[float]
    AnyNumbers: TypeAlias = list[float]
    PerJointPositive: TypeAlias = float | list[float]
    PerJointNonNegative: TypeAlias = float | list[float]
    PerAxisPositive: TypeAlias = float | list[float]
    ScalarOrListPositive: TypeAlias = float | list[float]
    Bool: TypeAlias = bool
    Text: TypeAlias = str
    Name: TypeAlias = str
    Frame: TypeAlias = str
    JointVector: TypeAlias = list[float]
    Names: TypeAlias = list[str]
    FilePath: TypeAlias = Path
    DirPath: TypeAlias = Path
else:
    Bool, Text, Name, Frame = _Bool, _Text, _Name, _Frame
    JointVector, Names, FilePath, DirPath = _JointVector, _Names, _FilePath, _DirPath
    Positive = Number(gt=0)
    NonNegative = Number(ge=0)
    Negative = Number(lt=0)
    Real = Number()
    Count = Integer(ge=1)
    Priority = Integer(ge=0, le=5)
    NaturalInt = Integer(ge=0)
    Int = Integer()
    Vec3 = Vector3()
    NonZeroVec3 = Vector3(nonzero=True)
    PositiveVec3 = Vector3(gt=0)
    AnyNumbers = Numbers()
    PerJointPositive = PerJoint(gt=0)
    PerJointNonNegative = PerJoint(ge=0)
    PerAxisPositive = PerAxis(gt=0)
    ScalarOrListPositive = ScalarOrList(gt=0)
