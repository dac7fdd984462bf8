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
