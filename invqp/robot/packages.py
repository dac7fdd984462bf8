"""Where ``package://PKG/...`` URIs of robot descriptions are found."""

from __future__ import annotations

import sys
from collections.abc import Sequence
from pathlib import Path


def package_roots() -> list[Path]:
    """Folders where ``package://PKG/...`` is looked up: the robot folders of installed
    pip packages that ship ROS-style descriptions (example-robot-data's cmeel layout:
    site-packages/cmeel.prefix/share/example-robot-data/robots/PKG) and their share/."""
    roots = []
    for entry in sys.path:
        share = Path(entry) / "cmeel.prefix" / "share"
        for root in (share / "example-robot-data" / "robots", share):
            if root.is_dir() and root not in roots:
                roots.append(root)
    return roots


def resolve_package_uri(uri: str, package_dirs: Sequence[str | Path] = ()) -> Path | None:
    """The file ``package://PKG/REST`` names: DIR/PKG/REST for DIR in `package_dirs`, then
    in `package_roots()`; None if none exists."""
    pkg, _, rest = uri.removeprefix("package://").partition("/")
    for root in [*map(Path, package_dirs), *package_roots()]:
        candidate = root / pkg / rest
        if candidate.is_file():
            return candidate.resolve()
    return None
