"""Supervisor cycle time on the LWR4+ with 1 to 1000 sphere-distance constraints.

Each configuration runs a closed loop (`invqp.sim.plants.pinocchio.PinocchioPlant`, 500 Hz,
obstacles sweeping past the arm so constraints switch on and off) and times the whole
`Supervisor.step` call with time.perf_counter around it (the garbage collector off while
timing, as `floor.py` times the floor); `StepReport.cycle_time_s` is kept as
`cycle_time_median_us` / `cycle_time_p99_us`, and the thread's CPU time per step as
`cpu_median_us` / `cpu_p99_us` (the wall time less preemption: on a shared machine the
wall-time p99 is often other processes' time slices).

Layouts (robot spheres × obstacles): 1 × 1, 10 × 1, 1 × 10, 10 × 10, 42 × 10 (420 rows) and
100 × 10 (1000 rows); the 42 and 100 spheres are spread along the seven links. Observer
records ("momentum", "extended_state") repeat the 1 × 1, 10 × 1 and 42 × 10 layouts.

`--floor` runs the lean plain floor (`floor.py`) in the same process, interleaved with each
record in blocks of cycles/10, and adds `floor_median_us`, `floor_p99_us`, `ratio_median`,
`ratio_p99` and `ratio_cpu_p99` (of CPU times) to each record, plus a record of kind
"floor". The first record (kind "run") says when and on which commit. When 100 and 1000
rows are run, a record of kind "linear_fit" per (supervisor, backend, observer) holds the least-
squares line of the median against the row count (slope [µs/constraint], R²).

    python benchmarks/cycle.py --json --floor > docs/cycle_benchmark.json
    python benchmarks/cycle.py --constraints 10,420 --supervisors augmented --backends daqp
"""

from __future__ import annotations

import argparse
import gc
import json
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import floor as floor_bench  # noqa: E402

import invqp  # noqa: E402
from invqp.sim.plants.pinocchio import PinocchioPlant  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
URDF = ROOT / "robots" / "lwr4plus" / "lwr4plus.urdf"
Q0 = np.array([0.0, -0.5236, 0.0, 1.0472, 0.0, -1.5708, 0.0])
DT = 0.002
ROUNDS = 10  # blocks per record when the floor is interleaved
pc = time.perf_counter
tc = time.thread_time

# ten robot spheres along the arm: (frame, offset [m], radius [m])
SPHERES = [
    ("lwr_link_7", (0.0, 0.0, 0.0), 0.1),
    ("lwr_link_6", (0.0, 0.0, 0.0), 0.08),
    ("lwr_link_5", (0.0, 0.02, 0.1), 0.07),
    ("lwr_link_5", (0.0, 0.0, 0.0), 0.07),
    ("lwr_link_4", (0.0, 0.03, 0.1), 0.07),
    ("lwr_link_4", (0.0, 0.0, 0.0), 0.07),
    ("lwr_link_3", (0.0, -0.03, 0.1), 0.07),
    ("lwr_link_3", (0.0, 0.0, 0.0), 0.07),
    ("lwr_link_2", (0.0, -0.03, 0.1), 0.07),
    ("lwr_link_2", (0.0, 0.0, 0.0), 0.07),
]
# sphere radius per link for the generated layouts [m]
LINK_RADII = {1: 0.07, 2: 0.07, 3: 0.07, 4: 0.07, 5: 0.065, 6: 0.08, 7: 0.05}
FLANGE_LENGTH = 0.06  # [m] link 7's extent along its z axis (its body has no child joint)

# (robot spheres, obstacles): 10 constraints both as 10 arm spheres x 1 obstacle and as the
# end effector x 10 obstacles (one frame to differentiate instead of six)
LAYOUTS = [(1, 1), (10, 1), (1, 10), (10, 10), (42, 10), (100, 10)]
OBSERVER_LAYOUTS = [(1, 1), (10, 1), (42, 10)]
# the same arm with capsule bodies (r as the spheres', cores 0.1 m long): the floor's shape
CAPSULE_LAYOUTS = [(10, 1)]
BODIES = ("sphere", "capsule")
SUPERVISORS = {"plain": 0, "augmented": 1}
BACKENDS = ("daqp", "analytic")
OBSERVERS = ("none", "momentum", "extended_state")
FIT_RANGE = (100, 1000)  # row counts of the linear fit [-]
# the paper scene's controller terms that hold the arm's free degrees of freedom
HOLD = {
    "inertial_damping": 2.0,
    "nullspace_stiffness": [50.0] * 6 + [1.0],
    "nullspace_damping": [5.0] * 4 + [0.5, 0.5, 0.01],
}


def arm_spheres(robot: invqp.RobotModel, count: int) -> list[tuple[str, tuple, float]]:
    """`count` spheres (frame, offset [m], radius [m]) spread along the seven links: each
    link's segment runs from its origin to the next joint (link 7: FLANGE_LENGTH along z),
    links get spheres in proportion to their length (at least one each), evenly spaced."""
    model = robot.model
    n = model.njoints - 1
    if count < n:
        raise ValueError(f"arm_spheres: count {count}: expected at least one per link ({n})")
    ends = [np.array(model.jointPlacements[j + 1].translation) for j in range(1, n)]
    ends.append(np.array([0.0, 0.0, FLANGE_LENGTH]))
    lengths = np.array([np.linalg.norm(e) for e in ends])
    share = 1 + (count - n) * lengths / lengths.sum()
    per = np.floor(share).astype(int)
    for k in np.argsort(per - share)[: count - per.sum()]:  # largest remainders
        per[k] += 1
    out = []
    for link, (end, k) in enumerate(zip(ends, per, strict=True), start=1):
        for s in (np.arange(k) + 0.5) / k:
            out.append((f"lwr_link_{link}", tuple(float(x) for x in s * end), LINK_RADII[link]))
    return out


def spheres_for(robot: invqp.RobotModel, count: int) -> list[tuple[str, tuple, float]]:
    """The robot spheres of a layout: the hand-placed ten for up to 10, else generated."""
    return SPHERES[:count] if count <= len(SPHERES) else arm_spheres(robot, count)


def build(
    spheres: int,
    obstacles: int,
    degree: int,
    backend: str,
    observer: str = "none",
    bodies_shape: str = "sphere",
) -> tuple[invqp.Supervisor, invqp.RobotModel]:
    """A supervisor with spheres × obstacles distance rows (robot spheres, or capsules of
    the same radii with 0.1 m cores)."""
    robot = invqp.RobotModel(URDF)
    p0, _ = robot.frame_placement(Q0, "lwr_link_7")

    def shape(r: float) -> invqp.Shape:
        return invqp.Sphere(r) if bodies_shape == "sphere" else invqp.Capsule(r, 0.1)

    bodies = [
        invqp.RobotBody(f"s{i}", frame, shape(r), offset=np.array(off))
        for i, (frame, off, r) in enumerate(spheres_for(robot, spheres))
    ]
    obs = [
        invqp.Obstacle(
            f"o{j}",
            invqp.Sphere(0.15),
            invqp.Linear(
                p0 + np.array([-0.05 * j, -0.6 - 0.08 * j, -0.16 - 0.04 * j]),
                np.array([0.0, 0.1, 0.0]),
            ),
        )
        for j in range(obstacles)
    ]
    ctrl = invqp.CartesianImpedance("lwr_link_7", 300.0, 100.0, **HOLD)  # type: ignore[arg-type]
    estimator: invqp.DisturbanceEstimator | None = None
    if observer == "momentum":
        estimator = invqp.MomentumObserver(robot, 100.0)
    elif observer == "extended_state":
        estimator = invqp.ExtendedStateObserver(robot, 60.0, DT)
    sup = invqp.Supervisor(
        robot,
        ctrl,
        [invqp.DistanceConstraint(bodies)],
        obs,
        degree=degree,
        dt=DT,
        backend=backend,
        weight="inverse_inertia",
        observer=estimator,
    )
    return sup, robot


def run(
    spheres: int,
    obstacles: int,
    degree: int,
    backend: str,
    cycles: int,
    warmup: int,
    observer: str = "none",
    floor: Callable[[], Any] | None = None,
    bodies_shape: str = "sphere",
) -> dict:
    """Closed loop for warmup + cycles steps; statistics of the timed cycles. With `floor`
    (a zero-argument floor cycle), the floor is timed in blocks between the record's."""
    sup, robot = build(spheres, obstacles, degree, backend, observer, bodies_shape)
    plant = PinocchioPlant(invqp.RobotModel(URDF), Q0, 1.0 / DT, substeps=4)
    wall = np.empty(cycles)
    times = np.empty(cycles)
    estimation = np.empty(cycles)
    cpu = np.empty(cycles)
    floor_us: list[np.ndarray] = []
    floor_cpu: list[np.ndarray] = []
    active = 0
    rows = 0
    t0 = 2.5  # start when the first obstacle is about to reach the arm
    if floor is not None:
        for _ in range(warmup):
            floor()
    bounds = np.linspace(0, cycles, ROUNDS + 1 if floor is not None else 2).astype(int)
    for k in range(warmup):
        _, q, dq = plant.measure()
        tau, rep = sup.step(t0 + k * DT, q, dq)
        plant.apply(tau, coefficients=rep.torque_coefficients)
    was = gc.isenabled()
    try:
        for a, b in zip(bounds[:-1], bounds[1:], strict=True):
            gc.collect()
            gc.disable()
            for i in range(a, b):
                _, q, dq = plant.measure()
                c = tc()
                s = pc()
                tau, rep = sup.step(t0 + (warmup + i) * DT, q, dq)
                wall[i] = pc() - s
                cpu[i] = tc() - c
                times[i] = rep.cycle_time_s
                estimation[i] = rep.estimation_time_s
                active += rep.any_active
                rows = len(rep.h)
                plant.apply(tau, coefficients=rep.torque_coefficients)
            if floor is not None:
                f_wall, f_cpu = floor_bench.time_calls_cpu(floor, int(b - a), warmup=0)
                floor_us.append(f_wall)
                floor_cpu.append(f_cpu)
    finally:
        if was:
            gc.enable()
    us = wall * 1e6
    record = {
        "kind": "cycle",
        "robot": "lwr4plus",
        "supervisor": "augmented" if degree else "plain",
        "constraints": spheres * obstacles,
        "rows": rows,
        "layout": f"{spheres} {bodies_shape}s x {obstacles} obstacles",
        "bodies": bodies_shape,
        "backend": backend,
        "observer": observer,
        "median_us": round(float(np.median(us)), 2),
        "p99_us": round(float(np.percentile(us, 99)), 2),
        # the thread's CPU time of each step: the wall time less preemption by other processes
        "cpu_median_us": round(float(np.median(cpu) * 1e6), 2),
        "cpu_p99_us": round(float(np.percentile(cpu, 99) * 1e6), 2),
        "cycle_time_median_us": round(float(np.median(times) * 1e6), 2),
        "cycle_time_p99_us": round(float(np.percentile(times, 99) * 1e6), 2),
        "cycles": cycles,
        # the observer's share of the same cycles (robust to the machine's load)
        "estimation_fraction": round(float(np.sum(estimation) / np.sum(times)), 4),
        "estimation_median_us": round(float(np.median(estimation) * 1e6), 2),
        "active_fraction": round(active / cycles, 3),
        "gc": "off while timing",
    }
    if floor_us:
        f = np.concatenate(floor_us)
        fs = floor_bench.stats(f)
        record["floor_median_us"] = fs["median_us"]
        record["floor_p99_us"] = fs["p99_us"]
        record["ratio_median"] = round(record["median_us"] / fs["median_us"], 3)
        record["ratio_p99"] = round(record["p99_us"] / fs["p99_us"], 3)
        fc = floor_bench.stats(np.concatenate(floor_cpu))
        record["floor_cpu_p99_us"] = fc["p99_us"]
        record["ratio_cpu_p99"] = round(record["cpu_p99_us"] / fc["p99_us"], 3)
        record["_floor_samples"] = f  # pooled into the floor record, dropped from the output
        record["_floor_cpu"] = np.concatenate(floor_cpu)
    return record


def linear_fits(records: Sequence[dict]) -> list[dict]:
    """Least-squares lines of median [µs] against rows, per (supervisor, backend, observer),
    over the records with FIT_RANGE[0] ≤ rows ≤ FIT_RANGE[1] (both ends present)."""
    lo, hi = FIT_RANGE
    groups: dict[tuple[str, str, str], dict[int, list[float]]] = {}
    for r in records:
        if r.get("kind", "cycle") == "cycle" and lo <= r["constraints"] <= hi:
            key = (r["supervisor"], r["backend"], r["observer"])
            groups.setdefault(key, {}).setdefault(r["constraints"], []).append(r["median_us"])
    out = []
    for (sup, backend, observer), by_n in groups.items():
        if lo not in by_n or hi not in by_n:
            continue
        n = np.array(sorted(by_n), dtype=float)
        y = np.array([np.mean(by_n[int(k)]) for k in n])
        slope, intercept = np.polyfit(n, y, 1)
        residual = y - (slope * n + intercept)
        spread = float(np.sum((y - y.mean()) ** 2))
        r2 = 1.0 - float(np.sum(residual**2)) / spread if spread > 0 else 1.0
        out.append(
            {
                "kind": "linear_fit",
                "supervisor": sup,
                "backend": backend,
                "observer": observer,
                "constraints": [int(k) for k in n],
                "median_us": [round(float(v), 2) for v in y],
                "slope_us_per_constraint": round(float(slope), 4),
                "intercept_us": round(float(intercept), 2),
                "r2": round(r2, 4),
            }
        )
    return out


def run_info(argv: Sequence[str] | None) -> dict[str, Any]:
    """A record of when, where and on which commit the benchmark ran."""
    import datetime
    import os
    import platform
    import subprocess

    try:
        commit = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=ROOT
        ).stdout.strip()
    except OSError:
        commit = ""
    return {
        "kind": "run",
        "date": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC"),
        "commit": commit or "unknown",
        "python": platform.python_version(),
        "cpus": os.cpu_count(),
        "load_average": [round(x, 2) for x in os.getloadavg()],
        "argv": list(sys.argv[1:] if argv is None else argv),
    }


def _choices(text: str, allowed: Sequence[Any], what: str, cast: Callable = str) -> list:
    """The comma-separated values of a filter, each checked against `allowed`."""
    try:
        values = [cast(v.strip()) for v in text.split(",") if v.strip()]
    except ValueError:
        raise SystemExit(f"--{what}: {text!r}: expected a comma-separated list") from None
    bad = [v for v in values if v not in allowed]
    if bad or not values:
        raise SystemExit(
            f"--{what}: {', '.join(map(str, bad)) or 'empty'}: expected some of "
            f"{', '.join(map(str, allowed))}"
        )
    return values


def plan(
    constraints: Sequence[int],
    supervisors: Sequence[str],
    backends: Sequence[str],
    observers: Sequence[str],
    bodies: Sequence[str] = BODIES,
) -> list[tuple[int, int, int, str, str, str]]:
    """The (spheres, obstacles, degree, backend, observer, bodies) configurations the
    filters keep (capsule bodies: daqp, no observer)."""
    out = []
    for backend in backends:
        for sup in supervisors:
            for observer in observers:
                layouts = [
                    (s, o, "sphere")
                    for s, o in (LAYOUTS if observer == "none" else OBSERVER_LAYOUTS)
                ]
                if observer == "none" and backend == "daqp":
                    layouts += [(s, o, "capsule") for s, o in CAPSULE_LAYOUTS]
                for s, o, shape in layouts:
                    if s * o in constraints and shape in bodies:
                        out.append((s, o, SUPERVISORS[sup], backend, observer, shape))
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0], formatter_class=argparse.RawTextHelpFormatter
    )
    sizes = sorted({s * o for s, o in LAYOUTS})
    parser.add_argument("--json", action="store_true", help="print a JSON list")
    parser.add_argument("--cycles", type=int, default=3000, help="timed cycles per record")
    parser.add_argument("--warmup", type=int, default=300)
    parser.add_argument("--floor", action="store_true", help="time the lean floor alongside")
    parser.add_argument("--constraints", default=",".join(map(str, sizes)), help="row counts")
    parser.add_argument("--supervisors", default="plain,augmented")
    parser.add_argument("--backends", default=",".join(BACKENDS))
    parser.add_argument("--observers", default=",".join(OBSERVERS))
    parser.add_argument("--bodies", default=",".join(BODIES), help="robot body shapes")
    args = parser.parse_args(argv)
    if args.cycles < ROUNDS or args.warmup < 0:
        parser.error(f"--cycles ≥ {ROUNDS} and --warmup ≥ 0 expected")
    configs = plan(
        _choices(args.constraints, sizes, "constraints", int),
        _choices(args.supervisors, list(SUPERVISORS), "supervisors"),
        _choices(args.backends, BACKENDS, "backends"),
        _choices(args.observers, OBSERVERS, "observers"),
        _choices(args.bodies, BODIES, "bodies"),
    )
    if not configs:
        parser.error("no layout matches the filters (observers run on 1, 10 and 420 rows)")
    floor = None
    floor_record: dict[str, Any] = {}
    if args.floor:
        f = floor_bench.Floor()
        floor_record = {"kind": "floor", "floor": "lean plain cycle (benchmarks/floor.py)"}
        floor_record["checks"] = f.checks()
        floor = f.step
    records = []
    for spheres, obstacles, degree, backend, observer, shape in configs:
        r = run(
            spheres, obstacles, degree, backend, args.cycles, args.warmup, observer, floor, shape
        )
        records.append(r)
        if not args.json:
            ratio = f"  ×{r['ratio_median']:.2f} floor" if "ratio_median" in r else ""
            print(
                f"{r['supervisor']:>9} {r['backend']:>9} {r['layout']:>26} "
                f"{r['observer']:>14}: median {r['median_us']:8.1f} µs  "
                f"p99 {r['p99_us']:8.1f} µs  active {r['active_fraction']:.0%}{ratio}",
                file=sys.stderr,
            )
    out: list[dict] = [run_info(argv)]
    if floor is not None:
        pooled = np.concatenate([r.pop("_floor_samples") for r in records])
        pooled_cpu = np.concatenate([r.pop("_floor_cpu") for r in records])
        floor_record.update(floor_bench.stats(pooled), cycles=int(pooled.size))
        floor_record.update({f"cpu_{k}": v for k, v in floor_bench.stats(pooled_cpu).items()})
        out.append(floor_record)
        if not args.json:
            print(
                f"floor: median {floor_record['median_us']:.1f} µs  "
                f"p99 {floor_record['p99_us']:.1f} µs",
                file=sys.stderr,
            )
    out += records
    fits = linear_fits(records)
    out += fits
    if not args.json:
        for fit in fits:
            print(
                f"linear fit {fit['supervisor']} {fit['backend']} {fit['observer']}: "
                f"{fit['slope_us_per_constraint']:.3f} µs/constraint, R² {fit['r2']:.3f}",
                file=sys.stderr,
            )
    if args.json:
        print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
