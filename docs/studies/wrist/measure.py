"""Step 2: each option over the same samples (the augmented divergences of the
neighbourhood, and the paper scene itself).

    .venv/bin/python docs/studies/wrist/measure.py --samples 8,20,30,36,38,40,55 \
        --options base active:20 state:20 arm:0.1 --out docs/studies/wrist/options.json

Options: base (the supervisor as it is), active:K / state:K (`options.SplitDecay` with
k_fast = K [1/s], watching the active rows / every state row), power:state:K
(`options.PowerGated`), arm:A (armature A [kg m²]
on every joint of model and plant). Index −1 is the paper scene.
"""

from __future__ import annotations

import argparse
import json
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

import common  # noqa: E402
import options  # noqa: E402

KEYS = (
    "max_violation_m",
    "diverged_at_s",
    "stopped_at_s",
    "stop_reason",
    "integrated_abs_force_Ns",
    "max_abs_force_N",
    "max_torque_step_Nm",
    "chattering_hz",
    "relaxed_cycles",
)


def one(arg: tuple[int, str, str]) -> dict[str, Any]:
    i, option, scene_name = arg
    base = common.PAPER if scene_name == "paper" else common.PANDA
    arm = float(option.split(":")[1]) if option.startswith("arm:") else 0.0
    if i >= 0 and scene_name == "paper":
        data = common.paper_variant(common.neighbour(i), armature=arm or None)
    else:
        data = common.scene_data(base)
        if arm:
            data.setdefault("plant", {})["armature"] = arm
    cls = None
    if option.startswith("power:"):
        _, watch, k = option.split(":")
        cls = options.power_gated(float(k), watch)
    elif option.startswith(("active:", "state:")):
        watch, k = option.split(":")
        cls = options.split_decay(float(k), watch)
    scene = common.load(data, base)
    if arm:
        common.set_model_armature(scene, arm)
    m = common.run(scene, "augmented", cls)
    return {"index": i, "scene": scene_name, "option": option, **{k: m.get(k) for k in KEYS}}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--samples", default="8,20,30,36,38,40,55")
    ap.add_argument("--scene", default="paper", choices=("paper", "panda"))
    ap.add_argument("--options", nargs="+", default=["base", "active:20", "state:20"])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", required=True)
    a = ap.parse_args()
    idx = [int(x) for x in a.samples.split(",")]
    jobs = [(i, o, a.scene) for o in a.options for i in idx]
    with ProcessPoolExecutor(a.workers) as pool:
        rows = list(pool.map(one, jobs))
    Path(a.out).write_text(json.dumps(rows, indent=1))
    for o in a.options:
        rs = [r for r in rows if r["option"] == o]
        bad = [r["index"] for r in rs if r["diverged_at_s"] is not None or r["stopped_at_s"]]
        print(
            o,
            "runaways",
            bad,
            "worst violation [mm]",
            round(1e3 * max(r["max_violation_m"] for r in rs), 4),
            "max torque step [Nm]",
            round(max(r["max_torque_step_Nm"] for r in rs), 3),
            {r["index"]: round(r["integrated_abs_force_Ns"], 3) for r in rs if r["index"] < 0},
        )


if __name__ == "__main__":
    main()
