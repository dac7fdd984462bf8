"""Supervisor cycle time on the LWR4+ with 1, 10 and 100 sphere-distance constraints.

Each configuration runs a closed loop (`invqp.sim.pinocchio_plant.PinocchioPlant`, 500 Hz,
obstacles sweeping past the arm so constraints switch on and off) and times only
`Supervisor.step`. `--json` prints a JSON list of records
{"robot", "supervisor", "constraints", "backend", "observer", "median_us", "p99_us", ...};
the observer records ("momentum", "extended_state") repeat the 1- and 10-constraint
layouts with disturbance estimation on (the realistic scene's setting).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

import invqp
from invqp.sim.pinocchio_plant import PinocchioPlant

ROOT = Path(__file__).resolve().parents[1]
URDF = ROOT / "robots" / "lwr4plus" / "lwr4plus.urdf"
Q0 = np.array([0.0, -0.5236, 0.0, 1.0472, 0.0, -1.5708, 0.0])
DT = 0.002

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

# (robot spheres, obstacles): 10 constraints both as 10 arm spheres x 1 obstacle and as the
# end effector x 10 obstacles (one frame to differentiate instead of six)
LAYOUTS = [(1, 1), (10, 1), (1, 10), (10, 10)]
OBSERVERS = ("momentum", "extended_state")
# the paper scene's controller terms that hold the arm's free degrees of freedom
HOLD = {
    "inertial_damping": 2.0,
    "nullspace_stiffness": [50.0] * 6 + [1.0],
    "nullspace_damping": [5.0] * 4 + [0.5, 0.5, 0.01],
}


def build(
    spheres: int, obstacles: int, degree: int, backend: str, observer: str = "none"
) -> tuple[invqp.Supervisor, invqp.RobotModel]:
    """A supervisor with spheres × obstacles sphere-distance rows."""
    robot = invqp.RobotModel(URDF)
    p0, _ = robot.frame_placement(Q0, "lwr_link_7")
    bodies = [
        invqp.RobotBody(f"s{i}", frame, invqp.Sphere(r), offset=np.array(off))
        for i, (frame, off, r) in enumerate(SPHERES[:spheres])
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
) -> dict:
    """Closed loop for warmup + cycles steps; statistics of the timed cycles."""
    sup, robot = build(spheres, obstacles, degree, backend, observer)
    plant = PinocchioPlant(invqp.RobotModel(URDF), Q0, 1.0 / DT, substeps=4)
    times = np.empty(cycles)
    estimation = np.empty(cycles)
    active = 0
    t0 = 2.5  # start when the first obstacle is about to reach the arm
    for k in range(warmup + cycles):
        _, q, dq = plant.measure()
        tau, rep = sup.step(t0 + k * DT, q, dq)
        if k >= warmup:
            times[k - warmup] = rep.cycle_time_s
            estimation[k - warmup] = rep.estimation_time_s
            active += rep.any_active
        plant.apply(tau, coefficients=rep.torque_coefficients)
    us = times * 1e6
    return {
        "robot": "lwr4plus",
        "supervisor": "augmented" if degree else "plain",
        "constraints": spheres * obstacles,
        "layout": f"{spheres} spheres x {obstacles} obstacles",
        "backend": backend,
        "observer": observer,
        "median_us": round(float(np.median(us)), 2),
        "p99_us": round(float(np.percentile(us, 99)), 2),
        "cycles": cycles,
        # the observer's share of the same cycles (robust to the machine's load)
        "estimation_fraction": round(float(np.sum(estimation) / np.sum(times)), 4),
        "estimation_median_us": round(float(np.median(estimation) * 1e6), 2),
        "active_fraction": round(active / cycles, 3),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--json", action="store_true", help="print a JSON list")
    parser.add_argument("--cycles", type=int, default=3000)
    parser.add_argument("--warmup", type=int, default=300)
    parser.add_argument("--backends", default="daqp,analytic")
    args = parser.parse_args(argv)
    records = []
    for backend in args.backends.split(","):
        for degree in (0, 1):
            layouts = [(*lay, "none") for lay in LAYOUTS]
            if backend == "daqp":
                layouts += [(s, o, obs) for obs in OBSERVERS for s, o in ((1, 1), (10, 1))]
            for spheres, obstacles, observer in layouts:
                records.append(
                    run(spheres, obstacles, degree, backend, args.cycles, args.warmup, observer)
                )
                if not args.json:
                    r = records[-1]
                    print(
                        f"{r['supervisor']:>9} {r['backend']:>9} {r['layout']:>24} "
                        f"{r['observer']:>14}: "
                        f"median {r['median_us']:7.1f} µs  p99 {r['p99_us']:7.1f} µs  "
                        f"active {r['active_fraction']:.0%}",
                        file=sys.stderr,
                    )
    if args.json:
        print(json.dumps(records, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
