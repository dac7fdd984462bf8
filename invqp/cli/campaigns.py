"""`invqp sweep` (with --rerun of one sample) and `invqp fuzz`: the Monte-Carlo campaigns of
docs/videos_and_sweeps.md and docs/reliability.md.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from invqp.cli.common import (
    DIVERGED,
    SCENE_HELP,
    check_backend,
    check_duration,
    check_out,
    duration_option,
    run_failed,
    save_with_plots,
    simulate_recorded,
    snapshot_options,
    video_options,
    warn_run,
)
from invqp.exceptions import InvalidInput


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
    check_backend(args.backend)
    check_duration(args.duration)
    check_out(args.out)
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

    check_out(args.out)
    check_duration(args.duration)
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
    check_out(args.out)
    report = sw.load_report(args.rerun)
    task = sw.rerun_task(report, args.index, args.scene)
    _, _, digest = sw.scene_tables(args.scene)
    if report.get("scene_sha256") not in (None, digest):
        print(
            f"invqp: warning: {args.scene} changed since the sweep was run; the rerun uses it",
            file=sys.stderr,
        )
    scene = sw.load_sample(task)
    result = simulate_recorded(args, scene, task.supervisor, task.backend, task.duration)
    out = Path(args.out) if args.out else Path(args.rerun).parent / f"sample_{args.index}"
    save_with_plots(result, out)
    recorded = next(r for r in report["samples"] if r["index"] == args.index)
    print(json.dumps({"index": task.index, "params": task.params, **result.metrics}, indent=2))
    print(f"wrote {out}/metrics.json, log.npz and plots", file=sys.stderr)
    warn_run(scene.name, result.supervisor, result.metrics)
    # a rerun that diverged or stopped exits 3, unless it does not reproduce the sweep (1)
    failed = DIVERGED if run_failed(result.metrics) else 0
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


def add_sweep(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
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
    duration_option(sw)
    sw.add_argument("--rerun", default=None, metavar="SWEEP.json", help="rerun one sample")
    sw.add_argument("--index", type=int, default=None, help="the sample to rerun")
    video_options(sw, "FILE.mp4", "with --rerun: a video of the rerun sample")
    snapshot_options(sw)
    sw.set_defaults(func=_cmd_sweep)


def add_fuzz(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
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


__all__ = [
    "add_fuzz",
    "add_sweep",
    "sweep_table",
]
