"""Names, choices and the base model shared by the scene models."""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Annotated, Any, TypeAlias

from pydantic import BaseModel, ConfigDict, Discriminator, ValidationInfo

from invqp.exceptions import InvalidInput
from invqp.plugins import load_class, registered
from invqp.scene_fields import Choice, check_string, context, fail, fmt

SUPERVISOR_TYPES = ("augmented", "plain", "none")
COLLISION_MODES = ("bodies", "urdf")
NOMINAL_RATES = ("model", "measured")
OBSERVERS = ("none", "momentum", "extended_state")
WEIGHTS = ("inverse_inertia", "euclidean")
BODY_SHAPES = ("sphere", "capsule", "box", "cylinder", "mesh")
OBSTACLE_SHAPES = (*BODY_SHAPES, "halfspace")
MOTION_TYPES = ("static", "linear", "waypoints", "circular")
CONTROLLER_TYPES = ("cartesian_impedance", "joint_impedance")
CONSTRAINT_TYPES = (
    "distance",
    "joint_position",
    "joint_velocity",
    "cartesian_speed",
    "approach_speed",
    "torque",
)
#: the type of custom (Python) constraints and controllers
PYTHON = "python"
#: the union tag of entry-point (registered) names
PLUGIN = "registered"

if TYPE_CHECKING:
    SupervisorType: TypeAlias = str
    Collision: TypeAlias = str
    NominalRate: TypeAlias = str
    Observer: TypeAlias = str
    Weight: TypeAlias = str
else:
    SupervisorType = Choice(*SUPERVISOR_TYPES)
    Collision = Choice(*COLLISION_MODES)
    NominalRate = Choice(*NOMINAL_RATES)
    Observer = Choice(*OBSERVERS)
    Weight = Choice(*WEIGHTS)


class SceneModel(BaseModel):
    """A table of a scene file: unknown keys are errors."""

    model_config = ConfigDict(extra="forbid", arbitrary_types_allowed=True)


def _unique(kind: str, name: str, info: ValidationInfo) -> str:
    """`name` not used before by another `kind` in this file (the context remembers)."""
    seen = context(info).seen.setdefault(kind, set())
    if name in seen:
        fail(f"duplicate {kind} name {fmt(name)}")
    seen.add(name)
    return name


def _tag(key: str, classify: Callable[[str], str]) -> Callable[[Any], str | None]:
    """A discriminator reading `key` of a table (or model) and mapping it to a union tag."""

    def tag(value: Any) -> str | None:
        raw = value.get(key) if isinstance(value, dict) else getattr(value, key, None)
        return classify(raw) if isinstance(raw, str) else None

    return tag


def _union(members: list[Any], discriminator: Callable[[Any], str | None]) -> Any:
    from typing import Union

    return Annotated[Union[tuple(members)], Discriminator(discriminator)]  # noqa: UP007


class _CustomPart(BaseModel):
    """A custom class: every key but the ones of the model goes to its constructor."""

    model_config = ConfigDict(extra="allow", arbitrary_types_allowed=True)

    def kwargs(self) -> dict[str, Any]:
        """The constructor's keyword arguments (the table's other keys)."""
        return dict(self.model_extra or {})


def _check_spec(spec: Any, base: type, info: ValidationInfo) -> str:
    text = check_string(spec)
    try:
        load_class(text, base, context(info).base)
    except InvalidInput as exc:
        fail(f"must be {exc.expected}, got {fmt(text)}")
    return text


def construct(cls: type, kwargs: dict[str, Any]) -> Any:
    """cls(**kwargs); a wrong keyword is bad input naming the class."""
    try:
        return cls(**kwargs)
    except TypeError as exc:
        raise InvalidInput("class", f"{cls.__module__}:{cls.__qualname__}", str(exc)) from exc


def _classify(builtin: tuple[str, ...], kind: str) -> Callable[[str], str]:
    def classify(value: str) -> str:
        if value in builtin or value == PYTHON:
            return value
        if value in registered(kind):
            return PLUGIN
        return value

    return classify


def controller_types() -> list[str]:
    """Every valid [controller] type here (built-in, "python", registered names)."""
    return [*CONTROLLER_TYPES, PYTHON, *registered("controller")]


def constraint_types() -> list[str]:
    """Every valid [[constraints]] type here (built-in, "python", registered names)."""
    return [*CONSTRAINT_TYPES, PYTHON, *registered("constraint")]


def one_line(exc: BaseException) -> str:
    """A C++ library's (multi-line) error message on one line."""
    text = str(exc)
    if "message:" in text:  # Coal / Pinocchio: "From file: ... message: <what>"
        text = text.split("message:", 1)[1]
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    return "; ".join(lines) or type(exc).__name__
