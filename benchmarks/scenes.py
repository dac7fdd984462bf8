"""Supervisor step time on real scenes: every bundled scene and fuzzed scenes of each robot.

Each record simulates one scene (`invqp.simulate`, the MuJoCo plant) with one supervisor
("plain" or "augmented") on one plant and takes the time `Supervisor.step` reports of
itself, `StepReport.cycle_time_s` (the runner logs it as `Result.log["cycle_time_s"]`, the
source of the metrics' cycle_time_us_median / _p99), over the cycles after `--warmup`:
`median_us`, `p99_us` [µs]. The garbage collector is off while a record runs (as
`floor.py` times the floor) and collects between blocks.

Plants: a scene whose [plant] has a real-robot switch on (friction, noise, delay, …, see
docs/scenes.md) is "realistic"; it also runs "ideal", every [plant] key at its default
(the plant_overrides of `invqp.simulate`). An ideal scene runs ideal only.

Fuzzed scenes are drawn by the public command, `invqp fuzz --samples N --robots R
--plant P --duration S --out DIR` (one call per robot × plant, before any timing), and
DIR/scenes/NNNN.toml is loaded with `invqp.load_scene`.

`--floor` runs the lean plain floor (`floor.py`) in the same process, interleaved with
each record in ROUNDS blocks of the record's timed cycles, and adds `floor_median_us`,
`floor_p99_us`, `ratio_median` and `ratio_p99` (record / floor) to each record, plus a
record of kind "floor" (all blocks pooled). The first record (kind "run") says when, on
which commit and machine (CPUs, load average).

`--markdown FILE.json` writes the table of a saved run into `--page` (default
docs/scene_benchmarks.md) between MARKERS, each row's targets of issue 16 marked met or
missed (see `TARGETS`).

    python benchmarks/scenes.py --json --floor > docs/scene_benchmarks.json
    python benchmarks/scenes.py --markdown docs/scene_benchmarks.json
    python benchmarks/scenes.py --scenes paper_lwr4 --fuzz-robots none --duration 0.2
"""

from __future__ import annotations

import argparse
import gc
import json
import math
import os
import platform
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import floor as floor_bench  # noqa: E402
from cycle import ROUNDS, _choices, run_info  # noqa: E402

import invqp  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SCENES = ROOT / "scenes"
PAGE = ROOT / "docs" / "scene_benchmarks.md"
INVQP = [sys.executable, "-m", "invqp.cli"]
# the robots of `invqp fuzz --robots` (its error message lists them if this goes stale)
FUZZ_ROBOTS = ("lwr4", "panda", "ur3", "ur5", "ur10", "xarm7", "so101")
PLANTS = ("ideal", "realistic")
SUPERVISORS = ("plain", "augmented")
# the [plant] keys of a real robot at their ideal values (docs/scenes.md, `[plant]`)
IDEAL_PLANT: dict[str, Any] = {
    "joint_damping": 0.0,
    "joint_friction": 0.0,
    "armature": 0.0,
    "position_noise": 0.0,
    "velocity_from_positions": False,
    "velocity_filter": 0.0,
    "delay_cycles": 0,
    "mass_scale": 1.0,
}
MARKERS = ("<!-- scene-benchmarks:begin (generated) -->", "<!-- scene-benchmarks:end -->")
# issue 16's targets, ratios measured in one run: (name, applies to, test)
BUNDLED_MEDIAN, BUNDLED_P99, FUZZED_MEDIAN, P99_BUDGET_US = 2.0, 3.0, 3.0, 1000.0


def plant_kind(plant: dict[str, Any]) -> str:
    """ "realistic" when a [plant] table switches a real-robot effect on, else "ideal"."""
    for key, ideal in IDEAL_PLANT.items():
        if key in plant and np.any(np.asarray(plant[key], dtype=float) != float(ideal)):
            return "realistic"
    return "ideal"


def fuzz_scene(robot: str, plant: str, seed: int, samples: int, duration: float, out: Path):
    """Paths of the scenes `invqp fuzz` draws for one robot and plant kind into out/ (drawn
    once: existing scene files are reused). The campaign's own runs are discarded; its
    exit code (3 when a supervised run diverged) does not matter here."""
    scenes = [out / "scenes" / f"{i:04d}.toml" for i in range(samples)]
    if not all(p.exists() for p in scenes):
        cmd = [
            *INVQP,
            "fuzz",
            "--samples",
            str(samples),
            "--seed",
            str(seed),
            "--robots",
            robot,
            "--plant",
            plant,
            "--duration",
            str(duration),
            "--supervisor",
            "plain",  # the campaign's runs are discarded: the cheaper of its two
            "--engine",
            "local",
            "--workers",
            "1",
            "--out",
            str(out),
        ]
        done = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
        missing = [p for p in scenes if not p.exists()]
        if missing:
            tail = (done.stderr or done.stdout).strip().splitlines()[-3:]
            raise RuntimeError(
                f"invqp fuzz --robots {robot} --plant {plant} (exit {done.returncode}) wrote "
                f"no {missing[0].name}: {' | '.join(tail)}"
            )
    return scenes


def plan(args: argparse.Namespace, fuzz_dir: Path) -> list[dict[str, Any]]:
    """The records to run: {"path", "source", "robot", "plant", "override", "duration",
    "supervisor"} each; fuzzed scenes are drawn here (before any timing)."""
    cases: list[dict[str, Any]] = []
    for name in args.scenes:
        path = SCENES / f"{name}.toml"
        kind = plant_kind(invqp.load_scene(path).plant)
        for plant in (p for p in PLANTS if p in args.plants):
            if plant == kind or (plant == "ideal" and kind == "realistic"):
                override = None if plant == kind else dict(IDEAL_PLANT)
                cases.append(
                    {"path": path, "source": "bundled", "robot": "", "plant": plant}
                    | {"override": override, "duration": args.duration}
                )
    for robot in args.fuzz_robots:
        for plant in args.plants:
            out = fuzz_dir / f"{robot}_{plant}"
            try:
                paths = fuzz_scene(
                    robot, plant, args.fuzz_seed, args.fuzz_samples, args.fuzz_duration, out
                )
            except RuntimeError as err:
                cases.append(
                    {"error": str(err), "source": "fuzzed", "robot": robot}
                    | {"plant": plant, "path": out}
                )
                continue
            for path in paths:
                cases.append(
                    {"path": path, "source": "fuzzed", "robot": robot, "plant": plant}
                    | {"override": None, "duration": args.fuzz_duration}
                )
    return [c | {"supervisor": s} for c in cases for s in args.supervisors]


def run(case: dict[str, Any], warmup: int, floor: Callable[[], Any] | None) -> dict[str, Any]:
    """Simulate one case; the step-time statistics after `warmup` cycles. With `floor`, the
    floor is timed in ROUNDS blocks of the timed cycles, between the record's cycles."""
    scene = invqp.load_scene(case["path"])
    duration = case["duration"] or scene.duration
    cycles = max(1, int(round(duration * scene.control_rate)))
    warmup = min(warmup, cycles // 2)
    record: dict[str, Any] = {
        "kind": "scene",
        "scene": scene.name,
        "source": case["source"],
        "robot": case["robot"],
        "supervisor": case["supervisor"],
        "plant": case["plant"],
        "plant_from": "scene" if case["override"] is None else "ideal override",
        "file": str(Path(case["path"]).resolve().relative_to(ROOT))
        if Path(case["path"]).resolve().is_relative_to(ROOT)
        else Path(case["path"]).name,
        "duration_s": duration,
    }
    bounds = set(np.linspace(warmup, cycles, ROUNDS + 1).astype(int)[1:].tolist())
    qp = np.full(cycles, np.nan)
    estimation = np.full(cycles, np.nan)
    floor_wall: list[np.ndarray] = []
    last = [warmup]

    def on_cycle(k: int, t: float, plant: Any, rep: Any) -> None:
        qp[k] = rep.qp_time_s
        estimation[k] = rep.estimation_time_s
        if k + 1 in bounds:
            if floor is not None and k + 1 > last[0]:
                floor_wall.append(floor_bench.time_calls(floor, k + 1 - last[0], warmup=0))
            last[0] = k + 1
            gc.collect()

    was = gc.isenabled()
    gc.collect()
    gc.disable()
    try:
        result = invqp.simulate(
            scene,
            case["supervisor"],
            progress=False,
            plant_overrides=case["override"],
            duration=duration,
            on_cycle=on_cycle,
        )
    finally:
        if was:
            gc.enable()
    times = np.asarray(result.log["cycle_time_s"])[warmup:] * 1e6
    ran = times.size
    if ran == 0:
        return record | {"error": "the run diverged within the warm-up cycles"}
    record |= {
        "rows": int(np.asarray(result.log["h"]).shape[1]),
        "cycles": int(ran),
        "warmup": int(warmup),
        "median_us": round(float(np.median(times)), 2),
        "p99_us": round(float(np.percentile(times, 99)), 2),
        "qp_median_us": round(float(np.nanmedian(qp[warmup : warmup + ran]) * 1e6), 2),
        "estimation_median_us": round(float(np.nanmedian(estimation[warmup:]) * 1e6), 2),
        "estimation_fraction": round(
            float(np.nansum(estimation[warmup : warmup + ran]) / (times.sum() * 1e-6)), 4
        ),
        "active_fraction": round(
            float(np.asarray(result.log["active"])[warmup:].any(axis=1).mean()), 3
        ),
        "diverged_at_s": result.metrics.get("diverged_at_s"),
        "gc": "off while timing",
    }
    if floor_wall:
        f = np.concatenate(floor_wall)
        fs = floor_bench.stats(f)
        record["floor_median_us"] = fs["median_us"]
        record["floor_p99_us"] = fs["p99_us"]
        record["ratio_median"] = round(record["median_us"] / fs["median_us"], 3)
        record["ratio_p99"] = round(record["p99_us"] / fs["p99_us"], 3)
        record["_floor_samples"] = f
    return record


def machine() -> dict[str, Any]:
    """The processor and the CPUs this process may use (besides run_info's cpus)."""
    model = ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    usable = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None
    return {"machine": platform.machine(), "processor": model, "nproc": usable}


# -- the markdown table ---------------------------------------------------------------------


def _cell(ok: bool | None, value: str) -> str:
    """A target's cell: "met", "**missed** (value)" or "—" (not applicable or not measured)."""
    if ok is None:
        return "—"
    return "met" if ok else f"**missed** ({value})"


def targets(r: dict[str, Any]) -> dict[str, bool | None]:
    """Issue 16's targets for one record: None where a target does not apply (plain rows
    have no ratio target) or the run has no floor."""
    bundled = r["source"] == "bundled"
    augmented = r["supervisor"] == "augmented"
    ratio_m, ratio_p = r.get("ratio_median"), r.get("ratio_p99")
    limit = BUNDLED_MEDIAN if bundled else FUZZED_MEDIAN
    return {
        "median": None if not augmented or ratio_m is None else ratio_m <= limit,
        "p99": None if not (augmented and bundled) or ratio_p is None else ratio_p <= BUNDLED_P99,
        "budget": r["p99_us"] < P99_BUDGET_US if bundled else None,
    }


def markdown(records: Sequence[dict[str, Any]]) -> str:
    """The generated part of docs/scene_benchmarks.md: the run, the floor, the table and a
    summary of the missed targets."""
    info = next((r for r in records if r.get("kind") == "run"), {})
    floor = next((r for r in records if r.get("kind") == "floor"), None)
    rows = [r for r in records if r.get("kind") == "scene"]
    lines = [
        f"Run {info.get('date', '?')} on commit `{info.get('commit', '?')}`, "
        f"{info.get('cpus', '?')} CPUs, load average "
        f"{' / '.join(str(x) for x in info.get('load_average', [])) or '?'} "
        f"(`benchmarks/scenes.py {' '.join(info.get('argv', []))}`), "
        f"{info.get('wall_time_s', '?')} s wall time, load average at the end "
        f"{' / '.join(str(x) for x in info.get('load_average_end', [])) or '?'}.",
        "",
    ]
    if floor is not None:
        lines += [
            f"Floor (benchmarks/floor.py, pooled over the run): median "
            f"{floor['median_us']:.1f} µs, p99 {floor['p99_us']:.1f} µs, "
            f"{floor['cycles']} cycles.",
            "",
        ]
    lines += [
        f"Targets (issue 16): bundled augmented median ≤ {BUNDLED_MEDIAN:g}× the floor's "
        f"median, p99 ≤ {BUNDLED_P99:g}× the floor's p99; fuzzed augmented median ≤ "
        f"{FUZZED_MEDIAN:g}×; every bundled p99 < {P99_BUDGET_US:g} µs. "
        "Ratios: each record against the floor blocks interleaved with it.",
        "",
        "| scene | robot | supervisor | plant | rows | median [µs] | p99 [µs] | floor median "
        "[µs] | floor p99 [µs] | × median | × p99 | median target | p99 target | p99 < 1 ms |",
        "|---|---|---|---|---:|---:|---:|---:|---:|---:|---:|---|---|---|",
    ]
    missed: list[str] = []

    def num(r: dict[str, Any], key: str, fmt: str) -> str:
        return format(r[key], fmt) if r.get(key) is not None else "—"

    for r in rows:
        plant = r["plant"] + (" (override)" if r.get("plant_from") == "ideal override" else "")
        robot = r.get("robot") or "—"
        scene = r["scene"] if r["source"] == "bundled" else f"{r['scene']} (fuzzed)"
        if "error" in r:
            lines.append(
                f"| {scene} | {robot} | {r['supervisor']} | {plant} | — | error: "
                f"{r['error'].replace('|', '/')} | | | | | | | | |"
            )
            missed.append(f"{scene} {r['supervisor']} {plant}: error")
            continue
        t = targets(r)
        limit = BUNDLED_MEDIAN if r["source"] == "bundled" else FUZZED_MEDIAN
        why = {
            "median": f"{num(r, 'ratio_median', '.2f')}× > {limit:g}×",
            "p99": f"{num(r, 'ratio_p99', '.2f')}× > {BUNDLED_P99:g}×",
            "budget": f"{r['p99_us']:.0f} µs",
        }
        cells = [_cell(t[what], why[what]) for what in ("median", "p99", "budget")]
        for what, ok in t.items():
            if ok is False:
                label = {"median": "median", "p99": "p99", "budget": "p99 ≥ 1 ms"}[what]
                who = scene if r["source"] == "bundled" else f"{r['scene']} ({robot}, fuzzed)"
                missed.append(f"{who}, {r['supervisor']}, {plant}: {label} {why[what]}")
        diverged = " (diverged)" if r.get("diverged_at_s") is not None else ""
        lines.append(
            f"| {scene}{diverged} | {robot} | {r['supervisor']} | {plant} | {r['rows']} | "
            f"{r['median_us']:.0f} | {r['p99_us']:.0f} | {num(r, 'floor_median_us', '.0f')} | "
            f"{num(r, 'floor_p99_us', '.0f')} | {num(r, 'ratio_median', '.2f')} | "
            f"{num(r, 'ratio_p99', '.2f')} | {' | '.join(cells)} |"
        )
    judged = sum(v is not None for r in rows if "error" not in r for v in targets(r).values())
    lines += ["", f"{len(missed)} of {judged} applicable targets missed" + (":" if missed else ".")]
    if missed:
        lines += ["", *(f"- {m}" for m in missed)]
    return "\n".join(lines) + "\n"


def write_page(records: Sequence[dict[str, Any]], page: Path) -> None:
    """Replace the text between MARKERS in `page` (a new page holds only them) by the
    table of `records`."""
    begin, end = MARKERS
    text = page.read_text(encoding="utf-8") if page.exists() else f"{begin}\n{end}\n"
    if text.count(begin) != 1 or text.count(end) != 1 or text.index(begin) > text.index(end):
        raise SystemExit(f"{page}: expected one {begin!r} line before one {end!r} line")
    head, rest = text.split(begin, 1)
    _, tail = rest.split(end, 1)
    page.write_text(f"{head}{begin}\n{markdown(records)}{end}{tail}", encoding="utf-8")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0], formatter_class=argparse.RawTextHelpFormatter
    )
    bundled = sorted(p.stem for p in SCENES.glob("*.toml"))
    parser.add_argument("--json", action="store_true", help="print a JSON list")
    parser.add_argument("--floor", action="store_true", help="time the lean floor alongside")
    parser.add_argument("--scenes", default="all", help="bundled scene names, all or none")
    parser.add_argument("--fuzz-robots", default="all", help="fuzz robots, all or none")
    parser.add_argument("--supervisors", default=",".join(SUPERVISORS))
    parser.add_argument("--plants", default=",".join(PLANTS))
    parser.add_argument(
        "--duration", type=float, default=None, help="bundled scenes' time [s] (default: own)"
    )
    parser.add_argument("--fuzz-duration", type=float, default=1.0, help="[s] (default 1)")
    parser.add_argument("--fuzz-samples", type=int, default=1, help="per robot and plant")
    parser.add_argument("--fuzz-seed", type=int, default=0)
    parser.add_argument("--fuzz-dir", help="where `invqp fuzz` writes (default: a temp dir)")
    parser.add_argument("--warmup", type=int, default=50, help="cycles left out (default 50)")
    parser.add_argument("--markdown", metavar="FILE.json", help="write FILE.json's table")
    parser.add_argument("--page", default=str(PAGE), help="the page --markdown writes")
    args = parser.parse_args(argv)
    if args.markdown:
        write_page(json.loads(Path(args.markdown).read_text(encoding="utf-8")), Path(args.page))
        return 0
    for what in ("duration", "fuzz_duration"):
        value = getattr(args, what)
        if value is not None and not (math.isfinite(value) and value > 0):
            parser.error(f"--{what.replace('_', '-')}: {value}: expected a time > 0 [s]")
    if args.fuzz_samples < 1 or args.warmup < 0:
        parser.error("--fuzz-samples ≥ 1 and --warmup ≥ 0 expected")

    def pick(text: str, allowed: Sequence[str], what: str) -> list[str]:
        if text in ("all", "none"):
            return list(allowed) if text == "all" else []
        return _choices(text, allowed, what)

    args.scenes = pick(args.scenes, bundled, "scenes")
    args.fuzz_robots = pick(args.fuzz_robots, FUZZ_ROBOTS, "fuzz-robots")
    args.supervisors = _choices(args.supervisors, SUPERVISORS, "supervisors")
    args.plants = _choices(args.plants, PLANTS, "plants")
    info = run_info(argv) | machine()  # when the run starts
    start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="invqp_scene_bench_") as tmp:
        cases = plan(args, Path(args.fuzz_dir or tmp))
        if not cases:
            parser.error("no scene matches the filters")
        floor = None
        floor_record: dict[str, Any] = {}
        if args.floor:
            f = floor_bench.Floor()
            floor_record = {"kind": "floor", "floor": "lean plain cycle (benchmarks/floor.py)"}
            floor_record["checks"] = f.checks()
            floor = f.step
            floor_bench.time_calls(floor, 1, warmup=200)
        records = []
        for case in cases:
            if "error" in case:
                r = (
                    {"kind": "scene", "scene": Path(case["path"]).name}
                    | {k: case[k] for k in ("source", "robot", "supervisor", "plant")}
                    | {"plant_from": "scene", "error": case["error"]}
                )
            else:
                try:
                    r = run(case, args.warmup, floor)
                except Exception as err:  # a scene that cannot run is a record, not a crash
                    r = (
                        {"kind": "scene", "scene": Path(case["path"]).stem}
                        | {k: case[k] for k in ("source", "robot", "supervisor", "plant")}
                        | {"plant_from": "scene", "error": f"{type(err).__name__}: {err}"}
                    )
            records.append(r)
            # progress on stderr (stdout carries the JSON): a full run takes minutes
            what = f"{r['scene']:>22} {r['robot'] or '':>6} {r['supervisor']:>9} {r['plant']:>9}"
            if "error" in r:
                print(f"{what}: {r['error']}", file=sys.stderr, flush=True)
            else:
                ratio = f"  ×{r['ratio_median']:.2f} floor" if "ratio_median" in r else ""
                print(
                    f"{what}: median {r['median_us']:8.1f} µs  p99 {r['p99_us']:8.1f} µs{ratio}",
                    file=sys.stderr,
                    flush=True,
                )
    info["load_average_end"] = [round(x, 2) for x in os.getloadavg()]
    info["wall_time_s"] = round(time.perf_counter() - start, 1)
    out: list[dict[str, Any]] = [info]
    if floor is not None:
        samples = [r.pop("_floor_samples") for r in records if "_floor_samples" in r]
        pooled = np.concatenate(samples) if samples else np.empty(0)
        if pooled.size:
            floor_record.update(floor_bench.stats(pooled), cycles=int(pooled.size))
            out.append(floor_record)
    out += records
    if args.json:
        print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
