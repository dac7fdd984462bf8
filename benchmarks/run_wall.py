"""Wall time of `invqp run SCENE --out DIR`, run as a user runs it, against issue 16's target.

Each record runs the command in a subprocess (``python -m invqp.cli run SCENE --out DIR
--timings``), times it from outside (`wall_s` [s]) and splits it with the phases the
command prints about itself (`--timings`, one ``timings: {json}`` line on stderr):

* `load_s`: the scene file read, validated and built into its parts;
* `simulate_s`: `invqp.simulate` (supervisor, plant and log over every cycle);
* `write_s`: metrics.json and log.npz;
* `plots_s`: the PNG plots (what the command still waits for once the files are written);
* `startup_s`: the rest, wall − the phases: the interpreter, the imports and the exit.

Issue 16's target is `target_s` = 2 × (cycles × median step) + 1 s, from the run's own
median `Supervisor.step` (`median_step_s`, the metrics' cycle time); `ratio` = wall /
target (met when ≤ 1). `mean_step_us` is the mean step (above the median on a loaded
machine), `sim_overhead_per_cycle_us` the simulation's time per cycle beside the steps
(plant, log, monitoring, and the building of the supervisor and the plant spread over
the cycles) [µs]. With `--repeat R` each scene runs R
times and the record of the median wall is kept. The first record (kind "run") says when,
on which commit and machine (CPUs, load average).

    python benchmarks/run_wall.py --json
    python benchmarks/run_wall.py --scenes paper_lwr4 --duration 2 --repeat 3 --json
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

from cycle import run_info  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SCENES = ("paper_lwr4", "multi_obstacle_lwr4")
PHASES = ("load", "simulate", "write", "plots")
TIMINGS_PREFIX = "timings: "


def run_once(scene: str, out: Path, duration: float | None, supervisor: str | None) -> dict:
    """One `invqp run` in a subprocess: its wall time [s] and the phases it printed."""
    cmd = [sys.executable, "-m", "invqp.cli", "run", scene, "--out", str(out), "--timings"]
    if duration is not None:
        cmd += ["--duration", str(duration)]
    if supervisor is not None:
        cmd += ["--supervisor", supervisor]
    start = time.perf_counter()
    done = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
    wall = time.perf_counter() - start
    lines = [ln for ln in done.stderr.splitlines() if ln.startswith(TIMINGS_PREFIX)]
    if done.returncode not in (0, 3) or not lines:  # 3: the run diverged or stopped
        tail = " | ".join(done.stderr.strip().splitlines()[-3:])
        raise RuntimeError(f"invqp run {scene} exited {done.returncode}: {tail}")
    timings = json.loads(lines[-1][len(TIMINGS_PREFIX) :])
    phases = {f"{p}_s": float(timings.get(f"{p}_s", 0.0)) for p in PHASES}
    cycles, median = int(timings["cycles"]), float(timings["median_step_s"])
    target = 2.0 * cycles * median + 1.0
    return {
        "kind": "invqp run",
        "scene": scene,
        "supervisor": supervisor or "scene's",
        "exit": done.returncode,
        "wall_s": round(wall, 4),
        **{k: round(v, 4) for k, v in phases.items()},
        "startup_s": round(wall - sum(phases.values()), 4),
        "cycles": cycles,
        "median_step_us": round(1e6 * median, 2),
        "mean_step_us": round(1e6 * float(timings["steps_s"]) / cycles, 2),
        "sim_overhead_per_cycle_us": round(
            1e6 * (phases["simulate_s"] - float(timings["steps_s"])) / cycles, 2
        ),
        "target_s": round(target, 4),
        "ratio": round(wall / target, 3),
        "met": wall <= target,
    }


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--scenes", default=",".join(SCENES), help="comma-separated scene names")
    p.add_argument("--duration", type=float, default=None, help="simulated time [s]")
    p.add_argument("--supervisor", default=None, choices=["augmented", "plain", "none"])
    p.add_argument("--repeat", type=int, default=1, help="runs per scene (median wall kept)")
    p.add_argument("--json", action="store_true", help="one JSON record per line")
    args = p.parse_args(argv)
    records: list[dict[str, Any]] = [run_info(argv)]
    with tempfile.TemporaryDirectory(prefix="invqp_run_wall_") as tmp:
        for scene in [s.strip() for s in args.scenes.split(",") if s.strip()]:
            runs = [
                run_once(scene, Path(tmp) / f"{scene}_{i}", args.duration, args.supervisor)
                for i in range(max(1, args.repeat))
            ]
            runs.sort(key=lambda r: r["wall_s"])
            records.append({**runs[len(runs) // 2], "repeats": len(runs)})
    for r in records:
        if args.json:
            print(json.dumps(r))
        elif r["kind"] != "run":
            print(
                f"{r['scene']:24s} wall {r['wall_s']:6.2f} s  target {r['target_s']:6.2f} s "
                f"({r['ratio']:.2f}×, {'met' if r['met'] else 'missed'})  startup "
                f"{r['startup_s']:.2f}  load {r['load_s']:.2f}  simulate {r['simulate_s']:.2f}"
                f"  write {r['write_s']:.2f}  plots {r['plots_s']:.2f}  [s]"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
