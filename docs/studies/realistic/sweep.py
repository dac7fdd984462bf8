"""The realistic neighbourhood, plain and augmented: counts above 1 mm, worst, divergences.

    .venv/bin/python docs/studies/realistic/sweep.py --samples 60 --seed 14 --workers 2 \
        --out docs/studies/realistic/before_s14.json [--set KEY=VALUE ...]

--set overrides a [supervisor] key for every sample (value parsed as TOML), e.g.
--set observer_gain=40.
"""

from __future__ import annotations

import argparse
import json
import sys
import tomllib
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

import common  # noqa: E402

KINDS = ("plain", "augmented")


def one(
    job: tuple[int, int, dict[str, Any], tuple[str, ...], float | None, float | None],
) -> dict[str, Any]:
    i, seed, sup, kinds, duration, friction_margin = job
    params = common.neighbour(i, seed)
    if friction_margin is not None:  # a margin of K × each joint's friction [Nm]
        joints = sup.pop("margin_joints", 7)
        margin = [
            friction_margin * f if j < joints else 0.0
            for j, f in enumerate(params["joint_friction"])
        ]
        sup = {**sup, "disturbance_margin": margin}
    scene = common.load(common.variant(params, sup))
    out: dict[str, Any] = {"index": i, "params": params, "runs": {}}
    for kind in kinds:
        try:
            if kind.endswith("_before"):  # without the scene layer's friction floor
                with common.without_friction_floor():
                    scene = common.load(common.variant(params, sup))
                    out["runs"][kind] = common.run(scene, kind.removesuffix("_before"), duration)
                continue
            scene = common.load(common.variant(params, sup))
            out["runs"][kind] = common.run(scene, kind, duration)
        except Exception as exc:  # noqa: BLE001 - a study records what failed
            out["runs"][kind] = {"error": f"{type(exc).__name__}: {exc}"}
    return out


def summary(samples: list[dict[str, Any]], kinds: tuple[str, ...]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for kind in kinds:
        runs = [(s["index"], s["runs"][kind]) for s in samples]
        viol = [(i, r.get("max_violation_m") or 0.0) for i, r in runs]
        worst = max(viol, key=lambda x: x[1])
        out[kind] = {
            "above_1mm": sum(v > 1e-3 for _, v in viol),
            "above_2mm": sum(v > 2e-3 for _, v in viol),
            "worst_mm": round(worst[1] * 1e3, 3),
            "worst_index": worst[0],
            "diverged": [i for i, r in runs if r.get("diverged_at_s") is not None],
            "stopped": [i for i, r in runs if r.get("stopped_at_s") is not None],
            "errors": [i for i, r in runs if "error" in r],
        }
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--samples", type=int, default=60)
    ap.add_argument("--first", type=int, default=0)
    ap.add_argument("--seed", type=int, default=common.SEED)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--duration", type=float, default=None)
    ap.add_argument("--kinds", default="plain,augmented")
    ap.add_argument("--indices", default=None, help="comma-separated sample indices")
    ap.add_argument("--set", action="append", default=[], help="[supervisor] KEY=VALUE")
    ap.add_argument("--friction-margin", type=float, default=None, help="margin K × friction")
    ap.add_argument("--out", required=True)
    a = ap.parse_args()
    sup = {}
    for item in a.set:
        key, value = item.split("=", 1)
        sup[key] = tomllib.loads(f"v = {value}")["v"]
    kinds = tuple(a.kinds.split(","))
    idx = (
        [int(x) for x in a.indices.split(",")]
        if a.indices
        else list(range(a.first, a.first + a.samples))
    )
    jobs = [(i, a.seed, sup, kinds, a.duration, a.friction_margin) for i in idx]
    with ProcessPoolExecutor(a.workers) as pool:
        samples = list(pool.map(one, jobs))
    summ = summary(samples, kinds)
    doc = {"seed": a.seed, "supervisor": sup, "summary": summ, "samples": samples}
    Path(a.out).write_text(json.dumps(doc, indent=1))
    print(json.dumps(summ))


if __name__ == "__main__":
    main()
