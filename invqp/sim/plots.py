"""PNG figures in the style of the paper: force (Fig. 4), h (Fig. 5), activation (Fig. 6),
and the end-effector path beside the obstacle's."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from invqp.sim.result import Result

COLORS = {"augmented": "tab:red", "plain": "tab:blue", "none": "tab:gray"}


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _distance_h(r: Result) -> np.ndarray:
    """Largest h of the distance rows at each cycle, at the true plant state."""
    values = r.log["h_true"] if "h_true" in r.log else r.log["h"]
    h = values[:, r.distance_columns] if r.distance_columns else values
    return h.max(axis=1) if h.shape[1] else np.zeros(len(r.log["t"]))


def _figures(runs: Mapping[str, Result], out: Path, suffix: str = "") -> None:
    plt = _pyplot()
    # Fig. 4: vertical force without gravity
    fig, ax = plt.subplots(figsize=(7, 3.2))
    for kind, r in runs.items():
        ax.plot(r.log["t"], r.log["F"][:, 2], color=COLORS.get(kind), lw=1, label=kind)
    ax.set(
        xlabel="t [s]", ylabel="F_z [N]", title="Vertical force at the end effector (no gravity)"
    )
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / f"force{suffix}.png", dpi=120)
    plt.close(fig)
    # Fig. 5: constraint h, whole run and a zoom on the boundary while constraints act
    fig, (ax, zoom) = plt.subplots(2, 1, figsize=(7, 5.2), sharex=True)
    for kind, r in runs.items():
        ax.plot(r.log["t"], 1e3 * _distance_h(r), color=COLORS.get(kind), lw=1, label=kind)
        zoom.plot(r.log["t"], 1e3 * _distance_h(r), color=COLORS.get(kind), lw=1)
    for a in (ax, zoom):
        a.axhline(0.0, color="k", lw=0.8, ls="--")
        a.grid(alpha=0.3)
    ax.set(ylabel="h [mm]", title="Distance constraint h (admissible: h ≤ 0)")
    ax.legend()
    zoom.set(xlabel="t [s]", ylabel="h [mm] (zoom)", ylim=(-2.0, 0.5))
    fig.tight_layout()
    fig.savefig(out / f"h{suffix}.png", dpi=120)
    plt.close(fig)
    # Fig. 6: activation
    fig, axes = plt.subplots(
        len(runs), 1, figsize=(7, 1.2 + 1.1 * len(runs)), sharex=True, squeeze=False
    )
    for ax, (kind, r) in zip(axes[:, 0], runs.items(), strict=True):
        ax.step(
            r.log["t"],
            r.log["active"].any(axis=1).astype(int),
            where="post",
            color=COLORS.get(kind),
            lw=1,
        )
        ax.set(ylabel=kind, yticks=[0, 1], ylim=(-0.2, 1.2))
        ax.grid(alpha=0.3)
    axes[0, 0].set_title("Constraint active (Φ ≥ 0)")
    axes[-1, 0].set_xlabel("t [s]")
    fig.tight_layout()
    fig.savefig(out / f"activation{suffix}.png", dpi=120)
    plt.close(fig)
    # path of the end effector beside the obstacles (y–z plane, the avoidance plane)
    fig, ax = plt.subplots(figsize=(5.5, 4.5))
    first = next(iter(runs.values()))
    for j in range(first.log["obstacles"].shape[1]):
        o = first.log["obstacles"][:, j]
        ax.plot(
            o[:, 1], o[:, 2], color="c", lw=1, ls="--", label="obstacle centre" if j == 0 else None
        )
    for kind, r in runs.items():
        ax.plot(r.log["p"][:, 1], r.log["p"][:, 2], color=COLORS.get(kind), lw=1.2, label=kind)
    ax.set(xlabel="y [m]", ylabel="z [m]", title="End-effector path and obstacle path")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / f"path{suffix}.png", dpi=120)
    plt.close(fig)


def plot_run(result: Result, out: str | Path) -> None:
    """force.png, h.png, activation.png, path.png of one run (a `Result` from
    `invqp.simulate` or `Result.load`) into the existing folder `out`."""
    _figures({result.supervisor: result}, Path(out))


def plot_comparison(runs: Mapping[str, Result], out: str | Path) -> None:
    """The same figures with both supervisors overlaid."""
    _figures(runs, Path(out))


def plot_sweep(report: Mapping[str, Any], path: str | Path, max_keys: int = 4) -> Path:
    """The summary figure of a sweep (sweep.json content): a histogram of the max violation
    [mm] and, for each numeric varied key (up to `max_keys`), its value against the max
    violation; diverged samples are crosses, samples that failed are left out."""
    plt = _pyplot()
    rows = [r for r in report["samples"] if r.get("metrics")]
    viol = np.array([1e3 * (r["metrics"].get("max_violation_m") or 0.0) for r in rows])
    diverged = np.array([r["metrics"].get("diverged_at_s") is not None for r in rows], bool)
    keys = [
        k
        for k in (rows[0]["params"] if rows else {})
        if all(isinstance(r["params"].get(k), int | float) for r in rows)
        and not all(isinstance(r["params"].get(k), bool) for r in rows)
    ][:max_keys]
    fig, axes = plt.subplots(1, 1 + len(keys), figsize=(3.6 * (1 + len(keys)), 3.2), squeeze=False)
    color = COLORS.get(str(report.get("supervisor")), "tab:green")
    ax = axes[0, 0]
    if viol.size:
        ax.hist(viol[~diverged], bins=min(30, max(5, viol.size // 3)), color=color, alpha=0.8)
    ax.set(xlabel="max violation [mm]", ylabel="samples")
    title = f"{report.get('scene')} [{report.get('supervisor')}]: {len(rows)} samples"
    if diverged.any():
        title += f", {int(diverged.sum())} diverged (not in the histogram)"
    ax.set_title(title, fontsize=9, loc="left")
    for ax, key in zip(axes[0, 1:], keys, strict=True):
        x = np.array([float(r["params"][key]) for r in rows])
        ax.scatter(x[~diverged], viol[~diverged], s=12, color=color, label="kept")
        if diverged.any():
            ax.scatter(x[diverged], viol[diverged], s=24, marker="x", color="k", label="diverged")
            ax.legend(fontsize=7)
        ax.set(xlabel=key, ylabel="max violation [mm]")
        ax.xaxis.label.set_fontsize(8)
    fig.tight_layout()
    out = Path(path)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
