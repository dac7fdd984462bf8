"""The `invqp` command: run, compare, sweep, fuzz, scenes, backends, schema (README.md,
docs/scenes.md, docs/videos_and_sweeps.md).

One module per group of commands: `runs` (run, compare, drive), `campaigns` (sweep, fuzz),
`info` (scenes, backends, schema); `common` holds what they share. The commands import what
they run inside their functions, so that `invqp --help` and a bad option answer at once,
without loading Pinocchio, MuJoCo or matplotlib.
"""

from __future__ import annotations

import argparse
import sys

from invqp.cli import campaigns, info, runs
from invqp.cli.campaigns import sweep_table
from invqp.cli.common import BAD_INPUT, DIVERGED, one_line_warnings
from invqp.exceptions import (
    BackendUnavailable,
    InvalidInput,
    NumericalFailure,
    RenderingUnavailable,
    UnknownName,
)


def parser() -> argparse.ArgumentParser:
    """The argument parser of `invqp`."""
    p = argparse.ArgumentParser(
        prog="invqp", description="Plain and augmented invariance control for robot arms."
    )
    sub = p.add_subparsers(dest="command", required=True)
    runs.add_run(sub)
    runs.add_compare(sub)
    campaigns.add_sweep(sub)
    campaigns.add_fuzz(sub)
    runs.add_drive(sub)
    info.add_info(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    """Entry point: exit 0 on success, 2 on bad input, 3 when a run (or a sample of a sweep)
    diverged or was stopped by the fail-safe stop, 1 otherwise."""
    args = parser().parse_args(argv)
    try:
        with one_line_warnings():
            return int(args.func(args))
    except (InvalidInput, NumericalFailure, UnknownName, BackendUnavailable) as exc:
        for line in str(exc).splitlines():  # a scene file: one line per problem
            print(f"invqp: error: {line}", file=sys.stderr)
        return BAD_INPUT
    except RenderingUnavailable as exc:
        print(f"invqp: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("invqp: interrupted", file=sys.stderr)
        return 1


__all__ = [
    "BAD_INPUT",
    "DIVERGED",
    "main",
    "parser",
    "sweep_table",
]
