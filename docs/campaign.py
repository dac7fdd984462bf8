"""The campaign figure and table of docs/campaign.md, from the sweeps docs/campaign/run.sh wrote.

    python docs/campaign.py     # writes docs/figures/campaign.png, prints the Markdown table
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

HERE = Path(__file__).resolve().parent
KINDS = ("plain", "augmented")
COLORS = {"plain": "tab:blue", "augmented": "tab:red"}
PANELS = [  # metric, scale, label
    ("max_violation_m", 1e3, "max violation [mm]"),
    ("max_abs_force_N", 1.0, "max |F_z| [N]"),
    ("integrated_abs_force_Ns", 1.0, "∫|F_z| dt [Ns]"),
    ("chattering_hz", 1.0, "chattering [Hz]"),
]
SCATTER = [
    ("plant.mass_scale", "plant mass scale"),
    ("obstacles[0].motion.velocity[1]", "ball speed [m/s]"),
]


def load() -> dict[str, dict[str, Any]]:
    """The two sweep.json files."""
    return {k: json.loads((HERE / "campaign" / k / "sweep.json").read_text()) for k in KINDS}


def values(report: dict[str, Any], key: str, kept_only: bool = True) -> np.ndarray:
    """A metric over the samples (NaN when null; diverged samples NaN if `kept_only`)."""
    out = []
    for s in report["samples"]:
        m = s.get("metrics") or {}
        bad = kept_only and m.get("diverged_at_s") is not None
        v = m.get(key)
        out.append(np.nan if v is None or bad else float(v))
    return np.array(out)


def params(report: dict[str, Any], key: str) -> np.ndarray:
    return np.array([float(s["params"][key]) for s in report["samples"]])


def diverged(report: dict[str, Any]) -> np.ndarray:
    return np.array(
        [(s.get("metrics") or {}).get("diverged_at_s") is not None for s in report["samples"]]
    )


def figure(reports: dict[str, dict[str, Any]], path: Path) -> None:
    """Distributions of the worst-case figures, and violation against two varied keys."""
    fig, axes = plt.subplots(2, 3, figsize=(13, 7))
    flat = axes.ravel()
    for ax, (key, scale, label) in zip(flat[:4], PANELS, strict=True):
        data = [scale * values(reports[k], key) for k in KINDS]
        finite = [d[np.isfinite(d)] for d in data]
        hi = max((float(d.max()) for d in finite if d.size), default=1.0)
        lo = min((float(d.min()) for d in finite if d.size), default=0.0)
        bins = np.linspace(lo, hi if hi > lo else lo + 1, 25)
        for kind, d in zip(KINDS, finite, strict=True):
            ax.hist(d, bins=bins, alpha=0.55, color=COLORS[kind], label=f"{kind} ({d.size})")
        ax.set(xlabel=label, ylabel="samples")
        ax.legend(fontsize=8)
    for ax, (key, label) in zip(flat[4:], SCATTER, strict=True):
        for kind in KINDS:
            r = reports[kind]
            x, v, dv = params(r, key), 1e3 * values(r, "max_violation_m", False), diverged(r)
            ax.scatter(x[~dv], v[~dv], s=14, color=COLORS[kind], label=kind)
            if dv.any():
                ax.scatter(x[dv], v[dv], s=30, marker="x", color=COLORS[kind],
                           label=f"{kind}: diverged")  # fmt: skip
        ax.set(xlabel=label, ylabel="max violation [mm]", yscale="symlog")
        ax.legend(fontsize=8)
    n = len(reports["plain"]["samples"])
    fig.suptitle(
        f"paper scene, {n} samples per supervisor: ball speed, height, radius and plant mass "
        "drawn per sample (diverged runs left out of the histograms)",
        fontsize=10,
    )
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def table(reports: dict[str, dict[str, Any]]) -> str:
    """Median / 95th percentile / max of each figure, kept runs only, and the divergences."""
    rows = ["| figure | plain: median / p95 / max | augmented: median / p95 / max |", "|---|---|---|"]
    for key, scale, label in PANELS:
        cells = []
        for kind in KINDS:
            v = scale * values(reports[kind], key)
            v = v[np.isfinite(v)]
            cells.append(
                f"{np.median(v):.3g} / {np.percentile(v, 95):.3g} / {v.max():.3g}" if v.size else "—"
            )
        rows.append(f"| {label} | {cells[0]} | {cells[1]} |")
    cells = []
    for kind in KINDS:
        r = reports[kind]
        dv = diverged(r)
        ms = params(r, "plant.mass_scale")[dv]
        where = f" (mass scale {ms.min():.2f}–{ms.max():.2f})" if dv.any() else ""
        cells.append(f"{int(dv.sum())} of {dv.size}{where}")
    rows.append(f"| diverged runs | {cells[0]} | {cells[1]} |")
    relaxed = [sum(1 for s in reports[k]["samples"] if (s.get("metrics") or {}).get("relaxed_cycles")) for k in KINDS]
    rows.append(f"| runs with relaxed cycles | {relaxed[0]} | {relaxed[1]} |")
    return "\n".join(rows)


def main() -> None:
    reports = load()
    figure(reports, HERE / "figures" / "campaign.png")
    print(table(reports))
    for kind in KINDS:
        r = reports[kind]
        print(f"{kind}: {len(r['samples'])} samples, {r['engine']} engine, {r['workers']} workers, "
              f"{r['wall_time_s']:.0f} s, worst violation sample {r['worst']['max_violation_m']}")  # fmt: skip


if __name__ == "__main__":
    main()
