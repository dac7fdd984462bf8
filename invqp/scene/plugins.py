"""Custom constraints and controllers for scene files: Python classes and entry points.

A scene names a class directly (``type = "python"``, ``class = "pkg.module:Name"``) or by a
name a package registered as an entry point::

    # the package's pyproject.toml
    [project.entry-points."invqp.constraints"]
    wall = "my_package.wall:WallConstraint"       # then: [[constraints]] type = "wall"

    [project.entry-points."invqp.controllers"]
    pd = "my_package.pd:PDController"             # then: [controller] type = "pd"

The other keys of the table are passed to the class's constructor as keyword arguments.
A module next to the scene file is found too (its folder is searched first).
"""

from __future__ import annotations

import importlib
import sys
from importlib.metadata import entry_points
from pathlib import Path

from invqp.exceptions import InvalidInput

#: entry-point groups: kind → group name
GROUPS = {"constraint": "invqp.constraints", "controller": "invqp.controllers"}


def registered(kind: str) -> dict[str, str]:
    """Names registered by installed packages for `kind` ("constraint" or "controller"):
    name → "module:attribute"."""
    return {ep.name: ep.value for ep in entry_points(group=GROUPS[kind])}


def load_class(spec: str, base: type, search: Path | None = None) -> type:
    """The class named by "pkg.module:Name", which must subclass `base`.

    Args:
        spec: "module:Name" (dotted module path, then the attribute, itself dotted if nested).
        base: the class it must derive from (invqp.Constraint, invqp.NominalController).
        search: a folder searched first for the module (the scene file's folder).

    Raises:
        InvalidInput: a malformed spec, a module that does not import, a missing attribute,
        or something that is not a subclass of `base`.
    """
    module_name, sep, attr = spec.partition(":")
    if not sep or not module_name.strip() or not attr.strip():
        raise InvalidInput("class", spec, '"package.module:ClassName"')
    added = False
    if search is not None and str(search) not in sys.path:
        sys.path.insert(0, str(search))
        added = True
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise InvalidInput("class", spec, f"an importable module ({exc})") from exc
    finally:
        if added:
            sys.path.remove(str(search))
    obj: object = module
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise InvalidInput("class", spec, f"a class defined in module {module_name!r}")
        obj = getattr(obj, part)
    if not (isinstance(obj, type) and issubclass(obj, base)):
        raise InvalidInput("class", spec, f"a subclass of invqp.{base.__name__}")
    return obj
