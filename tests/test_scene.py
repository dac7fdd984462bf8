"""Scene files: loading, validation errors with key paths, building the supervisor."""

from __future__ import annotations

import pickle
from pathlib import Path

import numpy as np
import pytest

from invqp.controllers import CartesianImpedance
from invqp.geometry import (
    Box,
    Capsule,
    ConvexMesh,
    Cylinder,
    HalfSpace,
    Linear,
    Sphere,
    Static,
    Waypoints,
)
from invqp.qp import available_backends
from invqp.robot.model import RobotModel
from invqp.scene import Scene, SceneError, list_scenes, load_scene
from invqp.supervisor.supervisor import Supervisor

URDF = (Path(__file__).resolve().parents[1] / "robots" / "lwr4plus" / "lwr4plus.urdf").as_posix()
Q0 = "[0.0, -0.5236, 0.0, 1.0472, 0.0, -1.5708, 0.0]"

MINIMAL = f"""
duration = 1.0

[robot]
urdf = "{URDF}"
q0 = {Q0}

[controller]
type = "joint_impedance"
stiffness = 100.0
damping = 10.0
"""

FULL = f"""
name = "full_scene"
description = "Every section and shape\\nsecond line"
duration = 2.0
control_rate = 500.0
physics_substeps = 4

[robot]
urdf = "{URDF}"
package_dirs = []
q0 = {Q0}
locked_joints = {{}}
collision = "bodies"
joint_damping = 0.1

[[robot.bodies]]
name = "ee"
frame = "lwr_link_7"
shape = "sphere"
radius = 0.1
offset = [0.0, 0.0, 0.05]

[[robot.bodies]]
name = "forearm"
frame = "lwr_link_5"
shape = "capsule"
radius = 0.07
length = 0.2
rpy = [0.1, 0.0, 0.0]

[controller]
type = "cartesian_impedance"
frame = "lwr_link_7"
stiffness = [300.0, 300.0, 300.0]
damping = 100.0
joint_damping = 1.0

[supervisor]
type = "augmented"
degree = 1
gains = [2.0]
backend = "analytic"
gamma = -2.0
weight = "euclidean"

[plant]
joint_friction = 0.1
velocity_from_positions = true
delay_cycles = 1
seed = 3

[[obstacles]]
name = "ball"
shape = "sphere"
radius = 0.2
[obstacles.motion]
type = "linear"
start = [0.45, -0.8, 0.42]
velocity = [0.0, 0.1, 0.0]

[[obstacles]]
name = "floor"
shape = "halfspace"
normal = [0.0, 0.0, 1.0]
offset = -0.3

[[obstacles]]
name = "crate"
shape = "box"
size = [0.2, 0.3, 0.4]
rpy = [0.0, 0.0, 0.5]
motion = {{ type = "circular", center = [0.5, 0.5, 0.5], radius = 0.1, angular_velocity = 1.0 }}

[[obstacles]]
name = "pole"
shape = "cylinder"
radius = 0.05
length = 1.0
motion = {{ type = "waypoints", points = [[1.0, 0.0, 0.5], [1.0, 0.5, 0.5]], times = [0.0, 2.0] }}

[[obstacles]]
name = "rock"
shape = "mesh"
file = "tet.stl"
scale = 2.0
motion = {{ type = "static", position = [0.0, 1.0, 0.2] }}

[[constraints]]
type = "distance"
bodies = ["ee", "forearm"]
obstacles = ["ball"]
margin = 0.02

[[constraints]]
type = "distance"
name = "all_pairs"

[[constraints]]
type = "joint_position"
gamma = -5.0

[[constraints]]
type = "joint_velocity"
joints = ["lwr_joint_1", "lwr_joint_2"]
max_velocity = [1.0, 1.5]

[[constraints]]
type = "cartesian_speed"
frame = "lwr_link_7"
max_speed = 1.0
directions = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]

[[constraints]]
type = "approach_speed"
max_speed = 0.5
obstacles = ["ball"]

[[constraints]]
type = "torque"
max_torque = 30.0
"""

TET_STL = """solid t
facet normal 0 0 -1
outer loop
vertex 0 0 0
vertex 0.1 0 0
vertex 0 0.1 0
endloop
endfacet
facet normal 0 -1 0
outer loop
vertex 0 0 0
vertex 0 0 0.1
vertex 0.1 0 0
endloop
endfacet
facet normal -1 0 0
outer loop
vertex 0 0 0
vertex 0 0.1 0
vertex 0 0 0.1
endloop
endfacet
facet normal 1 1 1
outer loop
vertex 0.1 0 0
vertex 0 0 0.1
vertex 0 0.1 0
endloop
endfacet
endsolid t
"""


def write(tmp_path: Path, text: str, name: str = "scene.toml") -> Path:
    (tmp_path / "tet.stl").write_text(TET_STL)
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def full_scene(tmp_path_factory: pytest.TempPathFactory) -> Scene:
    return load_scene(write(tmp_path_factory.mktemp("full"), FULL))


def test_minimal_scene_defaults(tmp_path: Path) -> None:
    """A minimal scene loads with the documented defaults."""
    scene = load_scene(write(tmp_path, MINIMAL))
    assert scene.name == "scene"
    assert scene.description == ""
    assert scene.control_rate == 500.0 and scene.physics_substeps == 4
    assert scene.robot.urdf == Path(URDF)
    assert scene.robot.collision == "bodies" and scene.robot.bodies == []
    assert scene.supervisor.type == "augmented" and scene.supervisor.degree == 1
    assert scene.supervisor.gains == [1.0] and scene.supervisor.gamma == -1.0
    assert scene.supervisor.weight == "inverse_inertia"
    assert scene.supervisor.backend in available_backends()
    assert scene.obstacles == [] and scene.constraints == []
    assert scene.plant["mass_scale"] == 1.0 and scene.plant["delay_cycles"] == 0
    assert scene.plant["velocity_from_positions"] is False
    np.testing.assert_allclose(scene.q0, [0.0, -0.5236, 0.0, 1.0472, 0.0, -1.5708, 0.0])


def test_full_scene_values(full_scene: Scene) -> None:
    """A scene using every section, shape, motion and constraint type loads its values."""
    s = full_scene
    assert s.name == "full_scene" and s.description.startswith("Every section")
    assert s.duration == 2.0 and s.physics_substeps == 4 and s.dt == pytest.approx(0.002)
    assert [b.name for b in s.robot.bodies] == ["ee", "forearm"]
    assert isinstance(s.robot.bodies[1].shape, Capsule)
    np.testing.assert_allclose(s.robot.bodies[0].offset, [0.0, 0.0, 0.05])
    shapes = [type(o.shape) for o in s.obstacles]
    assert shapes[:4] == [Sphere, HalfSpace, Box, Cylinder]
    assert isinstance(s.obstacles[4].shape, ConvexMesh)
    assert np.asarray(s.obstacles[4].shape.vertices).max() == pytest.approx(0.2)
    assert isinstance(s.obstacles[0].motion, Linear)
    assert isinstance(s.obstacles[1].motion, Static)
    assert isinstance(s.obstacles[3].motion, Waypoints)
    assert not np.allclose(s.obstacles[2].rotation, np.eye(3))
    assert [c.name for c in s.constraints] == [
        "distance_0",
        "all_pairs",
        "joint_position",
        "joint_velocity",
        "cartesian_speed",
        "approach_speed",
        "torque",
    ]
    assert s.controller.joint_damping == 1.0
    assert s.supervisor.weight == "euclidean" and s.supervisor.gains == [2.0]
    assert s.plant["joint_friction"] == 0.1 and s.plant["seed"] == 3
    assert s.build_robot() is s.build_robot()
    np.testing.assert_allclose(s.build_robot().joint_damping, 0.1)


def test_collision_urdf_adds_bodies(tmp_path: Path) -> None:
    """collision = "urdf" adds one body per URDF collision geometry, named after it."""
    text = FULL.replace('collision = "bodies"', 'collision = "urdf"')
    scene = load_scene(write(tmp_path, text))
    names = [b.name for b in scene.robot.bodies]
    robot = RobotModel(URDF, collision=True)
    assert robot.geometry is not None
    assert names == ["ee", "forearm", *[g.name for g in robot.geometry.geometryObjects]]
    sphere = next(b for b in scene.robot.bodies if b.name == "lwr_link_1_2")
    assert sphere.frame == "lwr_link_1" and isinstance(sphere.shape, Sphere)
    np.testing.assert_allclose(sphere.offset, [0.0, 0.06, 0.2])


@pytest.mark.parametrize("kind, degree", [("augmented", 1), ("plain", 0)])
def test_build_supervisor_steps(full_scene: Scene, kind: str, degree: int) -> None:
    """build_supervisor gives a Supervisor of the right degree whose step is finite at q0."""
    sup = full_scene.build_supervisor(kind)
    assert isinstance(sup, Supervisor) and sup.degree == degree
    assert sup.weight == "euclidean" and sup.backend == "analytic"  # as the file says
    tau, report = sup.step(0.0, full_scene.q0, np.zeros(7))
    assert tau.shape == (7,) and np.isfinite(tau).all()
    assert np.isfinite(report.h).all()


def test_build_supervisor_none_and_overrides(full_scene: Scene) -> None:
    """kind "none" gives None; the backend override is used and checked."""
    assert full_scene.build_supervisor("none") is None
    assert full_scene.build_supervisor().degree == 1  # type: ignore[union-attr]
    other = available_backends()[-1]
    assert full_scene.build_supervisor("plain", backend=other).backend == other  # type: ignore[union-attr]
    with pytest.raises(KeyError, match="analytic"):
        full_scene.build_supervisor("plain", backend="nope")
    with pytest.raises(ValueError, match="augmented"):
        full_scene.build_supervisor("sideways")


def test_cartesian_target_defaults_to_start(full_scene: Scene) -> None:
    """The cartesian target defaults to the frame's position at q0."""
    ctrl = full_scene.build_controller()
    assert isinstance(ctrl, CartesianImpedance)
    p, _ = full_scene.build_robot().frame_placement(full_scene.q0, "lwr_link_7")
    np.testing.assert_allclose(np.asarray(ctrl.target), p)


def test_list_scenes(tmp_path: Path) -> None:
    """list_scenes gives (name, first line of description) per *.toml, sorted."""
    write(tmp_path, FULL, "b.toml")
    write(tmp_path, MINIMAL, "a.toml")
    write(tmp_path, "x = [", "c.toml")
    listed = list_scenes(tmp_path)
    assert listed[0] == ("a", "")
    assert listed[1] == ("full_scene", "Every section and shape")
    assert listed[2][0] == "c" and "unreadable" in listed[2][1]


# (replace this, with that, expected key path, text the message must contain)
BROKEN = [
    ("radius = 0.2", "radius = -0.2", "obstacles[0].radius", "must be > 0, got -0.2"),
    ("duration = 2.0", "durration = 2.0", "durration", "allowed keys: name, description"),
    ("radius = 0.2", "raduis = 0.2", "obstacles[0].raduis", "allowed keys: name, shape, radius"),
    ("duration = 2.0", "", "duration", "missing required key"),
    (f"q0 = {Q0}", "", "robot.q0", "missing required key"),
    ("control_rate = 500.0", "control_rate = true", "control_rate", "must be a number"),
    ("offset = -0.3", 'offset = "low"', "obstacles[1].offset", "must be a number"),
    ("duration = 2.0", "duration = 0.0", "duration", "must be > 0"),
    ("control_rate = 500.0", "control_rate = -500.0", "control_rate", "must be > 0"),
    ("physics_substeps = 4", "physics_substeps = 0", "physics_substeps", "must be >= 1"),
    ("physics_substeps = 4", "physics_substeps = 2.5", "physics_substeps", "integer"),
    ("gamma = -2.0", "gamma = 0.5", "supervisor.gamma", "must be < 0"),
    ("gamma = -5.0", "gamma = 0.0", "constraints[2].gamma", "must be < 0"),
    ("degree = 1", "degree = 0", "supervisor.degree", "must be >= 1"),
    ("gains = [2.0]", "gains = [2.0, 1.0]", "supervisor.gains", "must have 1 values"),
    ("gains = [2.0]", "gains = [-2.0]", "supervisor.gains[0]", "must be > 0"),
    (f"q0 = {Q0}", "q0 = [0.0, 0.0, 0.0]", "robot.q0", "must have 7 values"),
    (f"q0 = {Q0}", "q0 = [0.0, -30.0, 0.0, 60.0, 0.0, -90.0, 0.0]", "robot.q0[1]", "limits"),
    ('frame = "lwr_link_5"', 'frame = "lwr_link_55"', "robot.bodies[1].frame", "unknown frame"),
    ('frame = "lwr_link_7"\nstiffness', 'frame = "tcp"\nstiffness', "controller.frame", "tcp"),
    ('bodies = ["ee", "forearm"]', 'bodies = ["ee", "hand"]', "constraints[0].bodies[1]", "ee"),
    (
        'obstacles = ["ball"]\nmargin',
        'obstacles = ["bal"]\nmargin',
        "constraints[0].obstacles[0]",
        "valid obstacles: ball, floor",
    ),
    ('name = "pole"', 'name = "ball"', "obstacles[3].name", "duplicate"),
    ('name = "forearm"', 'name = "ee"', "robot.bodies[1].name", "duplicate"),
    ('name = "all_pairs"', 'name = "torque"', "constraints[6].name", "duplicate"),
    ('backend = "analytic"', 'backend = "gurobi"', "supervisor.backend", "analytic"),
    ('shape = "cylinder"', 'shape = "cone"', "obstacles[3].shape", "sphere, capsule, box"),
    ('type = "linear"', 'type = "teleport"', "obstacles[0].motion.type", "static, linear"),
    ('type = "torque"', 'type = "force"', "constraints[6].type", "distance, joint_position"),
    ('type = "cartesian_impedance"', 'type = "pid"', "controller.type", "joint_impedance"),
    ('type = "augmented"', 'type = "super"', "supervisor.type", "augmented, plain, none"),
    ('weight = "euclidean"', 'weight = "mass"', "supervisor.weight", "inverse_inertia"),
    (f'urdf = "{URDF}"', 'urdf = "missing/robot.urdf"', "robot.urdf", "file not found"),
    ('file = "tet.stl"', 'file = "rock.stl"', "obstacles[4].file", "file not found"),
    ("size = [0.2, 0.3, 0.4]", "size = [0.2, -0.3, 0.4]", "obstacles[2].size[1]", "> 0"),
    ("length = 0.2", "length = 0.0", "robot.bodies[1].length", "must be > 0"),
    (
        'joints = ["lwr_joint_1", "lwr_joint_2"]',
        'joints = ["lwr_joint_1", "elbow"]',
        "constraints[3].joints[1]",
        "unknown joint",
    ),
    (
        "max_velocity = [1.0, 1.5]",
        "max_velocity = [1.0]",
        "constraints[3].max_velocity",
        "must have 2 values",
    ),
    ("max_speed = 0.5", "", "constraints[5].max_speed", "missing required key"),
    ("delay_cycles = 1", "delay_cycles = -1", "plant.delay_cycles", "must be >= 0"),
    (
        "velocity_from_positions = true",
        "velocity_from_positions = 1",
        "plant.velocity_from_positions",
        "true or false",
    ),
    ("joint_friction = 0.1", "joint_friction = [0.1]", "plant.joint_friction", "7 values"),
    ("seed = 3", "seeds = 3", "plant.seeds", "allowed keys: joint_damping"),
    (
        "locked_joints = {}",
        "locked_joints = { wrist = 0.0 }",
        "robot.locked_joints.wrist",
        "unknown joint",
    ),
    ("times = [0.0, 2.0]", "times = [2.0, 1.0]", "obstacles[3].motion.times[1]", "must be >"),
    (
        "stiffness = [300.0, 300.0, 300.0]",
        "stiffness = [300.0, 300.0]",
        "controller.stiffness",
        "must have 3 values",
    ),
    ('collision = "bodies"', 'collision = "mesh"', "robot.collision", "bodies, urdf"),
    ('collision = "bodies"', 'collision = "urdf"\n[robot.extra]', "robot.extra", "allowed keys"),
    ("joint_damping = 1.0", "joint_damping = -1.0", "controller.joint_damping", "must be >= 0"),
    ("joint_damping = 0.1", "joint_damping = [0.1, 0.2]", "robot.joint_damping", "7 values"),
    ("normal = [0.0, 0.0, 1.0]", "normal = [0.0, 0.0, 0.0]", "obstacles[1].normal", "non-zero"),
    (
        "max_speed = 1.0\ndirections",
        "max_speed = 1.0\nframe2 = 1\ndirections",
        "constraints[4].frame2",
        "allowed keys: type, name, gamma, priority, frame",
    ),
    ("duration = 2.0", "duration = = 2.0", "line", "invalid TOML"),
]


@pytest.mark.parametrize(
    "old, new, key, text", BROKEN, ids=[f"{b[2]}:{i}" for i, b in enumerate(BROKEN)]
)
def test_broken_scene_names_file_and_key(
    tmp_path: Path, old: str, new: str, key: str, text: str
) -> None:
    """Each broken variant raises SceneError naming the file, the exact key path and why."""
    assert old in FULL
    path = write(tmp_path, FULL.replace(old, new, 1), "broken.toml")
    with pytest.raises(SceneError) as info:
        load_scene(path)
    err = info.value
    if key == "line":
        assert err.key.startswith("line ")
        assert str(err).startswith(f"{path}: line ")
    else:
        assert err.key == key
        assert str(err).startswith(f"{path}: {key}: ")
    assert err.file == str(path)
    assert text in err.message


def test_scene_error_format_and_pickle() -> None:
    """SceneError's text is "<file>: <key>: <message>"; it is an InvalidInput and pickles."""
    err = SceneError("scenes/x.toml", "obstacles[1].radius", "must be > 0, got -0.2")
    assert str(err) == "scenes/x.toml: obstacles[1].radius: must be > 0, got -0.2"
    assert isinstance(err, ValueError)
    again = pickle.loads(pickle.dumps(err))
    assert str(again) == str(err) and again.key == err.key


def test_deeper_errors_become_scene_errors(tmp_path: Path) -> None:
    """A mesh file Coal cannot read is reported at the obstacle's file key."""
    path = write(tmp_path, FULL)
    (tmp_path / "tet.stl").write_text("not a mesh\n")
    with pytest.raises(SceneError) as info:
        load_scene(path)
    assert info.value.key == "obstacles[4].file"
    assert "cannot load the mesh" in info.value.message


def test_missing_scene_file(tmp_path: Path) -> None:
    """A scene file that does not exist is a SceneError naming it."""
    with pytest.raises(SceneError, match="no such scene file"):
        load_scene(tmp_path / "nope.toml")


def test_constraint_without_obstacles(tmp_path: Path) -> None:
    """A distance constraint in a scene without obstacles is rejected at its key."""
    text = MINIMAL + '\n[[constraints]]\ntype = "distance"\n'
    with pytest.raises(SceneError) as info:
        load_scene(write(tmp_path, text))
    assert info.value.key == "constraints[0].bodies"
