"""Value types of scene files: pydantic Annotated aliases, the one scene-file validation layer.

Types, bounds and lengths are pydantic's own constraints (`Field(strict=True, gt=…)`,
``min_length``), so the JSON Schema (`invqp schema`) states them; `invqp.scene.errors` words
their errors as invqp does ("must be > 0, got -0.2"). What pydantic cannot know — a count
that depends on the robot, a frame or a file that must exist, names that must differ — is
an `AfterValidator` here, rejecting with `fail`. The constructors the models build keep
their own checks: they are the Python API's layer.

Strict types: a TOML integer is a number, but true is not a number and 2.5 is not an
integer; numbers are finite.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, Literal, TypeAlias, Union

from pydantic import AfterValidator, Discriminator, Field, Tag, ValidationInfo

from invqp.robot.model import RobotModel
from invqp.robot.packages import package_roots, resolve_package_uri
from invqp.scene.models.context import check_length, context, did_you_mean, fail, fmt

#: the error type of a value that is neither a number nor an array of numbers
NUMBER_OR_ARRAY = "number_or_array"


def Number(gt: float | None = None, ge: float | None = None, lt: float | None = None) -> Any:
    """A finite number within the bounds (a TOML integer or float) [the key's unit]."""
    return Annotated[float, Field(strict=True, allow_inf_nan=False, gt=gt, ge=ge, lt=lt)]


def Integer(ge: int | None = None, le: int | None = None) -> Any:
    """An integer within the bounds."""
    return Annotated[int, Field(strict=True, ge=ge, le=le)]


def Choice(*options: str) -> Any:
    """One of `options` (a JSON Schema enum)."""
    return Literal[options]


def _list_of(item: Any) -> Any:
    """list[item] of an item type built at run time (which mypy cannot follow)."""
    return list[item]  # type: ignore[valid-type]


def _not_blank(text: str) -> str:
    if not text.strip():
        fail("must be a non-empty name")
    return text


_Bool = Annotated[bool, Field(strict=True)]
_Text = Annotated[str, Field(strict=True)]
_Name = Annotated[str, Field(strict=True, min_length=1), AfterValidator(_not_blank)]


def Vector3(nonzero: bool = False, gt: float | None = None) -> Any:
    """[x, y, z] (not all zero with `nonzero`)."""

    def not_zero(vec: list[float]) -> list[float]:
        if nonzero and not any(vec):
            fail(f"must be a non-zero vector, got {fmt(vec)}")
        return vec

    return Annotated[
        _list_of(Number(gt=gt)), Field(min_length=3, max_length=3), AfterValidator(not_zero)
    ]


def Numbers(gt: float | None = None, ge: float | None = None) -> Any:
    """An array of numbers (its length is checked by the model)."""
    return _list_of(Number(gt=gt, ge=ge))


def per_joint(robot: RobotModel) -> str:
    """The `what` of a per-joint array: " (one per actuated joint: names)"."""
    return f" (one per actuated joint: {', '.join(robot.joint_names)})"


def _one_per_joint(values: Any, info: ValidationInfo) -> Any:
    """An array has one value per actuated joint of the robot (when it is known)."""
    robot = context(info).robot
    if robot is not None and isinstance(values, list):
        check_length(values, robot.n, per_joint(robot))
    return values


#: one value per actuated joint of the robot [rad or m]
_JointVector: Any = Annotated[_list_of(Number()), AfterValidator(_one_per_joint)]


def _number_or_array(value: Any) -> str | None:
    if isinstance(value, list):
        return "array"
    if isinstance(value, int | float) and not isinstance(value, bool):
        return "number"
    return None


def ScalarOrList(
    gt: float | None = None, ge: float | None = None, length: int | None = None
) -> Any:
    """A number for every entry, or an array (of `length` numbers when given)."""
    item = Number(gt=gt, ge=ge)
    array: Any = Annotated[_list_of(item), Field(min_length=length, max_length=length)]
    return Annotated[
        Union[Annotated[item, Tag("number")], Annotated[array, Tag("array")]],  # noqa: UP007
        Discriminator(
            _number_or_array,
            custom_error_type=NUMBER_OR_ARRAY,
            custom_error_message="must be a number or an array of numbers",
        ),
    ]


def PerJoint(gt: float | None = None, ge: float | None = None) -> Any:
    """A number for every joint, or one per actuated joint."""
    return Annotated[ScalarOrList(gt=gt, ge=ge), AfterValidator(_one_per_joint)]


def PerAxis(gt: float | None = None, ge: float | None = None) -> Any:
    """A number for every axis, or one per axis x, y, z."""
    return ScalarOrList(gt=gt, ge=ge, length=3)


def _frame_exists(name: str, info: ValidationInfo) -> str:
    robot = context(info).robot
    if robot is not None and not robot.model.existFrame(name):
        hint = did_you_mean(name, robot.frame_names)
        fail(f"unknown frame {fmt(name)}; valid frames: {', '.join(robot.frame_names)}{hint}")
    return name


#: a frame of the robot (a Pinocchio frame: links, joints, fixed frames of the URDF)
_Frame = Annotated[_Name, AfterValidator(_frame_exists)]


def _distinct(names: list[str]) -> list[str]:
    for i, name in enumerate(names):
        if name in names[:i]:
            fail(f"duplicate name {fmt(name)}", i)
    return names


_Names = Annotated[
    list[_Name], AfterValidator(_distinct), Field(json_schema_extra={"uniqueItems": True})
]


def _resolve(text: str, info: ValidationInfo, directory: bool) -> Path:
    """An existing file (folder) given absolute, relative to the scene file, or (a file) as
    a package:// URI; the absolute path."""
    if text.startswith("package://") and not directory:
        found = resolve_package_uri(text)
        if found is None:
            roots = (
                ", ".join(map(str, package_roots())) or "none (is example-robot-data installed?)"
            )
            fail(f"file not found: {fmt(text)} (looked up under: {roots})")
        return found
    p = Path(text).expanduser()
    p = (p if p.is_absolute() else context(info).base / p).resolve()
    if directory and not p.is_dir():
        fail(f"must be an existing directory, got {fmt(text)} ({p})")
    if not directory and not p.is_file():
        fail(f"file not found: {fmt(text)} ({p})")
    return p


def _file(text: str, info: ValidationInfo) -> Path:
    return _resolve(text, info, directory=False)


def _folder(text: str, info: ValidationInfo) -> Path:
    return _resolve(text, info, directory=True)


#: a file, relative to the scene file, absolute or package://; validated to its absolute Path
_FilePath = Annotated[_Name, AfterValidator(_file)]
#: a folder, relative to the scene file or absolute; validated to its absolute Path
_DirPath = Annotated[_Name, AfterValidator(_folder)]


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
    PositiveNumbers: TypeAlias = list[float]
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
    PositiveNumbers = Numbers(gt=0)
    PerJointPositive = PerJoint(gt=0)
    PerJointNonNegative = PerJoint(ge=0)
    PerAxisPositive = PerAxis(gt=0)
    ScalarOrListPositive = ScalarOrList(gt=0)
