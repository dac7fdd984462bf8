"""What a sweep reports: each sample's outcome, the worst cases and the summary of the
metrics, sweep.json written and read back, and the metrics a rerun must reproduce."""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from invqp.exceptions import InvalidInput

#: metrics measured with a wall clock: they differ between any two runs
WALL_CLOCK = frozenset({"cycle_time_us_median", "cycle_time_us_p99"})
#: metrics whose largest value is the worst case, reported in sweep.json's "worst"
WORST = (
    "max_violation_m",
    "max_abs_force_N",
    "integrated_abs_force_Ns",
    "integrated_force_norm_Ns",
    "chattering_hz",
    "max_torque_step_Nm",
    "settle_time_s",
    "qp_fallbacks",
    "relaxed_cycles",
)
#: what became of a sample (`outcome`), counted in sweep.json's "counts"
OUTCOMES = ("completed", "diverged", "stopped", "error")


def json_ready(value: Any) -> Any:
    """JSON-ready copy (numpy scalars to Python)."""
    if isinstance(value, dict):
        return {k: json_ready(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_ready(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value


def outcome(record: Mapping[str, Any]) -> str:
    """What became of a sample: "error" (no metrics), "diverged" (diverged_at_s set, even
    if it stopped first), "stopped" (a fail-safe stop, stopped_at_s set) or "completed"."""
    metrics = record.get("metrics")
    if not metrics:
        return "error"
    if metrics.get("diverged_at_s") is not None:
        return "diverged"
    if metrics.get("stopped_at_s") is not None:
        return "stopped"
    return "completed"


def failed_samples(samples: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """The diverged and stopped samples, each {"index", "outcome", "at_s" (the time of the
    divergence or of the stop [s]), "stop_reason", "max_violation_m" (until then: a
    diverged run's is truncated, no bound on the run)}, in index order."""
    out = []
    for r in samples:
        kind = outcome(r)
        if kind not in ("diverged", "stopped"):
            continue
        m = r["metrics"]
        out.append(
            {
                "index": int(r["index"]),
                "outcome": kind,
                "at_s": m.get("diverged_at_s" if kind == "diverged" else "stopped_at_s"),
                "stop_reason": m.get("stop_reason"),
                "max_violation_m": m.get("max_violation_m"),
            }
        )
    return out


def worst_cases(samples: Sequence[Mapping[str, Any]]) -> dict[str, dict[str, Any]]:
    """{metric: {"index", "value"}}: the completed sample (`outcome`) with the largest value
    of each `WORST` metric (samples without the metric, or with null, are left out). A
    diverged or stopped sample is not among them: its figures cover a truncated or braked
    run, and a truncated violation is no bound (they are in "failed_samples")."""
    out: dict[str, dict[str, Any]] = {}
    completed = [r for r in samples if outcome(r) == "completed"]
    for key in WORST:
        best: tuple[float, int] | None = None
        for r in completed:
            v = (r.get("metrics") or {}).get(key)
            if v is None or not math.isfinite(float(v)):
                continue
            if best is None or float(v) > best[0]:
                best = (float(v), int(r["index"]))
        if best is not None:
            out[key] = {"index": best[1], "value": best[0]}
    return out


def summary(samples: Sequence[Mapping[str, Any]]) -> dict[str, dict[str, float]]:
    """{metric: {"min", "median", "p95", "max", "mean", "count"}} over the completed samples
    (`outcome`; the others are counted in sweep.json's "counts")."""
    out: dict[str, dict[str, float]] = {}
    completed = [r for r in samples if outcome(r) == "completed"]
    for key in WORST:
        values = [
            float(v)
            for r in completed
            if (v := (r.get("metrics") or {}).get(key)) is not None and math.isfinite(float(v))
        ]
        if values:
            a = np.asarray(values)
            out[key] = {
                "min": float(a.min()),
                "median": float(np.median(a)),
                "p95": float(np.percentile(a, 95)),
                "max": float(a.max()),
                "mean": float(a.mean()),
                "count": len(values),
            }
    return out


def comparable(metrics: Mapping[str, Any]) -> dict[str, Any]:
    """The metrics without the wall-clock figures (equal between engines and reruns)."""
    return {k: v for k, v in metrics.items() if k not in WALL_CLOCK}


def write(report: Mapping[str, Any], out: str | Path, figure: bool = True) -> Path:
    """Write DIR/sweep.json (and the summary figure DIR/sweep.png); the json's path."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "sweep.json"
    path.write_text(json.dumps(report, indent=2) + "\n")
    if figure:
        from invqp.sim.plots import plot_sweep  # here: matplotlib only when a figure is drawn

        plot_sweep(report, out / "sweep.png")
    return path


# -- rerun ----------------------------------------------------------------------------------


def load_report(path: str | Path) -> dict[str, Any]:
    """A sweep.json (InvalidInput if it is not one)."""
    p = Path(path)
    try:
        report = json.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError as exc:
        raise InvalidInput("--rerun", str(p), "an existing sweep.json") from exc
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InvalidInput("--rerun", str(p), f"a readable sweep.json ({exc})") from exc
    if not isinstance(report, dict) or not isinstance(report.get("samples"), list):
        raise InvalidInput("--rerun", str(p), "a sweep.json written by `invqp sweep`")
    return report


def differences(recorded: Mapping[str, Any], rerun: Mapping[str, Any]) -> dict[str, Any]:
    """{metric: (recorded, rerun)} of the comparable metrics that differ."""
    a, b = comparable(recorded), comparable(json_ready(dict(rerun)))
    return {k: (a.get(k), b.get(k)) for k in sorted(set(a) | set(b)) if a.get(k) != b.get(k)}


__all__ = [
    "OUTCOMES",
    "WALL_CLOCK",
    "WORST",
    "comparable",
    "differences",
    "failed_samples",
    "json_ready",
    "load_report",
    "outcome",
    "summary",
    "worst_cases",
    "write",
]
