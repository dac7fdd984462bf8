"""Scene models: all errors at once, JSON Schema, scenes by name, custom parts, warnings."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
import tomllib
from pathlib import Path

import jsonschema
import numpy as np
import pytest

import invqp
from invqp.cli import main
from invqp.scene import BUNDLED_SCENES, SceneError, find_scene, load_scene
from invqp.scene.models import SceneWarning, scene_json_schema
from invqp.sim.runner import simulate

sys.path.insert(0, str(Path(__file__).parent))
from test_scene import BROKEN, FULL, MINIMAL, URDF, write  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # tools/ (the scene-docs generator) is not an installed package
INVQP = Path(sys.executable).parent / "invqp"
BUNDLED = sorted(BUNDLED_SCENES.glob("*.toml"))


def broken(keys: list[str]) -> str:
    """FULL with the first BROKEN change of each key applied."""
    text, done = FULL, set()
    for old, new, key, _ in BROKEN:
        if key in keys and key not in done:
            assert old in text, key
            text, _ = text.replace(old, new, 1), done.add(key)
    assert done == set(keys)
    return text


# independent mistakes in every section: each is reported, nothing else
SEVERAL = [
    "control_rate",
    "robot.q0[1]",
    "robot.joint_damping",
    "robot.bodies[1].frame",
    "controller.stiffness",
    "supervisor.gains[0]",
    "supervisor.gamma",
    "plant.seeds",
    "obstacles[0].radius",
    "obstacles[2].size[1]",
    "obstacles[3].motion.times[1]",
    "constraints[0].obstacles[0]",
    "constraints[3].max_velocity",
    "constraints[4].frame2",
]


def test_every_error_of_a_file_is_reported_at_once(tmp_path: Path) -> None:
    """Fourteen independent mistakes in one file give exactly those fourteen key paths, with
    the same messages as one at a time, in file order; str() has one line per problem."""
    path = write(tmp_path, broken(SEVERAL))
    with pytest.raises(SceneError) as info:
        load_scene(path)
    errors = info.value.errors
    assert sorted(e.key for e in errors) == sorted(SEVERAL)
    messages = {key: text for _, _, key, text in reversed(BROKEN)}
    for e in errors:
        assert messages[e.key] in e.message, e.key
        assert e.file == str(path)
    assert [e.key for e in errors][:2] == ["control_rate", "robot.q0[1]"]
    lines = str(info.value).splitlines()
    assert lines == [f"{path}: {e.key}: {e.message}" for e in errors]


def test_scene_error_with_several_problems_pickles(tmp_path: Path) -> None:
    """A SceneError holding several problems survives pickling with all of them."""
    import pickle

    with pytest.raises(SceneError) as info:
        load_scene(write(tmp_path, broken(SEVERAL)))
    again = pickle.loads(pickle.dumps(info.value))
    assert [e.key for e in again.errors] == [e.key for e in info.value.errors]
    assert str(again) == str(info.value)


def test_misspelt_key_comes_before_what_it_leaves_missing(tmp_path: Path) -> None:
    """A misspelt required key reports the unknown key first, then the missing one."""
    path = write(tmp_path, FULL.replace("radius = 0.2", "raduis = 0.2", 1))
    with pytest.raises(SceneError) as info:
        load_scene(path)
    assert [e.key for e in info.value.errors] == ["obstacles[0].raduis", "obstacles[0].radius"]


@pytest.mark.parametrize(
    "old, new, key, hint",
    [
        ("margin = 0.02", "margni = 0.02", "constraints[0].margni", '"margin"'),
        ('type = "linear"', 'type = "linaer"', "obstacles[0].motion.type", '"linear"'),
        ('frame = "lwr_link_5"', 'frame = "lwr_lnk_5"', "robot.bodies[1].frame", '"lwr_link_5"'),
        ('weight = "euclidean"', 'weight = "euclidian"', "supervisor.weight", '"euclidean"'),
    ],
)
def test_close_names_are_suggested(tmp_path: Path, old, new, key, hint) -> None:
    """A misspelt key, type, frame or choice names the closest valid one."""
    with pytest.raises(SceneError) as info:
        load_scene(write(tmp_path, FULL.replace(old, new, 1)))
    assert info.value.key == key
    assert info.value.message.endswith(f"(did you mean {hint}?)")


def test_load_scene_validates_given_tables(tmp_path: Path) -> None:
    """load_scene(path, data) validates the given (modified) tables, with paths relative to
    path's folder and path in the messages."""
    path = write(tmp_path, FULL)
    data = tomllib.loads(FULL)
    data["obstacles"][0]["radius"] = 0.3
    assert load_scene(path, data).obstacles[0].shape.radius == 0.3
    data["obstacles"][0]["radius"] = -0.3
    with pytest.raises(SceneError, match=rf"^{path}: obstacles\[0\]\.radius: must be > 0"):
        load_scene(path, data)


def test_without_the_urdf_the_rest_is_still_checked(tmp_path: Path) -> None:
    """A missing URDF is reported together with the errors that do not depend on it."""
    text = FULL.replace(f'urdf = "{URDF}"', 'urdf = "missing/robot.urdf"')
    text = text.replace("gamma = -2.0", "gamma = 0.5").replace("radius = 0.2", "radius = -1.0")
    with pytest.raises(SceneError) as info:
        load_scene(write(tmp_path, text))
    keys = [e.key for e in info.value.errors]
    assert keys == ["robot.urdf", "supervisor.gamma", "obstacles[0].radius"]


def test_cli_prints_one_line_per_problem(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    """`invqp run` on a file with several mistakes exits 2 with one error line for each."""
    path = write(tmp_path, broken(SEVERAL))
    code = main(["run", str(path), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == len(SEVERAL)
    assert all(line.startswith(f"invqp: error: {path}: ") for line in err)
    assert not (tmp_path / "out").exists()


# -- JSON Schema ---------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def validator() -> jsonschema.Draft202012Validator:
    schema = scene_json_schema()
    jsonschema.Draft202012Validator.check_schema(schema)
    return jsonschema.Draft202012Validator(schema)


@pytest.mark.parametrize("path", BUNDLED, ids=lambda p: p.stem)
def test_bundled_scenes_validate_against_the_schema(validator, path: Path) -> None:
    """Every bundled scene is valid against `invqp schema`'s JSON Schema."""
    data = tomllib.loads(path.read_text(encoding="utf-8"))
    errors = [e.message for e in validator.iter_errors(data)]
    assert errors == []


@pytest.mark.parametrize(
    "old, new, where, needle",
    [
        ("radius = 0.2", "radius = -0.2", ["obstacles", 0], ""),
        ("duration = 2.0", "durration = 2.0\nduration = 2.0", [], "durration"),
        ('type = "torque"', 'type = "force"', ["constraints", 6], ""),
        ("gamma = -2.0", "gamma = 0.5", ["supervisor", "gamma"], "0.5"),
    ],
    ids=["negative-radius", "unknown-key", "unknown-type", "positive-gamma"],
)
def test_schema_rejects_what_load_scene_rejects(validator, old, new, where, needle) -> None:
    """The schema flags a negative radius, an unknown key, a type and a γ ≥ 0, each at (or
    below) its table, and nothing else."""
    errors = list(validator.iter_errors(tomllib.loads(FULL.replace(old, new, 1))))
    assert errors
    assert all(list(e.absolute_path)[: len(where)] == where for e in errors)
    assert all(needle in e.message for e in errors)


def test_full_scene_is_valid_against_the_schema(validator) -> None:
    """The test scene using every section, shape, motion and constraint type is valid."""
    assert list(validator.iter_errors(tomllib.loads(FULL))) == []


def test_schema_command_prints_the_schema(capsys: pytest.CaptureFixture) -> None:
    """`invqp schema` prints scene_json_schema() as JSON."""
    assert main(["schema"]) == 0
    assert json.loads(capsys.readouterr().out) == scene_json_schema()


def test_committed_schema_is_the_printed_one() -> None:
    """docs/scene.schema.json (for editors, named by the #:schema line of the bundled
    scenes) is what `invqp schema` prints."""
    committed = (ROOT / "docs" / "scene.schema.json").read_text(encoding="utf-8")
    assert json.loads(committed) == scene_json_schema(), "run: python -m tools.scene_docs --write"
    for name in (
        "multi_obstacle_lwr4",
        "paper_lwr4",
        "paper_lwr4_real",
        "squeeze_lwr4",
        "two_obstacles",
    ):
        text = (BUNDLED_SCENES / f"{name}.toml").read_text(encoding="utf-8")
        assert text.startswith("#:schema ../docs/scene.schema.json\n")


def test_committed_scenes_md_is_generated_from_the_models() -> None:
    """docs/scenes.md is exactly what `python -m tools.scene_docs` generates."""
    from tools.scene_docs import scenes_markdown

    committed = (ROOT / "docs" / "scenes.md").read_text(encoding="utf-8")
    assert committed == scenes_markdown(), "run: python -m tools.scene_docs --write"


def _schema_keys_and_kinds(node: object, keys: set[str], kinds: set[str]) -> None:
    """Every property name of a JSON Schema, and every const of a `type` or `shape` key."""
    if isinstance(node, dict):
        for key, prop in node.get("properties", {}).items():
            keys.add(key)
            if key in ("type", "shape") and isinstance(prop, dict) and "const" in prop:
                kinds.add(prop["const"])
        for value in node.values():
            _schema_keys_and_kinds(value, keys, kinds)
    elif isinstance(node, list):
        for value in node:
            _schema_keys_and_kinds(value, keys, kinds)


def test_scenes_md_documents_every_key_of_the_schema() -> None:
    """Every key of `invqp schema` is in a key table of docs/scenes.md, every type and
    shape has its section or row, and package:// paths are explained."""
    from invqp.scene.models import CONSTRAINT_TYPES

    text = (ROOT / "docs" / "scenes.md").read_text(encoding="utf-8")
    keys: set[str] = set()
    kinds: set[str] = set()
    _schema_keys_and_kinds(scene_json_schema(), keys, kinds)
    assert {"self_collision", "sphere", "halfspace", "waypoints"} <= kinds
    assert set(CONSTRAINT_TYPES) <= kinds
    assert sorted(k for k in keys if f"| `{k}` |" not in text) == []
    undocumented = [k for k in kinds if f'type = "{k}"' not in text and f"| `{k}` |" not in text]
    assert undocumented == []
    assert "package://" in text and "`package://` paths" in text


# -- CLI: scenes by name, --duration, --out ---------------------------------------------------


def test_find_scene_by_name_stem_or_path(tmp_path: Path) -> None:
    """A bundled scene is found by name; a path is returned as given."""
    assert find_scene("paper_lwr4") == BUNDLED_SCENES / "paper_lwr4.toml"
    assert find_scene("two_obstacles") == BUNDLED_SCENES / "two_obstacles.toml"
    assert find_scene("two_obstacles.toml") == BUNDLED_SCENES / "two_obstacles.toml"
    assert find_scene(tmp_path / "x.toml") == tmp_path / "x.toml"
    assert find_scene("nothing_like_it") == Path("nothing_like_it")
    with pytest.raises(SceneError, match=r"bundled scenes: .*paper_lwr4, "):
        load_scene(find_scene("nothing_like_it"))


def test_run_bundled_scene_by_name_from_any_directory(tmp_path: Path) -> None:
    """`invqp run paper_lwr4 --duration 1` in an unrelated folder runs 500 cycles and writes
    its results there."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    proc = subprocess.run(
        [str(INVQP), "run", "paper_lwr4", "--duration", "1", "--out", "res"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
        env=env,
    )
    assert proc.returncode == 0, proc.stderr
    metrics = json.loads((tmp_path / "res" / "metrics.json").read_text())
    assert metrics["cycles"] == 500 and metrics["scene"] == "paper_lwr4"


@pytest.mark.parametrize("value", ["0", "-1", "abc", "inf"])
def test_bad_duration_exits_2(value: str, capsys: pytest.CaptureFixture) -> None:
    """--duration must be a number of seconds > 0: anything else exits 2 naming the option."""
    try:
        code = main(["run", "paper_lwr4", "--duration", value])
    except SystemExit as exc:  # argparse: not a number at all
        code = exc.code  # type: ignore[assignment]
    assert code == 2 and "--duration" in capsys.readouterr().err


@pytest.mark.parametrize("command", ["run", "compare"])
def test_out_that_is_a_file_exits_2_before_running(
    command: str, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    """An --out that is an existing file is refused with exit 2 and left untouched."""
    target = tmp_path / "results.txt"
    target.write_text("keep me")
    code = main([command, "paper_lwr4", "--out", str(target)])
    assert code == 2 and "--out" in capsys.readouterr().err
    assert target.read_text() == "keep me"


def test_copied_bundled_scene_says_how_to_fix_its_urdf(tmp_path: Path) -> None:
    """A bundled scene copied elsewhere names the bundled URDF and `invqp run NAME`."""
    copy = tmp_path / "mine.toml"
    copy.write_text((BUNDLED_SCENES / "paper_lwr4.toml").read_text(encoding="utf-8"))
    with pytest.raises(SceneError) as info:
        load_scene(copy)
    assert info.value.key == "robot.urdf"
    assert "file not found" in info.value.message
    assert (ROOT / "robots" / "lwr4plus" / "lwr4plus.urdf").as_posix() in info.value.message
    assert "invqp run paper_lwr4" in info.value.message


def test_relative_paths_resolve_from_the_scene_file(tmp_path: Path) -> None:
    """A relative urdf path is relative to the scene file, not to the working directory."""
    sub = tmp_path / "deep" / "er"
    sub.mkdir(parents=True)
    rel = os.path.relpath(URDF, sub)
    scene = load_scene(write(sub, MINIMAL.replace(f'"{URDF}"', f'"{rel}"')))
    assert scene.robot.urdf == Path(URDF)


# -- custom parts ----------------------------------------------------------------------------

MODULE = '''
import numpy as np
import invqp
from invqp.robot.kinematics import point_jets


class FloorAt(invqp.Constraint):
    """p_z(frame) >= z_min [m]."""

    base_degree = 2

    def __init__(self, frame, z_min, name="floor_at", gamma=None, priority=0):
        super().__init__(name, gamma, priority)
        self.frame, self.z_min = frame, float(z_min)

    def bind(self, robot, obstacles):
        self.frame_id = robot.frame_id(self.frame)
        self.frames = [self.frame_id]
        self.row_names = [f"{self.name}:{self.frame}"]

    def terms(self, ctx):
        row = np.array([ctx.frame_rows[self.frame_id]])
        pj = point_jets(ctx.frames, row, np.zeros((1, 3)))
        r = self.relative_degree(ctx.degree)
        derivs = -pj.derivs[:, :r, 2]
        derivs[:, 0] += self.z_min
        return invqp.ConstraintTerms(derivs, -pj.input_map[:, 2], -pj.derivs[:, r, 2])


class Hold(invqp.JointImpedance):
    """Joint impedance at fixed gains."""

    def __init__(self, gain):
        super().__init__(gain, gain / 10)
'''

CUSTOM_SCENE = f"""
duration = 2.5
[robot]
urdf = "{URDF}"
q0 = [0.0, -0.5236, 0.0, 1.0472, 0.0, -1.5708, 0.0]
[controller]
type = "cartesian_impedance"
frame = "lwr_link_7"
stiffness = 300.0
damping = 100.0
target = [0.59, 0.0, 0.429]
inertial_damping = 2.0
nullspace_stiffness = [50.0, 50.0, 50.0, 50.0, 50.0, 50.0, 1.0]
nullspace_damping = [5.0, 5.0, 5.0, 5.0, 0.5, 0.5, 0.01]
[supervisor]
backend = "analytic"
[[constraints]]
type = "python"
class = "user_limits:FloorAt"
frame = "lwr_link_7"
z_min = 0.46
"""


@pytest.fixture
def user_module(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A user's module user_limits.py in a folder on sys.path (not next to the scene)."""
    folder = tmp_path / "site"
    folder.mkdir()
    (folder / "user_limits.py").write_text(textwrap.dedent(MODULE))
    monkeypatch.syspath_prepend(str(folder))
    monkeypatch.delitem(sys.modules, "user_limits", raising=False)
    return folder


def test_custom_constraint_from_toml_is_enforced_in_closed_loop(user_module, tmp_path) -> None:
    """A Constraint class of the user's module named in [[constraints]] type = "python"
    gets the table's keys and keeps the flange above z_min in MuJoCo, where the unsupervised
    run goes 2 cm below it."""
    scene = load_scene(write(tmp_path, CUSTOM_SCENE))
    (built,) = scene.build_constraints()
    assert type(built).__name__ == "FloorAt" and built.z_min == 0.46 and built.name == "python"
    for kind, bound in (("augmented", True), ("none", False)):
        lowest = simulate(scene, kind, progress=False).log["p"][:, 2].min()
        if bound:
            assert 0.46 - 1e-3 <= lowest < 0.47
        else:
            assert lowest < 0.44


def test_simulate_takes_extra_constraint_objects(user_module, tmp_path) -> None:
    """invqp.simulate(..., constraints=[obj]) enforces the object besides the scene's (and
    the drive's torque limits the supervisor adds last)."""
    import user_limits

    scene = load_scene(write(tmp_path, CUSTOM_SCENE))
    scene.duration = 1.0
    extra = user_limits.FloorAt("lwr_link_7", 0.48, name="higher")
    result = invqp.simulate(scene, "plain", progress=False, constraints=[extra])
    assert result.row_names[:2] == ["python:lwr_link_7", "higher:lwr_link_7"]
    assert all(name.startswith("drive_torque:") for name in result.row_names[2:])
    assert result.log["p"][:, 2].min() >= 0.48 - 1e-3


def test_custom_controller_from_toml(user_module, tmp_path) -> None:
    """[controller] type = "python" builds the user's NominalController with the other keys."""
    text = MINIMAL.replace(
        'type = "joint_impedance"\nstiffness = 100.0\ndamping = 10.0',
        'type = "python"\nclass = "user_limits:Hold"\ngain = 80.0',
    )
    scene = load_scene(write(tmp_path, text))
    ctrl = scene.build_controller()
    assert type(ctrl).__name__ == "Hold"
    ctrl.bind(scene.build_robot())
    np.testing.assert_allclose(ctrl.K, 80.0)
    np.testing.assert_allclose(ctrl.D, 8.0)


@pytest.mark.parametrize(
    "line, key, text",
    [
        ('class = "user_limits:FloorAt"', "constraints[0].class", "user_limits:Nope"),
        ('class = "user_limits:FloorAt"', "constraints[0].class", "no_such_module:X"),
        ('class = "user_limits:FloorAt"', "constraints[0].class", "numpy:ndarray"),
        ("z_min = 0.46", "constraints[0].z_max", "z_max = 0.46"),
        ("z_min = 0.46", "constraints[0].z_min", "# no z_min"),
    ],
    ids=["missing-class", "missing-module", "not-a-constraint", "unknown-keyword", "missing-arg"],
)
def test_bad_custom_constraint_names_the_key(user_module, tmp_path, line, key, text) -> None:
    """A class that does not exist, import or derive from Constraint, a key its constructor
    does not take or an argument it needs missing is a SceneError at that key."""
    new = f'class = "{text}"' if ":" in text else text
    with pytest.raises(SceneError) as info:
        load_scene(write(tmp_path, CUSTOM_SCENE.replace(line, new)))
    assert info.value.key == key and len(info.value.errors) == 1
    message = info.value.message
    if ":" in text:
        assert text in message
    elif "z_max" in text:
        assert message.startswith("unknown key; allowed keys: type, class, frame, z_min, name")
    else:
        assert message == "missing required key (an argument of user_limits:FloorAt)"


def test_entry_point_names_a_constraint_type(user_module, tmp_path, monkeypatch) -> None:
    """A name registered in the invqp.constraints entry-point group is a [[constraints]]
    type; an unknown type's message lists it."""
    dist = user_module / "user_limits-1.0.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: user-limits\nVersion: 1.0\n")
    (dist / "entry_points.txt").write_text("[invqp.constraints]\nfloor_at = user_limits:FloorAt\n")
    text = CUSTOM_SCENE.replace(
        'type = "python"\nclass = "user_limits:FloorAt"', 'type = "floor_at"'
    )
    scene = load_scene(write(tmp_path, text))
    (built,) = scene.build_constraints()
    assert type(built).__name__ == "FloorAt" and built.name == "floor_at"
    with pytest.raises(SceneError) as info:
        load_scene(write(tmp_path, text.replace('"floor_at"', '"flor_at"')))
    assert info.value.key == "constraints[0].type"
    assert "python, floor_at" in info.value.message
    assert "floor_at" in json.dumps(scene_json_schema())


# -- validation gaps ---------------------------------------------------------------------------


def test_torque_limit_above_the_urdf_effort_warns(tmp_path: Path) -> None:
    """max_torque above the URDF's effort limit warns, naming the joint and both values."""
    effort = invqp.RobotModel(URDF).effort_limit
    text = MINIMAL + f'\n[[constraints]]\ntype = "torque"\nmax_torque = {effort.max() * 2}\n'
    with pytest.warns(SceneWarning, match=r"above the URDF's effort limit: lwr_joint_1 \(") as rec:
        load_scene(write(tmp_path, text))
    assert len(rec) == 1 and "lwr_joint_7 (" in str(rec[0].message)
    ok = MINIMAL + f'\n[[constraints]]\ntype = "torque"\nmax_torque = {effort.min() / 2}\n'
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error", SceneWarning)
        load_scene(write(tmp_path, ok))


@pytest.mark.parametrize(
    "make",
    [
        lambda: invqp.Sphere("0.1"),
        lambda: invqp.Sphere(True),
        lambda: invqp.Capsule(0.1, "0.2"),
        lambda: invqp.Cylinder(None, 0.2),
        lambda: invqp.Box(("0.1", 0.1, 0.1)),
        lambda: invqp.HalfSpace((0.0, 0.0, 1.0), "0"),
        lambda: invqp.Static(["0", 0, 0]),
        lambda: invqp.Linear([0, 0, 0], "fast"),
        lambda: invqp.Circular([0, 0, 0], "0.1", 1.0),
        lambda: invqp.Circular([0, 0, 0], 0.1, 1.0, axis=[0, 0, 0]),
        lambda: invqp.Waypoints([[0, 0, 0], [1, 0, "0"]], [0, 1]),
        lambda: invqp.Obstacle("ball", "sphere", invqp.Static([0, 0, 0])),
        lambda: invqp.RobotBody("ee", "lwr_link_7", invqp.Sphere(0.1), offset=[0, 0]),
    ],
    ids=[str(i) for i in range(13)],
)
def test_geometry_refuses_wrong_types(make) -> None:
    """Shapes, motions, obstacles and bodies refuse strings, booleans and wrong shapes at
    construction with InvalidInput."""
    with pytest.raises(invqp.InvalidInput):
        make()


def test_the_examples_of_scenes_md_make_a_valid_scene(tmp_path: Path) -> None:
    """The example of every section of docs/scenes.md, put together, is a valid scene."""
    from tools.scene_docs import SECTIONS

    text = "\n".join(example for _, _, _, example in SECTIONS)
    text = text.replace('"../robots/lwr4plus/lwr4plus.urdf"', f'"{URDF}"')
    scene = load_scene(write(tmp_path, text))
    assert [o.name for o in scene.obstacles] == ["ball", "floor", "crate"]
    assert [c.name for c in scene.constraints] == [
        "distance",
        "joint_velocity",
        "torque",
        "self_collision",
    ]
    assert [b.name for b in scene.robot.bodies] == ["ee", "forearm"]


def test_every_supervisor_key_reaches_the_supervisor(tmp_path: Path) -> None:
    """Each [supervisor] key is a Supervisor argument (or builds one), and non-default values
    in a file arrive in the built supervisor."""
    import inspect

    from invqp.scene.build import supervisor_options
    from invqp.scene.models import SupervisorSection

    params = set(inspect.signature(invqp.Supervisor.__init__).parameters)
    options = supervisor_options(SupervisorSection.model_validate({}))
    assert set(options) <= params
    built_elsewhere = {"type", "degree", "gains", "backend", "observer", "observer_gain"}
    assert set(SupervisorSection.model_fields) == set(options) | built_elsewhere
    text = MINIMAL + (
        '\n[supervisor]\nobserver = "momentum"\nobserver_gain = 50.0\nlookahead = false\n'
        "disturbance_rate = false\ncompensate_sensing = false\ndisturbance_margin = 0.5\n"
        'nominal_rate = "measured"\nimplicit_nominal = false\nrecovery_rate = 1.5\n'
    )
    sup = load_scene(write(tmp_path, text)).build_supervisor()
    assert sup is not None
    assert sup.lookahead is False and sup.implicit_nominal is False
    assert sup.disturbance_rate is False and sup.compensate_sensing is False
    np.testing.assert_allclose(sup.disturbance_margin, 0.5)
    assert type(sup.observer).__name__ == "MomentumObserver" and sup.recovery_rate == 1.5


def test_cli_prints_a_scene_warning_on_one_line(tmp_path: Path, capsys) -> None:
    """`invqp run` shows the effort-limit warning as one `warning:` line and runs."""
    effort = invqp.RobotModel(URDF).effort_limit
    text = MINIMAL.replace("duration = 1.0", "duration = 0.02")
    text += f'\n[[constraints]]\ntype = "torque"\nmax_torque = {effort.max() * 2}\n'
    code = main(["run", str(write(tmp_path, text)), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if "effort limit" in ln]
    assert code == 0 and len(lines) == 1
    assert lines[0].startswith("warning: ") and "lwr_joint_1 (" in lines[0]


@pytest.mark.parametrize("old, new, key, text", BROKEN, ids=[b[2] for b in BROKEN])
def test_every_broken_scene_exits_2_naming_its_key(
    tmp_path: Path, capsys: pytest.CaptureFixture, old: str, new: str, key: str, text: str
) -> None:
    """`invqp run` on each malformed scene of test_scene.py exits 2 before running, and its
    first error line names the file, the key path and the reason."""
    path = write(tmp_path, FULL.replace(old, new, 1), "broken.toml")
    code = main(["run", str(path), "--out", str(tmp_path / "out")])
    first = capsys.readouterr().err.splitlines()[0]
    assert code == 2 and not (tmp_path / "out").exists()
    prefix = f"invqp: error: {path}: {key}" if key != "line" else f"invqp: error: {path}: line "
    assert first.startswith(prefix) and text in first


def test_torque_rate_constraint_from_toml(tmp_path: Path) -> None:
    """[[constraints]] type = "torque_rate" builds a TorqueRateConstraint; its max_rate needs one
    value per joint of the constraint and is required."""
    entry = '\n[[constraints]]\ntype = "torque_rate"\njoints = ["lwr_joint_1", "lwr_joint_2"]\n'
    scene = load_scene(write(tmp_path, MINIMAL + entry + "max_rate = [100.0, 200.0]\n"))
    (built,) = scene.build_constraints()
    assert isinstance(built, invqp.TorqueRateConstraint) and built.name == "torque_rate"
    for extra, message in (("max_rate = [100.0]\n", "must have 2 values"), ("", "missing")):
        with pytest.raises(SceneError) as info:
            load_scene(write(tmp_path, MINIMAL + entry + extra))
        assert info.value.key == "constraints[0].max_rate" and message in info.value.message


def test_trimesh_obstacle_from_toml(tmp_path: Path) -> None:
    """shape = "trimesh" reads a triangle mesh (relative to the scene) as an invqp.Mesh
    obstacle that a distance constraint binds to; a robot body cannot be one."""
    obstacle = (
        '\n[[robot.bodies]]\nname = "ee"\nframe = "lwr_link_7"\nshape = "sphere"\nradius = 0.1\n'
        '\n[[obstacles]]\nname = "shelf"\nshape = "trimesh"\nfile = "tet.stl"\nscale = 2.0\n'
        'motion = { type = "static", position = [0.6, 0.0, 0.0] }\n'
        '\n[[constraints]]\ntype = "distance"\n'
    )
    scene = load_scene(write(tmp_path, MINIMAL + obstacle))
    (shelf,) = scene.obstacles
    assert isinstance(shelf.shape, invqp.Mesh)
    assert np.asarray(shelf.shape.vertices).max() == pytest.approx(0.2)
    assert scene.build_supervisor("plain") is not None
    body = obstacle.replace('shape = "sphere"\nradius = 0.1', 'shape = "trimesh"\nfile = "tet.stl"')
    with pytest.raises(SceneError) as info:
        load_scene(write(tmp_path, MINIMAL + body))
    assert info.value.key == "robot.bodies[0].shape" and "trimesh" in info.value.message
