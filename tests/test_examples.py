"""Every script in examples/ runs on its own (subprocess) and prints what it promises."""

from __future__ import annotations

import ast
import re
import subprocess
import sys
from pathlib import Path

import pytest

import invqp

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
NUMBER = r"([-+]?\d+(?:\.\d+)?(?:e[-+]?\d+)?)"


def run_example(name: str, timeout: float = 60.0) -> str:
    """Run examples/<name> from another working directory; its stdout (exit code 0 asserted)."""
    proc = subprocess.run(
        [sys.executable, str(EXAMPLES / name)],
        cwd=EXAMPLES.parent.parent,  # the scripts find the robot relative to themselves
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    return proc.stdout


def grab(pattern: str, text: str) -> list[float]:
    """The numbers captured by `pattern` in `text` (asserting it matches)."""
    m = re.search(pattern, text)
    assert m, f"{pattern!r} not in:\n{text}"
    return [float(g) for g in m.groups()]


@pytest.mark.parametrize("path", sorted(EXAMPLES.glob("*.py")), ids=lambda p: p.name)
def test_example_has_docstring_main_and_guard(path):
    """Each example has a module docstring, a main() and an `if __name__ == "__main__"` guard."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    assert ast.get_docstring(tree), "module docstring"
    assert any(isinstance(n, ast.FunctionDef) and n.name == "main" for n in tree.body)
    assert '__name__ == "__main__"' in path.read_text(encoding="utf-8")
    assert len(path.read_text(encoding="utf-8").splitlines()) <= 75


def test_custom_constraint_keeps_the_flange_above_z_min():
    """The user-written MinHeight constraint stops the flange at z_min (within 1 mm) although the
    impedance target lies below it, and it was active."""
    out = run_example("custom_constraint.py")
    z_min, target = grab(rf"z_min: {NUMBER} m, target height: {NUMBER} m", out)
    lowest, active = grab(rf"lowest height reached: {NUMBER} m \({NUMBER} active cycles\)", out)
    assert target < z_min
    assert lowest >= z_min - 1e-3
    assert lowest < z_min + 0.01  # it really was pressed down to the limit
    assert active > 0


def test_swap_backend_every_backend_agrees_with_analytic():
    """Every available backend solves the same step itself and matches the analytic torque."""
    out = run_example("swap_backend.py")
    backends = invqp.available_backends()
    assert f"backends: {', '.join(backends)}" in out
    (correction,) = grab(rf"correction max\|tau_analytic - tau_no\| = {NUMBER} Nm", out)
    assert correction > 1.0  # the step really was corrected
    for name in backends:
        (diff,) = grab(rf"(?m)^{re.escape(name)} +solved by {re.escape(name)} .*= {NUMBER} Nm", out)
        assert diff < 1e-3, name


def test_several_obstacles_plain_and_augmented():
    """With three moving obstacles and two bodies both supervisors stay below 1 mm of h and the
    augmented torque steps are at least 10x smaller than the plain ones."""
    out = run_example("several_obstacles.py")
    plain_h, plain_step = grab(rf"plain +max h = {NUMBER} mm +largest torque step = {NUMBER}", out)
    aug_h, aug_step = grab(rf"augmented +max h = {NUMBER} mm +largest torque step = {NUMBER}", out)
    assert plain_h < 1.0 and aug_h < 1.0
    assert plain_h > -5.0 and aug_h > -5.0  # the obstacles did reach the margins
    assert aug_step < plain_step / 10


def test_wrong_model_observer_keeps_the_task_and_the_ball_out():
    """On a plant 10 % heavier than the model the augmented flange sags by > 0.3 m without
    an observer; with the momentum observer it sags < 30 mm and h stays ≤ 1 mm."""
    out = run_example("wrong_model.py")
    off_h, off_sag = grab(rf"observer=False: max h = +{NUMBER} mm, flange sag +{NUMBER} mm", out)
    on_h, on_sag = grab(rf"observer=True : max h = +{NUMBER} mm, flange sag +{NUMBER} mm", out)
    assert off_sag > 300.0 and on_sag < 30.0
    assert on_h <= 1.0 and "DIVERGED" not in out


def test_scene_run_simulates_the_shortened_paper_scene():
    """The paper scene shortened to 5 s runs 2500 augmented cycles with no violation and the
    activation before the ball's contact time of about 3.4 s."""
    out = run_example("scene_run.py")
    (cycles,) = grab(rf"scene: paper_lwr4 \({NUMBER} cycles, supervisor augmented\)", out)
    assert cycles == 2500
    (violation_mm,) = grab(rf"max violation: {NUMBER} mm", out)
    assert violation_mm <= 1.0
    (first,) = grab(rf"first activation: {NUMBER} s", out)
    assert 2.5 < first < 3.5
    assert "logged series:" in out and "tau_c" in out


def test_custom_constraint_from_toml_is_enforced_in_closed_loop():
    """MinHeight named in a scene's [[constraints]] type = "python" table, and passed as an
    object to invqp.simulate, holds the flange above each z_min in MuJoCo (within 1 mm)."""
    out = run_example("custom_constraint_toml.py")
    assert "constraints from the scene: ['python']" in out
    z_toml, low_toml = grab(rf"from TOML: z_min {NUMBER} m, lowest height {NUMBER} m", out)
    z_obj, low_obj = grab(rf"constraints=\[\.\.\.\]: z_min {NUMBER} m, lowest height {NUMBER}", out)
    assert z_toml - 1e-3 <= low_toml < z_toml + 0.01  # pressed down onto the limit, not past
    assert z_obj - 1e-3 <= low_obj < z_obj + 0.01
    assert "python:lwr_link_7" in out and "above_0_47:lwr_link_7" in out
