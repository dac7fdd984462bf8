"""The `Plant` Protocol (invqp/sim/plants/base.py): both plants satisfy it, agree where they
should, and `simulate(scene, plant=...)` runs on either."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

if importlib.util.find_spec("mujoco") is None:
    pytest.skip("mujoco not installed", allow_module_level=True)

# invqp.sim.plants.mujoco first: on a headless machine it picks MUJOCO_GL=egl before mujoco loads
from invqp.sim.plants.mujoco import MujocoPlant  # noqa: I001
from invqp.exceptions import InvalidInput
from invqp.robot.model import RobotModel
from invqp.scene.loader import load_scene
from invqp.sim.plants import Plant
from invqp.sim.plants.pinocchio import PinocchioPlant
from invqp.sim.runner import simulate

ROOT = Path(__file__).resolve().parents[1]
URDF = ROOT / "robots/lwr4plus/lwr4plus.urdf"
Q0 = np.array([0.0, -0.5236, 0.0, 1.0472, 0.0, -1.5708, 0.0])
RATE = 500.0


@pytest.fixture(scope="module")
def robot() -> RobotModel:
    return RobotModel(URDF)


def test_both_plants_are_plants(robot: RobotModel) -> None:
    """MujocoPlant and PinocchioPlant are instances of the runtime-checkable Protocol."""
    assert isinstance(MujocoPlant(robot, [], RATE, Q0), Plant)
    assert isinstance(PinocchioPlant(robot, Q0, RATE), Plant)
    assert not isinstance(object(), Plant)


def test_ideal_plants_give_the_same_first_cycles(robot: RobotModel) -> None:
    """Without damping, friction or armature both integrate semi-implicit Euler (MuJoCo's
    implicitfast has nothing implicit left): the same states over the first cycles, the
    same M(q) and g(q)."""
    mj = MujocoPlant(robot, [], RATE, Q0)
    pn = PinocchioPlant(RobotModel(URDF), Q0, RATE, substeps=4)
    np.testing.assert_allclose(mj.mass_matrix(Q0), pn.mass_matrix(Q0), atol=1e-10)
    np.testing.assert_allclose(mj.gravity(Q0), pn.gravity(Q0), atol=1e-10)
    rng = np.random.default_rng(0)
    for k in range(10):
        _, q, dq = mj.true_state()
        _, q2, dq2 = pn.true_state()
        np.testing.assert_allclose(q2, q, atol=1e-9, err_msg=f"cycle {k}")
        np.testing.assert_allclose(dq2, dq, atol=1e-7, err_msg=f"cycle {k}")
        tau = mj.gravity(q) + rng.normal(0.0, 2.0, robot.n)
        rate = rng.normal(0.0, 50.0, robot.n)
        mj.apply(tau, rate)
        pn.apply(tau, rate)
    assert mj.time == pn.time == pytest.approx(10 / RATE)
    t, q, dq = mj.measure()
    assert t == mj.time and np.abs(dq).max() > 1e-3  # it moved


def test_simulate_on_the_pinocchio_plant(robot: RobotModel) -> None:
    """simulate(plant="pinocchio") follows the MuJoCo run of the ideal scene closely, and a
    Plant instance is used as given; anything else is refused."""
    scene = load_scene(ROOT / "scenes/paper_lwr4.toml")
    mj = simulate(scene, "augmented", progress=False, duration=0.1)
    pn = simulate(scene, "augmented", progress=False, duration=0.1, plant="pinocchio")
    np.testing.assert_allclose(pn.log["q"], mj.log["q"], atol=1e-7)
    np.testing.assert_allclose(pn.log["tau_c"], mj.log["tau_c"], atol=1e-4)
    np.testing.assert_array_equal(pn.log["obstacles"], mj.log["obstacles"])
    mine = PinocchioPlant(scene.build_robot(fresh=True), scene.q0, scene.control_rate)
    own = simulate(scene, "augmented", progress=False, duration=0.1, plant=mine)
    np.testing.assert_allclose(own.log["q"], pn.log["q"], atol=1e-12)
    np.testing.assert_array_equal(own.log["obstacles"], pn.log["obstacles"])  # from the scene
    assert mine.time == pytest.approx(0.1)
    with pytest.raises(InvalidInput, match="plant"):
        simulate(scene, "augmented", progress=False, duration=0.01, plant="bullet")
    with pytest.raises(InvalidInput, match="plant"):
        simulate(scene, "augmented", progress=False, duration=0.01, plant=object())  # type: ignore[arg-type]


#: a scene with moving obstacles of three motion types
SCENE = ROOT / "scenes/multi_obstacle_lwr4.toml"


@pytest.mark.parametrize("plant", ["mujoco", "pinocchio"])
def test_the_obstacles_are_evaluated_once_per_cycle(plant: str, monkeypatch) -> None:
    """The plant shares the supervisor's obstacle table: each cycle's motions are evaluated
    once, for the plant, the supervisor's step and the log alike."""
    from invqp.geometry import obstacle_table

    made = []
    init = obstacle_table.ObstacleStates.__init__

    def counted(self, table, jets):
        made.append(jets)
        init(self, table, jets)

    monkeypatch.setattr(obstacle_table.ObstacleStates, "__init__", counted)
    scene = load_scene(SCENE)
    result = simulate(scene, "augmented", progress=False, duration=0.1, plant=plant)
    assert len(result.log["t"]) == 50
    assert len(made) <= 50 + 2  # one per cycle (and the plant's reset at t = 0)


def test_a_plant_refuses_another_obstacle_table(robot: RobotModel) -> None:
    """A plant given a table of other obstacles says which it expected."""
    from invqp.geometry.obstacle_table import ObstacleTable

    scene = load_scene(SCENE)
    sup = scene.build_supervisor("plain", None, scene.plant, ())
    obstacles = list(sup.obstacles.values())
    with pytest.raises(InvalidInput, match="obstacle_table"):
        MujocoPlant(robot, obstacles, 500.0, scene.q0, obstacle_table=ObstacleTable([]))
    with pytest.raises(InvalidInput, match="obstacle_table"):
        PinocchioPlant(robot, scene.q0, obstacles=obstacles, obstacle_table=ObstacleTable([]))
