"""Constraints that interact, in closed loop with MuJoCo at 500 Hz: several moving obstacles,
a table, joint position, joint speed, torque and torque-rate limits at once, and a squeeze
that no input can satisfy."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import invqp
from invqp.sim.runner import simulate

SCENES = Path(__file__).resolve().parents[1] / "scenes"


@pytest.mark.parametrize("kind", ["plain", "augmented"])
def test_multi_obstacle_scene_keeps_every_constraint(kind: str) -> None:
    """Distances within 1 mm, joint speed within 0.05 rad/s and torque within 0.5 Nm of
    their limits, torque steps within the rate limit, no divergence."""
    scene = invqp.load_scene(SCENES / "multi_obstacle_lwr4.toml")
    result = simulate(scene, kind, progress=False)
    m = result.metrics
    assert m["diverged_at_s"] is None
    assert m["violations"]["collision"] <= 1e-3
    assert m["violations"]["joint_speed"] <= 0.05
    assert m["violations"]["torque"] <= 0.5
    assert m["violations"]["joint_limits"] == 0.0
    assert m["max_torque_step_Nm"] <= 2000.0 * scene.dt + 1e-6
    active = result.log["active"].any(axis=0)
    rows = [n for n, a in zip(result.row_names, active, strict=True) if a]
    # the obstacles really interact with the arm: at least three distance rows switch on
    assert sum(r.startswith("collision:") for r in rows) >= 3


@pytest.mark.parametrize("kind", ["plain", "augmented"])
def test_squeeze_relaxes_reports_and_does_not_diverge(kind: str) -> None:
    """Two balls leave less room than the end effector needs: the set is relaxed, the
    relaxed rows are named with their slack, the torque limits hold, no divergence."""
    scene = invqp.load_scene(SCENES / "squeeze_lwr4.toml")
    result = simulate(scene, kind, progress=False)
    m = result.metrics
    assert m["diverged_at_s"] is None
    assert m["relaxed_cycles"] >= 1
    relaxed = [w for w in m["warnings"] if w.startswith("relaxed")]
    assert len(relaxed) == 1 and "collision:ee|" in relaxed[0] and "slack" in relaxed[0]
    assert m["violations"]["torque"] <= 0.5
    assert m["max_torque_step_Nm"] <= 2000.0 * scene.dt + 1e-6
    assert np.isfinite(result.log["tau_c"]).all()


@pytest.mark.parametrize("kind", ["plain", "augmented"])
def test_third_party_panda_scene_keeps_the_ball_out(kind: str) -> None:
    """scenes/panda_ball.toml (example-robot-data's Panda through package://): the ball is
    kept out within 1 mm, torque limits hold, no divergence; unsupervised it hits."""
    scene = invqp.load_scene(SCENES / "panda_ball.toml")
    assert scene.robot.urdf.name == "panda.urdf" and scene.robot.urdf.is_file()
    m = simulate(scene, kind, progress=False).metrics
    assert m["diverged_at_s"] is None and m["first_activation_s"] is not None
    assert m["violations"]["collision"] <= 1e-3 and m["violations"]["torque"] <= 0.5


def test_panda_scene_unsupervised_hits_the_ball() -> None:
    """Without a supervisor the Panda's hand is hit: the scene is not trivially safe."""
    scene = invqp.load_scene(SCENES / "panda_ball.toml")
    m = simulate(scene, "none", progress=False).metrics
    assert m["violations"]["collision"] > 0.05


@pytest.mark.parametrize("kind", ["plain", "augmented"])
def test_wrist_folding_stops_at_the_self_collision_margin(kind: str) -> None:
    """scenes/self_collision_lwr4.toml: the nominal target puts the tool 9.6 mm into the
    forearm's margin; both supervisors stop it within 1 mm of the margin."""
    scene = invqp.load_scene(SCENES / "self_collision_lwr4.toml")
    free = simulate(scene, "none", progress=False).metrics
    assert free["violations"]["self_collision"] > 5e-3
    m = simulate(scene, kind, progress=False).metrics
    assert m["diverged_at_s"] is None
    assert m["violations"]["self_collision"] <= 1e-3
    assert m["max_violation_m"] <= 1e-3  # self-collision rows count as distances
