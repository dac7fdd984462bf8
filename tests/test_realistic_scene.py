"""scenes/paper_lwr4_real.toml: the paper scene on a plant that is not the model, with the
supervisor's state and disturbance estimation (MuJoCo plant, true-state figures)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

import invqp
from invqp.scene import SceneError
from invqp.sim.runner import simulate

ROOT = Path(__file__).resolve().parents[1]
REAL = ROOT / "scenes" / "paper_lwr4_real.toml"


def test_real_scene_builds_its_estimation_from_the_file() -> None:
    """The scene's observer, margin and the [plant] sensing reach the Supervisor."""
    scene = invqp.load_scene(REAL)
    assert scene.plant["mass_scale"] >= 1.1 and min(scene.plant["joint_friction"][:4]) >= 1.0
    sup = scene.build_supervisor("augmented")
    assert sup is not None
    assert isinstance(sup.observer, invqp.ExtendedStateObserver)
    assert sup.sensing == invqp.Sensing(1, 0.005, True)
    assert sup.disturbance_margin is not None and sup.disturbance_margin[0] == 0.3
    assert any("observer" in line for line in sup.departures())


@pytest.mark.parametrize(
    "old, new, key, text",
    [
        ('observer = "extended_state"', 'observer = "kalman"', "supervisor.observer", "momentum"),
        ("observer_gain = 60.0", "observer_gain = 0.0", "supervisor.observer_gain", "> 0"),
        (
            "disturbance_margin = [0.3, 0.3, 0.3, 0.3, 0.0, 0.0, 0.0]",
            "disturbance_margin = [0.3, 0.3]",
            "supervisor.disturbance_margin",
            "7 values",
        ),
        (
            "compensate_sensing = true",
            "compensate_sensing = 1",
            "supervisor.compensate_sensing",
            "true or false",
        ),
    ],
)
def test_bad_estimation_keys_name_the_key(
    tmp_path: Path, old: str, new: str, key: str, text: str
) -> None:
    """A wrong estimation key is refused before anything runs, naming its path."""
    src = REAL.read_text()
    assert old in src
    urdf = str(ROOT / "robots" / "lwr4plus" / "lwr4plus.urdf")
    bad = src.replace(old, new).replace('"../robots/lwr4plus/lwr4plus.urdf"', f'"{urdf}"')
    path = tmp_path / "bad.toml"
    path.write_text(bad)
    with pytest.raises(SceneError) as info:
        invqp.load_scene(path)
    assert info.value.key == key and text in str(info.value)


def test_nominal_controller_alone_is_stable_on_the_real_plant() -> None:
    """--supervisor none: noise, delay and q̇ from positions do not destabilise the
    nominal controller running on the supervisor's state estimate."""
    scene = dataclasses.replace(invqp.load_scene(REAL), duration=3.0)
    m = simulate(scene, "none", progress=False).metrics
    assert m["diverged_at_s"] is None
    assert m["max_torque_step_Nm"] < 1.0


@pytest.mark.parametrize("kind", ["plain", "augmented"])
def test_both_supervisors_keep_the_ball_out_on_the_real_plant(kind: str) -> None:
    """The whole realistic run: h ≤ 1 mm at the true state, no divergence."""
    m = simulate(invqp.load_scene(REAL), kind, progress=False).metrics
    assert m["diverged_at_s"] is None
    assert m["first_activation_s"] is not None
    assert m["max_violation_m"] <= 1e-3
