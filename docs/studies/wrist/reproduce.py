"""Step 1: the neighbourhood of the paper scene (issue 14), none / plain / augmented.

    .venv/bin/python docs/studies/wrist/reproduce.py --samples 60 --workers 2

Writes docs/studies/wrist/neighbourhood.json: per sample the drawn values and the metrics
of each run (max violation, divergence time, ...).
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

KEYS = (
    "max_violation_m",
    "diverged_at_s",
    "max_torque_step_Nm",
    "integrated_abs_force_Ns",
    "max_abs_force_N",
    "relaxed_cycles",
    "qp_fallbacks",
)


def one(i: int) -> dict[str, Any]:
    params = common.neighbour(i)
    scene = common.load(common.paper_variant(params))
    out: dict[str, Any] = {"index": i, "params": params, "runs": {}}
    for kind in ("none", "plain", "augmented"):
        m = common.run(scene, kind)
        out["runs"][kind] = {k: m.get(k) for k in KEYS}
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--samples", type=int, default=60)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default=str(common.HERE / "neighbourhood.json"))
    a = ap.parse_args()
    with ProcessPoolExecutor(a.workers) as pool:
        samples = list(pool.map(one, range(a.samples)))
    hit = [s for s in samples if (s["runs"]["none"]["max_violation_m"] or 0) > 0]
    div = [s["index"] for s in hit if s["runs"]["augmented"]["diverged_at_s"] is not None]
    div_p = [s["index"] for s in hit if s["runs"]["plain"]["diverged_at_s"] is not None]
    summary = {
        "seed": common.SEED,
        "samples": a.samples,
        "hitting": len(hit),
        "augmented_diverged": div,
        "plain_diverged": div_p,
    }
    Path(a.out).write_text(json.dumps({"summary": summary, "samples": samples}, indent=1))
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
