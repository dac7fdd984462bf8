"""Where the cycle's time goes: the augmented (or plain) supervisor of `cycle.py` with its
parts timed separately, as JSON.

The parts are timed by wrapping them (`time.perf_counter` around each call, the garbage
collector off), in the same closed loop as `cycle.py`: the dynamics pass (ABA derivatives,
crba), the nominal controller (gravity and its derivative, Coriolis matrix and the compiled
impedance kernel), the constraint terms (joint jet, compiled frame jets, compiled distance
kernel), the invariance kernel, the implicit nominal step, the QP, and the whole `step`.
"Rest of step" is the difference: the Python between those calls (argument checks,
obstacle states, array bookkeeping, the StepReport). The wrappers add about 0.2 µs each.

    python benchmarks/breakdown.py                      # augmented, 10 spheres x 1 obstacle
    python benchmarks/breakdown.py --degree 0 --spheres 1 --obstacles 10
"""

from __future__ import annotations

import argparse
import functools
import gc
import json
import sys
import time
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import cycle  # noqa: E402

from invqp.controllers.cartesian_impedance import CartesianImpedance  # noqa: E402
from invqp.invariance.cycle_policy import InvariancePolicy  # noqa: E402
from invqp.qp.problem import CorrectiveQP  # noqa: E402
from invqp.robot.model import RobotModel  # noqa: E402
from invqp.sim.plants.pinocchio import PinocchioPlant  # noqa: E402
from invqp.supervisor import augmentation, rows  # noqa: E402

#: (owner, attribute, label) of the parts timed
PARTS = [
    (RobotModel, "dynamics", "dynamics pass (ABA derivatives, crba)"),
    (CartesianImpedance, "torques", "nominal controller (28) and its rate"),
    (rows, "joint_jet", "joint jet"),
    (rows, "frame_jets", "frame jets (compiled kinematics)"),
    (InvariancePolicy, "evaluate", "Φ, lookahead and policy over all rows"),
    (augmentation, "implicit_nominal_step", "implicit nominal step (compiled)"),
    (CorrectiveQP, "solve", "QP (fast path or daqp)"),
]


def _wrap(owner: Any, name: str, label: str, sink: dict[str, list[float]]) -> Callable[[], None]:
    """Time every call of owner.name into sink[label]; returns the undo."""
    f: Callable[..., Any] = getattr(owner, name)

    @functools.wraps(f)
    def timed(*args: Any, **kwargs: Any) -> Any:
        t0 = time.perf_counter()
        out = f(*args, **kwargs)
        sink[label].append(time.perf_counter() - t0)
        return out

    setattr(owner, name, timed)
    return lambda: setattr(owner, name, f)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--degree", type=int, default=1)
    parser.add_argument("--spheres", type=int, default=10)
    parser.add_argument("--obstacles", type=int, default=1)
    parser.add_argument("--cycles", type=int, default=3000)
    parser.add_argument("--warmup", type=int, default=300)
    args = parser.parse_args(argv)
    sink: dict[str, list[float]] = defaultdict(list)
    from invqp.constraints.distance import DistanceConstraint

    parts = [*PARTS, (DistanceConstraint, "terms", "distance rows (compiled)")]
    undo = [_wrap(owner, name, label, sink) for owner, name, label in parts]
    try:
        return _measure(args, sink)
    finally:
        for restore in reversed(undo):
            restore()


def _measure(args: argparse.Namespace, sink: dict[str, list[float]]) -> int:
    """The closed loop with the parts wrapped; prints the JSON."""
    sup, _robot = cycle.build(args.spheres, args.obstacles, args.degree, "daqp")
    plant = PinocchioPlant(RobotModel(cycle.URDF), cycle.Q0, 1.0 / cycle.DT, substeps=4)
    steps = []
    gc.disable()
    try:
        for k in range(args.warmup + args.cycles):
            if k == args.warmup:
                sink.clear()
            _, q, dq = plant.measure()
            t0 = time.perf_counter()
            tau, rep = sup.step(2.5 + k * cycle.DT, q, dq)
            if k >= args.warmup:
                steps.append(time.perf_counter() - t0)
            plant.apply(tau, coefficients=rep.torque_coefficients)
    finally:
        gc.enable()
    n = len(steps)
    total = float(np.sum(steps)) / n * 1e6
    parts = []
    for label, times in sink.items():
        per_cycle = float(np.sum(times)) / n * 1e6
        parts.append(
            {
                "part": label,
                "calls_per_cycle": round(len(times) / n, 2),
                "mean_us_per_cycle": round(per_cycle, 2),
                "share": round(per_cycle / total, 3),
            }
        )
    rest = total - sum(p["mean_us_per_cycle"] for p in parts)
    parts.append(
        {
            "part": "rest of step (Python between the calls)",
            "calls_per_cycle": 1.0,
            "mean_us_per_cycle": round(rest, 2),
            "share": round(rest / total, 3),
        }
    )
    print(
        json.dumps(
            {
                "supervisor": "augmented" if args.degree else "plain",
                "layout": f"{args.spheres} spheres x {args.obstacles} obstacles",
                "step_mean_us": round(total, 2),
                "step_median_us": round(float(np.median(steps)) * 1e6, 2),
                "parts": parts,
            },
            indent=1,
        )
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
