"""`invqp run`, `invqp compare` and `invqp drive`: one scene simulated (or driven on a
Franka), its metrics, log and plots written.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from invqp.cli.common import (
    BAD_INPUT,
    DIVERGED,
    SCENE_HELP,
    PhaseClock,
    check_backend,
    check_duration,
    check_out,
    duration_option,
    finish_recorders,
    load_scene_argument,
    run_failed,
    save_with_plots,
    simulate_recorded,
    snapshot_options,
    video_options,
    warn_run,
)
from invqp.cli.plot_worker import PlotWorker
from invqp.exceptions import InvalidInput


def _cmd_run(args: argparse.Namespace) -> int:
    clock = PhaseClock()
    check_out(args.out)
    check_backend(args.backend)
    check_duration(args.duration)
    # the plots' child imports matplotlib on the other core while this process simulates
    worker = PlotWorker() if args.plots else None
    try:
        with clock("load"):
            scene = load_scene_argument(args)
        with clock("simulate"):
            result = simulate_recorded(args, scene, args.supervisor, args.backend, args.duration)
    except BaseException:
        if worker is not None:
            worker.cancel()
        raise
    out = Path(args.out) if args.out else Path("results") / f"{scene.name}_{result.supervisor}"
    if worker is not None:
        save_with_plots(result, out, clock, worker)
    else:
        with clock("write"):
            result.save(out)
    print(json.dumps(result.metrics, indent=2))
    what = "and plots" if args.plots else "(no plots: --no-plots)"
    print(f"wrote {out}/metrics.json, log.npz {what}", file=sys.stderr)
    warn_run(scene.name, result.supervisor, result.metrics)
    if args.timings:
        print(f"timings: {json.dumps(clock.record(result))}", file=sys.stderr)
    return DIVERGED if run_failed(result.metrics) else 0


def _cmd_compare(args: argparse.Namespace) -> int:
    from invqp.sim.campaign.compare import compare, departures_text, table

    check_out(args.out)
    check_backend(args.backend)
    check_duration(args.duration)
    video_dir = Path(args.video) if args.video else None
    if video_dir is not None and video_dir.exists() and not video_dir.is_dir():
        raise InvalidInput("--video", args.video, "a folder for the videos (an existing file)")
    scene = load_scene_argument(args)
    out = Path(args.out) if args.out else Path("results") / scene.name
    callbacks: dict[str, Any] = {}
    recorders: list[Any] = []
    if video_dir is not None:
        from invqp.sim import render

        render.check_rendering(video=True)
        robot = scene.build_robot(fresh=True)
        for kind in ("plain", "augmented"):
            rec = render.VideoRecorder(
                video_dir / f"{kind}.mp4", robot, scene.bodies, fps=args.fps, label=kind
            )
            callbacks[kind] = rec
            recorders.append(rec)
    try:
        report = compare(scene, out, args.backend, duration=args.duration, on_cycle=callbacks)
    finally:
        finish_recorders(recorders, None)
    if video_dir is not None:
        from invqp.sim.render import side_by_side

        both = video_dir / "side_by_side.mp4"
        frames = side_by_side([r.path for r in recorders], both, args.fps)
        print(f"wrote {both} ({frames} frames, plain | augmented)", file=sys.stderr)
    print(f"scene {scene.name}: plain vs augmented invariance control")
    print(table(report))
    print(departures_text(report))
    print(f"wrote {out}/compare.json and figures", file=sys.stderr)
    for kind, metrics in report["runs"].items():
        warn_run(scene.name, kind, metrics)
    return DIVERGED if any(run_failed(m) for m in report["runs"].values()) else 0


def _cmd_drive(args: argparse.Namespace) -> int:
    """`invqp drive`: a scene on a Franka through franky (docs/franka.md): exit 3 when the
    arm was stopped (why: stderr and metrics.json), 2 when no robot answers or franky is
    missing."""
    from invqp.drivers.franka import FrankaDriver, FrankyMissing, RobotUnavailable

    check_out(args.out)
    check_backend(args.backend)
    check_duration(args.duration)
    scene = load_scene_argument(args)
    kind = args.supervisor or scene.supervisor.type
    try:
        driver = FrankaDriver(
            scene, args.robot, kind, args.duration, backend=args.backend, rate_row=args.rate_row
        )
        drive = driver.run()
    except (FrankyMissing, RobotUnavailable) as exc:
        print(f"invqp: error: {exc}", file=sys.stderr)
        return BAD_INPUT
    result = drive.result
    out = Path(args.out) if args.out else Path("results") / f"{scene.name}_drive_{kind}"
    save_with_plots(result, out)
    print(json.dumps(result.metrics, indent=2))
    print(f"wrote {out}/metrics.json, log.npz and plots", file=sys.stderr)
    warn_run(scene.name, kind, result.metrics)
    return DIVERGED if drive.stop_reason is not None else 0


def add_run(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    run = sub.add_parser("run", help="simulate one scene")
    run.add_argument("scene", help=SCENE_HELP)
    run.add_argument("--supervisor", choices=["augmented", "plain", "none"], default=None)
    run.add_argument("--backend", default=None, help="QP backend (see `invqp backends`)")
    run.add_argument("--out", default=None, help="output folder")
    duration_option(run)
    video_options(run, "FILE.mp4", "write a video of the run (offscreen rendering)")
    snapshot_options(run)
    run.add_argument(
        "--no-plots",
        dest="plots",
        action="store_false",
        help="write metrics.json and log.npz only, no PNG plots",
    )
    run.add_argument(
        "--timings",
        action="store_true",
        help="print the wall time [s] of each phase (load, simulate, write, plots) and the "
        "median step as one `timings: {json}` line on stderr (benchmarks/run_wall.py)",
    )
    run.set_defaults(func=_cmd_run)


def add_compare(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    cmp_ = sub.add_parser("compare", help="plain vs augmented on one scene")
    cmp_.add_argument("scene", help=SCENE_HELP)
    cmp_.add_argument("--backend", default=None, help="QP backend (see `invqp backends`)")
    cmp_.add_argument("--out", default=None, help="output folder")
    duration_option(cmp_)
    video_options(cmp_, "DIR", "write DIR/plain.mp4, DIR/augmented.mp4 and DIR/side_by_side.mp4")
    cmp_.set_defaults(func=_cmd_compare)


def add_drive(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    dr = sub.add_parser(
        "drive",
        help="run a scene on a Franka through franky/libfranka (docs/franka.md)",
        description="Drive a Franka (or franky-sim) at 1 kHz with the scene's controller and "
        "supervisor; write metrics.json, log.npz and plots from the measured state. Exit 3 "
        "when the arm was stopped, 2 when no robot answers.",
    )
    dr.add_argument("scene", help=SCENE_HELP)
    dr.add_argument("--robot", required=True, metavar="HOST", help="the robot's FCI address")
    dr.add_argument("--supervisor", choices=["augmented", "plain", "none"], default=None)
    dr.add_argument("--backend", default=None, help="QP backend (see `invqp backends`)")
    dr.add_argument("--out", default=None, help="output folder")
    dr.add_argument(
        "--no-rate-row",
        dest="rate_row",
        action="store_false",
        help="do not tell the supervisor franky's torque-rate limit (the paper's plain)",
    )
    dr.add_argument(
        "--duration",
        type=float,
        default=None,
        metavar="S",
        help="robot time [s] (> 0; overrides the scene's duration)",
    )
    dr.set_defaults(func=_cmd_drive)


__all__ = [
    "add_compare",
    "add_drive",
    "add_run",
]
