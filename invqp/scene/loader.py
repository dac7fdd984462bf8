"""Scene files (TOML): read, validate everything before anything runs, find bundled ones.

`load_scene` reads a scene file, validates it against the models of `invqp.scene.models`
(the schema: docs/scenes.md, `invqp schema`) — the URDF is loaded once, first, for the
joint counts, frames and names — and returns a `Scene` (`invqp.scene.build`) whose
`build_*` methods make the robot model, nominal controller, constraints and supervisor.
Every problem of the file is reported at once in one `SceneError`, one line each, naming
the file, the key path and what was expected:

    scenes/x.toml: obstacles[1].radius: must be > 0, got -0.2

Array indices in key paths count from 0 (``obstacles[1]`` is the second ``[[obstacles]]``).
`find_scene` and `list_scenes` find the bundled scenes (scenes/ of a source checkout).
"""

from __future__ import annotations

import re
import tomllib
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import ValidationError

from invqp.exceptions import InvalidInput, UnknownName
from invqp.geometry import RobotBody
from invqp.robot.model import RobotModel
from invqp.scene.build import RobotSettings, Scene, trial_build, urdf_bodies
from invqp.scene.errors import SceneError, located_errors
from invqp.scene.models import RobotSource, SceneFile, one_line
from invqp.scene.models.context import SceneContext, fmt

#: the bundled scenes and robots (next to the package in a source checkout / editable install)
BUNDLED_SCENES = Path(__file__).resolve().parents[2] / "scenes"
BUNDLED_ROBOTS = Path(__file__).resolve().parents[2] / "robots"


def _parse(path: Path, file: str) -> dict[str, Any]:
    try:
        raw = path.read_bytes()
    except FileNotFoundError as exc:
        hint = ""
        if BUNDLED_SCENES.is_dir() and len(Path(file).parts) == 1:
            hint = f" (bundled scenes: {', '.join(bundled_scene_names())})"
        raise SceneError(file, "", f"no such scene file{hint}") from exc
    except OSError as exc:
        raise SceneError(file, "", f"cannot read the scene file: {exc.strerror}") from exc
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise SceneError(file, "", f"not UTF-8 text: {exc}") from exc
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        msg = str(exc)
        m = re.search(r"\(at line (\d+), column (\d+)\)", msg)
        if m:
            line = m.group(1)
            msg = msg[: m.start()].rstrip() + f" (column {m.group(2)})"
        else:
            line = str(max(1, text.count("\n") + (0 if text.endswith("\n") else 1)))
            msg = re.sub(r"\s*\(at end of document\)", " (at the end of the file)", msg)
        raise SceneError(file, f"line {line}", f"invalid TOML: {msg}") from exc


def _load_robot(
    raw: Any, ctx: SceneContext
) -> tuple[RobotModel | None, list[RobotBody], list[tuple[str, str]]]:
    """The URDF of [robot], first (the rest of the file is checked against it)."""
    if not isinstance(raw, dict):
        return None, [], []  # reported by the full validation
    try:
        src = RobotSource.model_validate(raw, context=ctx)
    except ValidationError as exc:
        return None, [], located_errors(exc, RobotSource, ("robot",))
    try:
        model = RobotModel(
            src.urdf,
            src.package_dirs,
            locked_joints=src.locked_joints,
            collision=src.collision == "urdf",
        )
    except UnknownName as exc:
        return None, [], [(f"robot.locked_joints.{exc.name}", str(exc))]
    except InvalidInput as exc:
        key = f"robot.{exc.what}" if exc.what.startswith("locked_joints") else "robot.urdf"
        return None, [], [(key, f"{exc.expected}, got {fmt(exc.value)}")]
    except (ValueError, RuntimeError, OSError) as exc:
        return None, [], [("robot.urdf", f"cannot load the URDF: {one_line(exc)}")]
    if src.collision != "urdf":
        return model, [], []
    try:
        return model, urdf_bodies(model), []
    except InvalidInput as exc:
        return model, [], [("robot.collision", exc.expected)]


def _names(tables: Any, key: str = "name") -> list[str]:
    """The string names of an array of tables (what the file declares, before checks)."""
    if not isinstance(tables, list):
        return []
    return [t[key] for t in tables if isinstance(t, dict) and isinstance(t.get(key), str)]


def _missing_urdf_hint(data: dict[str, Any], message: str) -> str:
    """How to fix a relative URDF path a copied bundled scene lost."""
    robot = data.get("robot")
    urdf = robot.get("urdf") if isinstance(robot, dict) else None
    if not isinstance(urdf, str) or Path(urdf).is_absolute() or not BUNDLED_ROBOTS.is_dir():
        return message
    matches = sorted(BUNDLED_ROBOTS.rglob(Path(urdf).name))
    if not matches:
        return message
    return (
        f"{message}; paths are relative to the scene file: for the bundled robot set "
        f'urdf = "{matches[0].as_posix()}", or run a bundled scene by name '
        f"(`invqp run {data.get('name', 'NAME')}`)"
    )


def _top_index(key: str) -> int:
    """Position of a key path's section in the file's schema (to sort problems)."""
    head = re.split(r"[.\[]", key, maxsplit=1)[0]
    keys = list(SceneFile.model_fields)
    return keys.index(head) if head in keys else -1


def load_scene(path: str | Path, data: dict[str, Any] | None = None) -> Scene:
    """Parse and validate a scene file (schema: docs/scenes.md).

    Relative paths inside the file (urdf, package_dirs, mesh files) are relative to the
    scene file. The URDF is loaded once here; `Scene.build_robot` reuses it.

    Args:
        path: the scene file.
        data: the file's TOML tables, already parsed and possibly modified (e.g. by a
            sweep): validated instead of reading `path`, whose folder still anchors the
            relative paths and whose name is used in the messages.

    Raises:
        SceneError: every problem of the file, each with the key path and what was expected.
    """
    file = str(path)
    p = Path(path)
    data = _parse(p, file) if data is None else data
    base = p.resolve().parent
    ctx = SceneContext(file=file, base=base)
    model, extra_bodies, problems = _load_robot(data.get("robot"), ctx)
    ctx.robot = model
    robot_raw = data.get("robot")
    declared = _names(robot_raw.get("bodies") if isinstance(robot_raw, dict) else None)
    ctx.urdf_body_names = [b.name for b in extra_bodies]
    ctx.body_names = [*declared, *ctx.urdf_body_names]
    ctx.obstacle_names = _names(data.get("obstacles"))
    parsed: SceneFile | None = None
    try:
        parsed = SceneFile.model_validate(data, context=ctx)
    except ValidationError as exc:
        problems = problems + located_errors(exc, SceneFile)
    unique: list[tuple[str, str]] = []
    for key, message in problems:
        if key == "robot.urdf" and message.startswith("file not found"):
            message = _missing_urdf_hint(data, message)
        if (key, message) not in unique:
            unique.append((key, message))
    if unique:
        unique.sort(key=lambda km: _top_index(km[0]))
        raise SceneError.many(file, unique)
    assert parsed is not None and model is not None
    r = parsed.robot
    model.joint_damping = np.broadcast_to(np.asarray(r.joint_damping, float), (model.n,)).copy()
    bodies = [b.robot_body() for b in r.bodies] + extra_bodies  # type: ignore[attr-defined]
    scene = Scene(
        path=p,
        name=parsed.name or p.stem,
        description=parsed.description,
        duration=parsed.duration,
        control_rate=parsed.control_rate,
        physics_substeps=parsed.physics_substeps,
        robot=RobotSettings(
            r.urdf,
            r.package_dirs,
            np.array(r.q0, dtype=float),
            dict(r.locked_joints),
            r.collision,
            r.joint_damping,
            bodies,
        ),
        controller=parsed.controller,
        supervisor=parsed.supervisor,
        obstacles=[o.obstacle() for o in parsed.obstacles],  # type: ignore[attr-defined]
        constraints=list(parsed.constraints),
        plant=parsed.plant.model_dump(),
        _model=model,
    )
    trial_build(scene, model)
    return scene


# -- finding scenes ----------------------------------------------------------------------------


def list_scenes(directory: str | Path = BUNDLED_SCENES) -> list[tuple[str, str]]:
    """(name, one-line description) of every *.toml in `directory`, sorted by file name.

    Only the TOML is read (no validation): a file that does not parse is listed with the
    parse error as its description. The name is the file's `name` key (default: stem).
    """
    folder = Path(directory)
    if not folder.is_dir():
        raise InvalidInput("--dir", str(folder), "an existing folder of scene files")
    out = []
    for f in sorted(folder.glob("*.toml")):
        try:
            data = tomllib.loads(f.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
            out.append((f.stem, f"(unreadable: {exc})"))
            continue
        name = data.get("name", f.stem)
        name = name if isinstance(name, str) and name.strip() else f.stem
        desc = data.get("description", "")
        lines = (
            [ln.strip() for ln in desc.splitlines() if ln.strip()] if isinstance(desc, str) else []
        )
        out.append((name, lines[0] if lines else ""))
    return out


def bundled_scene_names() -> list[str]:
    """The names of the bundled scenes (`invqp scenes`)."""
    return [name for name, _ in list_scenes(BUNDLED_SCENES)] if BUNDLED_SCENES.is_dir() else []


def find_scene(scene: str | Path) -> Path:
    """A scene file from a path or the name of a bundled scene.

    An existing file wins. Otherwise a bare name (no folder) is looked up among the
    bundled scenes: "paper_lwr4" (file stem or `name` key) or "paper_lwr4.toml". Anything
    else is returned as given, so that `load_scene` reports it.
    """
    p = Path(scene)
    if p.is_file() or len(p.parts) != 1 or not BUNDLED_SCENES.is_dir():
        return p
    direct = BUNDLED_SCENES / (p.name if p.suffix == ".toml" else f"{p.name}.toml")
    if direct.is_file():
        return direct
    for f in sorted(BUNDLED_SCENES.glob("*.toml")):
        try:
            data = tomllib.loads(f.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
            continue
        if data.get("name") == p.name:
            return f
    return p


__all__ = [
    "BUNDLED_ROBOTS",
    "BUNDLED_SCENES",
    "bundled_scene_names",
    "find_scene",
    "list_scenes",
    "load_scene",
]
