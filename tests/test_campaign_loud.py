"""Loud runs and campaigns (issue 14, item 5): a fail-safe stop or a divergence exits 3 from
run, compare, sweep and rerun with the results written; sweeps keep such samples out of
`worst` and `summary`; a run that ends far from its target or at a singular pose says so;
the force metric stays finite at singular poses."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import invqp
from invqp.cli import main
from invqp.sim.campaign import sweep as sw
from invqp.sim.metrics import (
    SINGULAR_SIGMA_M,
    STATUSES,
    TARGET_RADIUS_M,
    end_effector_forces,
    smallest_singular_value,
)
from invqp.sim.result import Result
from invqp.sim.runner import simulate

ROOT = Path(__file__).resolve().parents[1]
URDF = (ROOT / "robots" / "lwr4plus" / "lwr4plus.urdf").as_posix()
Q0 = [0.0, -0.5236, 0.0, 1.0472, 0.0, -1.5708, 0.0]
CARTESIAN = """[controller]
type = "cartesian_impedance"
frame = "lwr_link_7"
stiffness = 300.0
damping = 100.0
inertial_damping = 2.0
nullspace_stiffness = [50.0, 50.0, 50.0, 50.0, 50.0, 50.0, 1.0]
nullspace_damping = [5.0, 5.0, 5.0, 5.0, 0.5, 0.5, 0.01]
"""
# joint 7's damping is drawn by the sweep: 0.3 Nms/rad is beyond 2I/Δt = 0.087 (diverges)
JOINT = """[controller]
type = "joint_impedance"
stiffness = [100.0, 100.0, 50.0, 50.0, 10.0, 1.0, 1.0]
damping = [10.0, 10.0, 5.0, 5.0, 0.5, 0.2, 0.01]
"""
# a user constraint whose terms turn NaN from t_bad on: the supervisor stops
NAN_MODULE = """
import numpy as np
from invqp.constraints.base import Constraint, ConstraintTerms


class TurnsNaN(Constraint):
    def __init__(self, name="turns_nan", t_bad=0.1):
        super().__init__(name, None, 3)
        self.t_bad = float(t_bad)
        self.row_names = [name + ":0"]
        self.frames = []

    def bind(self, robot, obstacles):
        pass

    def terms(self, ctx):
        value = np.nan if ctx.t >= self.t_bad else -1.0
        d = np.zeros((1, self.relative_degree(ctx.degree)))
        d[0, 0] = value
        return ConstraintTerms(d, np.zeros((1, ctx.robot.n)), np.array([value]))
"""


def write_scene(
    folder: Path,
    controller: str = CARTESIAN,
    supervisor: str = "plain",
    t_bad: float | None = None,
    duration: float = 0.3,
) -> Path:
    """A scene of the LWR4+ with a ball far away (and, with t_bad, the NaN constraint)."""
    folder.mkdir(parents=True, exist_ok=True)
    extra = ""
    if t_bad is not None:
        (folder / "turns_nan.py").write_text(NAN_MODULE)
        extra = f'[[constraints]]\ntype = "python"\nclass = "turns_nan:TurnsNaN"\nt_bad = {t_bad}\n'
    text = f"""name = "loud"
duration = {duration}
control_rate = 500.0

[robot]
urdf = "{URDF}"
q0 = {Q0}

[[robot.bodies]]
name = "ee"
frame = "lwr_link_7"
shape = "sphere"
radius = 0.1

{controller}
[supervisor]
type = "{supervisor}"

[[obstacles]]
name = "ball"
shape = "sphere"
radius = 0.1
[obstacles.motion]
type = "static"
position = [0.6, 0.7, 0.4]

[[constraints]]
type = "distance"
bodies = ["ee"]

{extra}"""
    path = folder / "scene.toml"
    path.write_text(text)
    return path


def invoke(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    """main(argv) in-process: (exit code, stdout, stderr)."""
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


def in_process(monkeypatch: pytest.MonkeyPatch) -> None:
    """Sweeps run their samples in this process (the pool is tested in test_sweep.py)."""

    def run_here(tasks: Any, workers: int, done: Any) -> None:
        for task in tasks:
            done(sw.run_sample(task))

    monkeypatch.setattr(sw, "run_local", run_here)


# -- status metrics --------------------------------------------------------------------------


def test_a_stop_is_counted_named_and_exits_3(tmp_path, capsys):
    """A numerical failure at 0.1 s: `invqp run` exits 3, metrics count 1 failed and the
    later cycles stopping, stopped_at_s and stop_reason name it, log.npz has the status of
    every cycle, and one stderr line names the stop."""
    scene = write_scene(tmp_path / "s", t_bad=0.1)
    out = tmp_path / "out"
    code, _, err = invoke(["run", str(scene), "--out", str(out)], capsys)
    assert code == 3
    metrics = json.loads((out / "metrics.json").read_text())
    cycles = metrics["cycles"]
    assert metrics["diverged_at_s"] is None
    assert metrics["stopped_at_s"] == pytest.approx(0.1)
    assert "numerical" in metrics["stop_reason"]
    counts = metrics["status_cycles"]
    assert set(counts) == set(STATUSES) and sum(counts.values()) == cycles
    assert counts["failed"] == 1 and counts["stopping"] == cycles - 51
    result = Result.load(out)
    statuses = result.statuses()
    assert statuses.index("failed") == 50 and set(statuses[51:]) == {"stopping"}
    assert set(statuses[:50]) == {"ok"}
    stop_lines = [ln for ln in err.splitlines() if "fail-safe stop at t = 0.100 s" in ln]
    assert len(stop_lines) == 1 and metrics["stop_reason"] in stop_lines[0]


def test_unsupervised_run_does_not_count_the_monitors_stop(tmp_path):
    """For supervisor "none" the plain monitor's stop is not the run's: every cycle "ok",
    no stopped_at_s, and the nominal torque is applied throughout."""
    scene = invqp.load_scene(write_scene(tmp_path / "s", t_bad=0.1))
    result = simulate(scene, "none", progress=False)
    m = result.metrics
    assert m["status_cycles"]["ok"] == m["cycles"] == 150
    assert m["stopped_at_s"] is None and m["stop_reason"] is None
    np.testing.assert_array_equal(result.log["tau_c"], result.log["tau_no"])
    assert not any("fail-safe" in w for w in m["warnings"])


def test_compare_exits_3_on_a_stop_with_a_stopped_row(tmp_path, capsys):
    """`invqp compare` exits 3 when one of its runs stopped, writes compare.json and prints
    a STOPPED row in the table."""
    scene = write_scene(tmp_path / "s", t_bad=0.1, duration=0.2)
    out = tmp_path / "cmp"
    code, stdout, _ = invoke(["compare", str(scene), "--out", str(out)], capsys)
    assert code == 3
    report = json.loads((out / "compare.json").read_text())
    assert report["runs"]["plain"]["stopped_at_s"] == pytest.approx(0.1)
    assert report["runs"]["augmented"]["stopped_at_s"] == pytest.approx(0.1)
    assert "STOPPED at [s]" in stdout


# -- sweeps ----------------------------------------------------------------------------------


def test_sweep_with_stopped_samples_exits_3_keeps_them_apart_and_rerun_exits_3(
    tmp_path, capsys, monkeypatch
):
    """Samples that stop (t_bad = 0.1 s drawn) make `invqp sweep` exit 3 with sweep.json
    written and one stderr line each; `worst` and `summary` cover the completed samples
    only, counts and failed_samples list the stopped ones; rerunning one exits 3 too."""
    in_process(monkeypatch)
    scene = write_scene(tmp_path / "s", t_bad=0.1, duration=0.2)
    out = tmp_path / "sweep"
    argv = ["sweep", str(scene), "--samples", "4", "--seed", "3", "--out", str(out)]
    code, _, err = invoke([*argv, "--vary", "constraints[1].t_bad=choice(0.1,100.0)"], capsys)
    report = json.loads((out / "sweep.json").read_text())
    stopped = [s["index"] for s in report["samples"] if s["params"]["constraints[1].t_bad"] < 1]
    completed = [s["index"] for s in report["samples"] if s["index"] not in stopped]
    assert stopped and completed, "the seed must draw both values"
    assert code == 3
    assert report["stopped"] == stopped and report["diverged"] == []
    assert report["counts"] == {
        "completed": len(completed),
        "diverged": 0,
        "stopped": len(stopped),
        "error": 0,
    }
    assert [f["index"] for f in report["failed_samples"]] == stopped
    assert all(f["outcome"] == "stopped" and f["at_s"] == 0.1 for f in report["failed_samples"])
    assert all(w["index"] in completed for w in report["worst"].values())
    assert report["summary"]["max_violation_m"]["count"] == len(completed)
    lines = [ln for ln in err.splitlines() if "stopped (fail-safe)" in ln]
    assert sorted(int(ln.split("sample ")[1].split()[0]) for ln in lines) == stopped
    # the rerun of a stopped sample reproduces it and exits 3 as well
    code, _, err = invoke(
        ["sweep", str(scene), "--rerun", str(out / "sweep.json"), "--index", str(stopped[0])],
        capsys,
    )
    assert code == 3 and "identical" in err
    code, _, err = invoke(
        ["sweep", str(scene), "--rerun", str(out / "sweep.json"), "--index", str(completed[0])],
        capsys,
    )
    assert code == 0, err


def test_sweep_with_diverged_samples_exits_3_and_their_violation_is_no_bound(
    tmp_path, capsys, monkeypatch
):
    """Unsupervised samples whose wrist damping is beyond 2I/Δt diverge: exit 3, one line
    each, and their truncated max violation is neither the worst nor in the summary."""
    in_process(monkeypatch)
    scene = write_scene(tmp_path / "s", controller=JOINT, supervisor="none", duration=0.3)
    out = tmp_path / "sweep"
    argv = ["sweep", str(scene), "--samples", "4", "--seed", "3", "--out", str(out)]
    code, _, err = invoke([*argv, "--vary", "controller.damping[6]=choice(0.01,0.3)"], capsys)
    report = json.loads((out / "sweep.json").read_text())
    wild = [s["index"] for s in report["samples"] if s["params"]["controller.damping[6]"] > 0.1]
    tame = [s["index"] for s in report["samples"] if s["index"] not in wild]
    assert wild and tame, "the seed must draw both values"
    assert code == 3
    assert report["diverged"] == wild and report["counts"]["diverged"] == len(wild)
    for f in report["failed_samples"]:
        assert f["outcome"] == "diverged" and 0 < f["at_s"] < 0.3
    assert all(w["index"] in tame for w in report["worst"].values())
    assert all(s["count"] <= len(tame) for s in report["summary"].values())
    assert sum("diverged at t =" in ln for ln in err.splitlines()) == len(wild)


def test_outcome_and_summaries_on_records():
    """outcome: error, diverged (even when it stopped first), stopped, completed; summary
    and worst_cases skip all but the completed samples."""
    records = [
        {"index": 0, "metrics": {"max_violation_m": 0.5, "diverged_at_s": 1.0}},
        {"index": 1, "metrics": {"max_violation_m": 0.2, "stopped_at_s": 2.0}},
        {"index": 2, "metrics": {"max_violation_m": 1e-4, "diverged_at_s": None}},
        {"index": 3, "error": "bad"},
        {"index": 4, "metrics": {"max_violation_m": 0.9, "stopped_at_s": 0.5, "diverged_at_s": 3}},
    ]
    assert [sw.outcome(r) for r in records] == [
        "diverged",
        "stopped",
        "completed",
        "error",
        "diverged",
    ]
    assert sw.worst_cases(records)["max_violation_m"] == {"index": 2, "value": 1e-4}
    assert sw.summary(records)["max_violation_m"]["count"] == 1
    failed = sw.failed_samples(records)
    assert [(f["index"], f["outcome"], f["at_s"]) for f in failed] == [
        (0, "diverged", 1.0),
        (1, "stopped", 2.0),
        (4, "diverged", 3),
    ]


# -- stuck runs and the force metric -----------------------------------------------------------


def test_a_run_held_away_from_its_target_says_so(tmp_path):
    """A Cartesian target 12 cm away behind a ball (contact after 5 cm): the run ends more
    than 5 cm from it,
    warned with final_target_error_m; with the ball far from the path it does not warn."""
    path = write_scene(tmp_path / "s", supervisor="augmented", duration=2.0)
    scene = invqp.load_scene(path)
    start = np.array(invqp.RobotModel(URDF).frame_placement(np.array(Q0), "lwr_link_7")[0])
    target = start + np.array([0.0, 0.12, 0.0])
    controller = scene.controller.model_copy(update={"target": [float(x) for x in target]})
    wall = invqp.Obstacle("wall", invqp.Sphere(0.05), invqp.Static(start + [0.0, 0.2, 0.0]))
    blocked = dataclasses.replace(scene, controller=controller, obstacles=[wall])
    m = simulate(blocked, progress=False).metrics
    assert m["final_target_error_m"] > TARGET_RADIUS_M
    assert m["final_joint_error_rad"] is None
    assert any(w.startswith("stuck:") and "lwr_link_7" in w for w in m["warnings"])
    # the scene's own ball is far from the path
    free = simulate(dataclasses.replace(blocked, obstacles=scene.obstacles), progress=False)
    free_m = free.metrics
    assert free_m["final_target_error_m"] < TARGET_RADIUS_M
    assert not any(w.startswith("stuck:") for w in free_m["warnings"])


def test_joint_impedance_reports_the_joint_error_and_the_frames_distance(tmp_path):
    """Joint impedance: final_joint_error_rad is ‖q − q_d‖ at the end and
    final_target_error_m the frame's distance from where q_d puts it (both small when
    the target is reached)."""
    scene = invqp.load_scene(write_scene(tmp_path / "s", controller=JOINT, supervisor="none"))
    target = np.array(Q0)
    target[3] += 0.02  # the elbow 0.02 rad away
    controller = scene.controller.model_copy(update={"target": [float(x) for x in target]})
    result = simulate(dataclasses.replace(scene, controller=controller), progress=False)
    m = result.metrics
    robot = invqp.RobotModel(URDF)
    q_end = result.log["q"][-1]
    assert m["final_joint_error_rad"] == pytest.approx(np.linalg.norm(q_end - target))
    goal = robot.frame_placement(target, robot.frame_names[-1])[0]
    end = robot.frame_placement(q_end, robot.frame_names[-1])[0]
    assert m["final_target_error_m"] == pytest.approx(np.linalg.norm(end - goal))
    assert m["final_min_singular_value"] > SINGULAR_SIGMA_M


def test_a_stretched_arm_ends_at_a_singular_pose_and_says_so(tmp_path):
    """Joint impedance holding the stretched arm (q = 0): the end's smallest singular
    value is below SINGULAR_SIGMA_M, warned; the force metric stays finite."""
    scene = invqp.load_scene(write_scene(tmp_path / "s", controller=JOINT, supervisor="none"))
    zeros = [0.0] * 7
    # half the damping: at q = 0 joints 1, 3, 5 and 7 turn about one axis and share inertia
    damping = [0.5 * d for d in scene.controller.damping]  # type: ignore[union-attr]
    controller = scene.controller.model_copy(update={"target": zeros, "damping": damping})
    robot = dataclasses.replace(scene.robot, q0=np.zeros(7))
    stretched = dataclasses.replace(scene, controller=controller, robot=robot, duration=0.1)
    m = simulate(stretched, progress=False).metrics
    assert not any("sampled-data" in w for w in m["warnings"])
    assert m["final_min_singular_value"] < SINGULAR_SIGMA_M
    assert any("singular pose" in w for w in m["warnings"])
    assert np.isfinite(m["max_abs_force_N"])


def test_force_is_bounded_at_a_singular_pose_and_exact_at_a_regular_one():
    """Damped least squares: a milliradian from the stretched arm (σ_min ≈ 1e-3 m) F stays
    below ‖J‖ ‖e‖/σ₀², where the pseudo-inverse gives over 10 times more; at the ready pose
    it is the exact least-squares force to 1e-6 relative."""
    robot = invqp.RobotModel(URDF)
    rng = np.random.default_rng(4)
    effort = rng.normal(0.0, 5.0, (3, 7))
    regular = robot.frame_jacobian(np.array(Q0), "lwr_link_7")[:3]
    near = np.zeros(7)
    near[3] = 1e-3  # the elbow a milliradian from stretched: σ_min ≈ 1e-3 m
    singular = robot.frame_jacobian(near, "lwr_link_7")[:3]
    assert smallest_singular_value(regular) > SINGULAR_SIGMA_M
    assert smallest_singular_value(singular) < 2e-3
    F = end_effector_forces(np.stack([regular, singular, singular]), effort)
    exact = np.linalg.lstsq(regular.T, effort[0], rcond=None)[0]
    np.testing.assert_allclose(F[0], exact, rtol=1e-6)
    pinv = np.linalg.pinv(singular.T) @ effort[1]
    bound = np.linalg.norm(effort[1:], axis=1) * np.linalg.norm(singular, 2) / SINGULAR_SIGMA_M**2
    assert np.all(np.isfinite(F[1:]))
    assert np.all(np.linalg.norm(F[1:], axis=1) <= bound)
    assert np.linalg.norm(pinv) > 10 * np.linalg.norm(F[1])  # what the pseudo-inverse gave
