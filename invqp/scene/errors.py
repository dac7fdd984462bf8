"""Scene-file problems: `SceneError`, and pydantic's validation errors as (key path, message).

The key path is the one a user reads in the TOML file (``obstacles[1].radius``): pydantic's
location without the tags of discriminated unions. Messages keep invqp's wording
("missing required key", "unknown key; allowed keys: …", "must be one of …, got …").
"""

from __future__ import annotations

import re
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from types import UnionType
from typing import Annotated, Any, Union, get_args, get_origin

from pydantic import BaseModel, Discriminator, Tag, ValidationError
from pydantic.fields import FieldInfo

from invqp.exceptions import InvalidInput, InvqpError, UnknownName
from invqp.scene.models import (
    PLUGIN,
    RegisteredConstraint,
    constraint_types,
    controller_types,
    one_line,
)
from invqp.scene.models.context import ERROR_TYPE, did_you_mean, fmt
from invqp.scene.models.fields import NUMBER_OR_ARRAY

# -- the error ------------------------------------------------------------------------------


class SceneError(InvalidInput):
    """A scene file that cannot be right: every problem found in it.

    Attributes:
        file: the scene file, as given to `load_scene`.
        key: key path of the (first) offending value, e.g. "obstacles[1].radius" ("" for
            the file itself).
        message: what is wrong and what was expected.
        errors: every problem of the file (this one first), each a SceneError.
    """

    def __init__(
        self,
        file: str | Path,
        key: str,
        message: str,
        others: Sequence[tuple[str, str]] = (),
    ) -> None:
        self.file = str(file)
        self.key = key
        self.message = message
        self.what = key
        self.value = None
        self.expected = message
        self._others = [(k, m) for k, m in others]
        text = f"{self.file}: {key}: {message}" if key else f"{self.file}: {message}"
        Exception.__init__(self, text)

    @property
    def errors(self) -> list[SceneError]:
        """Every problem of the file, one SceneError each (this one first)."""
        return [SceneError(self.file, self.key, self.message)] + [
            SceneError(self.file, k, m) for k, m in self._others
        ]

    @classmethod
    def many(cls, file: str | Path, problems: Sequence[tuple[str, str]]) -> SceneError:
        """One SceneError for (key, message) problems, in file order."""
        (key, message), *others = problems
        return cls(file, key, message, others)

    def __str__(self) -> str:
        return "\n".join(str(e.args[0]) for e in self.errors) if self._others else self.args[0]

    def __reduce__(self) -> tuple[Any, ...]:
        return (type(self), (self.file, self.key, self.message, self._others))


@contextmanager
def at(file: str, key: str) -> Iterator[None]:
    """Re-raise errors of the builders as a SceneError at `key`."""
    try:
        yield
    except SceneError:
        raise
    except UnknownName as exc:
        raise SceneError(file, key, str(exc)) from exc
    except InvalidInput as exc:
        raise SceneError(file, key, f"{exc.what}: {exc.expected}, got {fmt(exc.value)}") from exc
    except InvqpError as exc:
        raise SceneError(file, key, str(exc)) from exc
    except (ValueError, RuntimeError, OSError) as exc:  # Pinocchio, Coal, file system
        raise SceneError(file, key, one_line(exc)) from exc


# -- pydantic errors as (key path, message) -------------------------------------------------

# what a location points at: ("model", cls) | ("list", item) | ("dict", value) |
# ("union", {tag: model}) | ("scalar", None)
_Kind = tuple[str, Any]


def _unwrap(tp: Any) -> _Kind:
    while True:
        origin = get_origin(tp)
        if origin is Annotated:
            inner, *meta = get_args(tp)
            if any(isinstance(m, Discriminator) for m in meta):
                members: dict[str, Any] = {}
                for member in get_args(inner):
                    cls, *tags = get_args(member)
                    tag = next(t.tag for t in tags if isinstance(t, Tag))
                    members[tag] = cls if _is_model(cls) else _unwrap(cls)
                return ("union", members)
            tp = inner
            continue
        if origin in (Union, UnionType):
            args = [a for a in get_args(tp) if a is not type(None)]
            if len(args) == 1:
                tp = args[0]
                continue
            return ("scalar", None)
        if origin is list:
            return ("list", get_args(tp)[0])
        if origin is dict:
            return ("dict", get_args(tp)[1])
        if _is_model(tp):
            return ("model", tp)
        return ("scalar", None)


def _is_model(tp: Any) -> bool:
    return isinstance(tp, type) and issubclass(tp, BaseModel)


def _field(cls: type[BaseModel], key: Any) -> FieldInfo | None:
    for name, info in cls.model_fields.items():
        if key in (name, info.alias):
            return info
    return None


def _field_type(info: FieldInfo) -> Any:
    disc = [m for m in info.metadata if isinstance(m, Discriminator)]
    if (
        info.discriminator is not None
        and not disc
        and isinstance(info.discriminator, Discriminator)
    ):
        disc = [info.discriminator]
    return Annotated[info.annotation, disc[0]] if disc else info.annotation


def allowed_keys(cls: type[BaseModel]) -> list[str]:
    """The keys of a table's model, in file order."""
    return [info.alias or name for name, info in cls.model_fields.items()]


def locate(root: type[BaseModel], loc: tuple[Any, ...]) -> tuple[list[str | int], _Kind]:
    """The key path of a pydantic location and what it points at."""
    parts: list[str | int] = []
    kind: _Kind = ("model", root)
    for elem in loc:
        what, arg = kind
        if what == "model":
            parts.append(elem)
            info = _field(arg, elem)
            kind = _unwrap(_field_type(info)) if info is not None else ("scalar", None)
        elif what in ("list", "dict"):
            parts.append(elem)
            kind = _unwrap(arg)
        elif what == "union":  # the tag is not part of the key path
            member = arg.get(elem)
            kind = ("model", member) if _is_model(member) else member or ("scalar", None)
        else:
            parts.append(elem)
    return parts, kind


def key_path(parts: list[str | int]) -> str:
    """["obstacles", 1, "radius"] → "obstacles[1].radius"."""
    out = ""
    for p in parts:
        if isinstance(p, int):
            out += f"[{p}]"
        else:
            out = f"{out}.{p}" if out else str(p)
    return out


def _union_problem(parts: list[str | int], members: dict[str, Any], value: Any) -> tuple[str, str]:
    if not isinstance(value, dict):
        return key_path(parts), f"must be a table, got {fmt(value)}"
    models = [m for m in members.values() if _is_model(m)]
    key = "shape" if all("shape" in m.model_fields for m in models) else "type"
    if PLUGIN in members:
        valid = (
            constraint_types() if members[PLUGIN] is RegisteredConstraint else controller_types()
        )
    else:
        valid = list(members)
    path = key_path([*parts, key])
    if key not in value:
        return path, "missing required key"
    hint = did_you_mean(value[key], valid)
    return path, f"must be one of {', '.join(valid)}, got {fmt(value[key])}{hint}"


def _length(ctx: dict[str, Any], value: Any) -> str:
    n = ctx.get("min_length") if ctx.get("min_length") is not None else ctx.get("max_length")
    what = " [x, y, z]" if n == 3 else ""  # the scene's fixed-length arrays are 3-vectors
    got = ctx.get("actual_length", len(value) if isinstance(value, list) else "?")
    return f"must have {n} values{what}, got {got}: {fmt(value)}"


def _choice(ctx: dict[str, Any], value: Any) -> str:
    options = re.findall(r"'((?:[^'\\]|\\.)*)'", str(ctx.get("expected", "")))
    hint = did_you_mean(value, options)
    return f"must be one of {', '.join(options)}, got {fmt(value)}{hint}"


#: invqp's wording of pydantic's errors: error type → message(ctx, value)
WORDING: dict[str, Callable[[dict[str, Any], Any], str]] = {
    "float_type": lambda c, v: f"must be a number, got {fmt(v)}",
    "float_parsing": lambda c, v: f"must be a number, got {fmt(v)}",
    "finite_number": lambda c, v: f"must be a finite number, got {fmt(v)}",
    "greater_than": lambda c, v: f"must be > {c['gt']:g}, got {fmt(v)}",
    "greater_than_equal": lambda c, v: f"must be >= {c['ge']:g}, got {fmt(v)}",
    "less_than": lambda c, v: f"must be < {c['lt']:g}, got {fmt(v)}",
    "less_than_equal": lambda c, v: f"must be <= {c['le']:g}, got {fmt(v)}",
    "int_type": lambda c, v: f"must be an integer, got {fmt(v)}",
    "int_from_float": lambda c, v: f"must be an integer, got {fmt(v)}",
    "bool_type": lambda c, v: f"must be true or false, got {fmt(v)}",
    "string_type": lambda c, v: f"must be a string, got {fmt(v)}",
    "string_too_short": lambda c, v: "must be a non-empty name",
    "too_short": _length,
    "too_long": _length,
    "literal_error": _choice,
    NUMBER_OR_ARRAY: lambda c, v: f"must be a number or an array of numbers, got {fmt(v)}",
}


def located_errors(
    exc: ValidationError, root: type[BaseModel], prefix: tuple[str, ...] = ()
) -> list[tuple[str, str]]:
    """Every error of a validation as (key path, message), in pydantic's (file) order.

    Args:
        exc: the error of `root.model_validate(...)`.
        root: the model validated.
        prefix: key path of `root` in the file (("robot",) for the [robot] table alone).
    """
    out: list[tuple[str, str]] = []
    for err in exc.errors(include_url=False):
        loc = tuple(err["loc"])
        parts, (what, arg) = locate(root, loc)
        parts = [*prefix, *parts]
        kind = err["type"]
        value = err.get("input")
        ctx = err.get("ctx") or {}
        if kind == ERROR_TYPE:
            parts = [*parts, *ctx.get("sub", ())]
            message = str(ctx.get("message", err["msg"]))
        elif kind == "missing":
            message = "missing required key"
        elif kind == "extra_forbidden":
            _, (owner, cls) = locate(root, loc[:-1])
            allowed = allowed_keys(cls) if owner == "model" else []
            message = f"unknown key; allowed keys: {', '.join(allowed)}"
            message += did_you_mean(loc[-1], allowed)
        elif kind in ("union_tag_invalid", "union_tag_not_found") and what == "union":
            out.append(_union_problem(parts, arg, value))
            continue
        elif kind in ("model_type", "model_attributes_type", "dict_type"):
            message = f"must be a table, got {fmt(value)}"
        elif kind == "list_type":
            item = _unwrap(arg)[0] if what == "list" else "scalar"
            if item in ("model", "union"):
                message = f"must be an array of tables ([[{key_path(parts)}]]), got {fmt(value)}"
            else:
                message = f"must be an array, got {fmt(value)}"
        elif kind in WORDING:
            message = WORDING[kind](ctx, value)
        else:
            message = str(err["msg"])
        out.append((key_path(parts), message))
        if kind == "extra_forbidden":  # a misspelt key first, then what it leaves missing
            parent = key_path(parts[:-1])
            first = next(
                i
                for i, (k, _) in enumerate(out)
                if not parent or k == parent or k.startswith((f"{parent}.", f"{parent}["))
            )
            out.insert(first, out.pop())
    return out
