"""Regressions of issue 14, item 2: relative-degree-1 rows that never contradict each other,
rows a correction pushes across, closest-feature switches safe by default. The scenes are
written from the issue's description (tests/scenes/rows_*.toml), not copied."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import Any

import numpy as np

import invqp
from invqp.invariance.policy import lookahead_policy
from invqp.scene import load_scene
from invqp.sim.result import Result
from invqp.sim.runner import simulate

SCENES = Path(__file__).resolve().parent / "scenes"
UR10 = SCENES / "rows_ur10.toml"
LWR4_SPHERES = SCENES / "rows_lwr4_spheres.toml"
DT = 0.002
TAYLOR = np.array([DT**i / math.factorial(i) for i in range(4)])


def _speed_excess(result: Result) -> float:
    """Largest joint speed beyond its limit [rad/s] (the joint_speed rows' true h)."""
    cols = [i for i, n in enumerate(result.row_names) if n.startswith("joint_speed:")]
    return float(result.log["h_true"][:, cols].max())


def _relaxed_torque_step(result: Result) -> float:
    """Largest torque step [Nm] into or out of a relaxed cycle (0 without relaxation)."""
    tau, relaxed = result.log["tau_c"], result.log["relaxed"]
    steps = np.abs(np.diff(tau, axis=0)).max(axis=1)
    near = relaxed[1:] | relaxed[:-1]
    return float(steps[near].max()) if near.any() else 0.0


def _check_run(result: Result) -> None:
    """The issue's targets: no divergence or stop, ≤ 1 mm, joint speed ≤ 0.05 rad/s over
    its limit, no torque step above 20 Nm from a relaxation."""
    m = result.metrics
    assert m["diverged_at_s"] is None
    assert m.get("stopped_at_s") is None, m["warnings"]
    assert m["max_violation_m"] <= 1e-3
    assert _speed_excess(result) <= 0.05
    assert _relaxed_torque_step(result) <= 20.0


def test_both_speed_bounds_of_a_joint_hold_together() -> None:
    """A joint at −1.01 rad/s (limit 1) that the nominal accelerates by 1200 rad/s²: the
    lookahead activates its upper row at h = −2.01, whose bound −h/Δt = 1005 rad/s² leaves
    room for the lower row's q̈ ≥ 1 (with (26), q̈ ≤ 0 and q̈ ≥ 1 contradicted)."""
    dq = -1.01
    d = np.array([[dq - 1.0], [-dq - 1.0]])  # upper, lower rows of q̇ ∈ [−1, 1]
    z_no = np.array([1200.0, -1200.0])  # q̈_no and −q̈_no
    phi, res = lookahead_policy(d, d, z_no, -1.0, TAYLOR)
    assert res.active.all() and phi[0] < -2.0 < 0.0 < phi[1]
    upper, lower = res.z_c  # q̈ ≤ upper and −q̈ ≤ lower
    np.testing.assert_allclose(upper, (1.0 - dq) / DT, rtol=1e-12)
    assert lower <= -1.0  # the lower row still decelerates at γ
    assert -lower <= upper  # a q̈ meets both
    _, old = lookahead_policy(d, d, z_no, -1.0, None)  # (26) at the samples only
    assert not old.active[0]  # without lookahead the upper row is not even active


def test_speed_row_bound_is_continuous_across_its_boundary() -> None:
    """The degree-1 bound is continuous in h (−h/Δt inside, max(γ, −h/Δt) outside) and
    equals z_no where the lookahead starts to activate the row."""
    h = np.array([-1e-9, 0.0, 1e-9, -0.02, 0.001, 0.01])
    z_no = np.full(6, 1e4)
    _, res = lookahead_policy(h[:, None], h[:, None], z_no, -1.0, TAYLOR)
    assert res.active.all()
    np.testing.assert_allclose(res.z_c[:3], [5e-7, 0.0, -5e-7], atol=1e-15)
    assert res.z_c[3] == 10.0 and res.z_c[4] == -0.5 and res.z_c[5] == -1.0
    edge = np.array([[-0.02]])  # activated exactly where h + Δt z_no = 0
    _, at = lookahead_policy(edge, edge, np.array([10.0]), -1.0, TAYLOR)
    assert at.active[0] and at.z_c[0] == 10.0


def test_switch_safe_is_the_default() -> None:
    """DistanceConstraint, ApproachSpeedConstraint and scene files fade the curvature term
    at feature switches unless told otherwise."""
    body = [invqp.RobotBody("b", "lwr_link_7", invqp.Capsule(0.05, 0.1))]
    assert invqp.DistanceConstraint(body).pairs.switch_safe
    assert invqp.ApproachSpeedConstraint(body, 0.5).pairs.switch_safe
    assert not invqp.DistanceConstraint(body, switch_safe=False).pairs.switch_safe
    sup = load_scene(UR10).build_supervisor("augmented", None, {}, ())
    assert sup is not None
    assert all(c.pairs.switch_safe for c in sup.constraints if hasattr(c, "pairs"))


def test_ur10_ball_along_the_forearm_augmented() -> None:
    """UR10, a ball sliding from the forearm capsule's cap to its side: augmented within
    1 mm (10.6 mm with the exact d̈, switch_safe = false)."""
    _check_run(simulate(load_scene(UR10), "augmented", progress=False, duration=3.0))


def test_ur10_ball_along_the_forearm_plain() -> None:
    """The same UR10 scene with a ball twice as fast: plain within 1 mm, wrist speeds
    within 0.05 rad/s of 1 rad/s, no relaxation torque steps."""
    data: dict[str, Any] = tomllib.loads(UR10.read_text())
    motion = data["obstacles"][0]["motion"]
    motion["velocity"] = [0.5 / 0.3 * v for v in motion["velocity"]]
    result = simulate(load_scene(UR10, data), "plain", progress=False, duration=2.0)
    _check_run(result)
    assert result.metrics["first_activation_s"] is not None


def test_lwr4_twelve_spheres_plain() -> None:
    """LWR4+, 12 spheres on 4 links, three moving obstacles and a table, joint speed
    ≤ 1 rad/s, torque limits: plain within 1 mm and 0.05 rad/s, no relaxation (before:
    joint 5's two speed rows relaxed with slack 985, then joint 6 driven 0.2–3.8 rad/s past
    its limit by the collision corrections)."""
    result = simulate(load_scene(LWR4_SPHERES), "plain", progress=False, duration=3.0)
    _check_run(result)
    assert result.metrics["relaxed_cycles"] == 0
    active = result.log["active"].any(axis=0)
    hit = {n.split(":")[0] for n, a in zip(result.row_names, active, strict=True) if a}
    assert {"collision", "joint_speed"} <= hit  # the rows do interact
