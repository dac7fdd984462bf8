"""Checks before the run (issue 14, item 3): nominal gains beyond the sampled-data limit are
warned with the limit, a NaN controller value is refused naming the controller, Φ(0) is
compared with a tolerance, and the QP weight has one default in Python and scene files."""

from __future__ import annotations

import dataclasses
import warnings
from pathlib import Path

import numpy as np
import pytest

import invqp
from invqp.robot.checks import (
    DAMPING_LIMIT,
    SampledDataWarning,
    sampled_data_warnings,
)
from invqp.scene import BUNDLED_SCENES, list_scenes
from invqp.scene.models.controllers import JointImpedanceController
from invqp.sim import runner
from invqp.sim.metrics import PHI_TOLERANCE, compute_metrics, single_boundary_touches
from invqp.sim.runner import on_boundary, run_warnings, simulate
from invqp.supervisor.supervisor import Supervisor

ROOT = Path(__file__).resolve().parents[1]
URDF = ROOT / "robots" / "lwr4plus" / "lwr4plus.urdf"
PAPER = ROOT / "scenes" / "paper_lwr4.toml"
Q0 = np.array([0.0, -0.5236, 0.0, 1.0472, 0.0, -1.5708, 0.0])
DT = 0.002
# the wrist joint 7 at 0.3 Nms/rad, the rest within their limits
WILD = [10.0, 10.0, 5.0, 5.0, 0.5, 0.2, 0.3]


@pytest.fixture(scope="module")
def robot() -> invqp.RobotModel:
    return invqp.RobotModel(URDF)


def bound(controller: invqp.NominalController, robot: invqp.RobotModel):
    controller.bind(robot)
    return controller


# -- gains against the sampled-data limit ---------------------------------------------------


def test_wrist_damping_beyond_2I_over_dt_is_warned_with_joint_and_limit(robot):
    """LWR4+ joint impedance with D₇ = 0.3 Nms/rad at 500 Hz: one warning naming
    lwr_joint_7 and its limit 2I/Δt = 0.087 Nms/rad from I = 8.7e-5 kg m²."""
    c = bound(invqp.JointImpedance([100.0] * 6 + [10.0], WILD), robot)
    lines = sampled_data_warnings(c, Q0, DT)
    assert len(lines) == 1
    line = lines[0]
    assert "damping" in line and "JointImpedance" in line and "lwr_joint_7" in line
    assert "0.087" in line and "8.7e-05" in line
    assert "lwr_joint_6" not in line  # 0.2 < 2 × 3.44e-3 / 0.002 = 3.44
    inertia = 1.0 / np.linalg.inv(robot.inertia(Q0))[6, 6]
    assert 2 * inertia / DT == pytest.approx(0.087, abs=5e-4)


def test_stiffness_beyond_4I_over_dt2_is_warned(robot):
    """K₇ = 100 Nm/rad is beyond 4I/Δt² = 87 Nm/rad: a stiffness warning names the joint."""
    c = bound(invqp.JointImpedance(100.0, [10.0, 10.0, 5.0, 5.0, 0.5, 0.2, 0.05]), robot)
    lines = sampled_data_warnings(c, Q0, DT)
    assert len(lines) == 1
    assert "stiffness" in lines[0] and "lwr_joint_7" in lines[0] and "87" in lines[0]


def test_armature_raises_the_limit(robot):
    """With 0.01 kg m² of rotor inertia on every joint the same gains are within the limit,
    given as the option or as the plant's inertia matrix."""
    c = bound(invqp.JointImpedance([100.0] * 6 + [10.0], WILD), robot)
    assert sampled_data_warnings(c, Q0, DT, armature=0.01) == []
    M = robot.inertia(Q0) + 0.01 * np.eye(robot.n)
    assert sampled_data_warnings(c, Q0, DT, inertia=M) == []


def test_cartesian_damping_is_checked_in_joint_space(robot):
    """A Cartesian damping of 3000 Ns/m (Jᵀ D_C J beyond the limit) warns; the paper's
    controller (100 Ns/m, its joint, inertial and null-space terms) does not."""
    wild = bound(invqp.CartesianImpedance("lwr_link_7", 300.0, 3000.0), robot)
    lines = sampled_data_warnings(wild, Q0, DT)
    assert len(lines) == 1 and "CartesianImpedance" in lines[0] and "damping" in lines[0]
    paper = invqp.CartesianImpedance(
        "lwr_link_7",
        300.0,
        100.0,
        inertial_damping=2.0,
        nullspace_stiffness=[50.0] * 6 + [1.0],
        nullspace_damping=[5.0] * 4 + [0.5, 0.5, 0.01],
    )
    assert sampled_data_warnings(bound(paper, robot), Q0, DT) == []
    # the inertial damping d_M M alone: eig(M⁻¹ d_M M) Δt = d_M Δt
    fast = bound(invqp.CartesianImpedance("lwr_link_7", 1.0, 1.0, inertial_damping=1100.0), robot)
    assert sampled_data_warnings(fast, Q0, DT)
    slow = bound(invqp.CartesianImpedance("lwr_link_7", 1.0, 1.0, inertial_damping=900.0), robot)
    assert 900.0 * DT < DAMPING_LIMIT and sampled_data_warnings(slow, Q0, DT) == []


def test_a_coupled_mode_beyond_the_limit_is_named_by_its_leading_joint(robot):
    """At the stretched arm (q = 0) joints 1, 3, 5 and 7 turn about one axis: dampings each
    within 2I_j/Δt together exceed the limit of their shared mode, which is warned."""
    c = bound(invqp.JointImpedance(10.0, [10.0, 10.0, 5.0, 5.0, 0.5, 0.2, 0.01]), robot)
    q = np.zeros(robot.n)
    lines = sampled_data_warnings(c, q, DT)
    assert len(lines) == 1 and "mode led by joint" in lines[0]
    K, D = c.joint_space_gains(q)
    effective = 1.0 / np.diag(np.linalg.inv(robot.inertia(q)))
    assert np.all(np.diag(D) < DAMPING_LIMIT * effective / DT)  # no joint alone is beyond


def test_a_run_warns_before_it_starts_and_in_its_metrics():
    """simulate warns (SampledDataWarning) before the first cycle and lists the line in
    metrics["warnings"]; the plant's armature option is taken into account."""
    scene = invqp.load_scene(PAPER)
    controller = JointImpedanceController(
        type="joint_impedance", stiffness=[100.0] * 6 + [10.0], damping=WILD
    )
    wild = dataclasses.replace(scene, controller=controller, duration=0.01)
    with pytest.warns(SampledDataWarning, match="lwr_joint_7"):
        m = simulate(wild, "none", progress=False).metrics
    assert any("sampled-data limit" in w and "lwr_joint_7" in w for w in m["warnings"])
    with warnings.catch_warnings():
        warnings.simplefilter("error", SampledDataWarning)
        m = simulate(wild, "none", progress=False, plant_overrides={"armature": 0.01}).metrics
    assert not any("sampled-data" in w for w in m["warnings"])


def test_bundled_scenes_do_not_warn_of_their_gains():
    """No bundled scene's nominal controller is beyond the sampled-data limit at its q0."""
    from invqp.sim.plants.mujoco import MujocoPlant, PlantOptions

    names = [name for name, _ in list_scenes(BUNDLED_SCENES)]
    assert len(names) >= 7
    for name in names:
        scene = invqp.load_scene(BUNDLED_SCENES / f"{name}.toml")
        sup = scene.build_supervisor("plain")
        assert sup is not None
        options = PlantOptions(physics_substeps=scene.physics_substeps, **scene.plant)
        plant = MujocoPlant(
            scene.build_robot(), list(sup.obstacles.values()), scene.control_rate, scene.q0, options
        )
        M = plant.mass_matrix(scene.q0)
        assert sampled_data_warnings(sup.controller, scene.q0, scene.dt, inertia=M) == [], name


# -- NaN controller values --------------------------------------------------------------------


@pytest.mark.parametrize(
    ("make", "key"),
    [
        (lambda: invqp.JointImpedance(10.0, 1.0, target=[0.0, np.nan, 0, 0, 0, 0, 0]), "target"),
        (lambda: invqp.JointImpedance([10.0, np.inf], 1.0), "stiffness"),
        (lambda: invqp.JointImpedance(10.0, np.nan), "damping"),
        (lambda: invqp.CartesianImpedance("lwr_link_7", 1.0, 1.0, target=[0, np.nan, 0]), "target"),
        (lambda: invqp.CartesianImpedance("lwr_link_7", np.inf, 1.0), "stiffness"),
        (lambda: invqp.CartesianImpedance("lwr_link_7", 1.0, [1.0, np.nan, 1.0]), "damping"),
        (lambda: invqp.CartesianImpedance("lwr_link_7", 1.0, 1.0, posture=[np.nan] * 7), "posture"),
        (
            lambda: invqp.CartesianImpedance("lwr_link_7", 1.0, 1.0, nullspace_damping=np.nan),
            "nullspace_damping",
        ),
        (
            lambda: invqp.CartesianImpedance("lwr_link_7", 1.0, 1.0, inertial_damping=np.inf),
            "inertial_damping",
        ),
    ],
)
def test_nan_controller_values_are_refused_naming_controller_and_key(make, key):
    """A NaN or an infinity in a controller's target or gains raises InvalidInput naming
    the controller class and the key."""
    with pytest.raises(invqp.InvalidInput) as info:
        make()
    assert info.value.what.endswith(f".{key}")
    assert info.value.what.split(".")[0] in ("JointImpedance", "CartesianImpedance")
    assert "NaN" in str(info.value)


def test_a_nan_target_set_later_is_refused(robot):
    """Assigning a NaN target to a running controller raises as well (a streamed target)."""
    joint = bound(invqp.JointImpedance(10.0, 1.0), robot)
    with pytest.raises(invqp.InvalidInput, match="JointImpedance.target"):
        joint.target = np.full(robot.n, np.nan)
    cart = bound(invqp.CartesianImpedance("lwr_link_7", 1.0, 1.0), robot)
    with pytest.raises(invqp.InvalidInput, match="CartesianImpedance.target"):
        cart.target = [0.5, np.inf, 0.3]
    cart.target = [0.5, 0.0, 0.3]
    np.testing.assert_array_equal(cart.target, [0.5, 0.0, 0.3])


# -- Φ(0) with a tolerance ---------------------------------------------------------------------


def _start_log(phi0: float, h0: float) -> dict[str, np.ndarray]:
    """A 10-cycle log of one row: Φ(0) = phi0 with h(0) = h0, active at cycle 0 only."""
    N = 10
    phi = np.full((N, 1), -0.5)
    phi[0, 0] = phi0
    h = np.full((N, 1), -0.1)
    h[0, 0] = h0
    active = np.zeros((N, 1), bool)
    active[0, 0] = True
    return {
        "t": DT * np.arange(N),
        "phi": phi,
        "h": h,
        "h_true": h,
        "active": active,
        "recovering": np.zeros((N, 1), bool),
        "relaxed": np.zeros(N, bool),
        "slack": np.zeros((N, 1)),
    }


def _supervisor(robot: invqp.RobotModel) -> Supervisor:
    ball = invqp.Obstacle("ball", invqp.Sphere(0.2), invqp.Static([0.6, 0.6, 0.4]))
    ee = invqp.RobotBody("ee", "lwr_link_7", invqp.Sphere(0.1))
    return invqp.PlainInvarianceControl(
        robot,
        invqp.CartesianImpedance("lwr_link_7", 300.0, 100.0),
        [invqp.DistanceConstraint([ee])],
        [ball],
        dt=DT,
    )


def test_a_start_on_the_boundary_is_not_outside_the_safe_set(robot):
    """Φ(0) = 1e-14 is within PHI_TOLERANCE (1 + |h|): no start warning; Φ(0) = 1e-6 is
    outside and warned, naming the row."""
    sup = _supervisor(robot)
    on = _start_log(1e-14, 0.0)
    assert not any("start outside" in w for w in run_warnings(sup, on, on["phi"][0], None, "plain"))
    off = _start_log(1e-6, 0.0)
    lines = run_warnings(sup, off, off["phi"][0], None, "plain")
    assert sum("start outside the safe set" in w and sup.row_names[0] in w for w in lines) == 1
    # the tolerance grows with |h|: 1e-9 × (1 + 10) covers 5e-9 where h = 10
    big = _start_log(0.5 * PHI_TOLERANCE * 11, 10.0)
    assert not any("start" in w for w in run_warnings(sup, big, big["phi"][0], None, "plain"))


def test_a_one_cycle_touch_of_the_boundary_is_no_chattering():
    """A start on the boundary (Φ(0) = 1e-14, active one cycle) counts no pulse and no
    chattering (without the boundary flags it would be 1/Δt = 500 Hz); a one-cycle
    activation with Φ = 1e-3 > tolerance still counts."""
    N = 10
    t = DT * np.arange(N)
    zeros = np.zeros(N, bool)

    def metrics(phi0: float, flags: bool) -> dict:
        log = _start_log(phi0, 0.0)
        boundary = on_boundary(log["phi"], log["h"], log["active"]) if flags else None
        return compute_metrics(
            t,
            np.zeros((N, 2)),
            np.zeros((N, 3)),
            log["h"],
            log["active"].any(axis=1),
            np.zeros(N),
            np.full(N, 1e-4),
            zeros,
            zeros,
            boundary,
        )

    assert metrics(1e-14, False)["chattering_hz"] == pytest.approx(1 / DT)
    touch = metrics(1e-14, True)
    assert touch["chattering_hz"] is None and touch["activation_pulses"] == 0
    assert touch["first_activation_s"] is None
    real = metrics(1e-3, True)
    assert real["activation_pulses"] == 1 and real["chattering_hz"] == pytest.approx(1 / DT)
    # a two-cycle activation on the boundary is kept: only single touches are dropped
    active = np.array([1, 1, 0, 0, 1, 0, 0, 0, 0, 0], bool)
    boundary = np.array([1, 1, 0, 0, 1, 0, 0, 0, 0, 0], bool)
    kept = single_boundary_touches(active, boundary)
    np.testing.assert_array_equal(kept, [1, 1, 0, 0, 0, 0, 0, 0, 0, 0])


def test_the_runner_ignores_a_start_on_the_boundary(monkeypatch):
    """End to end: a paper run whose first cycle reports one row active at Φ(0) = 1e-14
    has no start warning and no chattering; at Φ(0) = 1e-3 both are reported."""
    scene = dataclasses.replace(invqp.load_scene(PAPER), duration=0.1)
    step = Supervisor.step

    def with_start(phi0: float):
        def patched(self, t, q, dq, *args, **kwargs):
            tau, rep = step(self, t, q, dq, *args, **kwargs)
            if t == 0.0:
                phi, active = rep.phi.copy(), rep.active.copy()
                phi[0], active[0] = phi0, True
                rep = dataclasses.replace(rep, phi=phi, active=active)
            return tau, rep

        return patched

    monkeypatch.setattr(runner.Supervisor, "step", with_start(1e-14))
    m = simulate(scene, "plain", progress=False).metrics
    assert m["chattering_hz"] is None and m["activation_pulses"] == 0
    assert not any("start outside" in w for w in m["warnings"])
    monkeypatch.setattr(runner.Supervisor, "step", with_start(1e-3))
    m = simulate(scene, "plain", progress=False).metrics
    assert m["activation_pulses"] == 1 and m["chattering_hz"] == pytest.approx(1 / DT)
    assert any("start outside" in w for w in m["warnings"])


# -- one weight default ------------------------------------------------------------------------


def test_weight_default_is_one_and_euclidean_passes_through(tmp_path):
    """The scene default of [supervisor] weight is Supervisor's own default, and
    weight = "euclidean" in a scene file reaches the Supervisor as "euclidean"."""
    import inspect

    default = inspect.signature(Supervisor.__init__).parameters["weight"].default
    scene = invqp.load_scene(PAPER)
    text = PAPER.read_text().replace('weight = "inverse_inertia"', "")
    path = tmp_path / "paper.toml"
    path.write_text(text.replace('urdf = "../robots', f'urdf = "{ROOT.as_posix()}/robots'))
    plain_default = invqp.load_scene(path)
    assert plain_default.supervisor.weight == default == "inverse_inertia"
    sup = plain_default.build_supervisor("plain")
    assert sup is not None and sup.weight == default
    euclid = dataclasses.replace(
        scene, supervisor=scene.supervisor.model_copy(update={"weight": "euclidean"})
    )
    sup = euclid.build_supervisor("augmented")
    assert sup is not None and sup.weight == "euclidean"
