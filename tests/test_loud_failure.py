"""Failure is loud: a diverged run exits 3 with its results written, every constraint's
violation and the run's warnings are in metrics.json and on stderr."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from invqp.cli import main

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "scenes" / "paper_lwr4.toml"
URDF = (ROOT / "robots" / "lwr4plus" / "lwr4plus.urdf").as_posix()


def scene_copy(tmp_path: Path, duration: float, edits: list[tuple[str, str]]) -> Path:
    """The paper scene with another duration, an absolute URDF and regex edits (each once)."""
    text = PAPER.read_text(encoding="utf-8")
    for pattern, repl in [
        (r"(?m)^duration = [^\n#]*", f"duration = {duration}"),
        (r'(?m)^urdf = "[^"]*"', f'urdf = "{URDF}"'),
        *edits,
    ]:
        text, n = re.subn(pattern, repl, text)
        assert n == 1, pattern
    path = tmp_path / "scene.toml"
    path.write_text(text, encoding="utf-8")
    return path


def invoke(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    """main(argv) in-process: (exit code, stdout, stderr)."""
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


def test_diverged_run_exits_3_and_still_writes_results(tmp_path, capsys):
    """A joint damping far above 2I/Δt on the light wrist diverges: exit 3, metrics written
    with diverged_at_s, a warning in metrics.json and one on stderr."""
    scene = scene_copy(
        tmp_path,
        2.0,
        [
            (
                r"(?ms)^\[controller\].*?(?=^\[supervisor\])",
                '[controller]\ntype = "joint_impedance"\nstiffness = 10.0\ndamping = 5.0\n\n',
            )
        ],
    )
    out = tmp_path / "out"
    code, _, err = invoke(["run", str(scene), "--supervisor", "plain", "--out", str(out)], capsys)
    assert code == 3
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["diverged_at_s"] is not None and metrics["diverged_at_s"] < 2.0
    assert any("diverged" in w for w in metrics["warnings"])
    assert sum("warning:" in ln and "diverged" in ln for ln in err.splitlines()) == 1


def test_metrics_name_every_constraint_in_its_unit(tmp_path, capsys):
    """violations has one entry per [[constraints]] table and per drive limit the supervisor
    adds (the URDF's efforts), 0.0 when kept, and a joint velocity limit the nominal motion
    breaks shows up in rad/s."""
    scene = scene_copy(
        tmp_path,
        1.0,
        [
            (
                r"(?m)^margin = 0\.0[^\n]*$",
                'margin = 0.0\nname = "ball"\n\n[[constraints]]\ntype = "joint_velocity"\n'
                'name = "wrist_speed"\njoints = ["lwr_joint_6"]\nmax_velocity = 1e-4',
            ),
            (r"(?m)^\[plant\][^\n]*$", "[plant]\nmass_scale = 0.9"),
        ],
    )
    out = tmp_path / "out"
    code, _, err = invoke(["run", str(scene), "--supervisor", "none", "--out", str(out)], capsys)
    assert code == 0, err
    metrics = json.loads((out / "metrics.json").read_text())
    assert set(metrics["violations"]) == {"ball", "wrist_speed", "drive_torque"}
    assert metrics["violations"]["drive_torque"] == 0.0
    assert metrics["violations"]["ball"] == 0.0
    assert metrics["violations"]["wrist_speed"] > 1e-4  # a light arm rises: the wrist moves
    assert isinstance(metrics["warnings"], list)


def test_start_inside_the_ball_warns(tmp_path, capsys):
    """An obstacle overlapping the end effector at t = 0: a start-outside-the-safe-set
    warning in metrics.json and one line on stderr."""
    scene = scene_copy(
        tmp_path, 0.2, [(r"(?m)^start = \[0\.59, -0\.6, 0\.423\]", "start = [0.59, 0.0, 0.35]")]
    )
    out = tmp_path / "out"
    code, _, err = invoke(["run", str(scene), "--out", str(out)], capsys)
    assert code == 0, err
    metrics = json.loads((out / "metrics.json").read_text())
    assert any(w.startswith("start outside the safe set") for w in metrics["warnings"])
    assert sum("start outside the safe set" in ln for ln in err.splitlines()) == 1


def test_torque_rate_violation_is_judged_at_the_torques_applied():
    """An unsupervised run that breaks a torque-rate limit reports, in Nm/s, exactly the
    largest rate of the applied torques over the limit."""
    import dataclasses

    import numpy as np

    import invqp
    from invqp.sim.runner import simulate

    scene = dataclasses.replace(invqp.load_scene(PAPER), duration=1.0)
    result = simulate(
        scene,
        "none",
        progress=False,
        plant_overrides={"mass_scale": 0.9},
        constraints=[invqp.TorqueRateConstraint(0.1)],
    )
    rates = np.abs(np.diff(result.log["tau_c"], axis=0)).max() / scene.dt
    assert rates > 1.0
    assert result.metrics["violations"]["torque_rate"] == pytest.approx(rates - 0.1, rel=1e-9)
