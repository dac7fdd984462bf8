"""Checks of the KUKA LWR 4+ URDF (robots/lwr4plus/lwr4plus.urdf) against its sources.

Expected values are copied from the sources S1–S6 of robots/lwr4plus/README.md.
"""

from pathlib import Path

import numpy as np
import pytest

pin = pytest.importorskip("pinocchio")
coal = pytest.importorskip("coal")

URDF = Path(__file__).resolve().parents[1] / "robots" / "lwr4plus" / "lwr4plus.urdf"

JOINTS = [f"lwr_joint_{i}" for i in range(1, 8)]
LINKS = ["lwr_base_link"] + [f"lwr_link_{i}" for i in range(1, 8)]
LOWER = np.array([-2.96706, -2.094395, -2.96706, -2.094395, -2.96706, -2.094395, -2.96706])
UPPER = -LOWER
VELOCITY = np.array([1.919862, 1.919862, 2.234021, 2.234021, 3.560472, 3.211406, 3.211406])
EFFORT = np.array([176.0, 176.0, 100.0, 100.0, 100.0, 38.0, 38.0])
MASSES = np.array([2.3034, 2.3034, 2.3034, 2.3034, 1.6006, 1.493, 0.1087])
TOTAL_MASS_YAML = 12.42  # mass_totals.S3_corrected_moving_links
# collision primitives per link: cylinder + 2 spheres for capsule links (1-5)
N_GEOMS = {"lwr_base_link": 1, "lwr_link_6": 1, "lwr_link_7": 1} | {
    f"lwr_link_{i}": 3 for i in range(1, 6)
}
Q_READY = np.array([0.0, -0.5236, 0.0, 1.0472, 0.0, -1.5708, 0.0])
GRAVITY = np.array([0.0, 0.0, -9.81])


@pytest.fixture(scope="module")
def model():
    return pin.buildModelFromUrdf(str(URDF))


@pytest.fixture(scope="module")
def mj_model():
    mujoco = pytest.importorskip("mujoco")
    m = mujoco.MjSpec.from_file(str(URDF)).compile()
    m.opt.gravity[:] = GRAVITY
    return m


def test_pinocchio_joints_and_limits(model):
    """Pinocchio loads 7 revolute dofs named lwr_joint_1..7 with the yaml's limits."""
    assert model.nq == 7 and model.nv == 7
    assert list(model.names)[1:] == JOINTS
    np.testing.assert_allclose(model.lowerPositionLimit, LOWER, rtol=0, atol=1e-12)
    np.testing.assert_allclose(model.upperPositionLimit, UPPER, rtol=0, atol=1e-12)
    np.testing.assert_allclose(model.velocityLimit, VELOCITY, rtol=0, atol=1e-12)
    np.testing.assert_allclose(model.effortLimit, EFFORT, rtol=0, atol=1e-12)


def test_pinocchio_masses(model):
    """Link masses 1..7 equal the yaml values and sum to its 12.42 kg total within 0.01 kg."""
    masses = np.array([inertia.mass for inertia in model.inertias[1:]])
    np.testing.assert_allclose(masses, MASSES, rtol=0, atol=1e-12)
    assert abs(masses.sum() - TOTAL_MASS_YAML) < 0.01


def test_ee_frame_is_flange(model):
    """The lwr_ee frame exists and coincides with the lwr_link_7 (flange) frame."""
    assert model.existFrame("lwr_ee")
    data = model.createData()
    pin.framesForwardKinematics(model, data, Q_READY)
    T_ee = data.oMf[model.getFrameId("lwr_ee")]
    T_7 = data.oMf[model.getFrameId("lwr_link_7")]
    assert np.allclose(T_ee.homogeneous, T_7.homogeneous, atol=1e-12)


def test_coal_collision_geometry(model):
    """Collision geometry loads into coal: every link has its primitives, all Sphere/Cylinder."""
    geom = pin.buildGeomFromUrdf(model, str(URDF), pin.GeometryType.COLLISION)
    counts: dict[str, int] = {}
    for obj in geom.geometryObjects:
        assert isinstance(obj.geometry, coal.Sphere | coal.Cylinder)
        link = model.frames[obj.parentFrame].name
        counts[link] = counts.get(link, 0) + 1
    assert counts == N_GEOMS
    assert geom.ngeoms == sum(N_GEOMS.values()) == 18


def test_forward_kinematics(model):
    """Flange at z=1.1785 m at q=0 and at ~(0.59, 0, 0.579) pointing down at the ready pose."""
    data = model.createData()
    fid = model.getFrameId("lwr_link_7")
    pin.framesForwardKinematics(model, data, np.zeros(7))
    np.testing.assert_allclose(data.oMf[fid].translation, [0.0, 0.0, 1.1785], atol=1e-12)
    pin.framesForwardKinematics(model, data, Q_READY)
    T = data.oMf[fid]
    np.testing.assert_allclose(T.translation, [0.59, 0.0, 0.58], atol=0.02)
    assert T.rotation[2, 2] < -0.99


def test_mujoco_loads_same_inertials(model, mj_model):
    """MuJoCo compiles the URDF (nq=7) with the same link masses and COMs as Pinocchio."""
    import mujoco

    m = mj_model
    assert m.nq == 7 and m.nv == 7
    for name, inertia in zip(LINKS[1:], model.inertias[1:], strict=True):
        bid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name)
        assert bid >= 0
        assert abs(m.body_mass[bid] - inertia.mass) < 1e-9
        np.testing.assert_allclose(m.body_ipos[bid], inertia.lever, rtol=0, atol=1e-9)
    # lwr_ee is kept as a separate massless body (fusestatic="false")
    ee = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "lwr_ee")
    assert ee >= 0 and m.body_mass[ee] == 0.0
    assert not m.dof_armature.any() and not m.dof_damping.any()
    assert not m.dof_frictionloss.any()


def test_mass_matrix_and_gravity_match_mujoco(model, mj_model):
    """Pinocchio and MuJoCo agree on M(q) and g(q) within 1e-8 at 5 random configurations."""
    import mujoco

    m = mj_model
    d = mujoco.MjData(m)
    pdata = model.createData()
    model.gravity.linear = GRAVITY
    rng = np.random.default_rng(0)
    M_mj = np.zeros((m.nv, m.nv))
    for _ in range(5):
        q = rng.uniform(LOWER, UPPER)
        d.qpos[:] = q
        d.qvel[:] = 0.0
        mujoco.mj_forward(m, d)
        mujoco.mj_fullM(m, d, M_mj)
        M = pin.crba(model, pdata, q)
        M = np.triu(M) + np.triu(M, 1).T
        g = pin.computeGeneralizedGravity(model, pdata, q)
        np.testing.assert_allclose(M, M_mj, rtol=0, atol=1e-8)
        np.testing.assert_allclose(g, d.qfrc_bias, rtol=0, atol=1e-8)
