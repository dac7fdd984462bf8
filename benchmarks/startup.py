"""Start-up latency and real-time factor of the paper scene (scenes/paper_lwr4.toml).

(a) In a fresh Python subprocess: `import invqp`, load the scene with invqp's scene loader
    and build its supervisor, then one `Supervisor.step`; the times of each stage [s], their
    total, and the subprocess's wall time (interpreter start included). One record per
    supervisor.
(b) Real-time factor, simulated duration / wall time, per supervisor: of the whole
    `invqp run SCENE --supervisor KIND` command (a subprocess: import, simulation, writing
    metrics, log and plots), and of `invqp.sim.runner.simulate` alone (in a subprocess too,
    timed around the call).

    python benchmarks/startup.py                       # JSON on stdout
    python benchmarks/startup.py --duration 1 --repeats 1
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "scenes" / "paper_lwr4.toml"
SUPERVISORS = ("plain", "augmented")

FIRST_CYCLE = """
import json, sys, time
t0 = time.perf_counter()
import numpy as np
import invqp
from invqp.scene import load_scene
t1 = time.perf_counter()
scene = load_scene(sys.argv[1])
sup = scene.build_supervisor(sys.argv[2])
t2 = time.perf_counter()
q0 = scene.q0
sup.step(0.0, q0, np.zeros_like(q0))
t3 = time.perf_counter()
sup.step(scene.dt, q0, np.zeros_like(q0))
t4 = time.perf_counter()
print(json.dumps({"import_s": t1 - t0, "build_s": t2 - t1, "first_cycle_s": t3 - t2,
                  "second_cycle_s": t4 - t3, "total_s": t3 - t0}))
"""

SIMULATE = """
import json, sys, time
from invqp.scene import load_scene
from invqp.sim.runner import simulate
scene = load_scene(sys.argv[1])
duration = float(sys.argv[3]) if len(sys.argv) > 3 else scene.duration
t0 = time.perf_counter()
result = simulate(scene, sys.argv[2], progress=False, duration=duration)
wall = time.perf_counter() - t0
print(json.dumps({"duration_s": duration, "wall_s": wall,
                  "diverged_at_s": result.metrics.get("diverged_at_s")}))
"""


def _python(code: str, *args: str) -> tuple[dict[str, Any], float]:
    """Run `code` in a fresh interpreter; its last stdout line (JSON) and the wall time [s]."""
    t0 = time.perf_counter()
    done = subprocess.run(
        [sys.executable, "-c", code, *args], capture_output=True, text=True, cwd=ROOT
    )
    wall = time.perf_counter() - t0
    if done.returncode != 0:
        raise RuntimeError(f"subprocess failed ({done.returncode}):\n{done.stderr[-2000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1]), wall


def first_cycle(scene: Path, kind: str) -> dict[str, Any]:
    """(a): import, build and first-cycle times [s] in a fresh subprocess."""
    rec, wall = _python(FIRST_CYCLE, str(scene), kind)
    rec = {k: round(v, 4) for k, v in rec.items()}
    return {"kind": "first_cycle", "supervisor": kind, **rec, "process_wall_s": round(wall, 4)}


def cli_run(scene: Path, kind: str, duration: float | None) -> dict[str, Any]:
    """(b): wall time [s] of `invqp run` and its real-time factor."""
    invqp = Path(sys.executable).with_name("invqp")
    with tempfile.TemporaryDirectory() as out:
        cmd = [str(invqp), "run", str(scene), "--supervisor", kind, "--out", out]
        if duration is not None:
            cmd += ["--duration", str(duration)]
        t0 = time.perf_counter()
        done = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
        wall = time.perf_counter() - t0
        if done.returncode != 0:
            raise RuntimeError(f"{' '.join(cmd)} failed ({done.returncode}):\n{done.stderr}")
        metrics = json.loads((Path(out) / "metrics.json").read_text())
    simulated = duration if duration is not None else _scene_duration(scene)
    return {
        "kind": "cli_run",
        "supervisor": kind,
        "command": f"invqp run {scene.relative_to(ROOT)} --supervisor {kind}",
        "duration_s": simulated,
        "wall_s": round(wall, 3),
        "real_time_factor": round(simulated / wall, 2),
        "diverged_at_s": metrics.get("diverged_at_s"),
    }


def simulate_only(scene: Path, kind: str, duration: float | None) -> dict[str, Any]:
    """(b): wall time [s] of `simulate` alone (fresh subprocess) and its real-time factor."""
    args = [str(scene), kind] + ([] if duration is None else [str(duration)])
    rec, _ = _python(SIMULATE, *args)
    return {
        "kind": "simulate",
        "supervisor": kind,
        "duration_s": rec["duration_s"],
        "wall_s": round(rec["wall_s"], 3),
        "real_time_factor": round(rec["duration_s"] / rec["wall_s"], 2),
        "diverged_at_s": rec["diverged_at_s"],
    }


def _scene_duration(scene: Path) -> float:
    """The scene's duration [s] (its loader, in this process)."""
    from invqp.scene import load_scene

    return float(load_scene(scene).duration)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scene", type=Path, default=SCENE)
    parser.add_argument("--supervisors", default=",".join(SUPERVISORS))
    parser.add_argument("--duration", type=float, default=None, help="simulated time [s]")
    parser.add_argument("--repeats", type=int, default=3, help="first-cycle subprocesses")
    args = parser.parse_args(argv)
    kinds = [k for k in args.supervisors.split(",") if k]
    bad = [k for k in kinds if k not in SUPERVISORS]
    if bad or not kinds:
        parser.error(f"--supervisors: {bad or 'empty'}: expected some of {SUPERVISORS}")
    if args.duration is not None and not args.duration > 0:
        parser.error(f"--duration: {args.duration}: expected a time > 0 [s]")
    if args.repeats < 1:
        parser.error(f"--repeats: {args.repeats}: expected ≥ 1")
    scene = args.scene.resolve()
    records: list[dict[str, Any]] = []
    for kind in kinds:
        runs = [first_cycle(scene, kind) for _ in range(args.repeats)]
        best = min(runs, key=lambda r: r["total_s"])  # the first is often a cold file cache
        records.append(
            {**best, "repeats": args.repeats, "worst_total_s": max(r["total_s"] for r in runs)}
        )
    for kind in kinds:
        records.append(cli_run(scene, kind, args.duration))
        records.append(simulate_only(scene, kind, args.duration))
    print(json.dumps(records, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
