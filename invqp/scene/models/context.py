"""What scene validators share: the validation context and the wording of their errors.

Values that depend on the robot (joint counts, frames, joint names) read the `RobotModel`
from the validation context (`SceneContext`); without one (the URDF could not be loaded)
only what does not depend on it is checked. A validator rejects a value with
`fail(message, *sub)`: a pydantic error whose message keeps invqp's wording
("must have 7 values (one per actuated joint: …), got 3: [0, 0, 0]") and whose `sub` extends
the key path (an index inside an array, ``gains[0]``); `invqp.scene.errors` turns it, and
pydantic's own errors, into (key path, message).
"""

from __future__ import annotations

import difflib
import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NoReturn

import numpy as np
from pydantic import ValidationInfo
from pydantic_core import PydanticCustomError

from invqp.robot.model import RobotModel

#: error type of every `fail` (its context holds "message" and "sub")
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


def check_length(values: Sequence[Any], length: int, what: str = "") -> None:
    """`values` has `length` entries (`what` says what one entry is for)."""
    if len(values) != length:
        fail(f"must have {length} values{what}, got {len(values)}: {fmt(list(values))}")


def check_existing(names: Sequence[str], valid: Sequence[str], kind: str) -> None:
    """Every name is one of `valid` (the message lists them)."""
    plural = f"{kind[:-1]}ies" if kind.endswith("y") else f"{kind}s"
    listed = ", ".join(dict.fromkeys(valid)) or "(none)"
    for i, nm in enumerate(names):
        if nm not in valid:
            hint = did_you_mean(nm, valid)
            fail(f"unknown {kind} {fmt(nm)}; valid {plural}: {listed}{hint}", i)
