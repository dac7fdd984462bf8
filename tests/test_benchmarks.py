"""The benchmarks' own correctness: the lean floor's terms, cycle.py's records, report.py."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

import cycle  # noqa: E402
import floor  # noqa: E402
import report  # noqa: E402


@pytest.fixture(scope="module")
def floor_checks() -> dict:
    """The floor's self-checks at its check state."""
    return floor.Floor().checks()


def test_floor_rate_and_drift_match_finite_differences(floor_checks: dict) -> None:
    """The floor's ḋ and drift n·(J̇_p q̇) agree with central differences to 1e-6 relative."""
    assert floor_checks["ddot_max"] > 1e-2 and floor_checks["drift_max"] > 1e-2
    assert floor_checks["ddot_fd_error"] < 1e-6 * floor_checks["ddot_max"]
    assert floor_checks["drift_fd_error"] < 1e-6 * floor_checks["drift_max"]


def test_floor_lean_glue_and_qp_solution_are_right(floor_checks: dict) -> None:
    """The timed lean glue equals the naive one, and daqp's τ solves the QP (KKT, quadprog)."""
    assert floor_checks["lean_vs_naive_error"] < 1e-9
    assert floor_checks["qp_exitflag"] == 1 and floor_checks["qp_active_rows"] >= 1
    assert floor_checks["qp_kkt_residual"] < 1e-8
    assert floor_checks["qp_vs_quadprog_error"] < 1e-8


def test_cycle_run_420_layout_has_420_rows_and_floor_ratios() -> None:
    """cycle.run on 42 spheres × 10 obstacles yields a record of 420 distance rows (plus
    the 28 of the drive's torque and torque-rate limits the augmented supervisor adds) with
    the floor's ratios, and the arm spheres sit on the seven links."""
    spheres = cycle.arm_spheres(cycle.invqp.RobotModel(cycle.URDF), 42)
    assert len(spheres) == 42 and {f for f, _, _ in spheres} == {
        f"lwr_link_{i}" for i in range(1, 8)
    }
    step = floor.floor_cycle()
    rec = cycle.run(42, 10, 1, "daqp", cycles=10, warmup=2, floor=step)
    assert rec["constraints"] == 420 and rec["rows"] == 420 + 2 * 7 + 2 * 7
    keys = ("median_us", "p99_us", "cpu_p99_us", "floor_median_us", "ratio_p99", "ratio_cpu_p99")
    for key in (*keys, "cycle_time_median_us"):
        assert np.isfinite(rec[key]) and rec[key] > 0, key
    assert rec["ratio_median"] == pytest.approx(rec["median_us"] / rec["floor_median_us"], 1e-2)


def test_report_renders_ratio_to_the_pooled_floor() -> None:
    """report.render computes a record's ratio to the run's floor and judges the 10-row
    target with it."""
    records = [
        {"kind": "floor", "median_us": 100.0, "p99_us": 200.0, "cycles": 10},
        {
            "supervisor": "augmented",
            "backend": "daqp",
            "observer": "none",
            "constraints": 10,
            "layout": "10 spheres x 1 obstacles",
            "median_us": 137.0,
            "p99_us": 512.0,
            "active_fraction": 0.5,
        },
    ]
    text = report.render(records, plot_name=None, history="## History\n\nold notes\n")
    row = next(line for line in text.splitlines() if line.startswith("| augmented | daqp"))
    assert "| 1.37 | 2.56 |" in row
    assert "| augmented, 10 constraints: median ≤ 1.5× the floor's | **met** |" in text
    assert "| augmented, 10 constraints: p99 ≤ 2× the floor's p99 | **missed** |" in text
    assert text.rstrip().endswith("old notes")


def test_breakdown_parts_add_up_to_the_step(capsys: pytest.CaptureFixture[str]) -> None:
    """breakdown.py's parts and its remainder add up to the mean step, every timed part is
    called each cycle, and report.py renders them as a table."""
    import json

    import breakdown

    breakdown.main(["--cycles", "150", "--warmup", "20"])
    out = json.loads(capsys.readouterr().out)
    parts = {p["part"]: p for p in out["parts"]}
    total = sum(p["mean_us_per_cycle"] for p in out["parts"])
    assert total == pytest.approx(out["step_mean_us"], abs=0.05)
    assert parts["dynamics pass (ABA derivatives, crba)"]["calls_per_cycle"] == 1.0
    assert parts["frame jets (compiled kinematics)"]["mean_us_per_cycle"] > 0.0
    table = report.breakdown_table(out)
    assert "| frame jets (compiled kinematics) | 1 |" in table
