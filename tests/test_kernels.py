"""The compiled cycle kernels (invqp/kernels/_kernel.c) against their NumPy references, on random
states, and the whole supervisor step under both implementations."""

from __future__ import annotations

import threading
from pathlib import Path

import numpy as np
import pytest
import test_momentum_kernel  # the momentum observer's kernel agreement test (likewise)
import test_observers  # the estimation kernels' agreement tests (a module: not collected twice)
import test_pair_features  # the classification kernel's (likewise)
from lwr4 import HOLD, Q0, URDF

import invqp
from invqp import kernels
from invqp.constraints.base import CycleContext
from invqp.constraints.pairs import closest_features
from invqp.exceptions import UnknownName
from invqp.invariance.policy import PolicyResult
from invqp.kernels import KERNELS
from invqp.robot.kinematics import (
    frame_jets,
    frame_jets_reference,
    frame_motion,
    frame_motion_reference,
    joint_jet,
)
from invqp.sim.plants.pinocchio import PinocchioPlant
from invqp.supervisor.augmentation import implicit_nominal_step

RNG = np.random.default_rng(7)


def random_state(robot: invqp.RobotModel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A generic configuration, velocity and torque of the LWR4+."""
    q = Q0 + 0.6 * RNG.standard_normal(robot.n)
    return q, 0.8 * RNG.standard_normal(robot.n), 20.0 * RNG.standard_normal(robot.n)


def test_the_compiled_kernels_are_built_and_in_use() -> None:
    """`make .venv` builds the extension, and invqp runs it by default."""
    assert kernels.compiled is not None
    assert kernels.current() == "compiled"


def test_an_unknown_implementation_is_refused_with_the_valid_names() -> None:
    """use() names the implementations that exist."""
    with pytest.raises(UnknownName) as err:
        kernels.use("fortran")
    assert err.value.valid == ["compiled", "numpy"]


@pytest.mark.parametrize("degree", [0, 1])
def test_frame_jets_match_the_numpy_reference(degree: int) -> None:
    """Every frame of the robot (joint, link and fixed frames, the universe): positions,
    rotations, all derivatives and input maps agree with the reference to 1e-12."""
    robot = invqp.RobotModel(URDF)
    frames = list(range(len(robot.model.frames)))
    for _ in range(5):
        q, dq, tau = random_state(robot)
        dyn = robot.dynamics(q, dq, tau, derivatives=degree == 1)
        jet = joint_jet(q, dq, dyn, degree)
        fast = frame_jets(robot, frames, jet, degree)
        ref = frame_jets_reference(robot, frames, jet, degree)
        for name, a, b in zip(fast._fields, fast, ref, strict=True):
            scale = 1.0 + np.abs(b).max()
            assert np.abs(a - b).max() <= 1e-12 * scale, name


def test_frame_motion_matches_pinocchio_frame_jacobians_and_their_rates() -> None:
    """Origins, position Jacobians and their time variation of every frame, from the
    compiled forward kinematics, agree with Pinocchio's getters to 1e-12."""
    robot = invqp.RobotModel(URDF)
    frames = list(range(len(robot.model.frames)))
    for _ in range(5):
        q, dq, _ = random_state(robot)
        fast = frame_motion(robot, frames, q, dq)
        ref = frame_motion_reference(robot, frames, q, dq)
        for name, a, b in zip(fast._fields, fast, ref, strict=True):
            assert np.abs(a - b).max() <= 1e-12 * (1.0 + np.abs(b).max()), name


def test_a_joint_the_compiled_kinematics_does_not_know_runs_the_reference() -> None:
    """A robot whose chain table cannot be built (here: forced to None) still gets exact
    frame jets, from the reference path."""
    robot = invqp.RobotModel(URDF)
    frames = [robot.frame_id("lwr_link_7")]
    robot.frame_table(frames).chain = None
    q, dq, tau = random_state(robot)
    dyn = robot.dynamics(q, dq, tau, derivatives=True)
    jet = joint_jet(q, dq, dyn, 1)
    got = frame_jets(robot, frames, jet, 1)
    ref = frame_jets_reference(robot, frames, jet, 1)
    assert np.array_equal(got.lin, ref.lin)


def pair_context(
    robot: invqp.RobotModel,
    bodies: list[invqp.RobotBody],
    obstacles: dict[str, invqp.Obstacle],
    degree: int,
    state: tuple[np.ndarray, np.ndarray, np.ndarray],
    t: float,
    switch_safe: bool = False,
) -> tuple:
    """A bound distance constraint's PairSet with the cycle context at (q, q̇, τ) and time t,
    its pairs' frame rows and obstacle jets: what `_sphere_jets` and `_feature_jets` read
    (by default the exact d̈, switch_safe off)."""
    constraint = invqp.DistanceConstraint(bodies, switch_safe=switch_safe)
    constraint.bind(robot, obstacles)
    pairs = constraint.pairs
    frame_ids = sorted(set(pairs.frames))
    frame_rows = {f: i for i, f in enumerate(frame_ids)}
    q, dq, tau = state
    dyn = robot.dynamics(q, dq, tau, derivatives=degree == 1)
    jet = joint_jet(q, dq, dyn, degree)
    frames = frame_jets(robot, frame_ids, jet, degree)
    states = {nm: o.motion.state(t) for nm, o in obstacles.items()}
    ctx = CycleContext(
        t, degree, robot, jet, np.zeros((degree, robot.n)), states, frames, frame_rows, 0.002
    )
    rows = np.array([frame_rows[f] for f in pairs.pair_frame])
    return pairs, ctx, rows, pairs._obstacle_jets(ctx)


@pytest.mark.parametrize("degree", [0, 1])
def test_sphere_pair_kernel_matches_the_numpy_reference(degree: int) -> None:
    """Robot spheres with offsets on several links against moving sphere obstacles: the
    distances, their derivatives and the input rows agree with the reference path."""
    robot = invqp.RobotModel(URDF)
    bodies = [
        invqp.RobotBody("a", "lwr_link_7", invqp.Sphere(0.1)),
        invqp.RobotBody("b", "lwr_link_5", invqp.Sphere(0.07), offset=np.array([0.0, 0.02, 0.1])),
        invqp.RobotBody("c", "lwr_link_3", invqp.Sphere(0.07), offset=np.array([0.03, 0.0, 0.1])),
    ]
    obstacles = {
        f"o{j}": invqp.Obstacle(
            f"o{j}",
            invqp.Sphere(0.1 + 0.05 * j),
            invqp.Linear(np.array([0.4, 0.1 * j, 0.6]), np.array([0.0, 0.2, -0.1 * j])),
        )
        for j in range(2)
    }
    q, dq, tau = random_state(robot)
    pairs, ctx, rows, obs = pair_context(robot, bodies, obstacles, degree, (q, dq, tau), 0.3)
    assert kernels.compiled is not None
    fast = pairs._sphere_point_kernel(kernels.compiled.sphere_pairs, ctx, rows, obs)
    ref = pairs._sphere_jets_reference(ctx, rows, obs)
    assert fast.derivs.shape == (6, degree + 3)
    for name, a, b in zip(fast._fields, fast, ref, strict=True):
        assert np.abs(a - b).max() <= 1e-11 * (1.0 + np.abs(b).max()), name


def _box_region(pairs: object, ctx: CycleContext, rows: np.ndarray, obs: np.ndarray) -> set:
    """The regions (number of axes beyond the half sides: 0 inside, 1 face, 2 edge, 3
    vertex) of the sphere centres against the box obstacle "box"."""
    j = [o.name for o in pairs.obstacles].index("box")
    sel = np.nonzero(pairs._sphere_obstacle == j)[0]
    box = pairs.obstacles[j]
    offsets = (ctx.frames.rotation[rows[sel]] @ pairs._sphere_local[sel][:, :, None])[:, :, 0]
    centres = ctx.frames.position[rows[sel]] + offsets
    local = (centres - obs[j, 0]) @ box.rotation
    return set((np.abs(local) > box.shape.half).sum(axis=1).tolist())


#: a convex rock: a box with a pyramid on top (faces, edges and vertices of several kinds)
ROCK = np.array(
    [[x, y, z] for x in (-0.1, 0.1) for y in (-0.08, 0.08) for z in (-0.06, 0.06)]
    + [[0.0, 0.0, 0.15]]
)


def _centres(pairs: object, ctx: CycleContext, rows: np.ndarray, j: int) -> np.ndarray:
    """The world centres of the robot spheres paired with obstacle j [m]."""
    at = pairs._sphere_obstacle == j  # type: ignore[attr-defined]
    local = pairs._sphere_local[at]  # type: ignore[attr-defined]
    rot = ctx.frames.rotation[rows[at]]
    return ctx.frames.position[rows[at]] + (rot @ local[:, :, None])[:, :, 0]


@pytest.mark.parametrize("switch_safe", [False, True])
@pytest.mark.parametrize("degree", [0, 1])
def test_sphere_feature_kernel_matches_the_numpy_reference(degree: int, switch_safe: bool) -> None:
    """Robot spheres (offsets, several links) against a ball, a half-space, a rotated box, a
    rotated capsule, a rotated cylinder and a rotated convex mesh, all moving, placed around
    the spheres so that the centres fall on a box face, edge and vertex, inside the box,
    beside the capsule's core and beyond its ends, on the cylinder's side, caps and rims, on
    the mesh's faces, edges and vertices, and within the switch band: distances, derivatives
    (with the switch-safe blend), rows and radii agree with the reference path (Coal's
    nearest point of the mesh)."""
    from invqp.geometry import rpy_matrix

    robot = invqp.RobotModel(URDF)
    bodies = [
        invqp.RobotBody("a", "lwr_link_7", invqp.Sphere(0.1)),
        invqp.RobotBody("b", "lwr_link_5", invqp.Sphere(0.07), offset=np.array([0.0, 0.02, 0.1])),
        invqp.RobotBody("c", "lwr_link_3", invqp.Sphere(0.07), offset=np.array([0.03, 0.0, 0.1])),
        invqp.RobotBody("d", "lwr_link_4", invqp.Sphere(0.06)),
    ]
    rng = np.random.default_rng(11)
    regions: set[int] = set()
    cylinder: set[str] = set()
    mesh_kinds: set[bool] = set()
    for trial in range(24):
        q, dq, tau = random_state(robot)
        hand = robot.frame_placement(q, "lwr_link_7")[0]
        wrist = robot.frame_placement(q, "lwr_link_5")[0]
        box_at = hand + rng.uniform(-0.25, 0.25, 3) * (trial % 4 != 0)
        obstacles = {
            "ball": invqp.Obstacle(
                "ball", invqp.Sphere(0.1), invqp.Linear(hand + 0.3, np.array([0.0, 0.2, -0.1]))
            ),
            "floor": invqp.Obstacle(
                "floor",
                invqp.HalfSpace((0.1, -0.2, 1.0), 0.05 * trial - 0.4),
                invqp.Linear(np.zeros(3), np.array([0.0, 0.0, 0.05])),
                rotation=rpy_matrix(rng.uniform(-0.3, 0.3, 3)),
            ),
            "box": invqp.Obstacle(
                "box",
                invqp.Box((0.3, 0.2, 0.25)),
                invqp.Linear(box_at, rng.standard_normal(3) * 0.2),
                rotation=rpy_matrix(rng.uniform(-np.pi, np.pi, 3)),
            ),
            "rod": invqp.Obstacle(
                "rod",
                invqp.Capsule(0.05, 0.3),
                invqp.Linear(wrist + rng.uniform(-0.3, 0.3, 3), rng.standard_normal(3) * 0.2),
                rotation=rpy_matrix(rng.uniform(-np.pi, np.pi, 3)),
            ),
            "can": invqp.Obstacle(
                "can",
                invqp.Cylinder(0.12, 0.25),
                invqp.Linear(hand + rng.uniform(-0.3, 0.3, 3), rng.standard_normal(3) * 0.2),
                rotation=rpy_matrix(rng.uniform(-np.pi, np.pi, 3)),
            ),
            "rock": invqp.Obstacle(
                "rock",
                invqp.ConvexMesh(ROCK),
                invqp.Linear(wrist + rng.uniform(-0.3, 0.3, 3), rng.standard_normal(3) * 0.2),
                rotation=rpy_matrix(rng.uniform(-np.pi, np.pi, 3)),
            ),
        }
        state = (q, dq, tau)
        pairs, ctx, rows, obs = pair_context(
            robot, bodies, obstacles, degree, state, 0.1, switch_safe
        )
        assert pairs._closed_form
        regions |= _box_region(pairs, ctx, rows, obs)
        can = [o.name for o in pairs.obstacles].index("can")
        at = pairs._sphere_obstacle == can
        centres = (
            ctx.frames.position[rows[at]]
            + (ctx.frames.rotation[rows[at]] @ pairs._sphere_local[at][:, :, None])[:, :, 0]
        )
        feats = closest_features(pairs.obstacles[can], obs[can, 0], centres)
        kinds = zip(feats.circle, feats.planar, strict=True)
        cylinder |= {"rim" if c else "cap" if p else "side" for c, p in kinds}
        rock = [o.name for o in pairs.obstacles].index("rock")
        mesh_kinds |= set(
            closest_features(
                pairs.obstacles[rock], obs[rock, 0], _centres(pairs, ctx, rows, rock)
            ).planar.tolist()
        )
        assert kernels.compiled is not None
        fast = pairs._sphere_feature_kernel(kernels.compiled.sphere_features, ctx, rows, obs)
        ref = pairs._sphere_jets_reference(ctx, rows, obs)
        assert fast.derivs.shape == (24, degree + 3)
        for name, a, b in zip(fast._fields, fast, ref, strict=True):
            assert np.abs(a - b).max() <= 1e-11 * (1.0 + np.abs(b).max()), (name, trial)
    assert regions == {0, 1, 2, 3}  # inside, face, edge and vertex of the box were checked
    assert cylinder == {"side", "cap", "rim"}
    assert mesh_kinds == {False, True}  # mesh faces, and its edges or vertices


@pytest.mark.parametrize("degree", [0, 1])
def test_sphere_pairs_of_other_obstacles_take_the_reference_in_the_same_call(degree: int) -> None:
    """Robot spheres against a box, a cylinder, a ball and a convex mesh (the compiled
    kernel) and a triangle mesh (the reference) in one PairSet, switch-safe: `_sphere_jets`
    gives every pair what the reference gives."""
    robot = invqp.RobotModel(URDF)
    bodies = [
        invqp.RobotBody("a", "lwr_link_7", invqp.Sphere(0.1)),
        invqp.RobotBody("b", "lwr_link_5", invqp.Sphere(0.07), offset=np.array([0.0, 0.02, 0.1])),
    ]
    tetra = np.array([[0.0, 0.0, 0.0], [0.2, 0.0, 0.0], [0.0, 0.2, 0.0], [0.0, 0.0, 0.2]])
    rng = np.random.default_rng(3)
    for _ in range(6):
        q, dq, tau = random_state(robot)
        hand = robot.frame_placement(q, "lwr_link_7")[0]
        obstacles = {
            "box": invqp.Obstacle(
                "box",
                invqp.Box((0.2, 0.3, 0.1)),
                invqp.Linear(hand + rng.uniform(-0.3, 0.3, 3), np.ones(3) * 0.1),
            ),
            "can": invqp.Obstacle(
                "can",
                invqp.Cylinder(0.05, 0.2),
                invqp.Linear(hand + rng.uniform(-0.3, 0.3, 3), np.zeros(3)),
            ),
            "ball": invqp.Obstacle("ball", invqp.Sphere(0.1), invqp.Static(hand + 0.4)),
            "mesh": invqp.Obstacle("mesh", invqp.ConvexMesh(tetra), invqp.Static(hand - 0.3)),
            "shelf": invqp.Obstacle(
                "shelf",
                invqp.Mesh(tetra, np.array([[0, 1, 2], [0, 1, 3], [0, 2, 3], [1, 2, 3]])),
                invqp.Static(hand + rng.uniform(-0.3, 0.3, 3)),
            ),
        }
        pairs, ctx, rows, obs = pair_context(
            robot, bodies, obstacles, degree, (q, dq, tau), 0.1, True
        )
        assert (len(pairs._closed_pairs), len(pairs._open_pairs)) == (8, 2)
        got = pairs._sphere_jets(ctx, rows, obs)
        ref = pairs._sphere_jets_reference(ctx, rows, obs)
        for name, a, b in zip(got._fields, got, ref, strict=True):
            assert np.abs(a - b).max() <= 1e-11 * (1.0 + np.abs(b).max()), name


@pytest.mark.parametrize("switch_safe", [False, True])
@pytest.mark.parametrize("degree", [0, 1])
def test_feature_pair_kernel_matches_the_numpy_reference(degree: int, switch_safe: bool) -> None:
    """Capsule, box, cylinder and mesh bodies against ball, box, half-space, capsule,
    cylinder and mesh obstacles at random configurations: on the features Coal's closest
    points name (point, line, plane, circle on either side), the compiled distance jets,
    rows and the switch-safe bound of the balls equal the NumPy reference."""
    from invqp.geometry import rpy_matrix

    robot = invqp.RobotModel(URDF)
    tetra = np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.0, 0.1, 0.0], [0.0, 0.0, 0.1]])
    bodies = [
        invqp.RobotBody(
            "fore", "lwr_link_4", invqp.Capsule(0.06, 0.3), offset=np.array([0, 0, 0.1])
        ),
        invqp.RobotBody(
            "wrist",
            "lwr_link_5",
            invqp.Box((0.1, 0.08, 0.15)),
            rotation=rpy_matrix([0.3, 0.2, 0.1]),
        ),
        invqp.RobotBody(
            "hand", "lwr_link_7", invqp.Cylinder(0.05, 0.12), offset=np.array([0.0, 0.0, 0.05])
        ),
        invqp.RobotBody(
            "tip", "lwr_link_6", invqp.ConvexMesh(tetra), offset=np.array([0.02, 0.0, 0.1])
        ),
    ]
    rng = np.random.default_rng(9)
    kinds_seen: set[tuple[int, int]] = set()
    for _ in range(10):
        q, dq, tau = random_state(robot)
        hand = robot.frame_placement(q, "lwr_link_7")[0]

        def near(scale: float = 0.3, hand: np.ndarray = hand) -> np.ndarray:
            return hand + rng.uniform(-scale, scale, 3)

        def turn() -> np.ndarray:
            return rpy_matrix(rng.uniform(-np.pi, np.pi, 3))

        obstacles = {
            "ball": invqp.Obstacle(
                "ball", invqp.Sphere(0.08), invqp.Linear(near(), np.ones(3) * 0.1)
            ),
            "box": invqp.Obstacle(
                "box",
                invqp.Box((0.2, 0.3, 0.1)),
                invqp.Linear(near(), np.zeros(3)),
                rotation=turn(),
            ),
            "floor": invqp.Obstacle(
                "floor", invqp.HalfSpace((0.1, 0.0, 1.0), -0.2), invqp.Static(np.zeros(3))
            ),
            "rod": invqp.Obstacle(
                "rod",
                invqp.Capsule(0.03, 0.3),
                invqp.Linear(near(), np.array([0.0, 0.1, 0.0])),
                rotation=turn(),
            ),
            "can": invqp.Obstacle(
                "can", invqp.Cylinder(0.05, 0.2), invqp.Static(near()), rotation=turn()
            ),
            "mesh": invqp.Obstacle(
                "mesh", invqp.ConvexMesh(tetra * 2), invqp.Static(near()), rotation=turn()
            ),
        }
        state = (q, dq, tau)
        pairs, ctx, rows, obs = pair_context(
            robot, bodies, obstacles, degree, state, 0.1, switch_safe
        )
        assert pairs._known_bodies
        features = pairs._closest_features(ctx, rows, obs)
        kinds_seen |= {tuple(x) for x in features.kind.tolist()}
        assert kernels.compiled is not None
        fast = pairs._feature_distance_kernel(
            kernels.compiled.feature_pairs, ctx, rows, obs, features
        )
        ref = pairs._feature_distances_reference(ctx, rows, obs, features)
        for name, a, b in zip(fast._fields, fast, ref, strict=True):
            ok = np.isfinite(b)
            assert np.array_equal(np.isfinite(a), ok), name
            assert np.abs(a[ok] - b[ok]).max() <= 1e-11 * (1.0 + np.abs(b[ok]).max()), name
    assert len(kinds_seen) >= 6, kinds_seen  # points, lines, planes and circles on both sides


def _self_context(
    robot: invqp.RobotModel,
    frame_ids: list[int],
    q: np.ndarray,
    dq: np.ndarray,
    tau: np.ndarray,
    degree: int,
) -> CycleContext:
    """The cycle context of a self-collision constraint's frames at (q, q̇) under τ, no
    obstacles."""
    dyn = robot.dynamics(q, dq, tau, derivatives=degree == 1)
    jet = joint_jet(q, dq, dyn, degree)
    frames = frame_jets(robot, frame_ids, jet, degree)
    frame_rows = {f: i for i, f in enumerate(frame_ids)}
    zeros = np.zeros((degree, robot.n))
    return CycleContext(0.0, degree, robot, jet, zeros, {}, frames, frame_rows, 0.002)


@pytest.mark.parametrize("degree", [0, 1])
def test_self_pair_kernel_matches_the_coal_path(degree: int) -> None:
    """Sphere and capsule bodies (offsets, rotated) on six links, every non-adjacent pair,
    at random configurations: the cores' closest features (line–line, line–point,
    point–point), the distances, derivatives, rows, radii and feature kinds of the compiled
    kernel equal the Coal-and-NumPy reference; pairs whose surfaces touch are left to it."""
    from invqp.geometry import rpy_matrix

    robot = invqp.RobotModel(URDF)
    bodies = [
        invqp.RobotBody(
            "upper", "lwr_link_2", invqp.Capsule(0.06, 0.3), rotation=rpy_matrix([0.2, 0.1, 0.0])
        ),
        invqp.RobotBody(
            "elbow", "lwr_link_3", invqp.Sphere(0.07), offset=np.array([0.0, 0.02, 0.1])
        ),
        invqp.RobotBody(
            "fore", "lwr_link_4", invqp.Capsule(0.05, 0.25), offset=np.array([0, 0, 0.1])
        ),
        invqp.RobotBody(
            "wrist", "lwr_link_5", invqp.Capsule(0.04, 0.2), rotation=rpy_matrix([1.2, 0.0, 0.3])
        ),
        invqp.RobotBody(
            "palm", "lwr_link_6", invqp.Sphere(0.05), offset=np.array([0.03, 0.0, 0.05])
        ),
        invqp.RobotBody(
            "tool", "lwr_link_7", invqp.Capsule(0.03, 0.15), offset=np.array([0.0, 0.0, 0.1])
        ),
    ]
    constraint = invqp.SelfCollisionConstraint(bodies, margin=0.002)
    constraint.bind(robot, {})
    assert constraint._cores
    frame_ids = constraint.frames
    rng = np.random.default_rng(5)
    kinds_seen: set[tuple[int, int]] = set()
    left = 0
    for trial in range(30):
        q = rng.uniform(-2.5, 2.5, robot.n)
        dq, tau = rng.standard_normal(robot.n), rng.standard_normal(robot.n) * 5
        ctx = _self_context(robot, frame_ids, q, dq, tau, degree)
        assert kernels.compiled is not None
        k = len(constraint.pair_a)
        fast = constraint._distances_kernel(kernels.compiled.self_pairs, ctx)
        ref = constraint._distances_reference(ctx, np.arange(k))
        assert np.array_equal(fast[3], ref[3]), trial  # the same features
        kinds_seen |= {tuple(x) for x in ref[3].tolist()}
        touching = ref[0][:, 0] <= ref[2]
        left += int(touching.sum())
        for name, a, b in zip(("derivs", "rows", "radius"), fast[:3], ref[:3], strict=True):
            assert np.abs(a - b).max() <= 1e-11 * (1.0 + np.abs(b).max()), (name, trial)
    assert {(1, 1), (0, 0)} <= kinds_seen and ({(1, 0), (0, 1)} & kinds_seen), kinds_seen
    assert left > 0  # some surfaces touched


@pytest.mark.parametrize("bodies_set", ["convex", "sphere_and_triangles"])
@pytest.mark.parametrize("degree", [0, 1])
def test_self_feature_kernel_matches_the_numpy_reference(degree: int, bodies_set: str) -> None:
    """Box, cylinder, convex-mesh and capsule bodies on six links, every non-adjacent pair,
    at random configurations: on the reference's features the compiled self_features gives
    its distances, derivatives and rows to 1e-11 relative (points, lines, planes and circles
    on both sides); the compiled features (feature_features, body b posed as an obstacle)
    are the reference's kinds, directions and radii, their points within GJK's tolerance
    (1e-8 m), and their jets the reference's to 1e-6 relative; SelfCollisionConstraint.terms
    runs both kernels. With a sphere body and a triangle-mesh body in place of two of them,
    the same, the triangle mesh's pairs by the reference in the same call."""
    from invqp.geometry import rpy_matrix

    tetra = np.array([[0.0, 0.0, 0.0], [0.08, 0.0, 0.0], [0.0, 0.08, 0.0], [0.0, 0.0, 0.08]])
    robot = invqp.RobotModel(URDF)
    bodies = [
        invqp.RobotBody(
            "upper", "lwr_link_2", invqp.Box((0.06, 0.08, 0.3)), rotation=rpy_matrix([0.2, 0.1, 0])
        ),
        invqp.RobotBody(
            "elbow", "lwr_link_3", invqp.Cylinder(0.06, 0.12), offset=np.array([0, 0.02, 0.1])
        ),
        invqp.RobotBody(
            "fore", "lwr_link_4", invqp.Capsule(0.05, 0.25), offset=np.array([0, 0, 0.1])
        ),
        invqp.RobotBody(
            "wrist", "lwr_link_5", invqp.Box((0.05, 0.05, 0.2)), rotation=rpy_matrix([1.2, 0, 0.3])
        ),
        invqp.RobotBody("palm", "lwr_link_6", invqp.ConvexMesh(tetra)),
        invqp.RobotBody(
            "tool", "lwr_link_7", invqp.Cylinder(0.03, 0.15), offset=np.array([0.0, 0.0, 0.1])
        ),
    ]
    if bodies_set == "sphere_and_triangles":
        triangles = np.array([[0, 1, 2], [0, 1, 3], [0, 2, 3], [1, 2, 3]])
        bodies[1] = invqp.RobotBody("elbow", "lwr_link_3", invqp.Sphere(0.07))
        bodies[4] = invqp.RobotBody("palm", "lwr_link_6", invqp.Mesh(2.0 * tetra, triangles))
    constraint = invqp.SelfCollisionConstraint(bodies, margin=0.002)
    constraint.bind(robot, {})
    assert not constraint._cores
    frame_ids = constraint.frames
    rng = np.random.default_rng(7)
    kinds_seen: set[int] = set()
    assert kernels.compiled is not None
    calls = []
    original = constraint._jets_of

    def spy(ctx: CycleContext, features: object, jets: object) -> object:
        calls.append(jets)
        return original(ctx, features, jets)  # type: ignore[arg-type]

    for trial in range(30):
        q = rng.uniform(-2.5, 2.5, robot.n)
        dq, tau = rng.standard_normal(robot.n), rng.standard_normal(robot.n) * 5
        ctx = _self_context(robot, frame_ids, q, dq, tau, degree)
        every = np.arange(len(constraint.pair_a))
        found = constraint._features_kernel(ctx, kernels.compiled.feature_features)
        want = constraint._features_reference(ctx, every)
        assert np.array_equal(found.kind, want.kind), trial  # the same features
        for name, a, b in zip(found._fields, found, want, strict=True):
            # a point of a plane or line feature is GJK's witness: where on the feature it
            # lies follows the poses' rounding (9e-10 m seen); it does not change d
            tol = 1e-8 if name.startswith("offset") else 1e-12
            assert np.abs(a - b).max() <= tol, (name, trial)
        ref = constraint._distances_reference(ctx, every)
        exact = constraint._jets_of(ctx, want, kernels.compiled.self_features)
        fast = constraint._jets_of(ctx, found, kernels.compiled.self_features)
        assert np.array_equal(exact[3], ref[3]) and np.array_equal(fast[3], ref[3]), trial
        kinds_seen |= set(ref[3].ravel().tolist())
        for name, a, b, c in zip(("derivs", "rows"), exact[:2], fast[:2], ref[:2], strict=True):
            scale = 1.0 + np.abs(c).max(axis=0)
            assert (np.abs(a - c) / scale).max() <= 1e-11, (name, trial)  # the same features
            assert (np.abs(b - c) / scale).max() <= 1e-6, (name, trial)  # 6.7e-8 seen
        constraint._jets_of = spy  # type: ignore[method-assign]
        constraint.terms(ctx)
        constraint._jets_of = original  # type: ignore[method-assign]
    # points, lines, planes and circles; the triangle mesh's pairs left to the reference
    assert kinds_seen == {0, 1, 2, 3}, kinds_seen
    assert constraint._closed.all() == (bodies_set == "convex")
    assert calls and all(c is kernels.compiled.self_features for c in calls)


def test_self_pair_kernel_matches_the_coal_path_where_the_surfaces_overlap() -> None:
    """Fat capsules on every link and a ball, every non-adjacent pair, many of them
    overlapping: the compiled kernel (which leaves only touching cores and parallel lines to
    Coal) gives the features, distances, rows and radii of the Coal path."""
    robot = invqp.RobotModel(URDF)
    bodies = [
        invqp.RobotBody(f"c{i}", f"lwr_link_{i}", invqp.Capsule(0.09, 0.25)) for i in range(1, 8)
    ]
    bodies.append(
        invqp.RobotBody("s", "lwr_link_6", invqp.Sphere(0.1), offset=np.array([0, 0.05, 0]))
    )
    constraint = invqp.SelfCollisionConstraint(bodies)
    constraint.bind(robot, {})
    rng = np.random.default_rng(1)
    overlapping = 0
    for _ in range(20):
        q, dq, tau = rng.uniform(-2.5, 2.5, 7), rng.standard_normal(7), rng.standard_normal(7)
        for degree in (0, 1):
            ctx = _self_context(robot, constraint.frames, q, dq, tau, degree)
            assert kernels.compiled is not None
            fast = constraint._distances_kernel(kernels.compiled.self_pairs, ctx)
            ref = constraint._distances_reference(ctx, np.arange(len(constraint.pair_a)))
            assert np.array_equal(fast[3], ref[3])
            for a, b in zip(fast[:3], ref[:3], strict=True):
                assert np.abs(a - b).max() <= 1e-11 * (1.0 + np.abs(b).max())
            overlapping += int((ref[0][:, 0] <= ref[2]).sum())
    assert overlapping > 50


def test_invariance_kernel_matches_phi_lookahead_and_policy() -> None:
    """Φ, the lookahead switch and the policy (26) of rows of degree 1, 2 and 3, including
    the borders of (I), (II) and zero derivatives, and the bound of rows the lookahead
    alone activates, agree with `lookahead_policy`."""
    from invqp.invariance.functions import phi_rows
    from invqp.invariance.policy import lookahead_policy

    sup, _ = build_supervisor(1)
    assert kernels.compiled is not None
    for r in (1, 2, 3):
        for lookahead in (False, True):
            sup.lookahead = lookahead
            k = 400
            d = RNG.standard_normal((k, r)) * np.array([0.01, 0.1, 1.0][:r])
            d[::7, 1:] = 0.0  # all lower derivatives zero
            d[::11, 0] = 0.0
            z = RNG.standard_normal(k)
            z[1::5] = RNG.uniform(0.0, 50.0 * 10.0 ** (r - 1), len(z[1::5]))  # ahead rows
            d[1::5, 0] = -RNG.uniform(0.0, 0.02, len(z[1::5]))
            g = -RNG.uniform(0.5, 20.0, k)
            policy_d = d + 1e-3 * RNG.standard_normal((k, r))
            phi, active, z_c = np.empty(k), np.empty(k, bool), np.empty(k)
            taylor_r = sup.policy.taylor[: r + 1]
            inside = kernels.compiled.invariance_rows(
                k, r, lookahead, d, policy_d, z, g, taylor_r, phi, active, z_c
            )
            res = PolicyResult(active, z_c)
            assert inside == int((policy_d[:, 0] > 0.0).sum())
            taylor = sup.policy.taylor[: r + 1] if lookahead else None
            ref_phi, ref = lookahead_policy(d, policy_d, z, g, taylor)
            assert np.abs(phi - ref_phi).max() <= 1e-13
            assert np.array_equal(ref_phi, phi_rows(d, g))
            assert (res.active == ref.active).all()
            assert (np.abs(res.z_c - ref.z_c) <= 1e-13 * (1.0 + np.abs(ref.z_c))).all()
            assert res.active.any() and not res.active.all()
            ahead = res.active & (phi < 0.0)
            assert (ahead.sum() > 10) == lookahead  # the lookahead bound is exercised


@pytest.mark.parametrize("hold", [False, True])
def test_impedance_kernel_matches_the_numpy_reference(hold: bool) -> None:
    """τ_no, τ̇_no and ∂τ̇_no/∂q̈ of the Cartesian impedance, with and without the inertial
    and null-space terms, agree with the reference to 1e-10."""
    robot = invqp.RobotModel(URDF)
    extra = HOLD if hold else {"joint_damping": 0.3}
    ctrl = invqp.CartesianImpedance(
        "lwr_link_7", [300.0, 250.0, 200.0], 100.0, target=[0.3, 0.1, 0.7], **extra
    )  # type: ignore[arg-type]
    ctrl.bind(robot)
    for _ in range(5):
        q, dq, _ = random_state(robot)
        ddq = 3.0 * RNG.standard_normal(robot.n)
        fast = ctrl.torques(0.0, q, dq, ddq, 1)
        gain_fast = ctrl.acceleration_gain(q, dq).copy()
        with kernels.using("numpy"):
            ref = ctrl.torques(0.0, q, dq, ddq, 1)
            gain_ref = ctrl.acceleration_gain(q, dq)
        assert np.abs(fast - ref).max() <= 1e-10 * (1.0 + np.abs(ref).max())
        assert np.abs(gain_fast - gain_ref).max() <= 1e-10 * (1.0 + np.abs(gain_ref).max())


def build_supervisor(
    degree: int, bodies_shape: str = "sphere"
) -> tuple[invqp.Supervisor, invqp.RobotModel]:
    """The paper scene's controller, three robot spheres (or capsules) and a ball crossing
    the arm."""
    robot = invqp.RobotModel(URDF)
    p0, _ = robot.frame_placement(Q0, "lwr_link_7")

    def shape(r: float) -> invqp.Shape:
        return invqp.Sphere(r) if bodies_shape == "sphere" else invqp.Capsule(r, 0.12)

    bodies = [
        invqp.RobotBody("ee", "lwr_link_7", shape(0.1)),
        invqp.RobotBody("wrist", "lwr_link_5", shape(0.07), offset=np.array([0, 0.02, 0.1])),
        invqp.RobotBody("elbow", "lwr_link_4", shape(0.07)),
    ]
    ball = invqp.Obstacle(
        "ball",
        invqp.Sphere(0.15),
        invqp.Linear(p0 + np.array([0.0, -0.32, -0.16]), np.array([0.0, 0.2, 0.0])),
    )
    sup = invqp.Supervisor(
        robot,
        invqp.CartesianImpedance("lwr_link_7", 300.0, 100.0, **HOLD),  # type: ignore[arg-type]
        [invqp.DistanceConstraint(bodies), invqp.JointVelocityConstraint(max_velocity=1.0)],
        [ball],
        degree=degree,
        dt=0.002,
        backend="daqp",
        weight="inverse_inertia",
    )
    return sup, robot


@pytest.mark.parametrize("bodies_shape", ["sphere", "capsule"])
@pytest.mark.parametrize("degree", [0, 1])
def test_a_closed_loop_gives_the_same_torques_with_either_implementation(
    degree: int, bodies_shape: str
) -> None:
    """1.5 s of closed loop in which the ball activates the rows, with sphere or capsule
    bodies: the compiled and the NumPy runs apply the same torques (1e-8 Nm) and activate
    the same rows."""
    runs = []
    for name in ("compiled", "numpy"):
        with kernels.using(name):
            sup, robot = build_supervisor(degree, bodies_shape)
            plant = PinocchioPlant(invqp.RobotModel(URDF), Q0, 500.0, substeps=2)
            taus, active = [], []
            for k in range(750):
                _, q, dq = plant.measure()
                tau, rep = sup.step(k * 0.002, q, dq)
                taus.append(tau)
                active.append(rep.active.copy())
                plant.apply(tau, coefficients=rep.torque_coefficients)
            runs.append((np.array(taus), np.array(active)))
    (t_fast, a_fast), (t_ref, a_ref) = runs
    assert a_fast.any(axis=1).mean() > 0.1  # the rows did act
    assert (a_fast == a_ref).all()
    assert np.abs(t_fast - t_ref).max() <= 1e-8


def test_implicit_nominal_step_matches_lapack() -> None:
    """The compiled solve of ((1 + Δt k) I − Δt S M⁻¹) x = u agrees with LAPACK's dgesv."""
    from scipy.linalg.lapack import dgesv

    sup, robot = build_supervisor(1)
    q, dq, _ = random_state(robot)
    dyn = robot.dynamics(q, dq)
    gain = sup.controller.acceleration_gain(q, dq)
    u = 50.0 * RNG.standard_normal(robot.n)
    c = 1.0 + sup.dt * sup.gains[-1]
    fast = implicit_nominal_step(gain, dyn.Minv, u, c, sup.dt)
    ref = dgesv(c * np.eye(robot.n) - sup.dt * (gain @ dyn.Minv), u)[2]
    assert np.abs(fast - ref).max() <= 1e-10 * np.abs(ref).max()
    assert np.abs(fast - u / c).max() > 1e-3  # the gain term matters here


def test_dynamics_with_derivatives_give_pinocchios_nonlinear_effects() -> None:
    """nle = τ − M q̈ from the ABA pass equals Pinocchio's C q̇ + g (+ D q̇ − τ̂_d)."""
    import pinocchio as pin

    robot = invqp.RobotModel(URDF, joint_damping=0.4)
    q, dq, tau = random_state(robot)
    tau_d = RNG.standard_normal(robot.n)
    dyn = robot.dynamics(q, dq, tau, derivatives=True, disturbance=tau_d)
    ref = pin.nonLinearEffects(robot.model, robot.model.createData(), q, dq) + 0.4 * dq - tau_d
    assert np.abs(dyn.nle - ref).max() <= 1e-10 * (1.0 + np.abs(ref).max())


def test_inertia_is_shared_only_at_the_same_configuration() -> None:
    """`inertia(q)` gives the last dynamics' M at that q, and Pinocchio's crba at any other
    q, even when the caller changed its array in place."""
    import pinocchio as pin

    robot = invqp.RobotModel(URDF)
    q, dq, tau = random_state(robot)
    dyn = robot.dynamics(q, dq, tau, derivatives=True)
    assert robot.inertia(q.copy()) is dyn.M
    q += 0.3  # the same array, another configuration
    ref = pin.crba(robot.model, robot.model.createData(), q)
    assert np.abs(robot.inertia(q) - ref).max() <= 1e-12 * np.abs(ref).max()


def test_a_bad_state_is_named() -> None:
    """check_state names the argument that is not finite or has the wrong shape."""
    robot = invqp.RobotModel(URDF)
    q = Q0.copy()
    with pytest.raises(invqp.InvalidInput, match="dq"):
        robot.check_state(q, np.full(robot.n, np.nan))
    with pytest.raises(invqp.InvalidInput, match="^q"):
        robot.check_state(q[:3], np.zeros(robot.n))


@pytest.mark.parametrize("weighted", [False, True])
def test_qp_fast_path_matches_the_reference(weighted: bool) -> None:
    """On random QPs with 0 to 6 violated rows (some where (8) is not the optimum), the
    compiled fast path gives the reference's solution, backend and residual."""
    from invqp.qp import CorrectiveQP

    n = 7
    qp = CorrectiveQP(n, backend="daqp")
    seen = set()
    for trial in range(300):
        k = int(RNG.integers(0, 9))
        G = RNG.standard_normal((k, n))
        u_no = 10.0 * RNG.standard_normal(n)
        h = G @ u_no + RNG.standard_normal(k) * (1.0 + trial % 3)
        if weighted:
            L = RNG.standard_normal((n, n))
            M = L @ L.T + n * np.eye(n)
            qp.set_inertia_weight(np.linalg.inv(M), M)
        fast = qp.solve(u_no, G, h)
        with kernels.using("numpy"):
            ref = qp.solve(u_no, G, h)
        seen.add(fast.backend)
        assert fast.backend == ref.backend
        assert np.abs(fast.u - ref.u).max() <= 1e-9 * (1.0 + np.abs(ref.u).max())
        assert fast.max_violation == pytest.approx(ref.max_violation, abs=1e-9)
    assert {"nominal", "fast_path", "daqp"} <= seen


def test_obstacle_table_gives_every_motion_models_state() -> None:
    """The batched table equals each motion's own state (static, linear, circular,
    waypoints, and a Linear subclass that moves otherwise), as array and as mapping."""
    from invqp.geometry.obstacle_table import ObstacleTable

    class Wobbly(invqp.Linear):
        def state(self, t: float) -> invqp.ObstacleState:
            st = super().state(t)
            return st._replace(position=st.position + np.sin(t))

    motions = [
        invqp.Static(np.array([0.1, 0.2, 0.3])),
        invqp.Linear(np.array([0.0, 1.0, 0.5]), np.array([0.2, -0.1, 0.05])),
        invqp.Circular(np.array([0.4, 0.0, 0.6]), 0.2, 1.5),
        invqp.Waypoints(np.array([[0.0, 0.0, 0.0], [0.3, 0.1, 0.2]]), np.array([0.0, 2.0])),
        Wobbly(np.array([0.5, 0.5, 0.5]), np.array([0.0, 0.1, 0.0])),
        invqp.Linear(np.array([-0.2, 0.0, 0.9]), np.array([0.0, 0.0, -0.3])),
    ]
    obstacles = [invqp.Obstacle(f"o{i}", invqp.Sphere(0.1), m) for i, m in enumerate(motions)]
    table = ObstacleTable(obstacles)
    for t in (0.0, 0.7, 3.1):
        states = table.at(t)
        assert list(states) == [o.name for o in obstacles]
        for i, o in enumerate(obstacles):
            ref = o.motion.state(t)
            for k in range(4):
                assert np.allclose(states.jets[i, k], ref[k], atol=1e-15)
                assert np.allclose(states[o.name][k], ref[k], atol=1e-15)
        given = {o.name: o.motion.state(t) for o in obstacles}
        assert np.array_equal(table.of(given).jets, states.jets)


def test_the_kernels_refuse_arrays_of_another_type_size_or_layout() -> None:
    """An int64 array where float64 is expected, float64 for an index array, a wrong length
    or a strided view raises ValueError instead of being read as something else."""
    k, r = 4, 3
    d, z, g = np.zeros((k, r)), np.zeros(k), -np.ones(k)
    taylor = np.ones(r + 1)
    phi, active, z_c = np.empty(k), np.empty(k, bool), np.empty(k)
    compiled = kernels.compiled
    assert compiled is not None
    compiled.invariance_rows(k, r, True, d, d, z, g, taylor, phi, active, z_c)  # accepted
    bad = [
        (d.astype(np.int64), z),  # another dtype
        (np.zeros((k, r + 1))[:, :r], z),  # a strided view
        (d, np.zeros(k + 1)),  # a wrong length
    ]
    for d_bad, z_bad in bad:  # (NumPy itself refuses to export the strided view)
        with pytest.raises(ValueError, match="invqp.kernels._kernel|not C-contiguous"):
            compiled.invariance_rows(k, r, True, d_bad, d, z_bad, g, taylor, phi, active, z_c)
    with pytest.raises(ValueError, match="invqp.kernels._kernel"):  # bool output given as float
        compiled.invariance_rows(k, r, True, d, d, z, g, taylor, phi, np.empty(k), z_c)


class _Broken(invqp.Constraint):
    """h = NaN: a constraint whose terms are not finite (a bug in a user's subclass)."""

    base_degree = 2

    def __init__(self, bad: str) -> None:
        super().__init__("broken")
        self.bad = bad

    def bind(self, robot: invqp.RobotModel, obstacles: object) -> None:
        self.frames = []
        self.row_names = ["broken:0"]
        self.n = robot.n

    def terms(self, ctx: CycleContext) -> invqp.ConstraintTerms:
        r = self.relative_degree(ctx.degree)
        derivs = np.full((1, r), -1.0)
        drift = np.zeros(1)
        if self.bad == "derivative":
            derivs[0, -1] = np.nan
        else:
            drift[0] = np.inf
        return invqp.ConstraintTerms(derivs, np.zeros((1, self.n)), drift)


@pytest.mark.parametrize("implementation", ["compiled", "numpy"])
@pytest.mark.parametrize("bad", ["derivative", "drift"])
def test_non_finite_constraint_terms_are_named(implementation: str, bad: str) -> None:
    """A NaN derivative or an infinite drift is a numerical failure naming the constraint,
    whichever implementation runs: the fail-safe stop starts (never a NaN torque)."""
    robot = invqp.RobotModel(URDF)
    with kernels.using(implementation):
        sup = invqp.Supervisor(
            robot,
            invqp.CartesianImpedance("lwr_link_7", 300.0, 100.0),
            [_Broken(bad)],
            degree=1,
            dt=0.002,
        )
        tau, rep = sup.step(0.0, Q0, np.zeros(robot.n))
        assert rep.status == "failed" and "broken" in (rep.stop_reason or "")
        assert np.isfinite(tau).all() and np.isfinite(rep.torque_coefficients).all()


def _link(name: str) -> str:
    return (
        f'<link name="{name}"><inertial><origin xyz="0.01 0.02 0.05" rpy="0.1 0.2 0.3"/>'
        '<mass value="1.0"/><inertia ixx="0.01" ixy="0.001" ixz="0" iyy="0.02" iyz="0.002" '
        'izz="0.015"/></inertial></link>'
    )


def _joint(name: str, parent: str, child: str, kind: str, axis: str, xyz: str, rpy: str) -> str:
    return (
        f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
        f'<origin xyz="{xyz}" rpy="{rpy}"/><axis xyz="{axis}"/>'
        '<limit lower="-3" upper="3" effort="100" velocity="3"/></joint>'
    )


def tree_urdf(path: Path) -> Path:
    """A branched robot: revolute about z, prismatic and revolute about unaligned
    (non-unit) axes, a branch from the first link, fixed frames on a leaf and the base."""
    spec = [
        ("j1", "base", "l1", "revolute", "0 0 1"),
        ("j2", "l1", "l2", "prismatic", "0.3 0.4 0.866"),
        ("j3", "l2", "l3", "revolute", "1 2 2"),
        ("j4", "l1", "l4", "prismatic", "1 0 0"),
        ("j5", "l4", "l5", "revolute", "0 1 0"),
        ("j6", "l3", "l6", "revolute", "0.6 0 0.8"),
    ]
    parts = ['<robot name="tree">', _link("base")]
    for j in spec:
        parts += [_link(j[2]), _joint(*j, xyz="0.05 0.02 0.2", rpy="0.3 -0.2 0.5")]
    parts += [
        '<link name="tool"/><joint name="jt" type="fixed"><parent link="l6"/>'
        '<child link="tool"/><origin xyz="0 0 0.1" rpy="0 0.4 0"/></joint>',
        '<link name="fix"/><joint name="jf" type="fixed"><parent link="base"/>'
        '<child link="fix"/><origin xyz="0.2 0 0.1"/></joint>',
        "</robot>",
    ]
    path.write_text("\n".join(parts))
    return path


def chain_urdf(path: Path, joints: int) -> Path:
    """A serial chain of `joints` revolute joints."""
    parts = ['<robot name="chain">', _link("l0")]
    for i in range(joints):
        parts += [
            _link(f"l{i + 1}"),
            _joint(f"j{i}", f"l{i}", f"l{i + 1}", "revolute", "0 0 1", "0 0 0.02", "0.2 0.1 0"),
        ]
    path.write_text("\n".join([*parts, "</robot>"]))
    return path


@pytest.mark.parametrize("degree", [0, 1])
def test_compiled_kinematics_of_a_tree_with_prismatic_and_unaligned_joints(
    tmp_path: Path, degree: int
) -> None:
    """On a branched robot with prismatic and unaligned joints, the compiled frame jets and
    frame motion of every frame equal Pinocchio's (the references) to 1e-12."""
    robot = invqp.RobotModel(tree_urdf(tmp_path / "tree.urdf"))
    frames = list(range(len(robot.model.frames)))
    assert robot.frame_table(frames).chain is not None
    q = 0.4 * RNG.standard_normal(robot.n)
    dq = RNG.standard_normal(robot.n)
    dyn = robot.dynamics(q, dq, RNG.standard_normal(robot.n), derivatives=degree == 1)
    jet = joint_jet(q, dq, dyn, degree)
    pairs = [
        (frame_jets(robot, frames, jet, degree), frame_jets_reference(robot, frames, jet, degree)),
        (frame_motion(robot, frames, q, dq), frame_motion_reference(robot, frames, q, dq)),
    ]
    for fast, ref in pairs:
        for name, a, b in zip(fast._fields, fast, ref, strict=True):
            assert np.abs(a - b).max() <= 1e-12 * (1.0 + np.abs(b).max()), name


def test_a_robot_beyond_the_compiled_bound_runs_the_references(tmp_path: Path) -> None:
    """With 70 joints (more than the kernels' 64) the supervisor still runs: frame jets,
    the controller and the QP take their NumPy references."""
    robot = invqp.RobotModel(chain_urdf(tmp_path / "chain.urdf", 70))
    assert robot.frame_table([robot.frame_id("l70")]).chain is None
    body = invqp.RobotBody("tip", "l70", invqp.Sphere(0.05))
    p0, _ = robot.frame_placement(np.zeros(robot.n), "l70")
    ball = invqp.Obstacle("ball", invqp.Sphere(0.1), invqp.Static(p0 + np.array([0.0, 0.0, 0.2])))
    sup = invqp.Supervisor(
        robot,
        invqp.CartesianImpedance("l70", 100.0, 20.0, target=p0 + np.array([0.0, 0.0, 0.3])),
        [invqp.DistanceConstraint([body])],
        [ball],
        degree=1,
        dt=0.002,
    )
    tau, rep = sup.step(0.0, np.zeros(robot.n), np.zeros(robot.n))
    assert tau.shape == (70,) and np.isfinite(tau).all() and np.isfinite(rep.h).all()


def test_user_inputs_of_other_layouts_and_types_are_accepted() -> None:
    """A strided q, a list as the controller's target, float32 constraint terms and a
    motion replaced after construction all work as before the kernels (and the new motion
    is the one the supervisor sees)."""
    robot = invqp.RobotModel(URDF)
    ee = invqp.RobotBody("ee", "lwr_link_7", invqp.Sphere(0.1))
    ball = invqp.Obstacle("ball", invqp.Sphere(0.1), invqp.Static(np.array([2.0, 0.0, 0.3])))

    class Float32Distance(invqp.DistanceConstraint):
        def terms(self, ctx: CycleContext) -> invqp.ConstraintTerms:
            tm = super().terms(ctx)
            return invqp.ConstraintTerms(*(np.asarray(x, np.float32) for x in tm))

    ctrl = invqp.CartesianImpedance("lwr_link_7", 300.0, 100.0, **HOLD)  # type: ignore[arg-type]
    sup = invqp.Supervisor(robot, ctrl, [Float32Distance([ee])], [ball], degree=1, dt=0.002)
    state = np.empty(2 * robot.n)
    state[0::2], state[1::2] = Q0, 0.0
    tau, _ = sup.step(0.0, state[0::2], state[1::2])
    ctrl.target = [0.4, 0.0, 0.5]
    tau2, _ = sup.step(0.002, Q0, np.zeros(robot.n))
    assert np.isfinite(tau).all() and np.isfinite(tau2).all()
    ball.motion = invqp.Static(np.array([0.0, 0.0, 1.0]))
    assert np.array_equal(sup.obstacle_states(0.0)["ball"].position, [0.0, 0.0, 1.0])


def test_a_singular_implicit_step_is_named() -> None:
    """A step matrix that cannot be inverted (here M⁻¹ with a NaN) raises NumericalFailure
    naming the implicit nominal step, with either implementation."""
    sup, robot = build_supervisor(1)
    gain = np.zeros((robot.n, robot.n))
    bad = np.full((robot.n, robot.n), np.nan)
    for name in ("compiled", "numpy"):
        with kernels.using(name), pytest.raises(invqp.NumericalFailure, match="implicit nominal"):
            implicit_nominal_step(gain, bad, np.ones(robot.n), 1.0 + sup.dt, sup.dt)


@pytest.mark.parametrize("degree", [0, 1])
@pytest.mark.filterwarnings("ignore::RuntimeWarning")  # the centre on the core (trial 7)
def test_capsule_ball_kernel_matches_the_coal_path(degree: int) -> None:
    """Capsule bodies (offset, rotated) against moving balls, the centres beside the core
    and beyond either end: the compiled kernel's distances, derivatives, rows and feature
    kinds equal the Coal-and-NumPy reference path."""
    from invqp.geometry import rpy_matrix

    robot = invqp.RobotModel(URDF)
    bodies = [
        invqp.RobotBody(
            "fore", "lwr_link_5", invqp.Capsule(0.07, 0.25), offset=np.array([0, 0, 0.1])
        ),
        invqp.RobotBody(
            "upper",
            "lwr_link_3",
            invqp.Capsule(0.06, 0.3),
            offset=np.array([0.02, 0.0, 0.1]),
            rotation=rpy_matrix([0.3, -0.2, 0.5]),
        ),
        invqp.RobotBody("hand", "lwr_link_7", invqp.Capsule(0.05, 0.12)),
    ]
    kinds_seen: set[int] = set()
    for trial in range(8):
        q, dq, tau = random_state(robot)
        centre = np.array([0.35, -0.25 + 0.1 * trial, 0.35 + 0.12 * trial])
        if trial == 6:  # a ball overlapping the hand's capsule
            centre = robot.frame_placement(q, "lwr_link_7")[0] + np.array([0.02, 0.01, 0.0])
        if trial == 7:  # a ball centre on the hand's core: the kernel leaves it to Coal
            centre = robot.frame_placement(q, "lwr_link_7")[0]
        obstacles = {
            "b0": invqp.Obstacle(
                "b0", invqp.Sphere(0.08), invqp.Linear(centre, np.array([0.0, 0.3, -0.1]))
            ),
            "b1": invqp.Obstacle(
                "b1", invqp.Sphere(0.05), invqp.Linear(-centre, np.array([0.1, 0.0, 0.2]))
            ),
        }
        t = 0.0 if trial >= 6 else 0.2
        pairs, ctx, rows, obs = pair_context(robot, bodies, obstacles, degree, (q, dq, tau), t)
        assert kernels.compiled is not None
        fast = pairs._capsule_ball_kernel(kernels.compiled.capsule_balls, ctx, rows, obs)
        fast_kinds = pairs.feature_kinds.copy()
        ref = pairs._feature_jets_reference(ctx, rows, obs)
        assert np.array_equal(fast_kinds, pairs.feature_kinds)
        kinds_seen |= set(fast_kinds[:, 0].tolist())
        if trial == 6:
            assert (ref.derivs[:, 0] < ref.radius).any()  # overlapping shapes were checked
        for name, a, b in zip(fast._fields, fast, ref, strict=True):
            ok = np.isfinite(b)
            assert np.array_equal(np.isfinite(a), ok), name  # the same degenerate entries
            assert np.abs(a[ok] - b[ok]).max() <= 1e-9 * (1.0 + np.abs(b[ok]).max()), name
    assert len(kinds_seen) == 2  # both the core line and an end point were checked


# ---------------------------------------------------------------- the table of the kernels


def test_the_table_lists_every_compiled_entry_point_and_only_those() -> None:
    """KERNELS and the extension's entry points are the same set of names."""
    assert kernels.compiled is not None
    entries = {
        name
        for name in dir(kernels.compiled)
        if not name.startswith("_") and callable(getattr(kernels.compiled, name))
    }
    assert entries == set(KERNELS)
    assert all(kernel.name == name for name, kernel in KERNELS.items())


@pytest.mark.parametrize("name", sorted(KERNELS))
def test_each_kernels_reference_is_a_named_function_that_imports(name: str) -> None:
    """Every entry names its NumPy reference as "invqp.module:function" (not an inline
    branch), it imports and is callable, and the entry says in words when it applies."""
    kernel = KERNELS[name]
    module, _, qualname = kernel.reference.partition(":")
    assert module.startswith("invqp.") and qualname, kernel.reference
    ref = kernels.reference(name)
    assert callable(ref)
    assert ref.__name__ == qualname.rsplit(".", 1)[-1] != "<lambda>"
    assert kernel.when and callable(kernel.applies)


@pytest.mark.parametrize(
    ("name", "facts", "applies"),
    [
        ("frame_jets", {"chain": ()}, True),
        ("frame_jets", {"chain": None}, False),
        ("frame_motion", {"chain": None}, False),
        ("impedance_at", {"chain": None}, False),
        ("sphere_pairs", {"spheres": True, "featured": False, "degree": 1}, True),
        ("sphere_pairs", {"spheres": False, "featured": False, "degree": 1}, False),
        ("sphere_pairs", {"spheres": True, "featured": True, "degree": 0}, False),
        ("sphere_pairs", {"spheres": True, "featured": False, "degree": 2}, False),
        ("sphere_features", {"spheres": True, "closed_form": True, "degree": 1, "n": 7}, True),
        ("sphere_features", {"spheres": True, "closed_form": False, "degree": 0, "n": 7}, False),
        ("sphere_features", {"spheres": True, "closed_form": True, "degree": 2, "n": 7}, False),
        ("sphere_features", {"spheres": True, "closed_form": True, "degree": 0, "n": 65}, False),
        ("feature_pairs", {"known_bodies": True, "degree": 1, "n": 7}, True),
        ("feature_pairs", {"known_bodies": False, "degree": 1, "n": 7}, False),
        ("feature_pairs", {"known_bodies": True, "degree": 2, "n": 7}, False),
        ("self_pairs", {"cores": True, "degree": 1, "n": 7}, True),
        ("self_pairs", {"cores": False, "degree": 1, "n": 7}, False),
        ("self_pairs", {"cores": True, "degree": 2, "n": 7}, False),
        ("self_pairs", {"cores": True, "degree": 0, "n": 65}, False),
        ("self_features", {"degree": 1, "n": 7}, True),
        ("self_features", {"degree": 2, "n": 7}, False),
        ("self_features", {"degree": 0, "n": 65}, False),
        ("capsule_balls", {"capsule_balls": True, "degree": 1, "switch_safe": False}, True),
        ("capsule_balls", {"capsule_balls": True, "degree": 0, "switch_safe": True}, True),
        ("capsule_balls", {"capsule_balls": True, "degree": 1, "switch_safe": True}, False),
        ("capsule_balls", {"capsule_balls": False, "degree": 0, "switch_safe": False}, False),
        ("invariance_rows", {"relative_degree": 3, "plain_margin": False}, True),
        ("invariance_rows", {"relative_degree": 4, "plain_margin": False}, False),
        ("invariance_rows", {"relative_degree": 0, "plain_margin": False}, False),
        ("invariance_rows", {"relative_degree": 1, "plain_margin": True}, False),
        ("implicit_nominal", {"n": 64}, True),
        ("implicit_nominal", {"n": 65}, False),
        ("qp_fast", {"n": 7}, True),
        ("qp_fast", {"n": 70}, False),
    ],
)
def test_compiled_for_gives_the_entry_point_exactly_when_the_table_says(
    name: str, facts: dict[str, object], applies: bool
) -> None:
    """compiled_for returns the compiled entry point when the facts satisfy the table's
    condition, None when they do not, and None for every kernel under "numpy"."""
    assert kernels.compiled is not None
    got = kernels.compiled_for(name, **facts)
    assert got is (getattr(kernels.compiled, name) if applies else None)
    with kernels.using("numpy"):
        assert kernels.compiled_for(name, **facts) is None


def test_compiled_for_refuses_an_unknown_kernel_or_fact() -> None:
    """An unknown kernel name lists the valid ones; a fact the condition does not read is
    a TypeError (so a caller cannot silently pass the wrong facts)."""
    with pytest.raises(UnknownName) as err:
        kernels.compiled_for("qp_slow", n=7)
    assert err.value.valid == sorted(KERNELS)
    with pytest.raises(UnknownName):
        kernels.reference("qp_slow")
    with pytest.raises(TypeError):
        kernels.compiled_for("qp_fast", joints=7)


def test_using_in_one_thread_leaves_another_threads_selection() -> None:
    """A `using("numpy")` block in one thread runs the references there only: meanwhile
    another thread still gets the compiled kernels."""
    assert kernels.compiled is not None
    entered, release = threading.Event(), threading.Event()
    seen: dict[str, object] = {}

    def worker() -> None:
        with kernels.using("numpy"):
            seen["inside"] = (kernels.current(), kernels.compiled_for("qp_fast", n=7))
            entered.set()
            release.wait(10.0)
        seen["after"] = kernels.current()

    thread = threading.Thread(target=worker)
    thread.start()
    try:
        assert entered.wait(10.0)
        assert kernels.current() == "compiled"
        assert kernels.compiled_for("qp_fast", n=7) is kernels.compiled.qp_fast
    finally:
        release.set()
        thread.join(10.0)
    assert seen == {"inside": ("numpy", None), "after": "compiled"}


def test_use_sets_the_process_default_and_a_using_block_overrides_it() -> None:
    """use() changes what every thread runs outside a block (a new thread sees it); a
    using() block overrides it for its own context and restores it on exit."""
    before = kernels.current()
    try:
        kernels.use("numpy")
        seen: list[str] = []
        thread = threading.Thread(target=lambda: seen.append(kernels.current()))
        thread.start()
        thread.join(10.0)
        assert seen == ["numpy"]
        with kernels.using("compiled"):
            assert kernels.current() == "compiled"
        assert kernels.current() == "numpy"
    finally:
        kernels.use(before)
    assert kernels.current() == before


def _qp_fast_args(rng: np.random.Generator, trial: int) -> list[object]:
    """qp_fast(n, k, G, h, u_no, Winv, identity, detect_tol, rank_tol, feas_tol, viol, u):
    0 to 8 rows, some violated (a few where (8) is not the optimum), W = I or M⁻¹."""
    from invqp.qp.fast_path import DETECT_TOL, FAST_FEAS_TOL, RANK_TOL

    n, k = 7, int(rng.integers(0, 9))
    G = rng.standard_normal((k, n))
    u_no = 10.0 * rng.standard_normal(n)
    h = G @ u_no + rng.standard_normal(k) * (1.0 + trial % 3)
    identity = trial % 2 == 0
    L = rng.standard_normal((n, n))
    winv = u_no.copy() if identity else L @ L.T + n * np.eye(n)
    return [
        n, k, G, h, u_no, winv, identity, DETECT_TOL, RANK_TOL, FAST_FEAS_TOL,
        np.zeros(k), np.zeros(n),
    ]  # fmt: skip


def _invariance_rows_args(rng: np.random.Generator, trial: int) -> list[object]:
    """invariance_rows(k, r, lookahead, d, d_policy, z_no, γ, Δtⁱ/i!, phi, active, z_c):
    rows of degree 1 to 3 with zero derivatives, rows inside the set and rows the
    lookahead alone activates."""
    from math import factorial

    r, lookahead, k = 1 + trial % 3, trial % 2 == 1, 60
    d = rng.standard_normal((k, r)) * np.array([0.01, 0.1, 1.0][:r])
    d[::7, 1:] = 0.0
    d[::11, 0] = 0.0
    z = rng.standard_normal(k)
    z[1::5] = rng.uniform(0.0, 50.0 * 10.0 ** (r - 1), len(z[1::5]))
    d[1::5, 0] = -rng.uniform(0.0, 0.02, len(z[1::5]))
    g = -rng.uniform(0.5, 20.0, k)
    policy_d = d + 1e-3 * rng.standard_normal((k, r))
    taylor = np.array([0.002**i / factorial(i) for i in range(r + 1)])
    return [
        k, r, lookahead, d, policy_d, z, g, taylor, np.zeros(k), np.zeros(k, bool), np.zeros(k)
    ]  # fmt: skip


def _implicit_nominal_args(rng: np.random.Generator, trial: int) -> list[object]:
    """implicit_nominal(n, c, Δt, gain, M⁻¹, u, x): a regular step matrix."""
    n, dt = 7, 0.002
    L = rng.standard_normal((n, n))
    Minv = np.linalg.inv(L @ L.T + n * np.eye(n))
    gain = 50.0 * rng.standard_normal((n, n))
    c = 1.0 + dt * rng.uniform(10.0, 200.0)
    return [n, c, dt, gain, Minv, 50.0 * rng.standard_normal(n), np.zeros(n)]


def _relaxed_newton_args(rng: np.random.Generator, trial: int) -> list[object]:
    """relaxed_newton(n, k, Lt, u_no, G, h, ρ, soft, lo, hi, steps, u): contradicting rows
    with weights up to 1e9 apart, a third of them hard, bounds that bind in every other
    trial (±inf in the others)."""
    n, k = 7, 20
    L = np.linalg.cholesky((lambda A: A @ A.T + n * np.eye(n))(rng.standard_normal((n, n))))
    G = rng.standard_normal((k, n))
    G[k // 2 :] = -G[: k // 2] + 0.1 * rng.standard_normal((k // 2, n))  # nearly opposed
    h = rng.uniform(-1.0, 0.2, k)
    rho = 1e3 * 1000.0 ** rng.integers(0, 3, k).astype(float)
    soft = rng.uniform(size=k) > 1.0 / 3.0
    bound = 0.2 if trial % 2 else np.inf
    return [
        n, k, np.ascontiguousarray(L.T), 3.0 * rng.standard_normal(n), G, h, rho, soft,
        np.full(n, -bound), np.full(n, bound), 25, np.zeros(n),
    ]  # fmt: skip


def _policy_blocks_args(rng: np.random.Generator, trial: int) -> list[object]:
    """policy_blocks(terms, blocks, n, v, lookahead, u_no, γ, Δtⁱ/i!, margin, A, z_nom, h,
    Φ, active, z_c, z_pol, input_rows, inside, braking, restore_scale): 1 to 6 constraints
    of degree 0 to 3 (1 to 12 rows each), half of them with derivatives and drifts that are
    views of one wider array (strided), plain or augmented, lookahead on or off, a
    disturbance margin in every other trial of each, rows inside the set, rows the
    lookahead alone activates and rows outside their set (Φ > 0 ≥ h: restored)."""
    from math import factorial

    from invqp.constraints.base import ConstraintTerms

    n, v, lookahead = 7, trial % 2, trial % 3 != 0
    terms, blocks, start = [], [], 0
    for _ in range(rng.integers(1, 7)):
        r, k = int(rng.integers(0, 4)), int(rng.integers(1, 13))
        d = rng.standard_normal((k, r)) * np.array([0.01, 0.1, 1.0][:r])
        if r:
            d[::4, 0] = -rng.uniform(0.0, 0.02, len(d[::4, 0]))
            d[::5, 1:] = 0.0
        rows = rng.standard_normal((k, n))
        drifts = 5.0 * rng.standard_normal(k)
        if rng.uniform() < 0.5:  # views of one wider array, as the pair paths return them
            wide = np.concatenate((d, drifts[:, None]), axis=1)
            d, drifts = wide[:, :r], wide[:, r]
        terms.append(ConstraintTerms(d, rows, drifts))
        blocks.append((r, start, start + k))
        start += k
    K = start
    margin = rng.uniform(0.0, 2.0, n) if trial % 4 in (1, 2) else None  # augmented, plain
    taylor = np.array([0.002**i / factorial(i) for i in range(8)])
    return [
        terms, np.array(blocks, dtype=np.int64), n, v, lookahead, 3.0 * rng.standard_normal(n),
        -rng.uniform(0.5, 20.0, K), taylor, margin, np.zeros((K, n)), np.zeros(K),
        np.zeros(K), np.zeros(K), np.zeros(K, bool), np.zeros(K), np.zeros(K),
        np.zeros(K, bool), np.zeros(len(blocks), dtype=np.int64), rng.uniform(1.0, 3.0),
        10.0 ** rng.uniform(-4.0, -1.0),
    ]  # fmt: skip


#: the kernels whose reference takes the entry point's own arguments, and random ones
SAME_ARGUMENTS = {
    "relaxed_newton": _relaxed_newton_args,
    "qp_fast": _qp_fast_args,
    "invariance_rows": _invariance_rows_args,
    "policy_blocks": _policy_blocks_args,
    "implicit_nominal": _implicit_nominal_args,
}


@pytest.mark.parametrize("name", sorted(SAME_ARGUMENTS))
def test_a_reference_with_the_entry_points_arguments_agrees_with_it(name: str) -> None:
    """On 200 random calls, the compiled entry point and its reference from the table,
    given the same arguments, return the same value and write the same outputs (floats
    to 1e-9 relative, flags and counts exactly)."""
    assert kernels.compiled is not None
    compiled, ref = getattr(kernels.compiled, name), kernels.reference(name)
    rng = np.random.default_rng(11)
    for trial in range(200):
        args = SAME_ARGUMENTS[name](rng, trial)
        mine = [a.copy() if isinstance(a, np.ndarray) else a for a in args]
        got, want = compiled(*args), ref(*mine)
        if got is None or want is None:  # an entry point that only writes its outputs
            assert got is want, (name, trial, got, want)
        else:
            assert np.allclose(got, want, rtol=1e-9, atol=1e-12), (name, trial, got, want)
        for i, (a, b) in enumerate(zip(args, mine, strict=True)):
            if isinstance(a, np.ndarray) and a.dtype == bool:
                assert np.array_equal(a, b), (name, trial, i)
            elif isinstance(a, np.ndarray):
                assert np.allclose(a, b, rtol=1e-9, atol=1e-12, equal_nan=True), (name, trial, i)


#: the test comparing each kernel with its reference on random inputs
AGREEMENT = {
    "frame_jets": test_frame_jets_match_the_numpy_reference,
    "frame_motion": test_frame_motion_matches_pinocchio_frame_jacobians_and_their_rates,
    "sphere_pairs": test_sphere_pair_kernel_matches_the_numpy_reference,
    "capsule_balls": test_capsule_ball_kernel_matches_the_coal_path,
    "sphere_features": test_sphere_feature_kernel_matches_the_numpy_reference,
    "self_pairs": test_self_pair_kernel_matches_the_coal_path,
    "self_features": test_self_feature_kernel_matches_the_numpy_reference,
    "feature_pairs": test_feature_pair_kernel_matches_the_numpy_reference,
    "invariance_rows": test_a_reference_with_the_entry_points_arguments_agrees_with_it,
    "policy_blocks": test_a_reference_with_the_entry_points_arguments_agrees_with_it,
    "impedance_at": test_impedance_kernel_matches_the_numpy_reference,
    "implicit_nominal": test_a_reference_with_the_entry_points_arguments_agrees_with_it,
    "qp_fast": test_a_reference_with_the_entry_points_arguments_agrees_with_it,
    "extended_state_step": test_observers.test_extended_state_kernel_matches_its_reference,
    "momentum_step": (
        test_momentum_kernel.test_momentum_kernel_matches_its_reference_on_random_states
    ),
    "sensing_predict": test_observers.test_sensing_kernel_matches_its_pinocchio_reference,
    "pair_features": (
        test_pair_features.test_pair_feature_kernel_matches_the_reference_at_every_feature_boundary
    ),
    "convex_distance": test_pair_features.test_closest_points_agree_with_coal_and_are_never_farther,
    "feature_features": (
        test_pair_features.test_closest_features_are_the_same_with_either_implementation
    ),
    "relaxed_newton": test_a_reference_with_the_entry_points_arguments_agrees_with_it,
}


def test_every_kernel_in_the_table_has_an_agreement_test() -> None:
    """A kernel added to KERNELS without a test against its reference fails here."""
    assert set(AGREEMENT) == set(KERNELS)


def test_docs_kernel_md_prints_the_table() -> None:
    """docs/kernel.md has one row per kernel with its reference and its condition, as in
    KERNELS (a kernel added or changed without its row fails here)."""
    doc = (Path(__file__).resolve().parents[1] / "docs" / "kernel.md").read_text()
    rows = [line for line in doc.splitlines() if line.startswith("| `")]
    want = [f"| `{k.name}` | `{k.reference}` | {k.when} |" for k in KERNELS.values()]
    assert [r for r in rows if r.split(" | ")[0][3:-1] in KERNELS] == want


def test_compiled_for_answers_follow_the_selection_and_the_facts() -> None:
    """compiled_for remembers its answers by name, selection and facts: the same question
    asked inside `using("numpy")`, outside it, and with facts outside the kernel's
    condition gets the answer of its own case every time, in any order."""
    assert kernels.compiled is not None
    for _ in range(2):
        assert kernels.compiled_for("implicit_nominal", n=7) is kernels.compiled.implicit_nominal
        with kernels.using("numpy"):
            assert kernels.compiled_for("implicit_nominal", n=7) is None
        assert kernels.compiled_for("implicit_nominal", n=kernels.MAX_JOINTS + 1) is None
        assert kernels.compiled_for("frame_jets", chain=False) is None
        assert kernels.compiled_for("frame_jets", chain=(np.zeros(1),)) is not None
