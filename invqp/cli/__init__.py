"""The `invqp` command: run, compare, sweep, fuzz, scenes, backends, schema (README.md,
docs/scenes.md, docs/videos_and_sweeps.md)."""

from __future__ import annotations

import argparse
import json
import math
import sys
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any

from invqp.exceptions import BackendUnavailable, InvalidInput, RenderingUnavailable, UnknownName

if TYPE_CHECKING:
    from invqp.scene.build import Scene
    from invqp.sim.result import Result

BAD_INPUT = 2
DIVERGED = 3  # the run finished but diverged or stopped (its results are written)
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
    from invqp.scene.models import scene_json_schema

    print(json.dumps(scene_json_schema(), indent=2, ensure_ascii=False))
    return 0


def _check_out(out: str | None) -> None:
    """--out must be a folder (or not exist yet): an existing file is refused (exit 2)."""
    if out is not None and Path(out).exists() and not Path(out).is_dir():
        raise InvalidInput("--out", out, "an output folder, not an existing file")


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


def _check_duration(value: float | None) -> None:
    """--duration must be a simulated time > 0 (exit 2 otherwise)."""
    if value is not None and not (math.isfinite(value) and value > 0):
        raise InvalidInput("--duration", value, "a simulated time > 0 [s]")


def _recorders(args: argparse.Namespace, scene: Any, kind: str) -> tuple[list[Any], Any, Any]:
    """The on_cycle recorders asked by --video / --snapshot (checked before any run):
    (recorders, the chained callback or None, the snapshot recorder or None)."""
    video = getattr(args, "video", None)
    snapshot = getattr(args, "snapshot", None)
    if not video and not snapshot:
        return [], None, None
    from invqp.sim import render

    if video:
        render.check_output(video, render.VIDEO_SUFFIXES, "--video")
    if snapshot:
        render.check_output(snapshot, (".png",), "--snapshot")
    render.check_rendering(video=bool(video))
    robot = scene.build_robot(fresh=True)
    recorders: list[Any] = []
    snap = None
    if video:
        recorders.append(
            render.VideoRecorder(
                video, robot, scene.bodies, fps=args.fps, label=kind, supervised=kind != "none"
            )
        )
    if snapshot:
        snap = render.SnapshotRecorder(
            snapshot,
            robot,
            scene.bodies,
            at=args.snapshot_at,
            label=kind,
            supervised=kind != "none",
        )
        recorders.append(snap)

    def on_cycle(*cycle: Any) -> None:
        for r in recorders:
            r(*cycle)

    return recorders, on_cycle, snap


def _finish_recorders(recorders: list[Any], snap: Any) -> None:
    for r in recorders:
        if r is snap:
            path = r.save()
            if path is not None:
                print(f"wrote {path} (t = {r.time:.3f} s)", file=sys.stderr)
        else:
            r.close()
            print(f"wrote {r.path} ({r.frames} frames at {r.fps:g} fps)", file=sys.stderr)


def _simulate_recorded(
    args: argparse.Namespace,
    scene: Scene,
    supervisor: str | None,
    backend: str | None,
    duration: float | None,
) -> Any:
    """`simulate` with the --video / --snapshot recorders of args, closed whatever happens."""
    from invqp.sim.runner import simulate

    kind = supervisor or scene.supervisor.type
    recorders, on_cycle, snap = _recorders(args, scene, kind)
    try:
        return simulate(scene, supervisor, backend, duration=duration, on_cycle=on_cycle)
    finally:
        _finish_recorders(recorders, snap)


def _save_with_plots(result: Result, out: Path) -> None:
    """metrics.json and log.npz of `result` and its PNG plots (`invqp.sim.plots.plot_run`)
    into the folder `out`."""
    from invqp.sim.plots import plot_run

    result.save(out)
    plot_run(result, out)


def _cmd_run(args: argparse.Namespace) -> int:
    _check_out(args.out)
    _check_backend(args.backend)
    _check_duration(args.duration)
    scene = _load(args)
    result = _simulate_recorded(args, scene, args.supervisor, args.backend, args.duration)
    out = Path(args.out) if args.out else Path("results") / f"{scene.name}_{result.supervisor}"
    _save_with_plots(result, out)
    print(json.dumps(result.metrics, indent=2))
    print(f"wrote {out}/metrics.json, log.npz and plots", file=sys.stderr)
    _warn(scene.name, result.supervisor, result.metrics)
    return DIVERGED if _failed(result.metrics) else 0


def _failed(metrics: dict[str, Any]) -> bool:
    """The run diverged or was stopped by the fail-safe stop (exit DIVERGED)."""
    return metrics.get("diverged_at_s") is not None or metrics.get("stopped_at_s") is not None


def _warn(scene: str, kind: str, metrics: dict[str, object]) -> None:
    """One line on stderr per warning of a run (those already shown as Python warnings
    before the run, the gain check's, are not repeated)."""
    for line in metrics.get("warnings") or []:  # type: ignore[attr-defined]
        if f"{scene}: {line}" not in _SHOWN:
            print(f"warning: {scene} [{kind}]: {line}", file=sys.stderr)


def _cmd_compare(args: argparse.Namespace) -> int:
    from invqp.sim.campaign.compare import compare, departures_text, table

    _check_out(args.out)
    _check_backend(args.backend)
    _check_duration(args.duration)
    video_dir = Path(args.video) if args.video else None
    if video_dir is not None and video_dir.exists() and not video_dir.is_dir():
        raise InvalidInput("--video", args.video, "a folder for the videos (an existing file)")
    scene = _load(args)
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
        _finish_recorders(recorders, None)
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
        _warn(scene.name, kind, metrics)
    return DIVERGED if any(_failed(m) for m in report["runs"].values()) else 0


def _cmd_sweep(args: argparse.Namespace) -> int:
    from invqp.scene import find_scene

    args.scene = str(find_scene(args.scene))  # a path or a bundled scene's name
    if args.rerun is not None:
        return _rerun(args)
    from invqp.sim.campaign import sweep as sw

    if args.samples is None:
        raise InvalidInput("--samples", None, "the number of samples N (or --rerun FILE --index I)")
    if args.index is not None or args.video or args.snapshot:
        raise InvalidInput("--index/--video/--snapshot", "given", "used with --rerun only")
    _check_backend(args.backend)
    _check_duration(args.duration)
    _check_out(args.out)
    report = sw.sweep(
        args.scene,
        args.samples,
        args.vary,
        seed=args.seed,
        engine=args.engine,
        workers=args.workers,
        address=args.address,
        supervisor=args.supervisor,
        backend=args.backend,
        duration=args.duration,
    )
    out = Path(args.out) if args.out else Path("results") / f"{report['scene']}_sweep"
    path = sw.write(report, out)
    print(sweep_table(report))
    for f in report["failed_samples"]:
        print(f"invqp: warning: {_failure_line(f)}", file=sys.stderr)
    for r in report["samples"]:
        if "error" in r:
            print(f"invqp: warning: sample {r['index']} failed: {r['error']}", file=sys.stderr)
    print(f"wrote {path} and {out / 'sweep.png'}", file=sys.stderr)
    return DIVERGED if report["failed_samples"] else 0


def _failure_line(f: dict[str, Any]) -> str:
    """One line on a diverged or stopped sample of a sweep."""
    mv = f.get("max_violation_m")
    until = "" if mv is None else f", max violation {1e3 * mv:.3g} mm until then"
    if f["outcome"] == "diverged":
        return f"sample {f['index']} diverged at t = {f['at_s']:.3f} s{until}"
    reason = f.get("stop_reason") or "no reason given"
    return f"sample {f['index']} stopped (fail-safe) at t = {f['at_s']:.3f} s: {reason}{until}"


def sweep_table(report: dict[str, Any]) -> str:
    """The worst case of each metric of a sweep, with the command that reruns it."""
    lines = [
        f"sweep {report['scene']} [{report['supervisor']}]: {len(report['samples'])} samples, "
        f"engine {report['engine']} ({report['workers']} workers), {report['wall_time_s']:.1f} s"
    ]
    counts = report.get("counts") or {}
    if counts:
        lines.append("  " + ", ".join(f"{v} {k}" for k, v in counts.items()))
    width = max((len(k) for k in report["worst"]), default=10)
    for key, w in report["worst"].items():
        med = report["summary"].get(key, {}).get("median")
        lines.append(
            f"  worst {key:<{width}} {w['value']:<12.4g} sample {w['index']:<5}"
            + (f" (median {med:.4g})" if med is not None else "")
        )
    return "\n".join(lines)


def _cmd_fuzz(args: argparse.Namespace) -> int:
    """`invqp fuzz`: exit 3 when a supervised run diverged (the nominal alone did not) or
    raised, 2 on bad options."""
    from invqp.sim.campaign import fuzz as fz

    _check_out(args.out)
    _check_duration(args.duration)
    report = fz.fuzz(
        args.samples,
        args.out,
        seed=args.seed,
        robots=args.robots,
        plant=args.plant,
        supervisor=args.supervisor,
        engine=args.engine,
        workers=args.workers,
        duration=fz.DEFAULT_DURATION if args.duration is None else args.duration,
    )
    print(fz.table(report))
    bad = fz.failing(report)
    for index, kind, cls in bad:
        sample = report["samples"][index]
        run = sample["runs"].get(kind) or {}
        why = run.get("error") or f"diverged at {run.get('diverged_at_s')} s"
        print(
            f"invqp: warning: sample {index} [{kind}] {cls}: {why} "
            f"(invqp run {Path(args.out) / sample['scene']} --supervisor {kind})",
            file=sys.stderr,
        )
    print(
        f"wrote {Path(args.out) / fz.FUZZ_FILE} and {len(report['samples'])} scenes",
        file=sys.stderr,
    )
    return DIVERGED if bad else 0


def _rerun(args: argparse.Namespace) -> int:
    from invqp.sim.campaign import sweep as sw

    if args.index is None:
        raise InvalidInput("--index", None, "the index of the sample to rerun")
    if args.samples is not None or args.vary:
        raise InvalidInput(
            "--samples/--vary", "given", "not with --rerun (the sweep.json has them)"
        )
    _check_out(args.out)
    report = sw.load_report(args.rerun)
    task = sw.rerun_task(report, args.index, args.scene)
    _, _, digest = sw.scene_tables(args.scene)
    if report.get("scene_sha256") not in (None, digest):
        print(
            f"invqp: warning: {args.scene} changed since the sweep was run; the rerun uses it",
            file=sys.stderr,
        )
    scene = sw.load_sample(task)
    result = _simulate_recorded(args, scene, task.supervisor, task.backend, task.duration)
    out = Path(args.out) if args.out else Path(args.rerun).parent / f"sample_{args.index}"
    _save_with_plots(result, out)
    recorded = next(r for r in report["samples"] if r["index"] == args.index)
    print(json.dumps({"index": task.index, "params": task.params, **result.metrics}, indent=2))
    print(f"wrote {out}/metrics.json, log.npz and plots", file=sys.stderr)
    _warn(scene.name, result.supervisor, result.metrics)
    # a rerun that diverged or stopped exits 3, unless it does not reproduce the sweep (1)
    failed = DIVERGED if _failed(result.metrics) else 0
    if "metrics" not in recorded:
        return failed
    diff = sw.differences(recorded["metrics"], result.metrics)
    if diff:
        print(
            f"invqp: warning: sample {args.index} rerun differs from {args.rerun}: {diff}",
            file=sys.stderr,
        )
        return 1
    print(f"sample {args.index}: metrics identical to {args.rerun}", file=sys.stderr)
    return failed


def _cmd_drive(args: argparse.Namespace) -> int:
    """`invqp drive`: a scene on a Franka through franky (docs/franka.md): exit 3 when the
    arm was stopped (why: stderr and metrics.json), 2 when no robot answers or franky is
    missing."""
    from invqp.drivers.franka import FrankaDriver, FrankyMissing, RobotUnavailable

    _check_out(args.out)
    _check_backend(args.backend)
    _check_duration(args.duration)
    scene = _load(args)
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
    _save_with_plots(result, out)
    print(json.dumps(result.metrics, indent=2))
    print(f"wrote {out}/metrics.json, log.npz and plots", file=sys.stderr)
    _warn(scene.name, kind, result.metrics)
    return DIVERGED if drive.stop_reason is not None else 0


def _duration_option(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--duration",
        type=float,
        default=None,
        metavar="S",
        help="simulated time [s] (> 0; overrides the scene's duration)",
    )


def _video_options(p: argparse.ArgumentParser, metavar: str, text: str) -> None:
    p.add_argument("--video", default=None, metavar=metavar, help=text)
    p.add_argument("--fps", type=float, default=30.0, help="video frame rate [1/s] (default 30)")


def _snapshot_options(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--snapshot",
        default=None,
        metavar="FILE.png",
        help="a still of the run (the closest approach, or --snapshot-at)",
    )
    p.add_argument(
        "--snapshot-at", type=float, default=None, metavar="T", help="time of the still [s]"
    )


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
    _duration_option(run)
    _video_options(run, "FILE.mp4", "write a video of the run (offscreen rendering)")
    _snapshot_options(run)
    run.set_defaults(func=_cmd_run)
    cmp_ = sub.add_parser("compare", help="plain vs augmented on one scene")
    cmp_.add_argument("scene", help=SCENE_HELP)
    cmp_.add_argument("--backend", default=None, help="QP backend (see `invqp backends`)")
    cmp_.add_argument("--out", default=None, help="output folder")
    _duration_option(cmp_)
    _video_options(cmp_, "DIR", "write DIR/plain.mp4, DIR/augmented.mp4 and DIR/side_by_side.mp4")
    cmp_.set_defaults(func=_cmd_compare)
    sw = sub.add_parser(
        "sweep",
        help="Monte-Carlo campaign: N simulations with scene keys drawn per sample",
        description="Run N simulations of SCENE with the --vary keys drawn per sample and "
        "write DIR/sweep.json and DIR/sweep.png; or rerun one sample of a sweep exactly "
        "(--rerun DIR/sweep.json --index I, optionally with --video).",
    )
    sw.add_argument("scene", help=SCENE_HELP)
    sw.add_argument("--samples", type=int, default=None, help="number of samples N")
    sw.add_argument("--seed", type=int, default=0, help="seed S of the sweep (default 0)")
    sw.add_argument(
        "--vary",
        action="append",
        default=[],
        metavar="KEY=DIST",
        help="a scene key drawn per sample, e.g. obstacles[0].motion.velocity[1]=uniform(0.05,0.3);"
        " DIST: uniform(a,b), normal(mean,std), choice(v1,v2,...); repeatable",
    )
    sw.add_argument("--engine", choices=["local", "ray"], default="local")
    sw.add_argument("--address", default=None, help="Ray cluster address (--engine ray)")
    sw.add_argument("--workers", type=int, default=None, help="parallel workers (default: CPUs)")
    sw.add_argument("--out", default=None, help="output folder (default results/NAME_sweep)")
    sw.add_argument("--supervisor", choices=["augmented", "plain", "none"], default=None)
    sw.add_argument("--backend", default=None, help="QP backend (see `invqp backends`)")
    _duration_option(sw)
    sw.add_argument("--rerun", default=None, metavar="SWEEP.json", help="rerun one sample")
    sw.add_argument("--index", type=int, default=None, help="the sample to rerun")
    _video_options(sw, "FILE.mp4", "with --rerun: a video of the rerun sample")
    _snapshot_options(sw)
    sw.set_defaults(func=_cmd_sweep)
    fz = sub.add_parser(
        "fuzz",
        help="scene fuzzer: N random scenes, each run unsupervised, plain and augmented",
        description="Draw N whole scenes from the seed (robot, bodies, obstacles, constraints, "
        "nominal, plant), run each with none, plain and augmented, classify the supervised "
        "runs and write DIR/fuzz.json and DIR/scenes/NNNN.toml (docs/reliability.md). "
        "Exit 3 when a supervised run diverged (the nominal alone did not) or raised.",
    )
    fz.add_argument("--samples", type=int, required=True, help="number of scenes N")
    fz.add_argument("--seed", type=int, default=0, help="seed S of the campaign (default 0)")
    fz.add_argument(
        "--robots", default=None, metavar="NAMES", help="comma-separated robots (default: all)"
    )
    fz.add_argument("--plant", choices=["ideal", "realistic", "both"], default="both")
    fz.add_argument("--supervisor", choices=["plain", "augmented", "both"], default="both")
    fz.add_argument("--engine", choices=["local", "ray"], default="local")
    fz.add_argument("--workers", type=int, default=None, help="parallel workers (default: CPUs)")
    fz.add_argument(
        "--duration", type=float, default=None, metavar="S", help="simulated time [s] (default 6)"
    )
    fz.add_argument("--out", required=True, help="output folder")
    fz.set_defaults(func=_cmd_fuzz)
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
    sc = sub.add_parser("scenes", help="list bundled scenes")
    sc.add_argument("--dir", default=None, help="folder of scenes (default: bundled)")
    sc.set_defaults(func=_cmd_scenes)
    be = sub.add_parser("backends", help="list QP backends usable here")
    be.set_defaults(func=_cmd_backends)
    sch = sub.add_parser("schema", help="print the JSON Schema of scene files")
    sch.set_defaults(func=_cmd_schema)
    return p


#: the Python warnings printed so far (`_warn` does not repeat them)
_SHOWN: set[str] = set()


@contextmanager
def _one_line_warnings() -> Iterator[None]:
    """Python warnings (a scene's questionable values, ...) as one `warning:` line each."""
    shown = warnings.showwarning

    def show(message: Warning | str, category: type[Warning], *args: object, **kw: object) -> None:
        _SHOWN.add(str(message))
        print(f"warning: {message}", file=sys.stderr)

    warnings.showwarning = show  # type: ignore[assignment]
    try:
        yield
    finally:
        warnings.showwarning = shown


def main(argv: list[str] | None = None) -> int:
    """Entry point: exit 0 on success, 2 on bad input, 3 when a run (or a sample of a sweep)
    diverged or was stopped by the fail-safe stop, 1 otherwise."""
    args = parser().parse_args(argv)
    try:
        with _one_line_warnings():
            return int(args.func(args))
    except (InvalidInput, UnknownName, BackendUnavailable) as exc:
        for line in str(exc).splitlines():  # a scene file: one line per problem
            print(f"invqp: error: {line}", file=sys.stderr)
        return BAD_INPUT
    except RenderingUnavailable as exc:
        print(f"invqp: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("invqp: interrupted", file=sys.stderr)
        return 1


if __name__ == "__main__":
    raise SystemExit(main())
