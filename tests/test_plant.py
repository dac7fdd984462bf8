"""Tests of the MuJoCo plant (invqp/sim/plants/mujoco.py) against the Pinocchio model."""

from __future__ import annotations

import copy
import importlib.util
import logging
import os
import subprocess
import sys
import sysconfig
from pathlib import Path

import numpy as np
import pytest

if importlib.util.find_spec("mujoco") is None:
    pytest.skip("mujoco is not installed (pip install -e '.[sim]')", allow_module_level=True)

# invqp.sim.plants.mujoco first: on a headless machine it picks MUJOCO_GL=egl before mujoco loads
from invqp.sim.plants.mujoco import MujocoPlant, PlantOptions, resolve_mesh_file  # noqa: E402, I001
import mujoco  # noqa: E402

from invqp.exceptions import InvalidInput, UnknownName  # noqa: E402
from invqp.geometry import (  # noqa: E402
    Box,
    Capsule,
    Circular,
    ConvexMesh,
    Cylinder,
    HalfSpace,
    Linear,
    Obstacle,
    Sphere,
    Static,
)
from invqp.robot.model import RobotModel  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
LWR_URDF = ROOT / "robots" / "lwr4plus" / "lwr4plus.urdf"
Q_READY = np.array([0.0, -0.5236, 0.0, 1.0472, 0.0, -1.5708, 0.0])
PANDA_Q0 = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
PANDA_LOCKED = {"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0}
RATE = 500.0


def panda_urdf() -> Path:
    """panda.urdf of the example-robot-data wheel (cmeel layout), or a test failure."""
    roots = {Path(sysconfig.get_paths()[k]) for k in ("purelib", "platlib")}
    rel = Path("cmeel.prefix/share/example-robot-data/robots/panda_description/urdf/panda.urdf")
    for root in sorted(roots):
        if (root / rel).is_file():
            return root / rel
    pytest.fail(
        f"example-robot-data is missing: no {rel} under {sorted(map(str, roots))}; "
        "install the test extras (pip install -e '.[test]', or make .venv)"
    )


@pytest.fixture(scope="module")
def lwr() -> RobotModel:
    return RobotModel(LWR_URDF)


@pytest.fixture(scope="module")
def panda() -> RobotModel:
    return RobotModel(panda_urdf(), locked_joints=PANDA_LOCKED)


def random_configurations(robot: RobotModel, k: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.uniform(robot.lower, robot.upper, size=(k, robot.n))


def holding_torque(robot: RobotModel, plant: MujocoPlant) -> np.ndarray:
    return robot.gravity(plant.true_state()[1])


# -- model agreement ---------------------------------------------------------------------


@pytest.mark.parametrize("which", ["lwr", "panda"])
def test_mass_matrix_and_gravity_match_pinocchio(which: str, request: pytest.FixtureRequest):
    """MuJoCo's M and g equal Pinocchio's to 1e-8 at 5 random q within limits (LWR4+, Panda)."""
    robot: RobotModel = request.getfixturevalue(which)
    q0 = Q_READY if which == "lwr" else PANDA_Q0
    locked = PANDA_LOCKED if which == "panda" else None
    plant = MujocoPlant(robot, [], RATE, q0, locked_joints=locked)
    assert plant.model.nv == robot.n and plant.model.nu == robot.n
    for q in random_configurations(robot, 5, seed=1):
        dyn = robot.dynamics(q, np.zeros(robot.n))
        np.testing.assert_allclose(plant.mass_matrix(q), dyn.M, rtol=0, atol=1e-8)
        np.testing.assert_allclose(plant.gravity(q), robot.gravity(q), rtol=0, atol=1e-8)


@pytest.mark.parametrize("which", ["lwr", "panda"])
def test_forward_dynamics_match_aba(which: str, request: pytest.FixtureRequest):
    """Held torque: MuJoCo's qacc and one tiny step's Δq̇/Δt equal Pinocchio's ABA to 1e-8."""
    robot: RobotModel = request.getfixturevalue(which)
    rng = np.random.default_rng(2)
    plant = MujocoPlant(robot, [], 1e6, robot.lower * 0.0, PlantOptions(physics_substeps=1))
    for q in random_configurations(robot, 3, seed=3):
        dq = rng.uniform(-1.0, 1.0, robot.n)
        tau = rng.uniform(-20.0, 20.0, robot.n)
        plant.reset(q, dq)
        plant.data.ctrl[:] = tau
        mujoco.mj_forward(plant.model, plant.data)
        ddq = robot.forward_dynamics(q, dq, tau)
        np.testing.assert_allclose(plant.data.qacc, ddq, rtol=0, atol=1e-8)
        plant.apply(tau)
        _, _, dq1 = plant.true_state()
        np.testing.assert_allclose((dq1 - dq) / plant.timestep, ddq, rtol=0, atol=1e-8)


def test_damping_enters_like_the_model(lwr: RobotModel):
    """Plant joint damping D gives the qacc of RobotModel(joint_damping=D) and is dof_damping."""
    D = np.array([0.5, 0.4, 0.3, 0.3, 0.2, 0.1, 0.05])
    damped = RobotModel(LWR_URDF, joint_damping=D)
    plant = MujocoPlant(lwr, [], RATE, Q_READY, PlantOptions(joint_damping=D))
    np.testing.assert_array_equal(plant.model.dof_damping, D)
    q, dq, tau = Q_READY + 0.1, np.linspace(-1, 1, 7), np.linspace(5, -5, 7)
    plant.reset(q, dq)
    plant.data.ctrl[:] = tau
    mujoco.mj_forward(plant.model, plant.data)
    np.testing.assert_allclose(plant.data.qacc, damped.forward_dynamics(q, dq, tau), atol=1e-8)


def test_locked_joints_are_frozen_at_their_value(panda: RobotModel):
    """Locked Panda fingers are removed from the plant at the model's locked values; a
    locked value that contradicts the model is refused."""
    plant = MujocoPlant(panda, [], RATE, PANDA_Q0, locked_joints=PANDA_LOCKED)
    names = [plant.model.joint(i).name for i in range(plant.model.njnt)]
    assert names == panda.joint_names
    assert plant.model.neq == 0  # the fingers' mimic equality went with them
    opened = RobotModel(panda_urdf(), locked_joints={k: 0.02 for k in PANDA_LOCKED})
    ok = MujocoPlant(opened, [], RATE, PANDA_Q0)  # values taken from the RobotModel
    pos, _ = opened.frame_placement(PANDA_Q0, "panda_leftfinger")
    np.testing.assert_allclose(ok.frame_position("panda_leftfinger"), pos, atol=1e-12)
    with pytest.raises(InvalidInput, match="locked_joints"):
        MujocoPlant(opened, [], RATE, PANDA_Q0, locked_joints={k: 0.0 for k in PANDA_LOCKED})


def test_package_uris_resolve_for_example_robot_data():
    """package://example-robot-data/... resolves by walking up from the URDF."""
    urdf = panda_urdf()
    uri = "package://example-robot-data/robots/panda_description/meshes/collision/link0.stl"
    path = resolve_mesh_file(uri, urdf.parent, [])
    assert path is not None and path.is_file()
    assert resolve_mesh_file("package://nope/x.stl", urdf.parent, []) is None


# -- obstacles, contacts ---------------------------------------------------------------------


def every_shape_obstacles(center: np.ndarray) -> list[Obstacle]:
    tetra = 0.1 * np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1.0]])
    return [
        Obstacle("ball", Sphere(0.2), Static(center)),  # overlaps the arm
        Obstacle("lin", Capsule(0.05, 0.2), Linear(np.array([0.5, -0.6, 0.4]), np.ones(3))),
        Obstacle("circ", Box((0.1, 0.2, 0.3)), Circular(np.array([0.4, 0, 0.5]), 0.2, 3.0)),
        Obstacle("cyl", Cylinder(0.05, 0.3), Static(np.array([0.3, 0.3, 0.3]))),
        Obstacle("mesh", ConvexMesh(tetra), Static(np.array([-0.4, 0.2, 0.3]))),
        Obstacle("floor2", HalfSpace((0.0, 0.0, 1.0), 0.05), Static(np.zeros(3))),
    ]


def test_obstacles_follow_motion_and_never_touch(lwr: RobotModel):
    """Mocap obstacles sit at motion.state(t) after apply; no contact force ever acts."""
    elbow, _ = lwr.frame_placement(Q_READY, "lwr_link_4")
    obstacles = every_shape_obstacles(elbow)
    plant = MujocoPlant(lwr, obstacles, RATE, Q_READY)
    free = MujocoPlant(lwr, [], RATE, Q_READY)
    m = plant.model
    assert np.all(m.geom_contype == 0) and np.all(m.geom_conaffinity == 0)
    assert m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT
    tau = np.full(7, 3.0)
    for _ in range(50):
        plant.apply(tau)
        free.apply(tau)
        t = plant.time
        assert plant.data.ncon == 0 and plant.data.nefc == 0
        for obs in obstacles:
            bid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"obstacle:{obs.name}")
            want = obs.motion.state(t).position
            np.testing.assert_allclose(plant.data.mocap_pos[m.body_mocapid[bid]], want, atol=1e-15)
            np.testing.assert_allclose(plant.data.xpos[bid], want, atol=1e-15)
    # the overlapping obstacles changed nothing: same trajectory as without them
    np.testing.assert_array_equal(plant.true_state()[1], free.true_state()[1])
    np.testing.assert_array_equal(plant.true_state()[2], free.true_state()[2])
    assert plant.time == pytest.approx(50 / RATE, abs=1e-15)


def test_frame_position_matches_model(lwr: RobotModel):
    """frame_position of a MuJoCo body equals Pinocchio's frame position; unknown names raise."""
    plant = MujocoPlant(lwr, [], RATE, Q_READY)
    for _ in range(10):
        plant.apply(np.full(7, 2.0))
    _, q, _ = plant.true_state()
    pos, _ = lwr.frame_placement(q, "lwr_link_7")
    np.testing.assert_allclose(plant.frame_position("lwr_link_7"), pos, atol=1e-12)
    with pytest.raises(UnknownName):
        plant.frame_position("no_such_body")


# -- torque inside the cycle ------------------------------------------------------------------


def test_ramp_sets_midpoint_ctrl_at_each_substep(lwr: RobotModel):
    """With tau_rate, substep i holds τ_c + (i + ½) h τ̇_c, as manual stepping confirms."""
    plant = MujocoPlant(lwr, [], RATE, Q_READY, PlantOptions(physics_substeps=4))
    h = plant.timestep
    assert h == pytest.approx(1.0 / (RATE * 4))
    tau, rate = np.linspace(-4, 4, 7), np.linspace(300, -100, 7)
    manual = copy.copy(plant.data)
    plant.apply(tau, rate)
    expected = tau + ((np.arange(4) + 0.5) * h)[:, None] * rate
    np.testing.assert_allclose(plant.applied_ctrl, expected, rtol=0, atol=1e-12)
    for i in range(4):
        manual.ctrl[:] = expected[i]
        mujoco.mj_step(plant.model, manual)
    np.testing.assert_array_equal(plant.data.qpos, manual.qpos)
    np.testing.assert_array_equal(plant.data.qvel, manual.qvel)
    # no rate (or zeros): the torque is held
    plant.apply(tau)
    np.testing.assert_array_equal(plant.applied_ctrl, np.tile(tau, (4, 1)))


def test_ramp_is_more_accurate_than_held(lwr: RobotModel):
    """The midpoint ramp tracks a fine-step reference of the continuous ramp better than holding."""
    tau0 = lwr.gravity(Q_READY)
    rate = np.full(7, 200.0)

    def run(substeps: int, ramp: bool) -> np.ndarray:
        plant = MujocoPlant(lwr, [], RATE, Q_READY, PlantOptions(physics_substeps=substeps))
        plant.apply(tau0, rate if ramp else None)
        return plant.true_state()[2]

    ref = run(256, True)
    held_error = np.abs(run(4, False) - ref).max()
    ramp_error = np.abs(run(4, True) - ref).max()
    assert ramp_error < 0.05 * held_error


# -- options -------------------------------------------------------------------------------


def test_position_noise_has_requested_std_and_is_seeded(lwr: RobotModel):
    """position_noise=σ: measured − true q has mean ≈ 0 and std ≈ σ; the seed reproduces it."""
    sigma = 1e-3
    opts = PlantOptions(position_noise=sigma, seed=7)
    plant = MujocoPlant(lwr, [], RATE, Q_READY, opts)

    def errors(p: MujocoPlant) -> np.ndarray:
        out = []
        for _ in range(300):
            p.apply(holding_torque(lwr, p))
            out.append(p.measure()[1] - p.true_state()[1])
        return np.array(out)

    e = errors(plant)
    assert abs(e.mean()) < 4 * sigma / np.sqrt(e.size)
    assert e.std() == pytest.approx(sigma, rel=0.06)
    plant.reset(Q_READY)
    np.testing.assert_array_equal(errors(plant), e)
    other = MujocoPlant(lwr, [], RATE, Q_READY, PlantOptions(position_noise=sigma, seed=8))
    assert not np.allclose(errors(other), e)
    exact = MujocoPlant(lwr, [], RATE, Q_READY)
    np.testing.assert_array_equal(exact.measure()[1], exact.true_state()[1])


def test_delay_returns_previous_cycle(lwr: RobotModel):
    """delay_cycles=1: measure() gives the previous cycle's q, q̇ at the current time."""
    now = MujocoPlant(lwr, [], RATE, Q_READY)
    late = MujocoPlant(lwr, [], RATE, Q_READY, PlantOptions(delay_cycles=1))
    np.testing.assert_array_equal(late.measure()[1], now.measure()[1])  # first sample repeated
    prev = now.measure()
    for k in range(20):
        tau = np.sin(0.3 * k + np.arange(7))
        now.apply(tau)
        late.apply(tau)
        t, q, dq = late.measure()
        assert t == now.measure()[0] == pytest.approx((k + 1) / RATE)
        np.testing.assert_array_equal(q, prev[1])
        np.testing.assert_array_equal(dq, prev[2])
        prev = now.measure()


def test_velocity_estimation_and_filter(lwr: RobotModel):
    """velocity_from_positions differentiates measured q; velocity_filter is a first-order lag."""
    tc = 0.01
    fd = MujocoPlant(lwr, [], RATE, Q_READY, PlantOptions(velocity_from_positions=True))
    filt = MujocoPlant(lwr, [], RATE, Q_READY, PlantOptions(velocity_filter=tc))
    raw = MujocoPlant(lwr, [], RATE, Q_READY)
    alpha = 1.0 - np.exp(-1.0 / (RATE * tc))
    q_prev, dq_f = fd.measure()[1], raw.measure()[2]
    for _ in range(30):
        tau = np.full(7, 5.0)
        for p in (fd, filt, raw):
            p.apply(tau)
        _, q, dq = fd.measure()
        np.testing.assert_allclose(dq, (q - q_prev) * RATE, rtol=0, atol=1e-12)
        q_prev = q
        dq_f = dq_f + alpha * (raw.measure()[2] - dq_f)
        np.testing.assert_allclose(filt.measure()[2], dq_f, rtol=0, atol=1e-12)
    assert np.abs(filt.measure()[2]).max() < np.abs(raw.measure()[2]).max()


def test_mass_scale_scales_m_and_g(lwr: RobotModel):
    """mass_scale=1.2: the plant's M and g are exactly 1.2 times Pinocchio's."""
    plant = MujocoPlant(lwr, [], RATE, Q_READY, PlantOptions(mass_scale=1.2))
    for q in random_configurations(lwr, 3, seed=4):
        dyn = lwr.dynamics(q, np.zeros(7))
        np.testing.assert_allclose(plant.mass_matrix(q), 1.2 * dyn.M, rtol=0, atol=1e-8)
        np.testing.assert_allclose(plant.gravity(q), 1.2 * lwr.gravity(q), rtol=0, atol=1e-8)


def test_joint_options_reach_mujoco(lwr: RobotModel):
    """joint_damping, joint_friction and armature become dof_damping, frictionloss, armature."""
    damping, friction, armature = np.arange(1, 8) * 0.1, 0.2, np.full(7, 0.05)
    opts = PlantOptions(joint_damping=damping, joint_friction=friction, armature=armature)
    plant = MujocoPlant(lwr, [], RATE, Q_READY, opts)
    m = plant.model
    np.testing.assert_array_equal(m.dof_damping, damping)
    np.testing.assert_array_equal(m.dof_frictionloss, np.full(7, friction))
    np.testing.assert_array_equal(m.dof_armature, armature)
    assert not m.jnt_actfrclimited.any() and not m.actuator_ctrllimited.any()
    assert not m.actuator_forcelimited.any()
    q = Q_READY + 0.2
    expected = lwr.dynamics(q, np.zeros(7)).M + np.diag(armature)
    np.testing.assert_allclose(plant.mass_matrix(q), expected, atol=1e-8)
    with pytest.raises(InvalidInput, match="joint_damping"):
        MujocoPlant(lwr, [], RATE, Q_READY, PlantOptions(joint_damping=[1.0, 2.0]))


def test_no_torque_clamping(lwr: RobotModel):
    """Torques beyond the URDF effort limits are applied unclipped (the supervisor owns limits)."""
    plant = MujocoPlant(lwr, [], RATE, Q_READY)
    tau = 10.0 * lwr.effort_limit
    plant.apply(tau)
    np.testing.assert_array_equal(plant.data.actuator_force, tau)
    with pytest.raises(InvalidInput, match="tau_c"):
        plant.apply(np.zeros(3))


# -- rendering ---------------------------------------------------------------------------


def test_render_returns_image_or_none(lwr: RobotModel, caplog: pytest.LogCaptureFixture):
    """render gives an (h, w, 3) uint8 image, or None with a logged reason; it never raises."""
    plant = MujocoPlant(lwr, every_shape_obstacles(np.array([0.5, 0.0, 0.5])), RATE, Q_READY)
    with caplog.at_level(logging.WARNING, logger="invqp.sim.plants"):
        image = plant.render(64, 48)
        if image is None:
            assert plant.render_error and plant.render_error in caplog.text
        else:
            assert image.shape == (48, 64, 3) and image.dtype == np.uint8
            assert image.std() > 0  # not a blank frame
        assert plant.render(100_000, 10) is None
        assert "outside" in plant.render_error and "outside" in caplog.text
    plant.close()


def test_render_in_a_fresh_headless_process():
    """With MUJOCO_GL=egl and no display, a fresh process renders or says why; it never crashes."""
    code = (
        "import numpy as np\n"
        "from invqp.robot.model import RobotModel\n"
        "from invqp.sim.plants.mujoco import MujocoPlant\n"
        f"p = MujocoPlant(RobotModel({str(LWR_URDF)!r}), [], 500.0, np.zeros(7))\n"
        "img = p.render(64, 48)\n"
        "print('IMAGE', img.shape, img.dtype) if img is not None "
        "else print('NONE', p.render_error)\n"
    )
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env["MUJOCO_GL"] = "egl"
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=60
    )
    assert out.returncode == 0, out.stderr
    last = out.stdout.strip().splitlines()[-1]
    assert last == "IMAGE (48, 64, 3) uint8" or (last.startswith("NONE ") and len(last) > 10)
