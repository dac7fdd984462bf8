"""Peak joint speed and peak Cartesian spring force per run: how close each supervisor
comes to the stretched pose (the runaway region) on the same samples.

    .venv/bin/python docs/studies/wrist/peaks.py --out docs/studies/wrist/peaks.json
"""

from __future__ import annotations

import argparse
import json
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import common  # noqa: E402
import options  # noqa: E402

VARIANTS = {
    "plain": ("plain", None),
    "base": ("augmented", None),
    "state:20": ("augmented", "state"),
    "active:20": ("augmented", "active"),
}


def one(arg: tuple[int, str]) -> dict[str, Any]:
    i, name = arg
    kind, watch = VARIANTS[name]
    cls = None if watch is None else options.split_decay(20.0, watch)
    params = common.neighbour(i)
    scene = common.load(common.paper_variant(params))
    robot = scene.build_robot()
    fid = robot.frame_id("lwr_link_7")
    target = np.array(params["target"])
    peak = {"dq": np.zeros(7), "force": 0.0, "sigma": np.inf}

    def cb(k: int, t: float, plant: Any, rep: Any) -> None:
        if getattr(rep, "status", "ok") in ("failed", "stopping"):
            return
        peak["dq"] = np.maximum(peak["dq"], np.abs(rep.dq))
        p = robot.frame_placement(rep.q, fid)[0]
        peak["force"] = max(peak["force"], 300.0 * float(np.linalg.norm(target - p)))
        J = robot.frame_jacobian(rep.q, fid)[:3]
        peak["sigma"] = min(peak["sigma"], float(np.linalg.svd(J, compute_uv=False)[-1]))

    m = common.run(scene, kind, cls, on_cycle=cb)
    return {
        "index": i,
        "variant": name,
        "stopped_at_s": m.get("stopped_at_s"),
        "max_abs_dq": np.round(peak["dq"], 3).tolist(),
        "max_spring_force_N": peak["force"],
        "min_sigma_Jp_m": peak["sigma"],
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--samples", default="8,20,30,36,38,40,55")
    ap.add_argument("--variants", nargs="+", default=list(VARIANTS))
    ap.add_argument("--out", required=True)
    a = ap.parse_args()
    jobs = [(int(i), v) for i in a.samples.split(",") for v in a.variants]
    with ProcessPoolExecutor(2) as pool:
        rows = list(pool.map(one, jobs))
    Path(a.out).write_text(json.dumps(rows, indent=1))
    for r in rows:
        print(
            r["index"],
            r["variant"],
            "stop",
            r["stopped_at_s"],
            "max|q̇6|",
            r["max_abs_dq"][5],
            "max F",
            round(r["max_spring_force_N"], 1),
            "min σ",
            round(r["min_sigma_Jp_m"], 3),
        )


if __name__ == "__main__":
    main()
