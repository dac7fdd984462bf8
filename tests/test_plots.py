"""h.png (invqp/sim/plots.py): one panel per constraint, in its unit, its rows named, and a
breach of any constraint kind visible."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("matplotlib")
pytest.importorskip("mujoco")

from invqp.constraints import (  # noqa: E402
    CartesianSpeedConstraint,
    JointPositionConstraint,
    JointVelocityConstraint,
)
from invqp.scene.loader import load_scene  # noqa: E402
from invqp.sim.plots import constraint_figure, plot_run  # noqa: E402
from invqp.sim.result import Result  # noqa: E402
from invqp.sim.runner import simulate  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
UNITS = {
    "distance": "m",
    "drive_torque": "Nm",
    "drive_torque_rate": "Nm/s",
    "slow_joints": "rad/s",
    "slow_hand": "m/s",
    "joint_range": "rad",
}


@pytest.fixture(scope="module")
def run() -> Result:
    """The paper scene with three more constraint kinds, 0.1 s."""
    scene = load_scene(ROOT / "scenes/paper_lwr4.toml")
    extra = [
        JointVelocityConstraint(max_velocity=1.0, name="slow_joints"),
        CartesianSpeedConstraint("lwr_link_7", 0.5, name="slow_hand"),
        JointPositionConstraint(name="joint_range"),
    ]
    return simulate(scene, "augmented", progress=False, duration=0.1, constraints=extra)


def test_one_panel_per_constraint_in_its_unit(run: Result, tmp_path: Path) -> None:
    """Every constraint has its panel, titled and labelled with its name and unit, and the
    legend names its rows; the units survive save and load."""
    import matplotlib.pyplot as plt

    assert {c.name: c.unit for c in run.constraints} == UNITS
    fig = constraint_figure({"augmented": run})
    try:
        axes = fig.get_axes()
        assert len(axes) == len(UNITS)
        for ax, c in zip(axes, run.constraints, strict=True):
            name, unit = c.name, UNITS[c.name]
            assert ax.get_title(loc="left").startswith(f"{name} [{unit}]")
            assert ax.get_ylabel() == f"h [{unit}]"
            labels = [t.get_text() for t in ax.get_legend().get_texts()]
            rows = [r.partition(":")[2] for r in run.row_names if r.startswith(name + ":")]
            assert labels[: min(len(rows), 16)] == rows[:16]
    finally:
        plt.close(fig)
    again = Result.load(run.save(tmp_path))
    assert again.constraints == run.constraints
    plot_run(again, tmp_path)
    for png in ("h.png", "force.png", "activation.png", "path.png"):
        assert (tmp_path / png).stat().st_size > 0


@pytest.mark.parametrize("name", list(UNITS))
def test_a_breach_of_any_kind_is_visible(run: Result, name: str) -> None:
    """A row of any constraint put above 0 is named in its panel's title with its size,
    marked, and inside the panel's y range; the other panels say nothing."""
    import matplotlib.pyplot as plt

    group = next(c for c in run.constraints if c.name == name)
    log = dict(run.log)
    log["h_true"] = np.array(run.log["h_true"], dtype=float)
    log["h_true"][5, group.start] = 0.154
    broken = Result(run.scene, run.supervisor, run.metrics, log, run.row_names,
                    run.distance_columns, run.constraints)  # fmt: skip
    fig = constraint_figure({"augmented": broken})
    try:
        for ax, c in zip(fig.get_axes(), run.constraints, strict=True):
            title = ax.get_title(loc="left")
            if c.name == name:
                assert f"broken by 0.154 {c.unit}" in title
                assert ax.get_ylim()[1] > 0.154
            else:
                assert "broken" not in title
    finally:
        plt.close(fig)


def test_plot_run_draws_the_figures_asked_for(run: Result, tmp_path: Path) -> None:
    """plot_run(figures=...) writes only those PNGs; an unknown figure is refused by name."""
    from invqp.exceptions import UnknownName

    plot_run(run, tmp_path, figures=("h", "path"))
    assert sorted(p.name for p in tmp_path.glob("*.png")) == ["h.png", "path.png"]
    with pytest.raises(UnknownName, match="forces"):
        plot_run(run, tmp_path, figures=("forces",))


def test_thinned_series_keeps_every_peak_at_its_time() -> None:
    """A long series drawn thinned keeps its first and last sample, and the lowest and
    highest sample of every run at their times (a one-cycle breach stays visible)."""
    from invqp.sim.plots import THIN_ABOVE, THIN_BINS, _thin

    n = 7 * THIN_ABOVE + 3
    t = np.arange(n) * 0.002
    y = np.sin(t)
    y[1234], y[5678] = 5.0, -5.0  # one-sample spikes
    y[100:300] = np.nan
    x2, y2 = _thin(t, y)
    assert len(y2) <= 4 * THIN_BINS + n % THIN_BINS < n
    assert x2[0] == t[0] and x2[-1] == t[-1] and np.all(np.diff(x2) > 0)
    assert np.nanmax(y2) == 5.0 and x2[np.nanargmax(y2)] == t[1234]
    assert np.nanmin(y2) == -5.0 and x2[np.nanargmin(y2)] == t[5678]
    assert np.isnan(y2).any()  # a gap stays a gap
    short = np.arange(10.0)
    assert _thin(short, short)[1] is short


def test_figures_are_the_bytes_drawn_with_the_layout_engine_left_on(
    run: Result, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Removing tight_layout's placeholder engine (savefig's second draw) changes no byte
    of the four PNGs nor of a comparison's: drawn as before (plain ``fig.tight_layout()``)
    and as now, the files are equal."""
    from invqp.sim import plots

    now, before = tmp_path / "now", tmp_path / "before"
    for folder in (now, before):
        (folder / "compare").mkdir(parents=True)
    runs = {"plain": run, "augmented": run}
    import matplotlib.pyplot as plt

    fig = constraint_figure({"augmented": run})  # savefig then draws it once, not twice
    assert fig.get_layout_engine() is None
    plt.close(fig)
    plot_run(run, now)
    plots.plot_comparison(runs, now / "compare")
    monkeypatch.setattr(plots, "_tight_layout", lambda fig: fig.tight_layout())
    plot_run(run, before)
    plots.plot_comparison(runs, before / "compare")
    names = sorted(p.relative_to(now) for p in now.rglob("*.png"))
    assert len(names) == 8
    assert names == sorted(p.relative_to(before) for p in before.rglob("*.png"))
    for name in names:
        assert (now / name).read_bytes() == (before / name).read_bytes(), name
