"""PNG figures in the style of the paper: force (Fig. 4), h (Fig. 5), activation (Fig. 6),
and the end-effector path beside the obstacle's.

h.png has one panel per constraint, in its unit (distances in m, joint speeds in rad/s,
torques in Nm, torque rates in Nm/s, Cartesian speeds in m/s, ...), each row of the
constraint a line named in the legend, at the true plant state. h ≤ 0 is admissible: the
region above 0 is shaded red, and a breach is marked at its worst cycle with its size.
"""

from __future__ import annotations

from collections.abc import Callable, Collection, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from invqp.exceptions import UnknownName

if TYPE_CHECKING:
    from invqp.sim.result import Result

COLORS = {"augmented": "tab:red", "plain": "tab:blue", "none": "tab:gray"}
#: the line style of each supervisor in the panels of h.png (colours tell the rows apart)
STYLES = {"augmented": "-", "plain": "--", "none": ":"}
#: h below this bounds nothing (the first plain cycle of a torque-rate limit): not drawn
NO_BOUND = -1e9
#: rows named one by one in a panel's legend; beyond, the panel says how many
LEGEND_ROWS = 16
#: a time series longer than THIN_ABOVE samples is drawn thinned: of each of THIN_BINS
#: equal runs of samples, its first, lowest, highest and last (every peak and breach
#: stays, at its time); a path keeps every (n // THIN_BINS)-th point and its last. At the
#: figures' 1000 px this draws the same lines at a fraction of the cost (matplotlib's
#: placing of each legend scans every point drawn).
THIN_ABOVE, THIN_BINS = 4000, 1000


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _tight_layout(fig: Any) -> None:
    """``fig.tight_layout()``, the layout done once: matplotlib then leaves a placeholder
    layout engine on the figure, for which `savefig` draws the whole figure once more
    before it draws it into the file (legend placement, text layout: ~0.2 s of h.png).
    Without an engine (unless the rcParams ask for one) `savefig` draws it once, into the
    same pixels: the PNG files are the same byte for byte (tests/test_plots.py)."""
    import matplotlib

    fig.tight_layout()
    rc = matplotlib.rcParams
    if not (rc["figure.autolayout"] or rc["figure.constrained_layout.use"]):
        fig.set_layout_engine(None)


def _thin(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(x, y) (N,) of a time series, thinned for drawing (see `THIN_ABOVE`)."""
    n = len(y)
    if n <= THIN_ABOVE:
        return x, y
    width = n // THIN_BINS
    runs = np.asarray(y[: width * THIN_BINS], dtype=float).reshape(THIN_BINS, width)
    starts = np.arange(THIN_BINS) * width
    low = np.where(np.isnan(runs), np.inf, runs).argmin(axis=1)
    high = np.where(np.isnan(runs), -np.inf, runs).argmax(axis=1)
    # the kept indices in order, each once (a mask: np.unique's sort or hash cost more)
    kept = np.zeros(n, dtype=bool)
    kept[starts], kept[starts + low], kept[starts + high] = True, True, True
    kept[starts + width - 1] = True
    kept[width * THIN_BINS :] = True
    keep = np.flatnonzero(kept)
    return x[keep], y[keep]


def _thin_path(points: np.ndarray) -> np.ndarray:
    """(N, d) points of a path, thinned for drawing (see `THIN_ABOVE`)."""
    n = len(points)
    if n <= THIN_ABOVE:
        return points
    kept = np.zeros(n, dtype=bool)
    kept[:: n // THIN_BINS] = True
    kept[-1] = True
    return points[np.flatnonzero(kept)]


def _true_h(r: Result) -> np.ndarray:
    """h (N, K) at the true plant state (the supervisor's h for an old log)."""
    return np.asarray(r.log["h_true"] if "h_true" in r.log else r.log["h"], dtype=float)


def constraint_figure(runs: Mapping[str, Result]) -> Any:
    """The figure of h.png (a matplotlib Figure; close it with `matplotlib.pyplot.close`):
    one panel per constraint of the first run, titled with its name and unit, each row a
    line named in the legend, each supervisor of `runs` a line style; a breach (h > 0)
    is marked and given in the title."""
    plt = _pyplot()
    first = next(iter(runs.values()))
    groups = first.constraint_rows()
    fig, axes = plt.subplots(
        max(1, len(groups)), 1, figsize=(8, 1.2 + 2.2 * max(1, len(groups))), squeeze=False
    )
    for ax, group in zip(axes[:, 0], groups, strict=False):
        rows = first.row_names[group.start : group.stop]
        colors = plt.get_cmap("tab10" if len(rows) <= 10 else "tab20")
        worst: tuple[float, float, str] | None = None  # (h, t, row) of the largest breach
        for kind, r in runs.items():
            h = _true_h(r)[:, group.start : group.stop]
            h = np.where(h < NO_BOUND, np.nan, h)
            for j, row in enumerate(rows):
                label = row.partition(":")[2] or row
                ax.plot(
                    *_thin(r.log["t"], h[:, j]),
                    color=colors(j % colors.N),
                    ls=STYLES.get(kind, "-"),
                    lw=1,
                    label=label if kind == next(iter(runs)) and j < LEGEND_ROWS else None,
                )
                if np.isfinite(h[:, j]).any():
                    k = int(np.nanargmax(h[:, j]))
                    if h[k, j] > 0 and (worst is None or h[k, j] > worst[0]):
                        worst = (float(h[k, j]), float(r.log["t"][k]), f"{kind} {label}")
        ax.axhline(0.0, color="k", lw=0.8, ls="--")
        low, high = _limits(ax)
        ax.axhspan(0.0, high, color="tab:red", alpha=0.08)  # the inadmissible side
        title = f"{group.name} [{group.unit}] (admissible: h ≤ 0)"
        if worst is not None:
            value, t, who = worst
            ax.plot([t], [value], "v", color="tab:red", ms=7)
            title += f": broken by {value:.3g} {group.unit} ({who}, t = {t:.2f} s)"
        ax.set_title(title, fontsize=9, loc="left", color="tab:red" if worst else "k")
        ax.set_ylabel(f"h [{group.unit}]")
        ax.set_ylim(low, high)
        ax.grid(alpha=0.3)
        more = len(rows) - LEGEND_ROWS
        handles, labels = ax.get_legend_handles_labels()
        if more > 0:
            handles.append(plt.Line2D([], [], color="none"))
            labels.append(f"... {more} more row(s)")
        if len(runs) > 1:
            for kind in runs:
                handles.append(plt.Line2D([], [], color="k", ls=STYLES.get(kind, "-")))
                labels.append(kind)
        ncol = 2 if len(labels) > 6 else 1
        ax.legend(handles, labels, fontsize=6, ncol=ncol, loc=_emptiest_corner(ax))
    if not groups:
        axes[0, 0].set_title("no constraint rows")
    axes[-1, 0].set_xlabel("t [s]")
    _tight_layout(fig)
    return fig


def _emptiest_corner(ax: Any) -> str:
    """The corner of `ax` (a legend location) that the fewest drawn points fall in, each
    corner the outer 40 % of both axes; ties in matplotlib's order (upper right first).
    matplotlib's "best" tests every segment of every line against nine boxes, and drew
    the legend twice (layout, then the PNG): 0.5 s of h.png's 0.9 s for the 68 rows of
    multi_obstacle_lwr4."""
    points = [np.asarray(line.get_xydata(), dtype=float) for line in ax.get_lines()]
    xy = np.concatenate(points) if points else np.zeros((0, 2))
    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
    u = (xy[:, 0] - x0) / (x1 - x0 if x1 != x0 else 1.0)
    v = (xy[:, 1] - y0) / (y1 - y0 if y1 != y0 else 1.0)
    right, top, left, bottom = u > 0.6, v > 0.6, u < 0.4, v < 0.4
    crowd = {
        "upper right": right & top,
        "upper left": left & top,
        "lower left": left & bottom,
        "lower right": right & bottom,
    }
    return min(crowd, key=lambda corner: int(np.count_nonzero(crowd[corner])))


def _limits(ax: Any) -> tuple[float, float]:
    """The data's y range with 0 in it and a margin (the red band must not set it)."""
    lows, highs = [0.0], [0.0]
    for line in ax.get_lines():
        y = np.asarray(line.get_ydata(), dtype=float)
        if y.size > 1 and np.isfinite(y).any():  # data lines, not the breach marker alone
            lows.append(float(np.nanmin(y)))
            highs.append(float(np.nanmax(y)))
    lo, hi = min(lows), max(highs)
    pad = 0.05 * (hi - lo) or 1e-3
    return lo - pad, hi + pad


def _force_figure(runs: Mapping[str, Result]) -> Any:
    """Fig. 4: the vertical force without gravity at the end effector."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 3.2))
    for kind, r in runs.items():
        ax.plot(*_thin(r.log["t"], r.log["F"][:, 2]), color=COLORS.get(kind), lw=1, label=kind)
    ax.set(
        xlabel="t [s]", ylabel="F_z [N]", title="Vertical force at the end effector (no gravity)"
    )
    ax.grid(alpha=0.3)
    ax.legend()
    _tight_layout(fig)
    return fig


def _activation_figure(runs: Mapping[str, Result]) -> Any:
    """Fig. 6: whether a constraint is active, one panel per supervisor."""
    plt = _pyplot()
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
    _tight_layout(fig)
    return fig


def _path_figure(runs: Mapping[str, Result]) -> Any:
    """The end effector's path beside the obstacles' (y–z plane, the avoidance plane)."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(5.5, 4.5))
    first = next(iter(runs.values()))
    for j in range(first.log["obstacles"].shape[1]):
        o = _thin_path(first.log["obstacles"][:, j])
        ax.plot(
            o[:, 1], o[:, 2], color="c", lw=1, ls="--", label="obstacle centre" if j == 0 else None
        )
    for kind, r in runs.items():
        p = _thin_path(r.log["p"])
        ax.plot(p[:, 1], p[:, 2], color=COLORS.get(kind), lw=1.2, label=kind)
    ax.set(xlabel="y [m]", ylabel="z [m]", title="End-effector path and obstacle path")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    _tight_layout(fig)
    return fig


#: the figures of a run by name (NAME.png), each drawn by its function from the runs
FIGURES: dict[str, Callable[[Mapping[str, Result]], Any]] = {
    "force": _force_figure,
    "h": constraint_figure,
    "activation": _activation_figure,
    "path": _path_figure,
}


def _figures(
    runs: Mapping[str, Result],
    out: Path,
    suffix: str = "",
    figures: Collection[str] | None = None,
) -> None:
    plt = _pyplot()
    names = list(FIGURES) if figures is None else list(figures)
    unknown = [name for name in names if name not in FIGURES]
    if unknown:
        raise UnknownName("figure", unknown[0], list(FIGURES))
    for name in names:
        fig = FIGURES[name](runs)
        fig.savefig(out / f"{name}{suffix}.png", dpi=120)
        plt.close(fig)


def plot_run(result: Result, out: str | Path, figures: Collection[str] | None = None) -> None:
    """force.png, h.png, activation.png, path.png of one run (a `Result` from
    `invqp.simulate` or `Result.load`) into the existing folder `out`; `figures`: only
    these of `FIGURES` (e.g. ("h",)), default all.

    Raises:
        UnknownName: a figure not in `FIGURES`."""
    _figures({result.supervisor: result}, Path(out), figures=figures)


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
    _tight_layout(fig)
    out = Path(path)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
