"""Per-cycle trace of one neighbour run (augmented): q̇, τ_c − τ_no, u − u_no, activity,
Φ, solver, and the implicit step's input and output.

    .venv/bin/python docs/studies/wrist/cycle_trace.py 38 [--duration 2.0]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import common  # noqa: E402

from invqp.supervisor.supervisor import Supervisor  # noqa: E402


class Traced(Supervisor):
    """Supervisor that records its implicit step's input and output."""

    implicit_log: list[tuple[np.ndarray, np.ndarray]] = []

    def _implicit_step(self, gain: Any, Minv: Any, u_no: Any) -> Any:
        x = super()._implicit_step(gain, Minv, u_no)
        Traced.implicit_log.append((np.array(u_no), np.array(x)))
        return x


def trace(index: int, duration: float | None = None, cls: type[Supervisor] = Traced) -> dict:
    params = common.neighbour(index)
    scene = common.load(common.paper_variant(params))
    log = common.CycleLog()
    Traced.implicit_log = []
    metrics = common.run(scene, "augmented", cls, duration=duration, on_cycle=log)
    out: dict[str, Any] = log.arrays()
    if Traced.implicit_log:
        out["implicit_in"] = np.array([a for a, _ in Traced.implicit_log])
        out["implicit_out"] = np.array([b for _, b in Traced.implicit_log])
    out["diverged_at_s"] = np.array(
        np.nan if metrics["diverged_at_s"] is None else metrics["diverged_at_s"]
    )
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("index", type=int)
    ap.add_argument("--duration", type=float, default=None)
    ap.add_argument("--out", default=None)
    a = ap.parse_args()
    out = trace(a.index, a.duration)
    path = a.out or str(common.HERE / f"trace_{a.index}.npz")
    np.savez(path, **{k: v for k, v in out.items() if v.dtype != object})
    t = out["t"]
    dq = out["dq"]
    print("diverged at", out["diverged_at_s"], "cycles", len(t))
    first = np.argmax(np.abs(dq).max(axis=1) > 3.0) if (np.abs(dq) > 3.0).any() else None
    if first is not None:
        print("first |q̇| > 3 rad/s at", t[first], "joint (0-based)", np.argmax(np.abs(dq[first])))
    print("saved", path)


if __name__ == "__main__":
    main()
