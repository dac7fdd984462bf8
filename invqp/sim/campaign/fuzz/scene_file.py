"""A drawn scene written as its TOML file: a fixed layout with rounded numbers, so the same
draw gives the same file byte for byte.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from invqp.sim.campaign.fuzz.world import Draft

# -- writing -----------------------------------------------------------------------------


def _value(v: Any) -> str:
    """A TOML value."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int | np.integer):
        return str(int(v))
    if isinstance(v, float | np.floating):
        x = float(v)
        if not math.isfinite(x):
            raise ValueError(f"a non-finite number in a drawn scene: {x}")
        return repr(x)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(f"no TOML for {type(v).__name__}")


def _is_tables(v: Any) -> bool:
    return isinstance(v, list) and bool(v) and all(isinstance(x, dict) for x in v)


_INLINE = ("motion", "locked_joints")  # tables written inline


def _emit(lines: list[str], prefix: str, table: dict[str, Any]) -> None:
    """Keys of a table: values (and the inline tables) first, then sub-tables."""
    nested = {k for k, v in table.items() if (isinstance(v, dict) and k not in _INLINE)}
    nested |= {k for k, v in table.items() if _is_tables(v)}
    for k, v in table.items():
        if k not in nested:
            lines.append(f"{k} = {_value(v)}")
    for k in (k for k in table if k in nested):
        v = table[k]
        if isinstance(v, dict):
            lines += ["", f"[{prefix}{k}]"]
            _emit(lines, f"{prefix}{k}.", v)
        else:
            for item in v:
                lines += ["", f"[[{prefix}{k}]]"]
                _emit(lines, f"{prefix}{k}.", item)


def scene_toml(tables: dict[str, Any], header: str = "") -> str:
    """The scene file's text: a comment header, the top-level keys, then each table in
    order (motions and locked joints inline)."""
    lines = [f"# {line}" if line else "#" for line in header.splitlines()]
    _emit(lines, "", tables)
    return "\n".join(lines) + "\n"


def write_scene(draft: Draft, folder: str | Path, header: str = "") -> Path:
    """Write the draft as FOLDER/NNNN.toml (and its mesh files next to it); its path."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    for name, text in draft.meshes.items():
        (folder / name).write_text(text)
    path = folder / f"{draft.tables['name'].removeprefix('fuzz_')}.toml"
    path.write_text(scene_toml(draft.tables, header))
    return path


__all__ = [
    "scene_toml",
    "write_scene",
]
