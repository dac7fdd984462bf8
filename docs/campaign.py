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
SETS = {"": "as the scene is (no observer)", "_momentum": "with a momentum observer"}
COLORS = {"plain": "tab:blue", "augmented": "tab:red"}
PANELS = [  # metric, scale, label
    ("max_violation_m", 1e3, "max violation [mm] (< 0: never reached the margin)"),
    ("max_abs_force_N", 1.0, "max |F_z| [N]"),
    ("chattering_hz", 1.0, "chattering [Hz]"),
]
TABLE = [*PANELS[:2], ("integrated_abs_force_Ns", 1.0, "∫|F_z| dt [Ns]"), PANELS[2]]


def load() -> dict[str, dict[str, Any]]:
    """The sweep.json files, by set name ("plain", "augmented_momentum", ...)."""
    out = {}
    for suffix in SETS:
        for kind in KINDS:
            path = HERE / "campaign" / f"{kind}{suffix}" / "sweep.json"
            if path.is_file():
                out[kind + suffix] = json.loads(path.read_text())
    return out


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
    """Per set (row): distributions of the worst-case figures, and violation vs mass scale."""
    sets = [x for x in SETS if all(k + x in reports for k in KINDS)]
    fig, axes = plt.subplots(len(sets), 4, figsize=(16, 3.6 * len(sets)), squeeze=False)
    for row, suffix in zip(axes, sets, strict=True):
        for ax, (key, scale, label) in zip(row[:3], PANELS, strict=True):
            data = [scale * values(reports[k + suffix], key) for k in KINDS]
            finite = [d[np.isfinite(d)] for d in data]
            hi = max((float(d.max()) for d in finite if d.size), default=1.0)
            lo = min((float(d.min()) for d in finite if d.size), default=0.0)
            bins = np.linspace(lo, hi if hi > lo else lo + 1, 25)
            for kind, d in zip(KINDS, finite, strict=True):
                ax.hist(d, bins=bins, alpha=0.55, color=COLORS[kind], label=f"{kind} ({d.size} kept)")
            ax.set(xlabel=label, ylabel="samples")
            ax.legend(fontsize=8)
        row[0].set_title(SETS[suffix], fontsize=10, loc="left")
        ax = row[3]
        for kind in KINDS:
            r = reports[kind + suffix]
            x = params(r, "plant.mass_scale")
            v, dv = 1e3 * values(r, "max_violation_m", False), diverged(r)
            ax.scatter(x[~dv], v[~dv], s=14, color=COLORS[kind], label=kind)
            if dv.any():
                ax.scatter(x[dv], np.zeros(int(dv.sum())), s=30, marker="x", color="k",
                           label=f"{kind}: diverged (at 0)")  # fmt: skip
        ax.set(xlabel="plant mass scale", ylabel="max violation [mm]")
        if ax.get_ylim()[1] - ax.get_ylim()[0] > 20:  # mm to dm: linear below 1 mm
            ax.set_yscale("symlog", linthresh=1.0)
        ax.legend(fontsize=8)
    n = len(next(iter(reports.values()))["samples"])
    fig.suptitle(
        f"paper scene, {n} samples per set: ball speed, height, radius and plant mass drawn "
        "per sample (diverged runs left out of the histograms)",
        fontsize=10,
    )
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def table(reports: dict[str, dict[str, Any]]) -> str:
    """Median / 95th percentile / max of each figure over the kept runs, and divergences."""
    names = list(reports)
    rows = ["| figure: median / p95 / max | " + " | ".join(names) + " |"]
    rows.append("|---" * (len(names) + 1) + "|")
    for key, scale, label in TABLE:
        cells = []
        for name in names:
            v = scale * values(reports[name], key)
            v = v[np.isfinite(v)]
            cells.append(
                f"{np.median(v):.3g} / {np.percentile(v, 95):.3g} / {v.max():.3g}" if v.size else "—"
            )
        rows.append(f"| {label} | " + " | ".join(cells) + " |")
    cells = []
    for name in names:
        r = reports[name]
        dv = diverged(r)
        ms = params(r, "plant.mass_scale")[dv]
        where = f" (mass scale {ms.min():.3f}–{ms.max():.3f})" if dv.any() else ""
        cells.append(f"{int(dv.sum())} of {dv.size}{where}")
    rows.append("| diverged runs | " + " | ".join(cells) + " |")
    viol = []
    for name in names:
        v = values(reports[name], "max_violation_m")
        viol.append(f"{int(np.sum(v > 1e-3))} / {int(np.sum(v > 1e-4))}")
    rows.append("| kept runs with violation > 1 mm / > 0.1 mm | " + " | ".join(viol) + " |")
    return "\n".join(rows)


def main() -> None:
    reports = load()
    figure(reports, HERE / "figures" / "campaign.png")
    print(table(reports))
    for kind, r in reports.items():
        print(f"{kind}: {len(r['samples'])} samples, {r['engine']} engine, {r['workers']} workers, "
              f"{r['wall_time_s']:.0f} s, worst violation sample {r['worst']['max_violation_m']}")  # fmt: skip


if __name__ == "__main__":
    main()
