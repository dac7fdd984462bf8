"""`invqp scenes`, `invqp backends` and `invqp schema`: what this installation offers."""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def _cmd_backends(args: argparse.Namespace) -> int:
    from invqp.qp import available_backends

    for name in available_backends():
        print(name)
    return 0


def _cmd_scenes(args: argparse.Namespace) -> int:
    from invqp.scene import BUNDLED_SCENES, list_scenes

    directory = Path(args.dir) if args.dir else BUNDLED_SCENES
    for name, description in list_scenes(directory):
        print(f"{name:<24} {description}")
    return 0


def _cmd_schema(args: argparse.Namespace) -> int:
    from invqp.scene.models import scene_json_schema

    print(json.dumps(scene_json_schema(), indent=2, ensure_ascii=False))
    return 0


def add_info(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    sc = sub.add_parser("scenes", help="list bundled scenes")
    sc.add_argument("--dir", default=None, help="folder of scenes (default: bundled)")
    sc.set_defaults(func=_cmd_scenes)
    be = sub.add_parser("backends", help="list QP backends usable here")
    be.set_defaults(func=_cmd_backends)
    sch = sub.add_parser("schema", help="print the JSON Schema of scene files")
    sch.set_defaults(func=_cmd_schema)


__all__ = [
    "add_info",
]
