"""Closed-loop behaviour of the supervisors on the LWR4+ integrated with Pinocchio alone."""

from __future__ import annotations

import numpy as np
import pytest
from lwr4 import HOLD, Q0, URDF

import invqp
from invqp.invariance.policy import shift_rows
from invqp.sim.plants.pinocchio import PinocchioPlant

DT = 0.002
SUBSTEPS = 8


def closed_loop(
    degree: int,
    duration: float,
    direction: np.ndarray,
    offset: np.ndarray,
    weight: str | None = "inverse_inertia",
) -> dict[str, np.ndarray]:
    """Simulate the ee sphere (r = 0.1 m) and a ball (r = 0.2 m) at 0.1 m/s; log h, τ_c."""
    robot = invqp.RobotModel(URDF)
    plant = PinocchioPlant(invqp.RobotModel(URDF), Q0, 1.0 / DT, substeps=SUBSTEPS)
    p0, _ = robot.frame_placement(Q0, "lwr_link_7")
    start = p0 + offset - 0.6 * direction
    ball = invqp.Obstacle("ball", invqp.Sphere(0.2), invqp.Linear(start, 0.1 * direction))
    ee = invqp.RobotBody("ee", "lwr_link_7", invqp.Sphere(0.1))
    sup = invqp.Supervisor(
        robot,
        invqp.CartesianImpedance("lwr_link_7", 300.0, 100.0, **HOLD),  # type: ignore[arg-type]
        [invqp.DistanceConstraint([ee])],
        [ball],
        degree=degree,
        dt=DT,
        backend="daqp",
        weight=weight,
    )
    N = int(duration / DT)
    hs, taus, active = np.empty(N), np.empty((N, 7)), np.zeros(N, bool)
    for k in range(N):
        t, q, dq = plant.measure()
        tau, rep = sup.step(t, q, dq)
        hs[k], taus[k], active[k] = rep.h[0], tau, rep.any_active
        plant.apply(tau, coefficients=rep.torque_coefficients)
    return {"h": hs, "tau": taus, "active": active}


@pytest.fixture(scope="module")
def passing_ball() -> dict[str, dict[str, np.ndarray]]:
    """Both supervisors on a ball passing 0.156 m below the ee (the paper's geometry)."""
    direction = np.array([0.0, 1.0, 0.0])
    offset = np.array([0.0, 0.0, -0.156])
    return {deg: closed_loop(deg, 10.0, direction, offset) for deg in (0, 1)}


@pytest.fixture(scope="module")
def head_on_ball() -> dict[int, dict[str, np.ndarray]]:
    """Both supervisors on a ball moving straight at the ee, slightly off-centre."""
    direction = np.array([-1.0, 0.0, 0.0])
    offset = np.array([0.0, 0.02, -0.05])
    return {deg: closed_loop(deg, 10.0, direction, offset) for deg in (0, 1)}


def _max_step(tau: np.ndarray) -> float:
    return float(np.abs(np.diff(tau, axis=0)).max())


@pytest.mark.parametrize("case", ["passing_ball", "head_on_ball"])
def test_plain_and_augmented_keep_the_distance(case: str, request: pytest.FixtureRequest) -> None:
    """Plain and augmented keep h ≤ 1 mm at 500 Hz, and the constraint really was active."""
    runs = request.getfixturevalue(case)
    for deg, run in runs.items():
        assert run["active"].any(), f"degree {deg}: the constraint never became active"
        assert run["h"].max() <= 1e-3, f"degree {deg}: max h = {run['h'].max():.2e} m"


@pytest.mark.parametrize("case", ["passing_ball", "head_on_ball"])
def test_augmented_torque_steps_ten_times_smaller(
    case: str, request: pytest.FixtureRequest
) -> None:
    """The augmented supervisor's largest torque step is at least 10x smaller than plain's."""
    runs = request.getfixturevalue(case)
    plain, aug = _max_step(runs[0]["tau"]), _max_step(runs[1]["tau"])
    assert aug * 10 <= plain, f"plain {plain:.3g} Nm vs augmented {aug:.3g} Nm"


def test_nominal_alone_would_violate() -> None:
    """Without correction the ball would push into the ee: the test scenario is not vacuous."""
    robot = invqp.RobotModel(URDF)
    p0, _ = robot.frame_placement(Q0, "lwr_link_7")
    start = p0 + np.array([0.0, 0.0, -0.156]) - 0.6 * np.array([0.0, 1.0, 0.0])
    t = np.linspace(0, 7, 701)
    centre = start[None] + 0.1 * t[:, None] * np.array([0.0, 1.0, 0.0])
    assert (0.3 - np.linalg.norm(centre - p0, axis=1)).max() > 0.1


def _paper_supervisor(degree: int, **kwargs: object) -> invqp.Supervisor:
    robot = invqp.RobotModel(URDF)
    p0, _ = robot.frame_placement(Q0, "lwr_link_7")
    ball = invqp.Obstacle(
        "ball", invqp.Sphere(0.2), invqp.Linear(p0 + [0.0, -0.6, -0.156], [0.0, 0.1, 0.0])
    )
    ee = invqp.RobotBody("ee", "lwr_link_7", invqp.Sphere(0.1))
    return invqp.Supervisor(
        robot, invqp.CartesianImpedance("lwr_link_7", 300.0, 100.0, **HOLD),  # type: ignore[arg-type]
        [invqp.DistanceConstraint([ee])], [ball], degree=degree, dt=DT, **kwargs,  # type: ignore[arg-type]
    )  # fmt: skip


def test_lookahead_shift_is_the_taylor_step_of_a_constant_top_derivative() -> None:
    """The lookahead's derivatives one period ahead are exact when h⁽ʳ⁾ = z_no is constant."""
    sup = _paper_supervisor(1)
    d = np.array([[-0.01, 0.2, -0.5], [0.003, -0.1, 0.4]])
    z = np.array([2.0, -3.0])
    s = DT
    expected = np.column_stack(
        (
            d[:, 0] + d[:, 1] * s + d[:, 2] * s**2 / 2 + z * s**3 / 6,
            d[:, 1] + d[:, 2] * s + z * s**2 / 2,
            d[:, 2] + z * s,
        )
    )
    np.testing.assert_allclose(shift_rows(d, z, sup.policy.taylor), expected, rtol=1e-14)


def test_values_equal_the_step_report() -> None:
    """Supervisor.values(t, q, q̇) gives the h the step reports for the same state (the
    drive's torque rows at the torque the step applied)."""
    sup = _paper_supervisor(0)
    q, dq = Q0 + 0.01, np.full(7, 0.05)
    tau, rep = sup.step(3.0, q, dq)
    assert any(name.startswith("drive_torque:") for name in sup.row_names)
    np.testing.assert_allclose(sup.values(3.0, q, dq, tau=tau), rep.h, rtol=1e-12)


def test_measured_nominal_rate_is_the_backward_difference() -> None:
    """nominal_rate='measured' uses (τ_no,k − τ_no,k−1)/Δt for τ̇_no in (27)."""
    sup = _paper_supervisor(1, nominal_rate="measured", implicit_nominal=False)
    q0, q1 = Q0.copy(), Q0 + 1e-3
    _, r0 = sup.step(0.0, q0, np.zeros(7))
    tau0 = r0.tau_no
    chain = sup.chain.values.copy()
    _, r1 = sup.step(DT, q1, np.zeros(7))
    rate = (r1.tau_no - tau0) / DT
    expected = rate - sup.gains[0] * (chain[0] - r1.tau_no)
    np.testing.assert_allclose(r1.u_no, expected, rtol=1e-10, atol=1e-10)


def test_options_held_by_the_parts_cannot_disagree_with_them() -> None:
    """A supervisor's options read through to the part that uses them: `lookahead` set on
    the supervisor reaches its policy, and an option the parts derive state from at
    construction (e.g. `recovery_rate`, `gains`) refuses to be set rather than be ignored."""
    robot = invqp.RobotModel(URDF)
    ctrl = invqp.CartesianImpedance("lwr_link_7", 300.0, 100.0)
    sup = invqp.AugmentedInvarianceControl(robot, ctrl, [], recovery_rate=2.0)
    assert sup.lookahead is True and sup.policy.lookahead is True
    sup.lookahead = False
    assert sup.policy.lookahead is False
    assert sup.recovery_rate == 2.0 and sup.policy.recovery_rate == 2.0
    for name in ("recovery_rate", "gains", "implicit_nominal", "stale_decay", "stopped"):
        with pytest.raises(AttributeError, match=name):
            setattr(sup, name, 1.0)
    assert sup.stopped is False and sup.stop_reason is None and sup.stopped_at is None


def test_the_reported_cycle_time_includes_the_making_of_the_report(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """StepReport.cycle_time_s is taken after the report is made: a report that takes 5 ms
    to make shows in it, and it never exceeds the step's wall time measured outside."""
    import time

    import invqp.supervisor.supervisor as module

    robot = invqp.RobotModel(URDF)
    ee = invqp.RobotBody("ee", "lwr_link_7", invqp.Sphere(0.1))
    ball = invqp.Obstacle("ball", invqp.Sphere(0.2), invqp.Static([0.6, 0.6, 0.4]))
    ctrl = invqp.CartesianImpedance("lwr_link_7", 300.0, 100.0, **HOLD)  # type: ignore[arg-type]
    sup = invqp.AugmentedInvarianceControl(
        robot, ctrl, [invqp.DistanceConstraint([ee])], [ball], dt=DT
    )
    made = module.supervised_report

    def slow(*args: object) -> object:
        time.sleep(0.005)
        return made(*args)  # type: ignore[arg-type]

    monkeypatch.setattr(module, "supervised_report", slow)
    t0 = time.perf_counter()
    _, rep = sup.step(0.0, Q0, np.zeros(robot.n))
    wall = time.perf_counter() - t0
    assert 0.005 <= rep.cycle_time_s <= wall
