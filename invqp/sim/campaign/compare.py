"""Plain against augmented invariance control on identical conditions (paper, Section 4)."""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from invqp.scene.build import PLANT_DEFAULTS, Scene
from invqp.sim.result import Result
from invqp.sim.runner import OnCycle, simulate

# Section 4.2 of the paper (real KUKA LWR4+): augmented vs non-augmented.
PAPER: dict[str, Any] = {
    "integrated_abs_force": 0.897,  # reduction of the integrated absolute actuation
    "max_abs_force": 0.926,  # reduction of the maximum force (−40.1 N)
    "max_abs_force_N": {"plain": 43.3, "augmented": 3.2},  # 40.1 N / 0.926 and the rest
    "chattering": 0.70,  # reduction of the chattering frequency
    "chattering_hz": {"plain": 13.20, "augmented": 3.95},
    "activation_lead_s": 0.2,  # augmented activates about 0.2 s earlier
    "max_violation": "sub-millimetre, both",
}


def _reduction(plain: float | None, augmented: float | None) -> float | None:
    """1 − augmented/plain (None when undefined)."""
    if plain is None or augmented is None or plain == 0:
        return None
    return 1.0 - augmented / plain


def reductions(plain: dict[str, Any], augmented: dict[str, Any]) -> dict[str, Any]:
    """Augmented against plain, as fractions (1 − augmented/plain)."""
    lead = None
    if plain["first_activation_s"] is not None and augmented["first_activation_s"] is not None:
        lead = plain["first_activation_s"] - augmented["first_activation_s"]
    step_ratio = None
    if augmented["max_torque_step_Nm"]:
        step_ratio = plain["max_torque_step_Nm"] / augmented["max_torque_step_Nm"]
    return {
        "integrated_abs_force": _reduction(
            plain["integrated_abs_force_Ns"], augmented["integrated_abs_force_Ns"]
        ),
        "integrated_force_norm": _reduction(
            plain["integrated_force_norm_Ns"], augmented["integrated_force_norm_Ns"]
        ),
        "max_abs_force": _reduction(plain["max_abs_force_N"], augmented["max_abs_force_N"]),
        "chattering": _reduction(plain["chattering_hz"], augmented["chattering_hz"]),
        "max_torque_step": _reduction(plain["max_torque_step_Nm"], augmented["max_torque_step_Nm"]),
        "max_torque_step_ratio": step_ratio,
        "activation_lead_s": lead,
    }


def compare(
    scene: Scene,
    out: str | Path | None = None,
    backend: str | None = None,
    progress: bool = True,
    plant_overrides: dict[str, Any] | None = None,
    duration: float | None = None,
    on_cycle: Mapping[str, OnCycle] | None = None,
) -> dict[str, Any]:
    """Run plain and augmented on `scene`; write compare.json and figures into `out`.

    `duration` [s] replaces the scene's; `on_cycle` maps "plain" / "augmented" to the
    callback of that run (see `invqp.simulate`).
    """
    callbacks = on_cycle or {}
    runs: dict[str, Result] = {
        kind: simulate(
            scene,
            kind,
            backend,
            progress,
            plant_overrides,
            duration=duration,
            on_cycle=callbacks.get(kind),
        )
        for kind in ("plain", "augmented")
    }
    report = {
        "scene": scene.name,
        "runs": {k: r.metrics for k, r in runs.items()},
        "reduction": reductions(runs["plain"].metrics, runs["augmented"].metrics),
        "paper": PAPER,
        "departures": departures(scene, plant_overrides),
    }
    if out is not None:
        from invqp.sim.plots import plot_comparison, plot_run

        out = Path(out)
        for kind, r in runs.items():
            r.save(out / kind)
            plot_run(r, out / kind)
        (out / "compare.json").write_text(json.dumps(report, indent=2) + "\n")
        plot_comparison(runs, out)
    return report


def departures(scene: Scene, plant_overrides: dict[str, Any] | None = None) -> dict[str, Any]:
    """What departs from the paper's method and set-up, per supervisor and for both."""
    plant = {**scene.plant, **(plant_overrides or {})}
    common = []
    c = scene.controller
    extras = {  # keys of the cartesian controller (absent from other types)
        key: getattr(c, key, None)
        for key in ("joint_damping", "inertial_damping", "nullspace_stiffness", "nullspace_damping")
    }
    for key, value in extras.items():
        if value not in (None, 0, 0.0) and (not isinstance(value, list) or any(value)):
            common.append(f"controller.{key} = {value} (beyond (28))")
    s = scene.supervisor
    if s.gamma != -1.0:
        common.append(f"gamma = {s.gamma} (Table 1: -1.0)")
    real = {k: v for k, v in plant.items() if v != PLANT_DEFAULTS.get(k) and k != "seed"}
    if real:
        common.append(f"plant: {real}")
    out: dict[str, Any] = {"both": common}
    for kind in ("plain", "augmented"):
        sup = scene.build_supervisor(kind, plant=plant)
        assert sup is not None
        out[kind] = sup.departures()
    if s.gains != [1.0]:
        out["augmented"].append(f"gains = {s.gains} (Table 1: k0 = 1.0)")
    return out


def departures_text(report: dict[str, Any]) -> str:
    """The departures of a compare report, one line each."""
    dep = report.get("departures") or {}
    lines = ["departures from the paper that are on:"]
    for who in ("both", "plain", "augmented"):
        lines += [f"  [{who}] {item}" for item in dep.get(who, [])]
    return "\n".join(lines)


def _fmt(x: Any, spec: str = ".3g") -> str:
    if x is None:
        return "—"
    if isinstance(x, float):
        return format(x, spec)
    return str(x)


def table(report: dict[str, Any]) -> str:
    """The comparison as a text table, with the paper's figures beside ours."""
    p, a, red = report["runs"]["plain"], report["runs"]["augmented"], report["reduction"]
    paper = report["paper"]
    pct = lambda x: "—" if x is None else f"{100 * x:+.1f} %"  # noqa: E731
    rows = [
        (
            "max violation [mm]",
            _fmt(1e3 * p["max_violation_m"] if p["max_violation_m"] is not None else None),
            _fmt(1e3 * a["max_violation_m"] if a["max_violation_m"] is not None else None),
            "",
            "< 1 (both)",
        ),
        (
            "∫|F_z| dt [Ns]",
            _fmt(p["integrated_abs_force_Ns"]),
            _fmt(a["integrated_abs_force_Ns"]),
            pct(-red["integrated_abs_force"] if red["integrated_abs_force"] is not None else None),
            "-89.7 %",
        ),
        (
            "max |F_z| [N]",
            _fmt(p["max_abs_force_N"]),
            _fmt(a["max_abs_force_N"]),
            pct(-red["max_abs_force"] if red["max_abs_force"] is not None else None),
            "43.3 → 3.2 (-92.6 %)",
        ),
        (
            "chattering [Hz]",
            _fmt(p["chattering_hz"]),
            _fmt(a["chattering_hz"]),
            pct(-red["chattering"] if red["chattering"] is not None else None),
            "13.20 → 3.95 (-70 %)",
        ),
        (
            "first activation [s]",
            _fmt(p["first_activation_s"]),
            _fmt(a["first_activation_s"]),
            _fmt(red["activation_lead_s"], ".3f") + " s earlier",
            "≈ 0.2 s earlier",
        ),
        (
            "max torque step [Nm]",
            _fmt(p["max_torque_step_Nm"]),
            _fmt(a["max_torque_step_Nm"]),
            _fmt(red["max_torque_step_ratio"], ".3g") + "× smaller",
            "(not reported)",
        ),
        (
            "settle time [s]",
            _fmt(p["settle_time_s"]),
            _fmt(a["settle_time_s"]),
            "",
            "augmented slower",
        ),
        (
            "cycle median/p99 [µs]",
            f"{_fmt(p['cycle_time_us_median'], '.0f')}/{_fmt(p['cycle_time_us_p99'], '.0f')}",
            f"{_fmt(a['cycle_time_us_median'], '.0f')}/{_fmt(a['cycle_time_us_p99'], '.0f')}",
            "",
            "",
        ),
    ]
    del paper
    if p.get("stopped_at_s") is not None or a.get("stopped_at_s") is not None:
        rows.insert(
            0,
            (
                "STOPPED at [s]",
                _fmt(p.get("stopped_at_s")),
                _fmt(a.get("stopped_at_s")),
                "fail-safe stop: braked, then held",
                "",
            ),
        )
    if p.get("diverged_at_s") is not None or a.get("diverged_at_s") is not None:
        rows.insert(
            0,
            (
                "DIVERGED at [s]",
                _fmt(p.get("diverged_at_s")),
                _fmt(a.get("diverged_at_s")),
                "metrics cover the run until then",
                "",
            ),
        )
    head = ("metric", "plain", "augmented", "change", "paper (real LWR4+)")
    widths = [max(len(str(r[i])) for r in [head, *rows]) for i in range(5)]
    lines = [" | ".join(str(c).ljust(w) for c, w in zip(head, widths, strict=True))]
    lines.append("-+-".join("-" * w for w in widths))
    lines += [" | ".join(str(c).ljust(w) for c, w in zip(r, widths, strict=True)) for r in rows]
    return "\n".join(lines)
