"""Architecture rules that a refactoring must not break."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

SCRIPT = f"""
import sys
import numpy as np
import invqp
robot = invqp.RobotModel({str(ROOT / "robots/lwr4plus/lwr4plus.urdf")!r})
ball = invqp.Obstacle("ball", invqp.Sphere(0.2), invqp.Linear([0.59, -0.6, 0.42], [0, 0.1, 0]))
ee = invqp.RobotBody("ee", "lwr_link_7", invqp.Sphere(0.1))
sup = invqp.AugmentedInvarianceControl(
    robot, invqp.CartesianImpedance("lwr_link_7", 300.0, 100.0),
    [invqp.DistanceConstraint([ee])], [ball],
)
q = np.array([0.0, -0.5236, 0.0, 1.0472, 0.0, -1.5708, 0.0])
tau, report = sup.step(0.0, q, np.zeros(7))
assert np.isfinite(tau).all()
print("mujoco" in sys.modules)
"""


def test_supervisor_core_never_imports_mujoco() -> None:
    """Building and stepping a supervisor does not import MuJoCo (one plant among others)."""
    out = subprocess.run(
        [sys.executable, "-c", SCRIPT], capture_output=True, text=True, check=True, timeout=120
    )
    assert out.stdout.strip().splitlines()[-1] == "False"


def test_only_the_sim_package_imports_mujoco() -> None:
    """`import mujoco` appears only under invqp/sim/."""
    offenders = [
        p.relative_to(ROOT)
        for p in (ROOT / "invqp").rglob("*.py")
        if "sim" not in p.relative_to(ROOT / "invqp").parts[:1]
        and ("import mujoco" in p.read_text() or "from mujoco" in p.read_text())
    ]
    assert offenders == []


RUN_SCRIPT = f"""
import sys, tempfile
import invqp
from invqp.sim.result import Result
from invqp.sim.runner import simulate
scene = invqp.load_scene({str(ROOT / "scenes/paper_lwr4.toml")!r})
result = simulate(scene, "augmented", progress=False, duration=0.02)
with tempfile.TemporaryDirectory() as tmp:
    again = Result.load(result.save(tmp))
assert again.metrics == result.metrics and again.row_names == result.row_names
assert again.distance_columns == result.distance_columns
assert (again.log["q"] == result.log["q"]).all() and len(result.log["t"]) == 10
print(sorted(m for m in sys.modules if m == "invqp.sim.plots" or m.split(".")[0] == "matplotlib"))
"""


def test_runner_never_reaches_the_plots() -> None:
    """Simulating, saving and loading a run imports neither invqp.sim.plots nor matplotlib,
    and the loaded run equals the saved one."""
    out = subprocess.run(
        [sys.executable, "-c", RUN_SCRIPT], capture_output=True, text=True, timeout=300
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().splitlines()[-1] == "[]"
