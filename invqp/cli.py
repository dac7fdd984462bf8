"""The `invqp` command: run, compare, scenes, backends, schema (README.md, docs/scenes.md)."""

from __future__ import annotations

import argparse
import json
import sys
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING

from invqp.exceptions import BackendUnavailable, InvalidInput, UnknownName

if TYPE_CHECKING:
    from invqp.scene import Scene

BAD_INPUT = 2
DIVERGED = 3  # the run finished but diverged (its results are written)
SCENE_HELP = "scene file (TOML) or the name of a bundled scene (`invqp scenes`)"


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
    from invqp.scene_models import scene_json_schema

    print(json.dumps(scene_json_schema(), indent=2, ensure_ascii=False))
    return 0


def _check_out(out: str | None) -> None:
    """--out must be a folder (or not exist yet): an existing file is refused (exit 2)."""
    if out is not None and Path(out).exists() and not Path(out).is_dir():
        raise InvalidInput("--out", out, "an output folder, not an existing file")


def _positive_seconds(text: str) -> float:
    """--duration: a number of seconds > 0 (argparse reports anything else, exit 2)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number of seconds > 0, got {text!r}") from None
    if not (value > 0 and value < float("inf")):
        raise argparse.ArgumentTypeError(f"must be a number of seconds > 0, got {text!r}")
    return value


def _load(args: argparse.Namespace) -> Scene:
    """The scene of args.scene (a path or a bundled scene's name), --duration applied."""
    from invqp.scene import find_scene, load_scene

    scene = load_scene(find_scene(args.scene))
    if args.duration is not None:
        scene.duration = args.duration
    return scene


def _check_backend(name: str | None) -> None:
    """--backend must name a backend usable here (exit 2 otherwise)."""
    from invqp.qp import available_backends

    if name is not None and name not in available_backends():
        raise InvalidInput("--backend", name, f"one of {', '.join(available_backends())}")


def _cmd_run(args: argparse.Namespace) -> int:
    from invqp.sim.runner import simulate

    _check_out(args.out)
    _check_backend(args.backend)
    scene = _load(args)
    result = simulate(scene, args.supervisor, args.backend)
    out = Path(args.out) if args.out else Path("results") / f"{scene.name}_{result.supervisor}"
    result.save(out)
    print(json.dumps(result.metrics, indent=2))
    print(f"wrote {out}/metrics.json, log.npz and plots", file=sys.stderr)
    _warn(scene.name, result.supervisor, result.metrics)
    return DIVERGED if result.metrics["diverged_at_s"] is not None else 0


def _warn(scene: str, kind: str, metrics: dict[str, object]) -> None:
    """One line on stderr per warning of a run."""
    for line in metrics.get("warnings") or []:  # type: ignore[attr-defined]
        print(f"warning: {scene} [{kind}]: {line}", file=sys.stderr)


def _cmd_compare(args: argparse.Namespace) -> int:
    from invqp.sim.compare import compare, departures_text, table

    _check_out(args.out)
    _check_backend(args.backend)
    scene = _load(args)
    out = Path(args.out) if args.out else Path("results") / scene.name
    report = compare(scene, out, args.backend)
    print(f"scene {scene.name}: plain vs augmented invariance control")
    print(table(report))
    print(departures_text(report))
    print(f"wrote {out}/compare.json and figures", file=sys.stderr)
    for kind, metrics in report["runs"].items():
        _warn(scene.name, kind, metrics)
    diverged = any(m["diverged_at_s"] is not None for m in report["runs"].values())
    return DIVERGED if diverged else 0


def parser() -> argparse.ArgumentParser:
    """The argument parser of `invqp`."""
    p = argparse.ArgumentParser(
        prog="invqp", description="Plain and augmented invariance control for robot arms."
    )
    sub = p.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="simulate one scene")
    run.add_argument("scene", help=SCENE_HELP)
    run.add_argument("--supervisor", choices=["augmented", "plain", "none"], default=None)
    run.add_argument("--backend", default=None, help="QP backend (see `invqp backends`)")
    run.add_argument("--out", default=None, help="output folder")
    run.add_argument(
        "--duration",
        type=_positive_seconds,
        default=None,
        metavar="S",
        help="simulated time [s] (overrides the scene's duration)",
    )
    run.set_defaults(func=_cmd_run)
    cmp_ = sub.add_parser("compare", help="plain vs augmented on one scene")
    cmp_.add_argument("scene", help=SCENE_HELP)
    cmp_.add_argument("--backend", default=None, help="QP backend (see `invqp backends`)")
    cmp_.add_argument("--out", default=None, help="output folder")
    cmp_.add_argument(
        "--duration",
        type=_positive_seconds,
        default=None,
        metavar="S",
        help="simulated time [s] (overrides the scene's duration)",
    )
    cmp_.set_defaults(func=_cmd_compare)
    sc = sub.add_parser("scenes", help="list bundled scenes")
    sc.add_argument("--dir", default=None, help="folder of scenes (default: bundled)")
    sc.set_defaults(func=_cmd_scenes)
    be = sub.add_parser("backends", help="list QP backends usable here")
    be.set_defaults(func=_cmd_backends)
    sch = sub.add_parser("schema", help="print the JSON Schema of scene files")
    sch.set_defaults(func=_cmd_schema)
    return p


@contextmanager
def _one_line_warnings() -> Iterator[None]:
    """Python warnings (a scene's questionable values, ...) as one `warning:` line each."""
    shown = warnings.showwarning

    def show(message: Warning | str, category: type[Warning], *args: object, **kw: object) -> None:
        print(f"warning: {message}", file=sys.stderr)

    warnings.showwarning = show  # type: ignore[assignment]
    try:
        yield
    finally:
        warnings.showwarning = shown


def main(argv: list[str] | None = None) -> int:
    """Entry point: exit 0 on success, 2 on bad input, 3 when a run diverged, 1 otherwise."""
    args = parser().parse_args(argv)
    try:
        with _one_line_warnings():
            return int(args.func(args))
    except (InvalidInput, UnknownName, BackendUnavailable) as exc:
        for line in str(exc).splitlines():  # a scene file: one line per problem
            print(f"invqp: error: {line}", file=sys.stderr)
        return BAD_INPUT
    except KeyboardInterrupt:
        print("invqp: interrupted", file=sys.stderr)
        return 1


if __name__ == "__main__":
    raise SystemExit(main())
