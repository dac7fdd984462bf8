"""The options table of README.md from options_divergent.json (and options_panda.json).

.venv/bin/python docs/studies/wrist/table.py
"""

from __future__ import annotations

import json
from pathlib import Path

HERE = Path(__file__).resolve().parent
NAMES = {
    "base": "as it is (k₀ = 1 on all of τ_c − τ_no)",
    "state:20": "split decay, state rows watched, k_s = 20 1/s",
    "state:5": "split decay, state rows watched, k_s = 5 1/s",
    "active:20": "split decay, active rows watched, k_s = 20 1/s",
    "active:5": "split decay, active rows watched, k_s = 5 1/s",
    "power:state:20": "split decay gated by e_⊥ᵀq̇ > 0, state rows, k_s = 20 1/s",
    "arm:0.01": "armature 0.01 kg m² (model and plant)",
    "arm:0.1": "armature 0.1 kg m²",
    "arm:0.2": "armature 0.2 kg m²",
}


def main() -> None:
    rows = json.loads((HERE / "options_divergent.json").read_text())
    paper = {r["option"]: r for r in rows if r["index"] < 0}
    p0 = paper["base"]
    print(
        "| option | runaways of 7 (samples) | worst violation of the rest [mm] | max torque "
        "step of the rest [Nm] | paper ∫\\|F_z\\| [Ns] (Δ) | paper max \\|F_z\\| [N] (Δ) | "
        "paper chattering [Hz] |"
    )
    print("|---|---|---|---|---|---|---|")
    for opt, name in NAMES.items():
        rs = [r for r in rows if r["option"] == opt and r["index"] >= 0]
        if not rs:
            continue
        bad = [r["index"] for r in rs if r["stopped_at_s"] or r["diverged_at_s"] is not None]
        ok = [r for r in rs if r["index"] not in bad]
        viol = max((1e3 * r["max_violation_m"] for r in ok), default=float("nan"))
        step = max((r["max_torque_step_Nm"] for r in ok), default=float("nan"))
        p = paper[opt]
        dF = 100 * (p["integrated_abs_force_Ns"] / p0["integrated_abs_force_Ns"] - 1)
        dM = 100 * (p["max_abs_force_N"] / p0["max_abs_force_N"] - 1)
        print(
            f"| {name} | {len(bad)} ({', '.join(map(str, bad)) or '–'}) | {viol:.3f} | "
            f"{step:.2f} | {p['integrated_abs_force_Ns']:.3f} ({dF:+.1f} %) | "
            f"{p['max_abs_force_N']:.3f} ({dM:+.1f} %) | {p['chattering_hz']:.1f} |"
        )
    panda = HERE / "options_panda.json"
    if panda.is_file():
        print()
        print(
            "| scenes/panda_ball.toml, augmented | max violation [mm] | ∫\\|F_z\\| [Ns] | "
            "max \\|F_z\\| [N] | max torque step [Nm] | stopped |"
        )
        print("|---|---|---|---|---|---|")
        for r in json.loads(panda.read_text()):
            print(
                f"| {NAMES.get(r['option'], r['option'])} | {1e3 * r['max_violation_m']:.4f} | "
                f"{r['integrated_abs_force_Ns']:.3f} | {r['max_abs_force_N']:.3f} | "
                f"{r['max_torque_step_Nm']:.3f} | {r['stopped_at_s']} |"
            )


if __name__ == "__main__":
    main()
