"""Parallel efficiency of `invqp sweep`: N samples of the paper scene run one after the other
in this process, then as a sweep on W workers; efficiency = T_sequential / (W x T_sweep).

    python benchmarks/sweep_scaling.py --samples 100 --workers 2 [--engine local|ray]

Prints one JSON object. The machine may be shared: the load averages before and after each
phase, and the CPU time the sweep's workers used against W x its wall time, say how much of
the W cores the sweep really had.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from invqp.sim.campaign import sweep as sw  # noqa: E402

VARY = [
    "obstacles[0].motion.velocity[1]=uniform(0.05,0.3)",
    "obstacles[0].motion.start[2]=uniform(0.38,0.47)",
]


def _children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def main() -> None:
    """Run both phases and print the JSON report."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scene", default=str(ROOT / "scenes" / "paper_lwr4.toml"))
    p.add_argument("--samples", type=int, default=100)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--engine", choices=sw.ENGINES, default="local")
    p.add_argument("--duration", type=float, default=None, help="simulated time [s]")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", action="store_true", help="(JSON is always printed)")
    a = p.parse_args()

    variations = [sw.parse_vary(v) for v in VARY]
    _, base, _ = sw.scene_tables(a.scene)
    tasks = []
    for i in range(a.samples):
        s = sw.sample_seed(a.seed, i)
        params = sw.draw_params(variations, s)
        tasks.append(sw.SampleTask(a.scene, base, i, s, params, None, None, a.duration))

    load_seq = os.getloadavg()
    t0 = time.perf_counter()
    cpu0 = time.process_time()
    sequential = [sw.run_sample(t) for t in tasks]
    t_seq = time.perf_counter() - t0
    cpu_seq = time.process_time() - cpu0
    load_between = os.getloadavg()

    children0 = _children_cpu()
    t0 = time.perf_counter()
    report = sw.sweep(
        a.scene,
        a.samples,
        VARY,
        seed=a.seed,
        engine=a.engine,
        workers=a.workers,
        duration=a.duration,
        progress=False,
    )
    t_par = time.perf_counter() - t0
    children = _children_cpu() - children0
    load_after = os.getloadavg()

    same = all(
        sw.comparable(x["metrics"]) == sw.comparable(y["metrics"])
        for x, y in zip(sequential, report["samples"], strict=True)
    )
    out = {
        "benchmark": "sweep_scaling",
        "scene": report["scene"],
        "samples": a.samples,
        "duration_s": report["duration_s"],
        "vary": VARY,
        "engine": a.engine,
        "workers": a.workers,
        "sequential_s": t_seq,
        "sequential_cpu_s": cpu_seq,
        "sweep_s": t_par,
        "sweep_inner_s": report["wall_time_s"],
        "efficiency": t_seq / (a.workers * t_par),
        "speedup": t_seq / t_par,
        "per_sample_sequential_s": t_seq / a.samples,
        # local engine only: CPU time of the pool's processes / (W x sweep wall time)
        "sweep_worker_cpu_s": children if a.engine == "local" else None,
        "sweep_cpu_share": children / (a.workers * t_par) if a.engine == "local" else None,
        "metrics_identical_to_sequential": same,
        "loadavg_before": load_seq,
        "loadavg_between": load_between,
        "loadavg_after": load_after,
        "cpus": os.cpu_count(),
        "python": platform.python_version(),
        "machine": platform.machine(),
    }
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
