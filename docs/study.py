"""Plant-switch and departure study on the paper scene (docs/reproduction.md).

Runs plain and augmented invariance control on scenes/paper_lwr4.toml for the ideal plant,
each real-robot plant switch alone, all of them together, and with each of the
reconstruction's departures from the paper switched back. Writes

* docs/study_results.json  - every variant: overrides, both runs' metrics, reductions,
                             extra diagnostics computed from the logs;
* docs/study_table.md      - the markdown tables used in docs/reproduction.md;
* docs/figures/*.png       - the ideal-plant comparison figures (force, h, activation,
                             path) and the same for the "all switches" plant (real_*.png)
                             and the paper's sample-only policy on that plant
                             (real_nolookahead_*.png).

Usage:  .venv/bin/python docs/study.py [--jobs 2] [--only NAME ...]

Each variant is one `invqp.sim.campaign.compare.compare(scene, None, plant_overrides=...)`
equivalent: the two `invqp.simulate` calls and `invqp.sim.campaign.compare.reductions` that
compare() is made of, called directly so that the logs stay available for the
diagnostics below (compare() with out=None returns the metrics only). The metrics are
the library's (invqp/sim/metrics.py); nothing here recomputes them.

Runs stop at divergence (the runner's check: a non-finite state or a joint faster than
50 rad/s): the metrics then report `diverged_at_s` and the log ends there, so every
metric and diagnostic covers the run up to the divergence. The plant has MuJoCo's
automatic reset disabled, so there are no state resets to detect any more; the script
still records the largest one-cycle jump of q (`max_q_step_rad`) and warns if it exceeds
0.5 rad (what a reset looked like).

Diagnostics added per run (from the log):
* measured_max_violation_m: max over cycles and distance rows of the h the supervisor
  computed from the *measured* state (log key `h`). The library's max_violation_m is
  the same maximum at the *true* plant state (log key `h_true`), so the two differ
  exactly when noise or delay are on.
* force split inside the activation window [first activation, last deactivation]:
  max |F_z| and ∫|F_z| dt over active and over inactive cycles, and ∫|F_z| dt outside the
  window.
* spring_force_max_N: max K_C ‖p − p_d‖ (what the impedance spring would push with).
* max_abs_dq: max |q̇| (divergence indicator), final_frame_error_m, max_posture_dev_rad
  (max ‖q − q0‖∞, null-space drift).
"""

from __future__ import annotations

import argparse
import json
import math
import shutil
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "scenes" / "paper_lwr4.toml"
DOCS = ROOT / "docs"
FIGURES = DOCS / "figures"

FRICTION_S3 = [1.0, 1.0, 1.0, 1.0, 0.4, 0.1, 0.1]  # [Nm] source S3 of robots/lwr4plus/README.md
VEL_EST = {"velocity_from_positions": True, "velocity_filter": 0.005}
SENSING = {"position_noise": 2e-5, **VEL_EST, "delay_cycles": 1}
ALL = {**SENSING, "mass_scale": 1.1}
RESET_JUMP = 0.5  # [rad] a one-cycle jump of the true q would mean the state was reset

# name, group, what it is, plant overrides, scene edits (attribute path -> value), figure prefix
VARIANTS: list[dict[str, Any]] = [
    dict(name="ideal", group="plant", label="ideal plant (scene as is)", plant={}, edit={},
         figures=""),
    dict(name="noise_2e-5", group="plant", label="position noise σ = 2e-5 rad",
         plant={"position_noise": 2e-5}, edit={}),
    dict(name="noise_1e-4", group="plant", label="position noise σ = 1e-4 rad",
         plant={"position_noise": 1e-4}, edit={}),
    dict(name="vel_est", group="plant",
         label="q̇ from finite differences, 5 ms low-pass", plant=dict(VEL_EST), edit={}),
    dict(name="delay_1", group="plant", label="measurement delay 1 cycle (2 ms)",
         plant={"delay_cycles": 1}, edit={}),
    dict(name="friction_S3", group="plant", label="Coulomb friction [1,1,1,1,0.4,0.1,0.1] Nm",
         plant={"joint_friction": FRICTION_S3}, edit={}),
    dict(name="mass_1.1", group="plant", label="plant masses ×1.1 (model mismatch)",
         plant={"mass_scale": 1.1}, edit={}),
    dict(name="mass_1.02", group="plant", label="plant masses ×1.02",
         plant={"mass_scale": 1.02}, edit={}),
    dict(name="sensing", group="plant",
         label="noise 2e-5 + q̇ estimate + delay 1 (no mass error)", plant=dict(SENSING),
         edit={}),
    dict(name="all", group="plant",
         label="all: noise 2e-5 + q̇ estimate + delay 1 + mass ×1.1", plant=dict(ALL), edit={},
         figures="real_"),
    dict(name="all_friction", group="plant", label="all + friction S3",
         plant={**ALL, "joint_friction": FRICTION_S3}, edit={}),
    dict(name="no_lookahead", group="departure",
         label="supervisor.lookahead = false (paper: policy at samples only)", plant={},
         edit={"supervisor.lookahead": False}),
    dict(name="no_lookahead_all", group="departure",
         label="lookahead = false on the 'all' plant", plant=dict(ALL),
         edit={"supervisor.lookahead": False}, figures="real_nolookahead_"),
    dict(name="no_lookahead_sensing", group="departure",
         label="lookahead = false on the 'sensing' plant", plant=dict(SENSING),
         edit={"supervisor.lookahead": False}),
    dict(name="euclidean", group="departure",
         label='supervisor.weight = "euclidean" (paper\'s norm (7))', plant={},
         edit={"supervisor.weight": "euclidean"}),
    dict(name="no_nullspace", group="departure",
         label="nullspace_stiffness = nullspace_damping = 0", plant={},
         edit={"controller.nullspace_stiffness": 0.0, "controller.nullspace_damping": 0.0}),
]


def _diagnostics(res: Any, scene: Any) -> dict[str, Any]:
    """Extra figures from the log (up to the divergence, if any); see the module docstring."""
    L = res.log
    t, F, p, tgt = L["t"], L["F"], L["p"], L["target"]
    dt = 1.0 / scene.control_rate
    fz = np.abs(F[:, 2])
    active = L["active"].any(axis=1)
    cols = [i for i, nm in enumerate(res.row_names) if nm.startswith("distance")]
    h_meas = L["h"][:, cols]
    idx = np.flatnonzero(active)
    jump = np.r_[0.0, np.abs(np.diff(L["q"], axis=0)).max(axis=1)]
    if (jump > RESET_JUMP).any():
        print(f"warning: {res.supervisor}: one-cycle jump of q by {jump.max():.3g} rad",
              file=sys.stderr)
    err = np.linalg.norm(p - tgt, axis=1)
    before = err[: idx[0]] if idx.size else err
    out: dict[str, Any] = {
        "diverged_at_s": res.metrics.get("diverged_at_s"),
        "max_q_step_rad": float(jump.max()),
        "max_frame_error_before_activation_m": float(before.max()) if before.size else None,
        "measured_max_violation_m": float(np.nanmax(h_meas)) if np.isfinite(h_meas).any()
        else None,
        "nonfinite_cycles": int(np.count_nonzero(~np.isfinite(L["q"]).all(axis=1))),
        "max_abs_dq": float(np.nanmax(np.abs(L["dq"]))),
        "final_frame_error_m": float(np.linalg.norm(p[-1] - tgt[-1])),
        "max_posture_dev_rad": float(np.nanmax(np.abs(L["q"] - scene.q0))),
        "spring_force_max_N": float(
            np.nanmax(np.asarray(scene.controller.stiffness) * np.linalg.norm(p - tgt, axis=1))
        ),
    }
    if idx.size:
        win = np.zeros_like(active)
        win[idx[0] : min(idx[-1] + 2, len(t))] = True
        off = win & ~active
        out.update(
            window_s=[float(t[idx[0]]), float(t[min(idx[-1] + 1, len(t) - 1)])],
            inactive_cycles_in_window=int(off.sum()),
            max_abs_fz_active_N=float(fz[active].max()),
            max_abs_fz_inactive_in_window_N=float(fz[off].max()) if off.any() else 0.0,
            int_abs_fz_active_Ns=float(fz[active].sum() * dt),
            int_abs_fz_inactive_in_window_Ns=float(fz[off].sum() * dt),
            int_abs_fz_outside_window_Ns=float(fz[~win].sum() * dt),
        )
    return out


def _set(scene: Any, path: str, value: Any) -> None:
    obj = scene
    *head, last = path.split(".")
    for part in head:
        obj = getattr(obj, part)
    setattr(obj, last, value)


def run_variant(v: dict[str, Any]) -> dict[str, Any]:
    """Plain and augmented on the paper scene with this variant's changes."""
    import invqp
    from invqp.sim.campaign.compare import reductions
    from invqp.sim.runner import simulate

    scene = invqp.load_scene(SCENE)
    for path, value in v["edit"].items():
        _set(scene, path, value)
    start = time.perf_counter()
    runs, metrics, diag, errors = {}, {}, {}, {}
    for kind in ("plain", "augmented"):
        try:
            r = simulate(scene, kind, None, False, v["plant"])
        except Exception as exc:  # the runner should not raise; record it if it does
            errors[kind] = f"{type(exc).__name__}: {exc}"
            continue
        runs[kind] = r
        metrics[kind] = r.metrics
        diag[kind] = _diagnostics(r, scene)
    out: dict[str, Any] = {
        "name": v["name"],
        "group": v["group"],
        "label": v["label"],
        "plant_overrides": v["plant"],
        "scene_edits": v["edit"],
        "runs": metrics,
        "diagnostics": diag,
        "errors": errors,
        "reduction": reductions(metrics["plain"], metrics["augmented"]) if len(metrics) == 2
        else None,
        "wall_s": time.perf_counter() - start,
    }
    prefix = v.get("figures")
    if prefix is not None and len(runs) == 2:
        from invqp.sim.plots import plot_comparison

        FIGURES.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory() as tmp:
            plot_comparison(runs, tmp)
            for png in Path(tmp).glob("*.png"):
                shutil.copy(png, FIGURES / f"{prefix}{png.name}")
        _zoom_figure(runs, FIGURES / f"{prefix}zoom.png", v["label"])
    return out


def _zoom_figure(runs: dict[str, Any], path: Path, label: str) -> None:
    """F_z, h and activation of both supervisors over the sliding phase, stacked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colors = {"plain": "tab:blue", "augmented": "tab:red"}
    fig, axes = plt.subplots(3, 1, figsize=(8, 6), sharex=True)
    for kind, r in runs.items():
        L = r.log
        t = L["t"]
        cols = [i for i, nm in enumerate(r.row_names) if nm.startswith("distance")]
        axes[0].plot(t, L["F"][:, 2], color=colors[kind], lw=0.8, label=kind)
        axes[1].plot(t, 1e3 * L["h_true"][:, cols].max(axis=1), color=colors[kind], lw=0.8)
        off = 0.0 if kind == "plain" else 1.2
        axes[2].step(t, off + L["active"].any(axis=1), where="post", color=colors[kind], lw=0.8)
    axes[0].set(ylabel="F_z [N]", title=f"Sliding phase, {label}")
    axes[0].legend(loc="lower left", fontsize=8)
    axes[1].set(ylabel="true h [mm]", ylim=(-0.5, 0.1))
    axes[1].axhline(0, color="k", lw=0.6, ls="--")
    axes[2].set(ylabel="active", yticks=[0, 1, 1.2, 2.2], yticklabels=["p 0", "p 1", "a 0", "a 1"],
                xlabel="t [s]", xlim=(3.0, 9.0))
    for ax in axes:
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# -- tables -------------------------------------------------------------------------------


def _f(x: Any, spec: str = ".3g") -> str:
    if x is None:
        return "—"
    if isinstance(x, float) and not math.isfinite(x):
        return str(x)
    return format(x, spec)


def _pct(x: Any) -> str:
    return "—" if x is None else f"{-100 * x:+.1f} %"


def tables(results: list[dict[str, Any]]) -> str:
    lines = [
        "| variant | supervisor | max viol. [mm] (measured / true) | ∫\\|F_z\\| [Ns] | "
        "max \\|F_z\\| [N] | chattering [Hz] (pulses) | 1st act. [s] | max Δτ [Nm] | "
        "settle [s] | max \\|q̇\\| [rad/s] | diverged at [s] | "
        "max ‖p−p_d‖ before 1st act. [mm] |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for res in results:
        for kind in ("plain", "augmented"):
            m = res["runs"].get(kind)
            d = res["diagnostics"].get(kind, {})
            if m is None:
                lines.append(f"| {res['name']} | {kind} | error: {res['errors'].get(kind)} |"
                             " | | | | | | | | |")
                continue
            mv = d.get("measured_max_violation_m")
            tv = m["max_violation_m"]
            lines.append(
                f"| {res['name'] if kind == 'plain' else ''} | {kind} | "
                f"{_f(None if mv is None else 1e3 * mv)} / "
                f"{_f(None if tv is None else 1e3 * tv)} | "
                f"{_f(m['integrated_abs_force_Ns'])} | {_f(m['max_abs_force_N'])} | "
                f"{_f(m['chattering_hz'])} ({m['activation_pulses']}) | "
                f"{_f(m['first_activation_s'])} | {_f(m['max_torque_step_Nm'])} | "
                f"{_f(m['settle_time_s'])} | {_f(d.get('max_abs_dq'))} | "
                f"{_f(m.get('diverged_at_s'))} | "
                f"{_f(1e3 * d['max_frame_error_before_activation_m'])} |"
            )
    lines += [
        "",
        "Reductions use the metrics up to the divergence when a run diverged (last column).",
        "",
        "| variant | ∫\\|F_z\\| red. | max \\|F_z\\| red. | chattering change | "
        "torque-step ratio | activation lead [s] | diverged at [s] plain / aug. |",
        "|---|---|---|---|---|---|---|",
        "| paper (real LWR4+) | −89.7 % | −92.6 % (43 → 3 N) | −70 % (13.20 → 3.95 Hz) | — "
        "| ≈ 0.2 | — |",
    ]
    for res in results:
        red = res["reduction"]
        if red is None:
            lines.append(f"| {res['name']} | — | — | — | — | — | — |")
            continue
        div = " / ".join(_f(res["runs"][k].get("diverged_at_s")) for k in ("plain", "augmented"))
        lines.append(
            f"| {res['name']} | {_pct(red['integrated_abs_force'])} | "
            f"{_pct(red['max_abs_force'])} | {_pct(red['chattering'])} | "
            f"{_f(red['max_torque_step_ratio'])}× | {_f(red['activation_lead_s'], '.3f')} | "
            f"{div} |"
        )
    lines += [
        "",
        "| variant | supervisor | max \\|F_z\\| active / inactive [N] | "
        "∫\\|F_z\\| active / inactive / outside window [Ns] | inactive cycles in window | "
        "max K_C‖p−p_d‖ [N] | max ‖q−q0‖∞ [rad] |",
        "|---|---|---|---|---|---|---|",
    ]
    for res in results:
        named = False  # the variant's name on its first row (plain may never activate)
        for kind in ("plain", "augmented"):
            d = res["diagnostics"].get(kind)
            if not d or "window_s" not in d:
                continue
            lines.append(
                f"| {'' if named else res['name']} | {kind} | "
                f"{_f(d['max_abs_fz_active_N'])} / {_f(d['max_abs_fz_inactive_in_window_N'])} | "
                f"{_f(d['int_abs_fz_active_Ns'])} / {_f(d['int_abs_fz_inactive_in_window_Ns'])} / "
                f"{_f(d['int_abs_fz_outside_window_Ns'])} | {d['inactive_cycles_in_window']} | "
                f"{_f(d['spring_force_max_N'])} | {_f(d['max_posture_dev_rad'])} |"
            )
            named = True
    lines += ["", "Variants:", ""]
    lines += [f"* `{r['name']}`: {r['label']}" for r in results]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jobs", type=int, default=2, help="parallel processes (default 2)")
    ap.add_argument("--only", nargs="*", help="variant names to run (default: all)")
    ap.add_argument("--out", type=Path, default=DOCS / "study_results.json")
    args = ap.parse_args(argv)
    chosen = [v for v in VARIANTS if not args.only or v["name"] in args.only]
    unknown = set(args.only or ()) - {v["name"] for v in VARIANTS}
    if unknown:
        print(f"unknown variants: {sorted(unknown)}", file=sys.stderr)
        return 2
    # the slow (possibly diverging) variants first so the two workers stay busy
    order = sorted(chosen, key=lambda v: v["group"] != "departure")
    start = time.perf_counter()
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        done = {}
        for v, res in zip(order, pool.map(run_variant, order), strict=True):
            done[v["name"]] = res
            print(f"{v['name']:18s} {res['wall_s']:6.1f} s", flush=True)
    results = [done[v["name"]] for v in chosen]
    if args.only and args.out.exists():  # merge a partial rerun into the existing file
        old = {r["name"]: r for r in json.loads(args.out.read_text())["variants"]}
        old.update({r["name"]: r for r in results})
        results = [old[v["name"]] for v in VARIANTS if v["name"] in old]
    payload = {
        "scene": str(SCENE.relative_to(ROOT)),
        "generated_by": "docs/study.py",
        "wall_s": time.perf_counter() - start,
        "variants": results,
    }
    args.out.write_text(json.dumps(payload, indent=2) + "\n")
    (DOCS / "study_table.md").write_text(tables(results))
    print(tables(results))
    print(f"wrote {args.out.relative_to(ROOT)}, docs/study_table.md, docs/figures/")
    return 0


if __name__ == "__main__":
    sys.exit(main())
