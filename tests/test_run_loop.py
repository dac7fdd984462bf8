"""The simulation loop's own work (issue 16, invqp/sim/runner.py, the MuJoCo plant's
`apply`): the shortcuts it takes give what the calls they replace gave, bit for bit, and
each obstacle's motion is evaluated once per control cycle."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

# invqp.sim.plants.mujoco first: on a headless machine it picks MUJOCO_GL=egl before mujoco loads
from invqp.sim.plants.mujoco import MujocoPlant, PlantOptions

# isort: split
from invqp.estimation.sensing import substep_torques
from invqp.exceptions import InvalidInput
from invqp.geometry.motions import Linear, ObstacleState
from invqp.robot.model import RobotModel
from invqp.scene.loader import load_scene
from invqp.sim.metrics import end_effector_forces
from invqp.sim.runner import DIVERGED_SPEED, _EndEffector, _sane, simulate

ROOT = Path(__file__).resolve().parents[1]
LWR_URDF = ROOT / "robots/lwr4plus/lwr4plus.urdf"
Q_READY = np.array([0.0, -0.5236, 0.0, 1.0472, 0.0, -1.5708, 0.0])


@pytest.fixture(scope="module")
def lwr() -> RobotModel:
    """The LWR 4+ model."""
    return RobotModel(LWR_URDF)


def test_end_effector_kinematics_are_the_model_methods_bit_for_bit(lwr: RobotModel) -> None:
    """The loop's one Jacobian pass gives RobotModel.frame_jacobian's linear rows,
    frame_placement's position and gravity exactly, at 200 random configurations, in
    whatever state the robot's data was left."""
    fid = lwr.frame_id("lwr_link_7")
    kin = _EndEffector(lwr, fid, model_gravity=True)
    no_g = _EndEffector(lwr, fid, model_gravity=False)
    rng = np.random.default_rng(7)
    jac, p = np.empty((3, lwr.n)), np.empty(3)
    for _ in range(200):
        q = rng.uniform(-3.0, 3.0, lwr.n)
        lwr.dynamics(rng.uniform(-3, 3, lwr.n), rng.uniform(-1, 1, lwr.n))  # other data
        g = kin.at(q, jac, p)
        assert g is not None
        assert np.array_equal(jac, lwr.frame_jacobian(q, fid)[:3])
        assert np.array_equal(p, lwr.frame_placement(q, fid)[0])
        assert np.array_equal(g, lwr.gravity(q))
        assert no_g.at(q, jac, p) is None


def test_logged_positions_and_forces_are_those_of_the_logged_states() -> None:
    """A run's log: p is frame_placement at each logged q and F the damped least-squares
    force of frame_jacobian and τ_c − g there, exactly (0.2 s of the paper scene)."""
    scene = load_scene(ROOT / "scenes/paper_lwr4.toml")
    result = simulate(scene, progress=False, duration=0.2)
    robot = scene.build_robot()
    fid = robot.frame_id("lwr_link_7")
    log = result.log
    p = np.array([robot.frame_placement(q, fid)[0] for q in log["q"]])
    jac = np.array([robot.frame_jacobian(q, fid)[:3] for q in log["q"]])
    effort = log["tau_c"] - np.array([robot.gravity(q) for q in log["q"]])
    assert len(log["t"]) == 100
    assert np.array_equal(log["p"], p)
    assert np.array_equal(log["F"], end_effector_forces(jac, effort))


@pytest.fixture(scope="module")
def plant(lwr: RobotModel) -> MujocoPlant:
    """A 4-substep MuJoCo plant of the LWR at the ready pose."""
    return MujocoPlant(lwr, [], 500.0, Q_READY, PlantOptions(physics_substeps=4))


@pytest.mark.parametrize("m", [1, 2, 3])
def test_substep_torques_of_the_plant_are_substep_torques(plant: MujocoPlant, m: int) -> None:
    """The plant's folded check gives substep_torques' (substeps, n) torques bit for bit
    for 1 to 3 coefficients, held exactly when no coefficient beyond the first is set."""
    rng = np.random.default_rng(m)
    for zero_rates in (False, True):
        c = rng.uniform(-50.0, 50.0, (m, plant.n)) * np.array([1.0, 300.0, 1e4])[:m, None]
        if zero_rates:
            c[1:] = 0.0
        got, held = plant._substep_torques(c[0].copy(), None, c)
        want = substep_torques(c[0], None, c, plant.n, plant.control_period, plant.substeps)
        assert np.array_equal(got, want)
        assert held == bool((want == want[0]).all()) == (m == 1 or zero_rates)


def test_plant_refuses_non_finite_torques_as_before(plant: MujocoPlant) -> None:
    """NaN or infinite coefficients or τ_c, and a wrong shape, are refused by name."""
    c = np.ones((2, plant.n))
    for bad, what in (
        (np.where(np.arange(plant.n) == 3, np.nan, 1.0), "coefficients"),
        (np.where(np.arange(plant.n) == 0, np.inf, 1.0), "coefficients"),
    ):
        with pytest.raises(InvalidInput, match=what):
            plant._substep_torques(np.ones(plant.n), None, np.stack((np.ones(plant.n), bad)))
    with pytest.raises(InvalidInput, match="tau_c"):
        plant._substep_torques(np.full(plant.n, np.nan), None, c)
    with pytest.raises(InvalidInput, match="coefficients"):
        plant._substep_torques(np.ones(plant.n), None, np.ones((2, plant.n + 1)))
    # torques beyond 1e154 are not refused: the full check passes them, as before
    big = np.full((1, plant.n), 1e200)
    got, held = plant._substep_torques(big[0], None, big)
    assert held and np.array_equal(got, np.tile(big, (4, 1)))


def test_sane_is_the_finite_and_speed_check() -> None:
    """`_sane` is finite q and q̇ with every |q̇_i| < DIVERGED_SPEED, at the edges too."""
    q = np.zeros(7)

    def reference(q: np.ndarray, dq: np.ndarray) -> bool:
        finite = math.isfinite(q.dot(q) + dq.dot(dq))
        return finite and float(np.abs(dq).max()) < DIVERGED_SPEED

    below = np.nextafter(DIVERGED_SPEED, 0.0)
    cases = [
        np.zeros(7),
        np.full(7, below),  # |q̇|² far above the square, every joint below
        np.r_[DIVERGED_SPEED, np.zeros(6)],
        np.r_[-below, np.zeros(6)],
        np.r_[np.nan, np.zeros(6)],
        np.r_[np.inf, np.zeros(6)],
        np.full(7, 0.99 * DIVERGED_SPEED / math.sqrt(7)),
    ]
    for dq in cases:
        assert _sane(q, dq) == reference(q, dq), dq
    assert not _sane(np.r_[np.nan, np.zeros(6)], np.zeros(7))


@dataclass(frozen=True)
class CountedLinear(Linear):
    """A constant velocity that counts its evaluations (not a Linear by exact type, so the
    obstacle table evaluates it by `state`)."""

    calls: list[float] | None = None

    def state(self, t: float) -> ObstacleState:
        assert self.calls is not None
        self.calls.append(t)
        return super().state(t)


def test_each_obstacle_motion_is_evaluated_once_per_cycle() -> None:
    """Over N cycles the obstacle's motion is evaluated once when the plant's MJCF places
    its body, then N + 1 times, at t = 0 and at the end of every cycle: the plant's
    evaluation serves the supervisor, the log and the true values (none evaluates it
    again), and the log holds those positions."""
    scene = load_scene(ROOT / "scenes/paper_lwr4.toml")
    ball = scene.obstacles[0]
    motion = ball.motion
    assert isinstance(motion, Linear)
    calls: list[float] = []
    ball.motion = CountedLinear(motion.start, motion.velocity, calls)
    result = simulate(scene, progress=False, duration=0.1)
    n = len(result.log["t"])
    assert n == 50
    dt = 1.0 / scene.control_rate
    assert calls == [0.0] + [k * dt for k in range(n + 1)]
    positions = np.array([motion.state(t).position for t in result.log["t"]])
    assert np.array_equal(result.log["obstacles"][:, 0], positions)


def test_log_npz_deflates_what_shrinks_and_reads_back_equal(tmp_path: Path) -> None:
    """log.npz deflates the near-constant columns (flags, zeros, statuses, time) and stores
    the noisy ones, a column at rest over its first samples too; numpy.load gives every
    array back equal, and the zip's CRCs check."""
    import zipfile

    from invqp.sim.result import ConstraintRows, Result

    rng = np.random.default_rng(3)
    n = 20_000
    # at rest over its first quarter (more than a first 64 KB would show), noisy after
    settling = np.concatenate((np.zeros(n // 4), rng.normal(size=n - n // 4)))
    log = {
        "t": np.arange(n) * 0.002,
        "noisy": rng.normal(size=(n, 7)),
        "settling": settling,  # the sample spans it: stored
        "active": np.zeros((n, 3), bool),
        "slack": np.zeros((n, 3)),
        "status": np.zeros(n, np.int8),
        "empty": np.zeros((0, 3)),
    }
    result = Result("s", "augmented", {"scene": "s"}, log, ["a:0", "a:1", "a:2"], [0, 1, 2])
    result.constraints = [ConstraintRows("a", "m", 0, 3)]
    out = result.save(tmp_path / "run")
    with zipfile.ZipFile(out / "log.npz") as z:
        assert z.testzip() is None
        kinds = {i.filename: i.compress_type for i in z.infolist()}
    stored = {name for name, kind in kinds.items() if kind == zipfile.ZIP_STORED}
    assert {"noisy.npy", "settling.npy"} <= stored
    assert not {"active.npy", "slack.npy", "status.npy", "t.npy"} & stored
    back = Result.load(out)
    assert back.log.keys() == log.keys()
    for key, value in log.items():
        assert back.log[key].dtype == value.dtype and np.array_equal(back.log[key], value)
    assert back.row_names == result.row_names and back.constraints == result.constraints
