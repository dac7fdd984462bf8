"""Squeezes of issue 14: two balls that leave the end effector less room than it needs.
The supervisors must give way by priority and report it, without the torque jumps that
spin the light wrist, and never diverge."""

from __future__ import annotations

from pathlib import Path

import pytest

import invqp
from invqp.sim.runner import simulate

ROOT = Path(__file__).resolve().parents[1]


def test_newcomer_squeeze_augmented_escapes_without_divergence() -> None:
    """The squeeze as a newcomer writes it (distance rows only): augmented, which diverged
    at 1.6 s with the wrist first, now slips out sideways: ≤ 1 mm, no stop, no
    divergence, torque steps within the drive's 20 Nm per cycle."""
    scene = invqp.load_scene(ROOT / "tests" / "scenes" / "squeeze_newcomer_lwr4.toml")
    m = simulate(scene, "augmented", progress=False, duration=2.5).metrics
    assert m["diverged_at_s"] is None and m["stopped_at_s"] is None
    assert m["max_violation_m"] <= 1e-3
    assert m["max_torque_step_Nm"] <= 20.0 + 1e-9


def test_bundled_squeeze_plain_gives_way_evenly_without_spinning_the_wrist() -> None:
    """scenes/squeeze_lwr4.toml, plain: the relaxation shares the geometric overlap between
    the two balls (30 mm each side, the least any torque can do) instead of buying slack
    with torque on the wrist (which spun it past 1.5× its speed limit and stopped the
    arm); relaxed cycles are reported, the torque steps stay within the scene's rate."""
    scene = invqp.load_scene(ROOT / "scenes" / "squeeze_lwr4.toml")
    m = simulate(scene, "plain", progress=False, duration=4.5).metrics
    assert m["diverged_at_s"] is None and m["stopped_at_s"] is None
    assert m["relaxed_cycles"] > 0 and any("relaxed" in w for w in m["warnings"])
    assert m["max_violation_m"] <= 0.031  # 2 × 0.15 + 2 × 0.1 − 0.44 = 0.06 m, halved
    assert m["max_torque_step_Nm"] <= 2000.0 * scene.dt + 1e-9


@pytest.mark.parametrize("kind", ["plain", "augmented"])
def test_newcomer_squeeze_is_loud(kind: str) -> None:
    """Whatever each supervisor does in the newcomer's squeeze, a relaxation or a stop is
    named in the warnings, never silent."""
    scene = invqp.load_scene(ROOT / "tests" / "scenes" / "squeeze_newcomer_lwr4.toml")
    m = simulate(scene, kind, progress=False, duration=1.5).metrics
    assert m["diverged_at_s"] is None
    if m["relaxed_cycles"]:
        assert any(w.startswith("relaxed") for w in m["warnings"])
    if m["stopped_at_s"] is not None:
        assert any("fail-safe stop" in w for w in m["warnings"])
