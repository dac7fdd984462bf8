"""docs/figures/wrist_runaway.png and docs/studies/wrist/linearisation.json: one runaway
(neighbour 38) traced per cycle, with the growth rate of the linearised one-cycle map.

    .venv/bin/python docs/studies/wrist/figure.py [--index 38]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import common  # noqa: E402
import cycle_trace  # noqa: E402
import linearise  # noqa: E402
import options  # noqa: E402

FIG = common.ROOT / "docs" / "figures" / "wrist_runaway.png"


def growth(index: int, cls: type | None, logs: dict, times: list[float]) -> list[dict]:
    """ln ρ / Δt [1/s] of the one-cycle map of supervisor `cls` (None: as it is) at the
    logged states, with and without the QP."""
    scene = common.load(common.paper_variant(common.neighbour(index)))
    sup = scene.build_supervisor("augmented") if cls is None else None
    if sup is None:
        with common.patched(cls):
            sup = scene.build_supervisor("augmented")
    sup.step(0.0, np.array(scene.q0), np.zeros(7))
    out = []
    for t in times:
        k = int(round(t * 500))
        if k >= len(logs["t"]):
            break
        x = np.concatenate([logs["q"][k], logs["dq"][k], logs["tau_c"][k]])
        row = {"t": float(logs["t"][k]), "active": bool(logs["active"][k, 0])}
        for off in (False, True):
            rho, w, v = linearise.spectral_radius(
                linearise.jacobian(sup, float(logs["t"][k]), x, qp_off=off)
            )
            key = "no_row" if off else "with_rows"
            row[key] = {
                "rho": rho,
                "rate_per_s": float(np.log(rho) / sup.dt),
                "eigenvalue": [
                    float(np.real(w[np.argmax(abs(w))])),
                    float(np.imag(w[np.argmax(abs(w))])),
                ],
                "mode_dq": np.round(np.abs(v[7:14]) / np.abs(v[7:14]).max(), 3).tolist(),
            }
        out.append(row)
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--index", type=int, default=38)
    ap.add_argument("--duration", type=float, default=2.4)
    a = ap.parse_args()
    fixed_cls = options.split_decay(20.0, "state")
    base = cycle_trace.trace(a.index, a.duration)
    fixed = cycle_trace.trace(a.index, a.duration, fixed_cls)
    times = [0.5, 1.0, 1.3, 1.45, 1.55, 1.65]
    lin = {
        "index": a.index,
        "params": common.neighbour(a.index),
        "base": growth(a.index, None, base, times),
        "state:20": growth(a.index, fixed_cls, base, times),
    }
    (common.HERE / "linearisation.json").write_text(json.dumps(lin, indent=1))

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    scene = common.load(common.paper_variant(common.neighbour(a.index)))
    robot = scene.build_robot()
    fid = robot.frame_id("lwr_link_7")
    fig, ax = plt.subplots(5, 1, figsize=(10, 14), sharex=True)
    names = [f"joint {j + 1}" for j in range(7)]
    t = base["t"]
    stopping = np.isin(base["status"], ("failed", "stopping"))
    stop_t = float(t[np.argmax(stopping)]) if stopping.any() else None
    for key in ("dq", "tau_c", "tau_no", "u", "u_no"):  # the fail-safe stop's cycles: not drawn
        base[key] = np.where(stopping[:, None], np.nan, base[key])
    for j in range(7):
        ax[0].plot(t, base["dq"][:, j], label=names[j])
        ax[1].plot(t, base["tau_c"][:, j] - base["tau_no"][:, j], label=names[j])
        ax[2].plot(t, base["u"][:, j] - base["u_no"][:, j], label=names[j])
    ax[0].plot(
        fixed["t"],
        fixed["dq"][:, 5],
        "k--",
        label="joint 6 with the split decay (state rows, k_fast 20 1/s)",
    )
    ax[0].set_ylabel("q̇ [rad/s]")
    ax[0].legend(ncol=4, fontsize=7)
    ax[0].set_title(
        f"neighbour {a.index} of the paper scene, augmented: joint 6 runs away "
        "after the distance row releases",
        fontsize=10,
    )
    if stop_t is not None:
        for axis in ax:
            axis.axvline(stop_t, color="r", lw=0.8, ls=":")
        ax[0].text(
            stop_t, 0.5, " fail-safe stop (joint 6 > 1.5 × its limit)", color="r", fontsize=7
        )
    ax[1].set_ylabel("τ_c − τ_no [Nm]")
    ax[2].set_ylabel("u − u_no [Nm/s]")
    act = base["active"][:, 0].astype(float)
    ax[3].fill_between(t, 0, act, step="post", alpha=0.3, label="distance row active")
    sig = [np.linalg.svd(robot.frame_jacobian(q, fid)[:3], compute_uv=False)[-1] for q in base["q"]]
    ax[3].plot(t, np.array(sig) / sig[0], label="σ_min(J_p) / σ_min at start")
    ax[3].plot(t, base["q"][:, 3] / base["q"][0, 3], label="q₄ / q₄(0) (elbow)")
    ax[3].legend(fontsize=7)
    for key, style in (("base", "o-"), ("state:20", "s--")):
        rows = lin[key]
        ax[4].plot(
            [r["t"] for r in rows],
            [r["with_rows"]["rate_per_s"] for r in rows],
            style,
            label=f"{key}: ln ρ / Δt of the one-cycle map at the base run's states",
        )
    ax[4].axhline(0, color="k", lw=0.5)
    ax[4].set_ylabel("growth rate [1/s]")
    ax[4].set_xlabel("t [s]")
    ax[4].legend(fontsize=7)
    fig.tight_layout()
    FIG.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(FIG, dpi=110)
    print("wrote", FIG)


if __name__ == "__main__":
    main()
