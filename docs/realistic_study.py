"""Realistic-plant study (docs/reproduction.md §4): plant switch × supervisor × estimation.

Runs scenes/paper_lwr4.toml with each plant switch alone, the realistic combination of
scenes/paper_lwr4_real.toml, and harsher plants, for both supervisors under three
supervisor settings:

* ``paper``: Table 1's supervisor as in paper_lwr4.toml (no estimation, the measured
  state taken as the current one);
* ``observer``: the same plus disturbance estimation and sensing compensation — a
  `MomentumObserver` (K_O = 100 1/s) when q̇ is measured, an `ExtendedStateObserver`
  (ω = 60 rad/s) when q̇ comes from positions;
* ``real``: the supervisor of paper_lwr4_real.toml (observer as above, γ = −10,
  k₀ = 10 1/s, a 0.3 Nm disturbance margin on joints 1–4).

Writes docs/realistic_results.json (every run's metrics) and docs/realistic_table.md.
Usage: .venv/bin/python docs/realistic_study.py [--jobs 2]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
FRICTION = [1.0, 1.0, 1.0, 1.0, 0.4, 0.1, 0.1]
SENSING = {"position_noise": 2e-5, "velocity_from_positions": True, "velocity_filter": 0.005}
REAL = {"mass_scale": 1.1, "joint_friction": FRICTION, "delay_cycles": 1, **SENSING}
SWITCHES: dict[str, dict[str, Any]] = {
    "ideal": {},
    "masses x0.9": {"mass_scale": 0.9},
    "masses x1.1": {"mass_scale": 1.1},
    "friction": {"joint_friction": FRICTION},
    "1-cycle delay": {"delay_cycles": 1},
    "noise 2e-5 rad": {"position_noise": 2e-5},
    "q̇ from positions": {"velocity_from_positions": True, "velocity_filter": 0.005},
    "sensing (noise + q̇ from positions + delay)": {**SENSING, "delay_cycles": 1},
    "realistic (paper_lwr4_real)": REAL,
    "harsher: masses x0.8": {"mass_scale": 0.8},
    "harsher: masses x1.25": {"mass_scale": 1.25},
    "harsher: friction x2": {"joint_friction": [2 * f for f in FRICTION]},
    "harsher: 2-cycle delay": {"delay_cycles": 2},
    "harsher: noise 5e-5 + q̇ from positions": {**SENSING, "position_noise": 5e-5},
    "harsher: all (x1.2, friction x1.5, delay 2, noise 4e-5)": {
        **REAL,
        "mass_scale": 1.2,
        "joint_friction": [1.5 * f for f in FRICTION],
        "delay_cycles": 2,
        "position_noise": 4e-5,
    },
}
SETTINGS = ("paper", "observer", "real")
KEYS = (
    "max_violation_m",
    "diverged_at_s",
    "max_abs_force_N",
    "integrated_abs_force_Ns",
    "chattering_hz",
    "max_torque_step_Nm",
    "first_activation_s",
    "relaxed_cycles",
)


def supervisor_settings(setting: str, plant: dict[str, Any]) -> dict[str, Any]:
    """[supervisor] overrides of a setting on a plant."""
    if setting == "paper":
        return {"compensate_sensing": False}
    positions = bool(plant.get("velocity_from_positions"))
    out: dict[str, Any] = {
        "observer": "extended_state" if positions else "momentum",
        "observer_gain": 60.0 if positions else 100.0,
        "compensate_sensing": True,
    }
    if setting == "real":
        out |= {
            "gamma": -10.0,
            "gains": [10.0],
            "disturbance_margin": [0.3, 0.3, 0.3, 0.3, 0.0, 0.0, 0.0],
        }
    return out


def one(job: tuple[str, str, str]) -> dict[str, Any]:
    """One run: (switch, setting, supervisor) → its metrics."""
    import invqp
    from invqp.sim.runner import simulate

    switch, setting, kind = job
    scene = invqp.load_scene(ROOT / "scenes" / "paper_lwr4.toml")
    plant = SWITCHES[switch]
    sup = scene.supervisor.model_copy(update=supervisor_settings(setting, plant))
    scene = dataclasses.replace(scene, supervisor=sup)
    start = time.perf_counter()
    result = simulate(scene, kind, progress=False, plant_overrides=plant)
    metrics = {k: result.metrics[k] for k in KEYS}
    return {
        "switch": switch,
        "setting": setting,
        "supervisor": kind,
        "metrics": metrics,
        "wall_s": time.perf_counter() - start,
    }


def cell(m: dict[str, Any]) -> str:
    """Violation [mm], or 'div t' when the run diverged."""
    if m["diverged_at_s"] is not None:
        return f"**diverged {m['diverged_at_s']:.1f} s**"
    v = 1e3 * m["max_violation_m"]
    text = f"{v:.3f}" if abs(v) < 10 else f"{v:.0f}"
    return f"**{text}**" if v > 1.0 else text


def table(rows: list[dict[str, Any]]) -> str:
    """Markdown: one line per switch, violation [mm] per setting × supervisor."""
    index = {(r["switch"], r["setting"], r["supervisor"]): r["metrics"] for r in rows}
    head = "| plant | " + " | ".join(f"{s} plain | {s} augm." for s in SETTINGS) + " |"
    lines = [head, "|" + "---|" * (1 + 2 * len(SETTINGS))]
    for sw in SWITCHES:
        cells = [cell(index[(sw, s, k)]) for s in SETTINGS for k in ("plain", "augmented")]
        lines.append(f"| {sw} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--settings", default=",".join(SETTINGS), help="rerun only these")
    args = p.parse_args()
    wanted = args.settings.split(",")
    jobs = [(sw, s, k) for sw in SWITCHES for s in wanted for k in ("plain", "augmented")]
    with ProcessPoolExecutor(args.jobs) as pool:
        rows = list(pool.map(one, jobs))
    old = DOCS / "realistic_results.json"
    if set(wanted) != set(SETTINGS) and old.exists():  # keep the other settings' runs
        rows += [r for r in json.loads(old.read_text()) if r["setting"] not in wanted]
    (DOCS / "realistic_results.json").write_text(json.dumps(rows, indent=1) + "\n")
    text = (
        "Largest violation at the true state [mm] (bold: above 1 mm), "
        "`docs/realistic_study.py`.\n\n" + table(rows) + "\n"
    )
    (DOCS / "realistic_table.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
