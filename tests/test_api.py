"""The user-facing API of issue 15: the supervisors are classes, and RobotModel is built from a
URDF, from Pinocchio objects (a pin.Model, a RobotWrapper) or from an example-robot-data name."""

from __future__ import annotations

import inspect
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import invqp
from invqp.scene.models.supervisor import SupervisorSection
from invqp.sim.plants.pinocchio import scaled_masses

ROOT = Path(__file__).resolve().parents[1]
URDF = ROOT / "robots" / "lwr4plus" / "lwr4plus.urdf"
Q0 = np.array([0.0, -0.5236, 0.0, 1.0472, 0.0, -1.5708, 0.0])
HOLD = dict(
    inertial_damping=2.0,
    nullspace_stiffness=[50.0] * 6 + [1.0],
    nullspace_damping=[5.0] * 4 + [0.5, 0.5, 0.01],
)
FRAMES = ("lwr_link_3", "lwr_link_7", "lwr_ee")


@pytest.fixture(scope="module")
def robot() -> invqp.RobotModel:
    return invqp.RobotModel(URDF)


def controller() -> invqp.CartesianImpedance:
    return invqp.CartesianImpedance("lwr_link_7", 300.0, 100.0, **HOLD)  # type: ignore[arg-type]


def ball_setup() -> tuple[list[invqp.Constraint], list[invqp.Obstacle]]:
    """A ball closing on the end effector fast enough that the supervisor corrects."""
    ball = invqp.Obstacle(
        "ball", invqp.Sphere(0.2), invqp.Linear([0.59, -0.45, 0.42], [0.0, 0.6, 0.0])
    )
    ee = invqp.RobotBody("ee", "lwr_link_7", invqp.Sphere(0.1))
    return [invqp.DistanceConstraint([ee])], [ball]


def run(sup: invqp.Supervisor, n: int, cycles: int = 25) -> tuple[np.ndarray, int]:
    """Step `cycles` cycles from Q0 at rest; the torques and how many cycles corrected."""
    q, dq = Q0.copy(), np.zeros(n)
    torques, corrected = [], 0
    for k in range(cycles):
        tau, rep = sup.step(k * sup.dt, q, dq)
        torques.append(tau)
        corrected += int(np.abs(tau - rep.tau_no).max() > 1e-6)
    return np.array(torques), corrected


# -- the supervisor classes ------------------------------------------------------------------


def test_the_supervisors_are_classes_isinstance_works(robot: invqp.RobotModel) -> None:
    """Both supervisors are Supervisor subclasses of the degree they name (gains default 1)."""
    constraints, obstacles = ball_setup()
    plain = invqp.PlainInvarianceControl(robot, controller(), constraints, obstacles)
    aug = invqp.AugmentedInvarianceControl(robot, controller(), constraints, obstacles)
    assert issubclass(invqp.PlainInvarianceControl, invqp.Supervisor)
    assert isinstance(plain, invqp.Supervisor) and isinstance(plain, invqp.PlainInvarianceControl)
    assert not isinstance(plain, invqp.AugmentedInvarianceControl)
    assert isinstance(aug, invqp.Supervisor) and isinstance(aug, invqp.AugmentedInvarianceControl)
    assert plain.degree == 0 and aug.degree == 1
    np.testing.assert_array_equal(aug.gains, [1.0])
    aug2 = invqp.AugmentedInvarianceControl(robot, controller(), [], degree=2, gains=[2.0, 3.0])
    assert aug2.degree == 2
    np.testing.assert_array_equal(aug2.gains, [2.0, 3.0])


def test_plain_refuses_a_degree_and_augmented_refuses_degree_zero(
    robot: invqp.RobotModel,
) -> None:
    """A degree given to the plain class, or degree 0 to the augmented one, is InvalidInput."""
    with pytest.raises(invqp.InvalidInput, match="PlainInvarianceControl is degree 0") as e:
        invqp.PlainInvarianceControl(robot, controller(), [], degree=1)
    assert e.value.what == "degree"
    with pytest.raises(invqp.InvalidInput, match="degree ≥ 1") as e:
        invqp.AugmentedInvarianceControl(robot, controller(), [], degree=0)
    assert e.value.what == "degree"
    with pytest.raises(invqp.InvalidInput, match="augmentation gains"):
        invqp.AugmentedInvarianceControl(robot, controller(), [], gains=[1.0, 2.0])


def test_the_classes_step_as_the_supervisor_of_their_degree(robot: invqp.RobotModel) -> None:
    """Each class steps to the very torques of Supervisor(degree=...) with the same options,
    on a run where the supervisor corrects the nominal torque."""
    for cls, degree in ((invqp.PlainInvarianceControl, 0), (invqp.AugmentedInvarianceControl, 1)):
        constraints, obstacles = ball_setup()
        ours, corrected = run(cls(robot, controller(), constraints, obstacles, dt=0.002), robot.n)
        constraints, obstacles = ball_setup()
        base = invqp.Supervisor(robot, controller(), constraints, obstacles, degree=degree)
        theirs, _ = run(base, robot.n)
        assert corrected > 0, cls.__name__
        np.testing.assert_array_equal(ours, theirs)


def test_the_scene_builds_the_class_asked_for() -> None:
    """Scene.build_supervisor gives an AugmentedInvarianceControl or a PlainInvarianceControl,
    and the scene defaults are still read from Supervisor.__init__'s signature."""
    scene = invqp.load_scene(ROOT / "scenes" / "paper_lwr4.toml")
    aug, plain = scene.build_supervisor("augmented"), scene.build_supervisor("plain")
    assert isinstance(aug, invqp.AugmentedInvarianceControl) and aug.degree == 1
    assert isinstance(plain, invqp.PlainInvarianceControl) and plain.degree == 0
    defaults = inspect.signature(invqp.Supervisor.__init__).parameters
    section = SupervisorSection()
    assert section.gamma == defaults["gamma"].default
    assert section.recovery_rate == defaults["recovery_rate"].default


# -- RobotModel from Pinocchio ---------------------------------------------------------------


def test_from_pinocchio_has_the_dynamics_and_frames_of_the_urdf_model(
    robot: invqp.RobotModel,
) -> None:
    """A model from pin.buildModelFromUrdf gives the M(q), g(q) and frame placements of
    RobotModel(URDF) to 1e-12, with the same joints and limits."""
    other = invqp.RobotModel.from_pinocchio(pin.buildModelFromUrdf(str(URDF)))
    assert other.source == "pinocchio" and robot.source == "urdf"
    assert other.joint_names == robot.joint_names and other.n == robot.n
    for name in ("lower", "upper", "velocity_limit", "effort_limit"):
        np.testing.assert_array_equal(getattr(other, name), getattr(robot, name))
    rng = np.random.default_rng(15)
    for _ in range(5):
        q = rng.uniform(robot.lower, robot.upper) * 0.9
        np.testing.assert_allclose(other.dynamics(q, Q0).M, robot.dynamics(q, Q0).M, atol=1e-12)
        np.testing.assert_allclose(other.gravity(q), robot.gravity(q), atol=1e-12)
        for frame in FRAMES:
            ours, theirs = other.frame_placement(q, frame), robot.frame_placement(q, frame)
            np.testing.assert_allclose(ours[0], theirs[0], atol=1e-12)
            np.testing.assert_allclose(ours[1], theirs[1], atol=1e-12)


def test_a_supervisor_on_a_pinocchio_model_steps_to_the_same_torque(
    robot: invqp.RobotModel,
) -> None:
    """The augmented supervisor on from_pinocchio's robot steps to the torques (to 1e-12) of
    the one on RobotModel(URDF), over cycles where it corrects."""
    other = invqp.RobotModel.from_pinocchio(pin.buildModelFromUrdf(str(URDF)))
    results = []
    for model in (robot, other):
        constraints, obstacles = ball_setup()
        sup = invqp.AugmentedInvarianceControl(model, controller(), constraints, obstacles)
        results.append(run(sup, model.n))
    (ours, corrected), (theirs, _) = results
    assert corrected > 0
    np.testing.assert_allclose(theirs, ours, rtol=0.0, atol=1e-12)


def test_from_pinocchio_copies_the_model_and_keeps_its_gravity() -> None:
    """The robot owns a copy (changing the user's model later changes nothing); gravity None
    keeps the model's, a given gravity replaces it in the robot only."""
    model = pin.buildModelFromUrdf(str(URDF))
    model.gravity.linear = np.array([0.0, 0.0, -3.0])
    kept = invqp.RobotModel.from_pinocchio(model)
    moon = invqp.RobotModel.from_pinocchio(model, gravity=(0.0, 0.0, -1.62))
    model.gravity.linear = np.array([0.0, 0.0, -9.81])
    np.testing.assert_array_equal(kept.model.gravity.linear, [0.0, 0.0, -3.0])
    np.testing.assert_array_equal(moon.model.gravity.linear, [0.0, 0.0, -1.62])
    np.testing.assert_allclose(kept.gravity(Q0) * 1.62, moon.gravity(Q0) * 3.0, atol=1e-12)
    assert np.abs(kept.gravity(Q0)).max() > 1.0


def test_from_pinocchio_takes_a_robot_wrapper_with_its_collision_model() -> None:
    """A pin.RobotWrapper gives its model and its collision geometry, the geometry the URDF
    route loads with collision=True; locked joints work on that route too."""
    wrapper = pin.RobotWrapper.BuildFromURDF(str(URDF))
    other = invqp.RobotModel.from_pinocchio(wrapper)
    urdf = invqp.RobotModel(URDF, collision=True)
    assert other.geometry is not None and urdf.geometry is not None
    assert [g.name for g in other.geometry.geometryObjects] == [
        g.name for g in urdf.geometry.geometryObjects
    ]
    np.testing.assert_allclose(other.gravity(Q0), urdf.gravity(Q0), atol=1e-12)
    locked = invqp.RobotModel.from_pinocchio(wrapper, locked_joints={"lwr_joint_7": 0.3})
    assert locked.n == 6 and "lwr_joint_7" not in locked.joint_names
    assert locked.geometry is not None
    assert locked.geometry.ngeoms == urdf.geometry.ngeoms


def test_from_pinocchio_refuses_what_is_not_a_pinocchio_model() -> None:
    """Something else than a pin.Model/RobotWrapper, a wrong geometry model, or a free-flyer
    robot are InvalidInput naming the argument."""
    with pytest.raises(invqp.InvalidInput, match="pinocchio.Model or pinocchio.RobotWrapper") as e:
        invqp.RobotModel.from_pinocchio(str(URDF))  # type: ignore[arg-type]
    assert e.value.what == "model"
    model = pin.buildModelFromUrdf(str(URDF))
    with pytest.raises(invqp.InvalidInput, match="GeometryModel") as e:
        invqp.RobotModel.from_pinocchio(model, geometry_model=model)  # type: ignore[arg-type]
    assert e.value.what == "geometry_model"
    flyer = pin.buildModelFromUrdf(str(URDF), pin.JointModelFreeFlyer())
    with pytest.raises(invqp.InvalidInput, match="nq == nv") as e:
        invqp.RobotModel.from_pinocchio(flyer)
    assert e.value.what == "model"
    with pytest.raises(invqp.InvalidInput, match="finite 3-vector"):
        invqp.RobotModel.from_pinocchio(model, gravity=(0.0, -9.81))


def test_a_pinocchio_robot_cannot_be_simulated_and_says_why() -> None:
    """The MuJoCo plant and scaled_masses need a URDF: for a from_pinocchio robot they raise
    InvalidInput saying the robot description is missing."""
    from invqp.sim.plants.mujoco import MujocoPlant

    other = invqp.RobotModel.from_pinocchio(pin.buildModelFromUrdf(str(URDF)))
    with pytest.raises(invqp.InvalidInput, match="robot description") as e:
        MujocoPlant(other, [], 500.0, Q0)
    assert e.value.what == "robot"
    with pytest.raises(invqp.InvalidInput, match="robot description"):
        scaled_masses(other, 1.1)


# -- RobotModel from a URDF and from example-robot-data --------------------------------------


def test_from_urdf_is_the_constructor(robot: invqp.RobotModel) -> None:
    """RobotModel.from_urdf(path) is RobotModel(path): the same file, joints and dynamics."""
    other = invqp.RobotModel.from_urdf(URDF, joint_damping=0.5)
    assert other.urdf_path == robot.urdf_path == URDF
    assert other.joint_names == robot.joint_names
    np.testing.assert_array_equal(other.joint_damping, np.full(robot.n, 0.5))
    np.testing.assert_array_equal(other.gravity(Q0), robot.gravity(Q0))


def test_from_example_robot_data_loads_the_installed_arm() -> None:
    """ur10 and panda by name: their URDF from the installed package (a package:// URI gives
    the same file), Panda's fingers locked by default; the MuJoCo plant builds on ur3."""
    from invqp.sim.plants.mujoco import MujocoPlant

    ur10 = invqp.RobotModel.from_example_robot_data("ur10")
    assert ur10.n == 6 and "example-robot-data" in str(ur10.urdf_path)
    by_uri = invqp.RobotModel("package://ur_description/urdf/ur10_robot.urdf")
    assert by_uri.urdf_path == ur10.urdf_path
    np.testing.assert_array_equal(by_uri.gravity(np.ones(6)), ur10.gravity(np.ones(6)))
    panda = invqp.RobotModel.from_example_robot_data("panda")
    assert panda.n == 7 and not any("finger" in j for j in panda.joint_names)
    ur3 = invqp.RobotModel.from_example_robot_data("ur3")
    plant = MujocoPlant(ur3, [], 500.0, np.array([0.0, -1.57, 1.57, -1.57, -1.57, 0.0]))
    np.testing.assert_allclose(plant.measure()[1], [0.0, -1.57, 1.57, -1.57, -1.57, 0.0])


def test_from_example_robot_data_refuses_unknown_names_with_the_reason() -> None:
    """An unknown name lists the valid ones; an unsupported arm says why; a missing
    package:// file is InvalidInput."""
    with pytest.raises(invqp.InvalidInput, match="ur10") as e:
        invqp.RobotModel.from_example_robot_data("ur11")
    assert e.value.what == "name"
    with pytest.raises(invqp.InvalidInput, match="nq != nv"):
        invqp.RobotModel.from_example_robot_data("kinova")
    with pytest.raises(invqp.InvalidInput, match="installed robot description"):
        invqp.RobotModel("package://no_such_description/robot.urdf")


def test_old_constraint_names_resolve_with_a_deprecation_warning() -> None:
    """Every renamed constraint class is still reachable by its old name, from `invqp` and
    `invqp.constraints`, as the same class, with a DeprecationWarning naming the new one."""
    import invqp.constraints as constraints

    for old, new in constraints.RENAMED.items():
        for where in (invqp, constraints):
            with pytest.warns(DeprecationWarning, match=new):
                assert getattr(where, old) is getattr(constraints, new)
    with pytest.raises(AttributeError, match="Nope"):
        _ = invqp.Nope  # type: ignore[attr-defined]


def test_numerical_failures_are_not_input_errors() -> None:
    """NumericalFailure (a cycle's computation failed) is an invqp error apart from
    InvalidInput (the user gave an impossible value): a handler of one never swallows the
    other, and both carry what failed, the value and what was expected."""
    assert issubclass(invqp.NumericalFailure, invqp.InvqpError)
    assert not issubclass(invqp.NumericalFailure, invqp.InvalidInput)
    assert not issubclass(invqp.InvalidInput, invqp.NumericalFailure)
    exc = invqp.NumericalFailure("observer", float("nan"), "a finite estimate")
    assert (exc.what, exc.expected) == ("observer", "a finite estimate")
    assert "observer: a finite estimate, got nan" in str(exc)
