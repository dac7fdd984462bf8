"""Memory over many cycles: is the supervisor's resident set flat?

The augmented supervisor of `cycle.py` with 10 sphere-distance constraints (the ten arm
spheres × one obstacle r = 0.15 m) runs `--cycles` cycles (default 10⁶) in closed loop with
`invqp.sim.plants.pinocchio.PinocchioPlant` (substeps = 1; `--plant hold` feeds the start
state every cycle instead). The obstacle circles under the end effector at 0.1 m/s (one
pass every 19 s, ≈ 9400 cycles) so that the constraint switches on and off all run long.

Every `--every` cycles (default 10 000) it samples the process's resident set size (from
/proc/self/statm; no tracemalloc, which would itself allocate) and the number of objects
the garbage collector tracks. Reported: start and end RSS [B], the least-squares slope of
RSS against the cycle count over the second half of the samples [B/cycle], and
`flat` = |slope| × 10⁶ cycles < 1 MB. JSON on stdout.

    python benchmarks/memory.py                  # 10⁶ cycles (≈ 25–50 min here)
    python benchmarks/memory.py --cycles 20000   # a smoke run
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import cycle  # noqa: E402

import invqp  # noqa: E402
from invqp.sim.plants.pinocchio import PinocchioPlant  # noqa: E402

FLAT_BYTES = 1_000_000  # [B] allowed growth over 10⁶ cycles
PAGE = os.sysconf("SC_PAGE_SIZE")


def rss_bytes() -> int:
    """This process's resident set size [B] (/proc/self/statm, second field × page size)."""
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * PAGE


def build() -> invqp.Supervisor:
    """The augmented supervisor: ten arm spheres × one circling obstacle, daqp."""
    robot = invqp.RobotModel(cycle.URDF)
    p0, _ = robot.frame_placement(cycle.Q0, "lwr_link_7")
    bodies = [
        invqp.RobotBody(f"s{i}", frame, invqp.Sphere(r), offset=np.array(off))
        for i, (frame, off, r) in enumerate(cycle.SPHERES)
    ]
    # a circle of 0.3 m through the point 0.16 m below the end effector, at 0.1 m/s
    motion = invqp.Circular(p0 + np.array([0.0, -0.3, -0.16]), 0.3, 0.1 / 0.3, phase=-np.pi / 2)
    ctrl = invqp.CartesianImpedance("lwr_link_7", 300.0, 100.0, **cycle.HOLD)  # type: ignore[arg-type]
    return invqp.Supervisor(
        robot,
        ctrl,
        [invqp.DistanceConstraint(bodies)],
        [invqp.Obstacle("o", invqp.Sphere(0.15), motion)],
        degree=1,
        dt=cycle.DT,
        backend="daqp",
        weight="inverse_inertia",
    )


def slope(x: np.ndarray, y: np.ndarray) -> float:
    """Least-squares slope dy/dx (0 for fewer than two points)."""
    if x.size < 2 or np.ptp(x) == 0:
        return 0.0
    return float(np.polyfit(x, y, 1)[0])


def run(cycles: int, every: int, plant_kind: str = "pinocchio") -> dict[str, Any]:
    """`cycles` closed-loop cycles, sampling RSS every `every` cycles; the report."""
    sup = build()
    q0 = cycle.Q0.copy()
    plant = PinocchioPlant(invqp.RobotModel(cycle.URDF), q0, 1.0 / cycle.DT, substeps=1)
    q, dq = q0.copy(), np.zeros_like(q0)
    samples: list[tuple[int, int, int]] = []
    active = 0
    gc.collect()
    samples.append((0, rss_bytes(), len(gc.get_objects())))
    t_start = time.perf_counter()
    for k in range(1, cycles + 1):
        if plant_kind == "pinocchio":
            _, q, dq = plant.measure()
        tau, rep = sup.step(k * cycle.DT, q, dq)
        active += rep.any_active
        if plant_kind == "pinocchio":
            plant.apply(tau, coefficients=rep.torque_coefficients)
            if not np.all(np.isfinite(tau)):
                raise RuntimeError(f"closed loop diverged at cycle {k} (τ not finite)")
        if k % every == 0:
            samples.append((k, rss_bytes(), len(gc.get_objects())))
    wall = time.perf_counter() - t_start
    s = np.array(samples, dtype=float)
    half = s[len(s) // 2 :]
    rate = slope(half[:, 0], half[:, 1])
    return {
        "benchmark": "memory",
        "supervisor": "augmented",
        "constraints": sup.rows,
        "plant": plant_kind,
        "cycles": cycles,
        "sample_every": every,
        "wall_s": round(wall, 2),
        "active_fraction": round(active / cycles, 3),
        "rss_start_bytes": int(s[0, 1]),
        "rss_end_bytes": int(s[-1, 1]),
        "rss_growth_bytes": int(s[-1, 1] - s[0, 1]),
        "slope_bytes_per_cycle": round(rate, 4),
        "slope_fit": f"least squares over the last {len(half)} of {len(s)} samples",
        "growth_per_1e6_cycles_bytes": round(rate * 1e6),
        "flat": bool(abs(rate) * 1e6 < FLAT_BYTES),
        "flat_threshold_bytes_per_1e6_cycles": FLAT_BYTES,
        "objects_start": int(s[0, 2]),
        "objects_end": int(s[-1, 2]),
        "samples": [[int(a), int(b), int(c)] for a, b, c in samples],
        "sample_columns": ["cycle", "rss_bytes", "gc_objects"],
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--cycles", type=int, default=1_000_000)
    parser.add_argument("--every", type=int, default=10_000, help="cycles between samples")
    parser.add_argument("--plant", choices=("pinocchio", "hold"), default="pinocchio")
    args = parser.parse_args(argv)
    if args.every < 1 or args.cycles < 2 * args.every:
        parser.error(
            f"--cycles {args.cycles} --every {args.every}: expected every ≥ 1 and "
            "cycles ≥ 2 × every (at least two samples to fit)"
        )
    print(json.dumps(run(args.cycles, args.every, args.plant), indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
