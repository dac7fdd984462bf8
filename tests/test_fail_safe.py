"""The fail-safe stop: when the supervisor cannot find a safe torque it brakes and holds the
arm within its torque and torque-rate limits, says so in the report, and never passes the
nominal torque through."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import invqp
from invqp.constraints.base import Constraint, ConstraintTerms, CycleContext
from invqp.sim.plants.pinocchio import PinocchioPlant
from invqp.supervisor.fail_safe import FailSafeStop

URDF = Path(__file__).resolve().parents[1] / "robots" / "lwr4plus" / "lwr4plus.urdf"
Q0 = np.array([0.0, -0.5236, 0.0, 1.0472, 0.0, -1.5708, 0.0])
HOLD = dict(
    inertial_damping=2.0,
    nullspace_stiffness=[50.0] * 6 + [1.0],
    nullspace_damping=[5.0] * 4 + [0.5, 0.5, 0.01],
)


@pytest.fixture(scope="module")
def robot() -> invqp.RobotModel:
    return invqp.RobotModel(URDF)


def controller() -> invqp.CartesianImpedance:
    return invqp.CartesianImpedance("lwr_link_7", 300.0, 100.0, **HOLD)  # type: ignore[arg-type]


def test_contradicting_hard_rows_stop_instead_of_passing_the_nominal_through(
    robot: invqp.RobotModel,
) -> None:
    """Plain, |τ| ≤ 5 Nm and |τ̇| ≤ 100 Nm/s after the drive applied 8 Nm: no torque meets
    both; the status is "failed", the torque moves by at most the rate limit from the
    applied one (not to the 52 Nm nominal), and later cycles are "stopping"."""
    limits = [invqp.TorqueConstraint(max_torque=5.0), invqp.TorqueRateConstraint(max_rate=100.0)]
    sup = invqp.PlainInvarianceControl(robot, controller(), limits, dt=0.002)
    dq = np.zeros(robot.n)
    sup.step(0.0, Q0, dq)
    sup.record_applied(np.full((1, robot.n), 8.0))
    tau, rep = sup.step(0.002, Q0, dq)
    assert rep.status == "failed"
    assert rep.stop_reason is not None and "contradict" in rep.stop_reason
    assert sup.stopped and sup.stopped_at == pytest.approx(0.002)
    assert np.abs(rep.tau_no).max() > 20.0  # the nominal it did not apply
    assert np.abs(tau - 8.0).max() <= 100.0 * 0.002 + 1e-12
    previous = tau
    for k in range(2, 200):
        tau, rep = sup.step(0.002 * k, Q0, dq)
        assert rep.status == "stopping"
        assert np.abs(tau - previous).max() <= 0.2 + 1e-12
        previous = tau
    # the braking torque is clipped to the torque limit once the ramp reaches it
    assert np.abs(tau).max() <= 5.0 + 1e-12


def test_a_joint_beyond_its_stop_speed_stops_and_names_the_joint(robot: invqp.RobotModel) -> None:
    """A measured joint speed above stop_speed × the URDF velocity limit is a state beyond
    recovery: "failed", the joint named in the reason."""
    ball = invqp.Obstacle("ball", invqp.Sphere(0.2), invqp.Static([0.6, 0.6, 0.4]))
    ee = invqp.RobotBody("ee", "lwr_link_7", invqp.Sphere(0.1))
    sup = invqp.AugmentedInvarianceControl(
        robot, controller(), [invqp.DistanceConstraint([ee])], [ball], dt=0.002
    )
    dq = np.zeros(robot.n)
    assert sup.step(0.0, Q0, dq)[1].status == "ok"
    dq[5] = 1.6 * robot.velocity_limit[5]
    _, rep = sup.step(0.002, Q0, dq)
    assert rep.status == "failed"
    assert robot.joint_names[5] in (rep.stop_reason or "")
    sup.reset()
    assert not sup.stopped and sup.step(0.0, Q0, np.zeros(robot.n))[1].status == "ok"


class NaNAfter(Constraint):
    """A user constraint whose terms turn NaN after `t_bad` [s] (a numerical failure)."""

    def __init__(self, t_bad: float) -> None:
        super().__init__("nan_after", None, 3)
        self.t_bad = t_bad
        self.row_names = ["nan_after:0"]
        self.frames: list[int] = []

    def bind(self, robot: invqp.RobotModel, obstacles: object) -> None:
        pass

    def terms(self, ctx: CycleContext) -> ConstraintTerms:
        r = self.relative_degree(ctx.degree)
        value = np.nan if ctx.t >= self.t_bad else -1.0
        d = np.zeros((1, r))
        d[0, 0] = value
        return ConstraintTerms(d, np.zeros((1, ctx.robot.n)), np.array([value]))


@pytest.mark.parametrize("degree", [0, 1])
def test_brakes_then_holds_within_limits_in_closed_loop(
    robot: invqp.RobotModel, degree: int
) -> None:
    """A numerical failure mid-motion: the arm, moving at ~0.4 rad/s, is braked below
    hold_speed within 0.5 s and then held (drift < 1 cm at the end effector over 1.2 s),
    the torque stays within the URDF efforts and moves at most 10⁴ Nm/s; augmented, the
    torque is continuous (each cycle's ramp starts where the last ended)."""
    sup = invqp.Supervisor(robot, controller(), [NaNAfter(0.3)], degree=degree, dt=0.002)
    fid = robot.frame_id("lwr_link_7")
    start = robot.frame_placement(Q0, fid)[0]
    sup.controller.target = start + np.array([0.0, 0.25, -0.1])  # 27 cm away: the arm moves
    plant = PinocchioPlant(robot, Q0, 500.0, substeps=4)
    statuses, torques, speeds, ends = [], [], [], []
    for _k in range(1000):
        t, q, dq = plant.measure()
        tau, rep = sup.step(t, q, dq)
        statuses.append(rep.status)
        torques.append(rep.torque_coefficients.copy())
        speeds.append(np.abs(dq).max())
        ends.append(robot.frame_placement(q, fid)[0])
        plant.apply(tau, coefficients=rep.torque_coefficients)
    first = statuses.index("failed")
    assert first == 150 and set(statuses[first + 1 :]) == {"stopping"}
    assert max(speeds[first - 5 : first]) > 0.2  # it was moving when it failed
    assert max(speeds[first + 250 :]) < 0.02  # braked within 0.5 s
    assert np.linalg.norm(ends[-1] - ends[first + 250]) < 0.01  # then held
    c = np.array(torques)
    start_of_cycle = c[:, 0]
    assert (np.abs(start_of_cycle[first:]).max(axis=0) <= robot.effort_limit + 1e-9).all()
    assert np.abs(np.diff(start_of_cycle[first:], axis=0)).max() <= 1.0e4 * 0.002 + 1e-9
    if degree:
        end_of_cycle = c[:, 0] + 0.002 * c[:, 1]
        assert np.allclose(end_of_cycle[first:-1], start_of_cycle[first + 1 :], atol=1e-9)


def test_stop_settings_are_checked(robot: invqp.RobotModel) -> None:
    """A braking rate outside the sampled-data stability range, a non-positive hold speed or
    stop speed are refused with InvalidInput naming the setting."""
    with pytest.raises(invqp.InvalidInput, match="braking_rate"):
        FailSafeStop(robot, 0.002, braking_rate=1500.0)
    with pytest.raises(invqp.InvalidInput, match="hold_speed"):
        FailSafeStop(robot, 0.002, hold_speed=0.0)
    with pytest.raises(invqp.InvalidInput, match="stop_speed"):
        invqp.Supervisor(robot, controller(), [], stop_speed=-1.0)


def test_weight_default_and_euclidean_name(robot: invqp.RobotModel) -> None:
    """The Python default of the QP norm is the scene files' (M⁻¹), and "euclidean" names
    the paper's norm (None too)."""
    assert invqp.Supervisor(robot, controller(), []).weight == "inverse_inertia"
    assert invqp.Supervisor(robot, controller(), [], weight="euclidean").weight == "euclidean"
    assert invqp.Supervisor(robot, controller(), [], weight=None).weight == "euclidean"
    with pytest.raises(invqp.InvalidInput, match="weight"):
        invqp.Supervisor(robot, controller(), [], weight="inertia")


@pytest.mark.parametrize("degree", [0, 1])
def test_a_solver_that_raises_a_linear_algebra_error_stops_the_arm(
    robot: invqp.RobotModel, degree: int
) -> None:
    """A QP backend whose KKT solve raises numpy's LinAlgError (seen on a fuzzed SO-101)
    does not crash the control loop: the cycle starts the fail-safe stop and names the
    numerical failure, and the torque stays finite."""
    ball = invqp.Obstacle("ball", invqp.Sphere(0.2), invqp.Static([0.45, 0.0, 0.75]))
    ee = invqp.RobotBody("ee", "lwr_link_7", invqp.Sphere(0.1))
    sup = invqp.Supervisor(
        robot, controller(), [invqp.DistanceConstraint([ee])], [ball], degree=degree
    )
    tau, rep = sup.step(0.0, Q0, np.zeros(robot.n))
    assert rep.status in ("ok", "relaxed", "recovering") and np.isfinite(tau).all()

    def singular(*args: object, **kwargs: object) -> None:
        raise np.linalg.LinAlgError("Singular matrix")

    sup.qp.solve = singular  # type: ignore[method-assign]
    tau, rep = sup.step(0.002, Q0, np.zeros(robot.n))
    assert rep.status == "failed" and sup.stopped
    assert rep.stop_reason is not None and "Singular matrix" in rep.stop_reason
    assert np.isfinite(tau).all()


def test_a_plain_correction_predicted_to_spin_a_joint_names_it(robot: invqp.RobotModel) -> None:
    """spun_by_correction: a torque that, held over the cycle, takes the last joint beyond
    stop_speed × its velocity limit by the next sample is refused with the joint named; the
    same torque as the nominal, a torque that slows it, and stop_speed=None are not."""
    from invqp.supervisor.stopping import spun_by_correction

    sup = invqp.PlainInvarianceControl(robot, controller(), [], dt=0.002)
    dq = np.zeros(robot.n)
    dyn = robot.dynamics(Q0, dq)
    j = robot.n - 1
    limit = sup.stop_speed * robot.velocity_limit[j]
    accel = np.zeros(robot.n)
    accel[j] = 2.0 * limit / sup.dt  # twice the stop speed after one cycle
    u = dyn.nle + dyn.M @ accel
    reason = spun_by_correction(sup, dyn, dq, u, dyn.nle)
    assert reason is not None and robot.joint_names[j] in reason and "next sample" in reason
    assert spun_by_correction(sup, dyn, dq, u, u) is None  # the nominal would do the same
    assert spun_by_correction(sup, dyn, dq, dyn.nle - dyn.M @ accel / 4.0, dyn.nle) is None
    free = invqp.PlainInvarianceControl(robot, controller(), [], dt=0.002, stop_speed=None)
    assert spun_by_correction(free, dyn, dq, u, dyn.nle) is None


def test_a_plain_correction_that_would_spin_a_light_wrist_stops_the_arm() -> None:
    """tests/scenes/spun_wrist_ur10.toml (fuzz seed 2030, sample 5): the plain supervisor's
    correction for a distance row asks the UR10's light wrist_3 for a torque step that
    would spin it to about 100 rad/s by the next sample (at 0.80 s before rows outside
    their set were restored, `InvariancePolicy._restore`, at 0.89 s since); the plant
    diverged there. The fail-safe stop starts at that cycle, names the joint, and the run
    does not diverge."""
    scene = invqp.load_scene(Path(__file__).resolve().parent / "scenes" / "spun_wrist_ur10.toml")
    result = invqp.simulate(scene, supervisor="plain", progress=False, duration=1.0)
    m = result.metrics
    assert m["diverged_at_s"] is None
    assert m["stopped_at_s"] == pytest.approx(0.89, abs=0.01)
    assert "wrist_3_joint" in m["stop_reason"] and "next sample" in m["stop_reason"]
    assert np.isfinite(result.log["dq"]).all() and np.abs(result.log["dq"]).max() < 10.0


def test_an_augmented_ramp_predicted_to_spin_a_joint_names_it(robot: invqp.RobotModel) -> None:
    """spun_by_correction, augmented: the cycle's torque is the chain's ramp τ_c + s u, of
    mean τ_c + Δt/2 u; a ramp whose mean takes the last joint beyond stop_speed × its
    limit by the next sample is refused with the joint named, the same ramp under the
    nominal input is not, nor a chain holding the joint still."""
    from invqp.supervisor.stopping import spun_by_correction

    ee = invqp.RobotBody("ee", "lwr_link_7", invqp.Sphere(0.1))
    ball = invqp.Obstacle("ball", invqp.Sphere(0.2), invqp.Static([0.6, 0.6, 0.4]))
    sup = invqp.AugmentedInvarianceControl(
        robot, controller(), [invqp.DistanceConstraint([ee])], [ball], dt=0.002
    )
    dq = np.zeros(robot.n)
    sup.step(0.0, Q0, dq)  # the chain starts
    dyn = robot.dynamics(Q0, dq)
    assert sup.chain.values is not None
    sup.chain.values[0] = dyn.nle  # τ_c holds the arm: q̈ = 0
    j = robot.n - 1
    accel = np.zeros(robot.n)
    accel[j] = 2.0 * sup.stop_speed * robot.velocity_limit[j] / sup.dt
    rate = 2.0 / sup.dt * (dyn.M @ accel)  # mean τ_c + Δt/2 · rate = nle + M accel
    reason = spun_by_correction(sup, dyn, dq, rate, np.zeros(robot.n))
    assert reason is not None and robot.joint_names[j] in reason
    assert spun_by_correction(sup, dyn, dq, rate, rate) is None
    assert spun_by_correction(sup, dyn, dq, np.zeros(robot.n), np.zeros(robot.n)) is None


def test_the_spin_prediction_is_the_models_next_sample(robot: invqp.RobotModel) -> None:
    """spun_by_correction predicts q̇(t + Δt) = q̇ + Δt M⁻¹(τ̄ − nle), τ̄ the ramp's mean
    τ_c + Δt/2 u, from a moving arm whose τ_c does not hold it: a ramp that takes the last
    joint 1 % beyond stop_speed × its limit is refused, 1 % within it is not."""
    from invqp.supervisor.stopping import spun_by_correction

    ee = invqp.RobotBody("ee", "lwr_link_7", invqp.Sphere(0.1))
    ball = invqp.Obstacle("ball", invqp.Sphere(0.2), invqp.Static([0.6, 0.6, 0.4]))
    sup = invqp.AugmentedInvarianceControl(
        robot, controller(), [invqp.DistanceConstraint([ee])], [ball], dt=0.002
    )
    dq = np.linspace(-0.3, 0.4, robot.n)
    sup.step(0.0, Q0, dq)
    dyn = robot.dynamics(Q0, dq)
    assert sup.chain.values is not None
    tau_c = dyn.nle + dyn.M @ np.linspace(20.0, -30.0, robot.n)  # q̈ of ±20–30 rad/s²
    sup.chain.values[0] = tau_c
    j, dt = robot.n - 1, sup.dt
    free = dq + dt * np.linalg.solve(dyn.M, tau_c - dyn.nle)  # under u = 0
    assert abs(free[j]) < sup.stop_speed * robot.velocity_limit[j] / 2
    for factor, refused in ((1.01, True), (0.99, False)):
        target = free.copy()
        target[j] = factor * sup.stop_speed * robot.velocity_limit[j]
        mean = dyn.nle + dyn.M @ ((target - dq) / dt)  # the mean torque that reaches it
        u = (mean - tau_c) * 2.0 / dt
        reason = spun_by_correction(sup, dyn, dq, u, np.zeros(robot.n))
        assert (reason is not None) == refused, (factor, reason)
