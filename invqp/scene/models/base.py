"""Names, choices and the base model shared by the scene models."""

from __future__ import annotations

import inspect
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, ClassVar, TypeAlias

from pydantic import (
    BaseModel,
    ConfigDict,
    Discriminator,
    Field,
    ValidationInfo,
    field_validator,
    model_validator,
)

from invqp.exceptions import InvalidInput
from invqp.scene.models.context import context, did_you_mean, fail, fmt
from invqp.scene.models.fields import Choice, Text
from invqp.scene.plugins import load_class, registered

SUPERVISOR_TYPES = ("augmented", "plain", "none")
COLLISION_MODES = ("bodies", "urdf")
NOMINAL_RATES = ("model", "measured")
OBSERVERS = ("none", "momentum", "extended_state")
WEIGHTS = ("inverse_inertia", "euclidean")
BODY_SHAPES = ("sphere", "capsule", "box", "cylinder", "mesh")
OBSTACLE_SHAPES = (*BODY_SHAPES, "halfspace", "trimesh")
MOTION_TYPES = ("static", "linear", "waypoints", "circular")
CONTROLLER_TYPES = ("cartesian_impedance", "joint_impedance")
CONSTRAINT_TYPES = (
    "distance",
    "joint_position",
    "joint_velocity",
    "cartesian_speed",
    "approach_speed",
    "torque",
    "torque_rate",
    "self_collision",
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


def signature_keys(cls: type) -> tuple[list[str], list[str], bool]:
    """A constructor's keyword arguments: (accepted, required, takes **kwargs)."""
    try:
        sig = inspect.signature(cls)
    except (TypeError, ValueError):  # no introspectable signature: accept anything
        return [], [], True
    named = (inspect.Parameter.POSITIONAL_OR_KEYWORD, inspect.Parameter.KEYWORD_ONLY)
    params = [p for p in sig.parameters.values() if p.kind in named]
    required = [p.name for p in params if p.default is inspect.Parameter.empty]
    var_kw = any(p.kind == inspect.Parameter.VAR_KEYWORD for p in sig.parameters.values())
    return [p.name for p in params], required, var_kw


#: a class (for annotations inside models that have a field named `type`)
AnyClass: TypeAlias = type


class _CustomPart(BaseModel):
    """A custom class: every key but the model's own goes to its constructor, checked
    against the constructor's signature."""

    model_config = ConfigDict(extra="allow", arbitrary_types_allowed=True)
    #: the class the custom class must derive from
    base_class: ClassVar[AnyClass] = object
    #: keys of the table that are not constructor arguments
    own_keys: ClassVar[tuple[str, ...]] = ("type", "class")

    def spec(self) -> str:
        """ "module:Class" of the custom class."""
        raise NotImplementedError

    def kwargs(self) -> dict[str, Any]:
        """The table's other keys."""
        return dict(self.model_extra or {})

    def implicit(self) -> dict[str, Any]:
        """Arguments invqp adds (a constraint's name, gamma, priority)."""
        return {}

    def arguments(self, cls: type) -> dict[str, Any]:
        """The constructor's keyword arguments: the other keys, and of the implicit ones
        those it accepts."""
        accepted, _, var_kw = signature_keys(cls)
        implicit = {k: v for k, v in self.implicit().items() if var_kw or k in accepted}
        return {**self.kwargs(), **implicit}

    def make(self, search: Path | None = None) -> Any:
        """A new instance of the custom class."""
        cls = load_class(self.spec(), self.base_class, search)
        return construct(cls, self.arguments(cls))

    @model_validator(mode="after")
    def _fits_the_constructor(self, info: ValidationInfo) -> _CustomPart:
        spec = self.spec()
        try:
            cls = load_class(spec, self.base_class, context(info).base)
        except InvalidInput as exc:  # a "class" key is checked by its own validator
            if "class" in self.own_keys:
                return self
            fail(f"registered as {spec}: must be {exc.expected}", "type")
        accepted, required, var_kw = signature_keys(cls)
        allowed = ", ".join([*self.own_keys, *accepted])
        given = {**self.kwargs(), **{k: v for k, v in self.implicit().items() if k != "name"}}
        for key in given:
            if not var_kw and key not in accepted:
                hint = did_you_mean(key, [*self.own_keys, *accepted])
                fail(f"unknown key; allowed keys: {allowed} (the arguments of {spec}){hint}", key)
        passed = self.arguments(cls)
        for key in required:
            if key not in passed:
                fail(f"missing required key (an argument of {spec})", key)
        return self


def _check_spec(text: str, base: type, info: ValidationInfo) -> str:
    try:
        load_class(text, base, context(info).base)
    except InvalidInput as exc:
        fail(f"must be {exc.expected}, got {fmt(text)}")
    return text


class _ClassSpec(_CustomPart):
    """A custom part named by `class = "module:Name"` (type = "python"), which must derive
    from `base_class`."""

    class_: Text = Field(
        alias="class",
        description='"package.module:ClassName" (a module next to the scene file is found too)',
    )

    @field_validator("class_")
    @classmethod
    def _importable(cls, spec: str, info: ValidationInfo) -> str:
        return _check_spec(spec, cls.base_class, info)

    def spec(self) -> str:
        return self.class_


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
