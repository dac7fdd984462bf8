"""The compiled classification of closest points (`pair_features`, invqp/kernels/_kernel.c)
against its reference (`PairClassifier.classify_reference`: each shape's `classify` and
`reduce_pair`), on points at every feature and feature boundary of every shape kind, and
the feature path's closest features with either implementation."""

from __future__ import annotations

from pathlib import Path

import coal
import numpy as np

import invqp
from invqp import kernels
from invqp.constraints.base import CycleContext
from invqp.constraints.pairs.closest_points import ClosestPoints
from invqp.constraints.pairs.feature_distance import reduce_pair
from invqp.constraints.pairs.pair_features import PairClassifier
from invqp.geometry import (
    Box,
    Capsule,
    ConvexMesh,
    Cylinder,
    HalfSpace,
    Mesh,
    Shape,
    Sphere,
    rpy_matrix,
)
from invqp.geometry.features import CIRCLE, LINE, PLANE, POINT
from invqp.robot.kinematics import frame_jets, joint_jet

URDF = Path(__file__).resolve().parents[1] / "robots" / "lwr4plus" / "lwr4plus.urdf"
CUBE = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
ROOF = np.vstack((0.05 * CUBE, [[0.0, 0.0, 0.09]]))  # a cube with a pyramid on top
TETRA = np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.0, 0.1, 0.0], [0.0, 0.0, 0.1]])
TRIANGLES = np.array([[0, 1, 2], [0, 1, 3], [0, 2, 3], [1, 2, 3]])


def surface_point(shape: Shape, rng: np.random.Generator) -> np.ndarray:
    """A point of the shape's surface (its frame) [m], often on a boundary between
    features (a box's edge or vertex, a capsule's core end, a cylinder's rim, a mesh's
    vertex or edge), sometimes inside it (overlapping shapes)."""
    if rng.uniform() < 0.1:
        return rng.uniform(-0.01, 0.01, 3)  # inside: the nearest face decides
    if isinstance(shape, Box):
        h = shape.half
        p = rng.uniform(-h, h)
        snap = rng.uniform(size=3) < 0.6
        p[snap] = np.sign(rng.uniform(-1, 1, int(snap.sum()))) * h[snap]
        return p
    if isinstance(shape, Capsule | Cylinder):
        half, r = 0.5 * shape.length, shape.radius
        angle = rng.uniform(-np.pi, np.pi)
        rho = r if rng.uniform() < 0.7 else rng.uniform(0.0, r)
        z = rng.choice([half, -half, rng.uniform(-half, half)])
        return np.array([rho * np.cos(angle), rho * np.sin(angle), z])
    if isinstance(shape, ConvexMesh | Mesh):
        v = np.asarray(shape.vertices, float)
        i, j, m = rng.integers(len(v), size=3)
        w = rng.choice([0.0, 0.5, rng.uniform()])
        p = w * v[i] + (1.0 - w) * v[j]
        return p if rng.uniform() < 0.7 else (p + v[m]) / 2.0
    return rng.uniform(-0.1, 0.1, 3)  # spheres, half-spaces: classify ignores the point


def classifier() -> PairClassifier:
    """Robot bodies of every feature-path kind against obstacles of every kind."""
    bodies: list[Shape] = [
        Capsule(0.04, 0.2),
        Box((0.1, 0.06, 0.14)),
        Cylinder(0.05, 0.12),
        ConvexMesh(ROOF),
        Mesh(TETRA, TRIANGLES),
    ]
    obstacles: list[Shape] = [
        Sphere(0.08),
        HalfSpace((0.1, 0.0, 1.0), -0.2),
        Box((0.2, 0.3, 0.1)),
        Capsule(0.03, 0.3),
        Cylinder(0.05, 0.2),
        ConvexMesh(2.0 * TETRA),
        Mesh(2.0 * TETRA, TRIANGLES),
    ]
    return PairClassifier(
        bodies, obstacles, [s.hull_planes() for s in bodies], [s.hull_planes() for s in obstacles]
    )


def test_pair_feature_kernel_matches_the_reference_at_every_feature_boundary() -> None:
    """On 4000 pairs of every body and obstacle kind, with closest points on faces, edges,
    vertices, rims, core ends and inside, apart or not, the compiled classification gives
    the reference's feature kinds exactly and its points, directions and radii to 1e-12
    (the pairs with a triangle mesh are the reference's in the same call)."""
    c = classifier()
    rng = np.random.default_rng(3)
    k = 4000
    a = rng.integers(c.first_b, size=k)
    b = rng.integers(len(c.shapes) - c.first_b, size=k)
    witness_a, witness_b = np.empty((k, 2, 3)), np.empty((k, 2, 3))
    for i in range(k):
        shape_a, shape_b = c.shapes[a[i]], c.shapes[c.first_b + b[i]]
        witness_a[i, 0] = surface_point(shape_a, rng)
        witness_a[i, 1] = witness_a[i, 0] + rng.uniform(-0.1, 0.1, 3)
        witness_b[i, 1] = surface_point(shape_b, rng)
        witness_b[i, 0] = witness_b[i, 1] + rng.uniform(-0.1, 0.1, 3)
    apart = rng.uniform(size=k) < 0.8
    triangles = rng.integers(len(TRIANGLES), size=(k, 2))
    rotation_a = np.array([rpy_matrix(rng.uniform(-np.pi, np.pi, 3)) for _ in range(k)])
    rotation_b = rotation_a.copy()
    parallel = rng.uniform(size=k) < 0.5  # parallel lines: the same orientation on both
    rotation_b[~parallel] = [
        rpy_matrix(rng.uniform(-np.pi, np.pi, 3)) for _ in range((~parallel).sum())
    ]
    args = (a, b, witness_a, witness_b, apart, triangles, rotation_a, rotation_b)
    assert kernels.compiled_for("pair_features", convex=True) is not None
    got, want = c.classify(*args), c.classify_reference(*args)
    assert np.array_equal(got.kind, want.kind)
    for name, x, y in zip(got._fields[1:], got[1:], want[1:], strict=True):
        assert np.abs(x - y).max() <= 1e-12, name
    seen = {tuple(p) for p in got.kind.tolist()}
    kinds = (POINT, LINE, PLANE, CIRCLE)
    assert {(ka, POINT) for ka in kinds} <= seen  # every body feature against a point
    assert {(POINT, kb) for kb in kinds} <= seen  # a point against every obstacle feature
    assert (LINE, LINE) in seen


def test_closest_features_are_the_same_with_either_implementation() -> None:
    """The feature path's closest features at random LWR4+ configurations, against boxes,
    cylinders, capsules, meshes and a half-space, compiled (GJK, the compiled
    classification) and with the references (Coal, each shape's classify): the same kinds,
    the same features where no cylinder is involved (1e-9), the same distances (1e-6 m)."""
    robot = invqp.RobotModel(URDF)
    bodies = [
        invqp.RobotBody("fore", "lwr_link_4", Capsule(0.06, 0.3), offset=np.array([0, 0, 0.1])),
        invqp.RobotBody("wrist", "lwr_link_5", Box((0.1, 0.08, 0.15))),
        invqp.RobotBody("hand", "lwr_link_7", Cylinder(0.05, 0.12)),
        invqp.RobotBody("tip", "lwr_link_6", ConvexMesh(TETRA), offset=np.array([0, 0, 0.1])),
    ]
    rng = np.random.default_rng(5)
    for _ in range(20):
        q = rng.uniform(-1.5, 1.5, robot.n)
        hand = robot.frame_placement(q, "lwr_link_7")[0]

        def near(hand: np.ndarray = hand) -> invqp.Static:
            return invqp.Static(hand + rng.uniform(-0.25, 0.25, 3))

        def turn() -> np.ndarray:
            return rpy_matrix(rng.uniform(-np.pi, np.pi, 3))

        obstacles = {
            "box": invqp.Obstacle("box", Box((0.2, 0.3, 0.1)), near(), rotation=turn()),
            "can": invqp.Obstacle("can", Cylinder(0.05, 0.2), near(), rotation=turn()),
            "rod": invqp.Obstacle("rod", Capsule(0.03, 0.3), near(), rotation=turn()),
            "rock": invqp.Obstacle("rock", ConvexMesh(2 * TETRA), near(), rotation=turn()),
            "shelf": invqp.Obstacle("shelf", Mesh(2 * TETRA, TRIANGLES), near(), rotation=turn()),
            "floor": invqp.Obstacle(
                "floor", HalfSpace((0.1, 0.0, 1.0), -0.2), invqp.Static(np.zeros(3))
            ),
        }
        constraint = invqp.DistanceConstraint(bodies)
        constraint.bind(robot, obstacles)
        pairs = constraint.pairs
        frame_ids = sorted(set(pairs.frames))
        frame_rows = {f: i for i, f in enumerate(frame_ids)}
        dq = rng.standard_normal(robot.n)
        dyn = robot.dynamics(q, dq, np.zeros(robot.n))
        jet = joint_jet(q, dq, dyn, 0)
        states = {nm: o.motion.state(0.0) for nm, o in obstacles.items()}
        frames = frame_jets(robot, frame_ids, jet, 0)
        ctx = CycleContext(
            0.0, 0, robot, jet, np.zeros((0, robot.n)), states, frames, frame_rows, 0.002
        )
        rows = np.array([frame_rows[f] for f in pairs.pair_frame])
        obs = pairs._obstacle_jets(ctx)
        fast = pairs._closest_features(ctx, rows, obs)
        with kernels.using("numpy"):
            slow = pairs._closest_features(ctx, rows, obs)
        assert np.array_equal(fast.kind, slow.kind)
        # a cylinder's closest point is only as accurate as Coal's GJK (~1e-5 m along the
        # surface, ~1e-7 m in distance): the features of polytopes and capsules are the same
        curved = np.array([isinstance(pairs.bodies[i].shape, Cylinder) for i in pairs.pair_body])
        curved |= [isinstance(pairs.obstacles[j].shape, Cylinder) for j in pairs.pair_obstacle]
        exact = ~curved[fast.sel]
        assert exact.sum() >= 15
        for name, x, y in zip(fast._fields, fast, slow, strict=True):
            assert np.abs(np.asarray(x, float)[exact] - y[exact]).max() <= 1e-9, name
        jets = pairs._feature_jets(ctx, rows, obs)
        with kernels.using("numpy"):
            ref = pairs._feature_jets(ctx, rows, obs)
        assert np.abs(jets.derivs[:, 0] - ref.derivs[:, 0]).max() <= 1e-6  # d [m]


def test_closest_points_agree_with_coal_and_are_never_farther() -> None:
    """GJK's closest points of 3000 pairs (capsule, box, cylinder, convex mesh bodies
    against ball, half-space, box, capsule, cylinder and convex mesh obstacles; near,
    touching and overlapping): the distance is Coal's to 5e-6 m (Coal's GJK tolerance on
    curved shapes) and never more than 1e-10 m above it; the points and normals of pairs
    without a cylinder are Coal's to 1e-9 (with one, the normals 1e-2 apart beyond 1 mm);
    overlapping pairs are Coal's exactly."""
    c = classifier()
    bodies, obstacles = c.shapes[: c.first_b - 1], c.shapes[c.first_b : -1]  # no triangles
    closest = ClosestPoints(
        c,
        [s.to_coal() for s in c.shapes[: c.first_b]],
        [s.to_coal() for s in c.shapes[c.first_b :]],
        [False] * c.first_b,
    )
    rng = np.random.default_rng(8)
    k = 3000
    a = rng.integers(len(bodies), size=k)
    b = rng.integers(len(obstacles), size=k)
    rotation_a = np.array([rpy_matrix(rng.uniform(-np.pi, np.pi, 3)) for _ in range(k)])
    rotation_b = np.array([rpy_matrix(rng.uniform(-np.pi, np.pi, 3)) for _ in range(k)])
    centre_a = rng.uniform(-0.3, 0.3, (k, 3))
    centre_b = centre_a + rng.uniform(-0.3, 0.3, (k, 3))
    got = closest.find(a, b, rotation_a, centre_a, rotation_b, centre_b)
    want = closest.find_reference(a, b, rotation_a, centre_a, rotation_b, centre_b)
    assert np.array_equal(got.apart, want.apart)
    assert 300 <= (~want.apart).sum() <= 2700  # overlapping pairs and pairs apart, both
    gap = np.linalg.norm(got.points[:, 1] - got.points[:, 0], axis=1)
    coal_gap = np.linalg.norm(want.points[:, 1] - want.points[:, 0], axis=1)
    apart = want.apart
    assert np.abs(gap - coal_gap)[apart].max() <= 5e-6
    assert (gap - coal_gap)[apart].max() <= 1e-10
    curved = np.array([isinstance(s, Cylinder) for s in bodies])[a]
    curved |= np.array([isinstance(s, Cylinder) for s in obstacles])[b]
    exact = apart & ~curved
    assert np.abs(got.points - want.points)[exact].max() <= 1e-9
    assert np.abs(got.normal - want.normal)[exact].max() <= 1e-9
    own = (got.points[:, 1] - got.points[:, 0]) / np.maximum(gap, 1e-300)[:, None]
    assert np.abs(got.normal - own)[apart].max() <= 1e-9  # from a's point towards b's
    wide = apart & (gap > 1e-3)  # curved shapes: Coal's normal is as good as its points
    assert np.abs(got.normal - want.normal)[wide].max() <= 1e-2
    assert np.array_equal(got.points[~apart], want.points[~apart])


def test_gjk_settles_on_cylinders_where_its_progress_test_stalls() -> None:
    """20000 random cylinder–cylinder pairs: GJK leaves at most 1.5 % of the pairs that Coal
    finds apart to Coal (it gave up on 9.5 % at its iteration cap before the settling test:
    a cylinder's rim converges slowly), and every distance it gives is Coal's to 5e-6 m and
    never more than 1e-10 m above it."""
    c = classifier()
    closest = ClosestPoints(
        c,
        [s.to_coal() for s in c.shapes[: c.first_b]],
        [s.to_coal() for s in c.shapes[c.first_b :]],
        [False] * c.first_b,
    )
    body = next(i for i, s in enumerate(c.shapes[: c.first_b]) if isinstance(s, Cylinder))
    obstacle = next(i for i, s in enumerate(c.shapes[c.first_b :]) if isinstance(s, Cylinder))
    rng = np.random.default_rng(1)
    k = 20000
    a, b = np.full(k, body, np.int64), np.full(k, obstacle, np.int64)
    rotation_a = np.array([rpy_matrix(rng.uniform(-np.pi, np.pi, 3)) for _ in range(k)])
    rotation_b = np.array([rpy_matrix(rng.uniform(-np.pi, np.pi, 3)) for _ in range(k)])
    centre_a = rng.uniform(-0.3, 0.3, (k, 3))
    centre_b = centre_a + rng.uniform(-0.3, 0.3, (k, 3))
    points, normal = np.empty((k, 2, 3)), np.empty((k, 3))
    distance, found = np.empty(k), np.empty(k, bool)
    assert kernels.compiled is not None
    kernels.compiled.convex_distance(
        k, c.code, c.size, c.mesh, a, b + c.first_b, rotation_a, centre_a, rotation_b,
        centre_b, *c.hull_tables, points, normal, distance, found,
    )  # fmt: skip
    want = closest.find_reference(a, b, rotation_a, centre_a, rotation_b, centre_b)
    coal_gap = np.linalg.norm(want.points[:, 1] - want.points[:, 0], axis=1)
    assert want.apart.sum() > 15000
    assert not (found & ~want.apart).any()  # never apart where Coal finds them touching
    assert (want.apart & ~found).sum() <= 0.015 * want.apart.sum()
    assert np.abs(distance - coal_gap)[found].max() <= 5e-6
    assert (distance - coal_gap)[found].max() <= 1e-10


def test_nearly_parallel_edges_take_the_distance_of_the_edges_not_of_their_lines() -> None:
    """Two box edges 7e-6 rad from parallel (a hand box turned by π about y beside a
    crate): the infinite lines' common normal has nothing to do with the edges' gap, so the
    pair is reduced (reduce_pair's ALIGNED) and the distance is the edges' — Coal's to 1e-6
    m with either implementation — not the lines' 0.16 m."""
    import test_pair_memo

    sup = test_pair_memo.supervisor()
    test_pair_memo.run(sup, 5)
    pairs = next(c.pairs for c in sup.table.constraints if hasattr(c, "pairs"))
    ctx = pairs.memo[0]
    i = pairs.names.index("hand|crate")
    a, b = pairs.bodies[pairs.pair_body[i]], pairs.obstacles[pairs.pair_obstacle[i]]
    frame = ctx.frame_rows[pairs.pair_frame[i]]
    rot, pos = ctx.frames.rotation[frame], ctx.frames.position[frame]
    res = coal.DistanceResult()
    coal.distance(
        a.shape.to_coal(),
        coal.Transform3s(
            rot @ pairs.body_rotation[pairs.pair_body[i]], pos + rot @ pairs.pair_local[i]
        ),
        b.shape.to_coal(),
        coal.Transform3s(b.rotation, b.motion.state(ctx.t).position),
        coal.DistanceRequest(),
        res,
    )
    lines = [0.0, 0.0, 1.0], [-7.3e-6, 0.0, -1.0]
    assert reduce_pair(LINE, LINE, *map(np.array, lines)) == (False, False)  # not parallel
    for implementation in ("compiled", "numpy"):
        with kernels.using(implementation):
            pairs.memo[:] = [None, None, None]
            d = pairs.jets(ctx).derivs[i, 0]  # type: ignore[arg-type]
        assert abs(d - res.min_distance) <= 1e-6, (implementation, d, res.min_distance)
        assert abs(d - 0.16) > 0.1
