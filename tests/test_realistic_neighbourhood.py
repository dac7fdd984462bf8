"""The realistic-plant neighbourhood of the paper scene (issue 14, item 2): the plain
supervisor's disturbance margin covers the Coulomb friction the plant states.

The closed-loop cases are two of the worst neighbours of docs/studies/realistic (seed 14),
rebuilt here from their values on top of scenes/paper_lwr4_real.toml and cut to 3 s.
"""

from __future__ import annotations

import copy
import tomllib
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import invqp
import invqp.scene.build as scene_module
from invqp.estimation.sensing import COULOMB_SWING, friction_margin
from invqp.exceptions import InvalidInput
from invqp.scene import load_scene

ROOT = Path(__file__).resolve().parents[1]
REAL = ROOT / "scenes" / "paper_lwr4_real.toml"
IDEAL = ROOT / "scenes" / "paper_lwr4.toml"

# two neighbours (ball start [m], speed [m/s], radius [m], target [m], plant) whose first
# contact comes within 1 s: the ball starts close and fast
CASES = {
    "close_fast_ball": {
        "start": [0.6972, -0.4574, 0.4905],
        "speed": 0.3125,
        "radius": 0.1968,
        "target": [0.6271, 0.0402, 0.5785],
        "mass_scale": 1.018,
        "joint_friction": [1.3213, 0.5997, 0.7369, 1.7311, 0.2853, 0.1077, 0.0726],
        "delay_cycles": 1,
        "position_noise": 4.7e-05,
    },
    "high_friction_shoulder": {
        "start": [0.4731, -0.4909, 0.5491],
        "speed": 0.1741,
        "radius": 0.1683,
        "target": [0.5428, 0.0364, 0.5682],
        "mass_scale": 1.0105,
        "joint_friction": [1.2533, 1.694, 1.1934, 0.8021, 0.4327, 0.1544, 0.0571],
        "delay_cycles": 1,
        "position_noise": 6e-06,
    },
}


def _scene(case: dict[str, Any]) -> invqp.Scene:
    data = copy.deepcopy(tomllib.loads(REAL.read_text()))
    ball = data["obstacles"][0]
    ball["radius"] = case["radius"]
    ball["motion"]["start"] = case["start"]
    ball["motion"]["velocity"] = [0.0, case["speed"], 0.0]
    data["controller"]["target"] = case["target"]
    for key in ("mass_scale", "joint_friction", "delay_cycles", "position_noise"):
        data["plant"][key] = case[key]
    return load_scene(REAL, data)


def _violation(scene: invqp.Scene, kind: str) -> float:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = invqp.simulate(scene, kind, progress=False, duration=3.0)
    assert res.metrics["diverged_at_s"] is None
    return float(res.metrics["max_violation_m"])


def test_friction_margin_is_the_coulomb_swing() -> None:
    """friction_margin gives 2F per joint, broadcasts a scalar and refuses bad friction."""
    assert COULOMB_SWING == 2.0
    np.testing.assert_allclose(friction_margin([1.0, 0.5, 0.0], 3), [2.0, 1.0, 0.0])
    np.testing.assert_allclose(friction_margin(0.25, 2), [0.5, 0.5])
    for bad in ([1.0, -0.1, 0.0], [1.0, 1.0], [np.nan, 0.0, 0.0]):
        with pytest.raises(InvalidInput, match="joint_friction"):
            friction_margin(bad, 3)


def test_scene_layer_gives_plain_the_friction_margin() -> None:
    """A plain supervisor of a plant with friction gets max(stated margin, 2F); the augmented
    one keeps the stated margin; a plant without friction changes nothing."""
    scene = load_scene(REAL)
    friction = np.array(scene.plant["joint_friction"])
    stated = np.array(scene.supervisor.disturbance_margin)
    plain = scene.build_supervisor("plain")
    augmented = scene.build_supervisor("augmented")
    assert plain is not None and augmented is not None
    np.testing.assert_allclose(plain.disturbance_margin, np.maximum(stated, 2.0 * friction))
    np.testing.assert_allclose(augmented.disturbance_margin, stated)
    ideal = load_scene(IDEAL).build_supervisor("plain")
    assert ideal is not None and ideal.disturbance_margin is None
    # the friction the run's plant states is what counts (e.g. a compare's plant switch)
    switched = scene.build_supervisor("plain", plant={"joint_friction": 0.0})
    assert switched is not None
    np.testing.assert_allclose(switched.disturbance_margin, stated)


@pytest.mark.parametrize("name", sorted(CASES))
def test_plain_neighbour_within_1mm(name: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """On a worst neighbour the plain supervisor stays within 1 mm with the friction margin,
    and exceeds 1.5 mm with the stated margin alone (the margin is what holds it)."""
    scene = _scene(CASES[name])
    with_floor = _violation(scene, "plain")
    monkeypatch.setattr(scene_module, "plain_margin", lambda margin, friction, n: margin)
    without = _violation(scene, "plain")
    assert with_floor <= 1e-3, f"{with_floor * 1e3:.2f} mm"
    assert without > 1.5e-3, f"{without * 1e3:.2f} mm"
