"""The tables of a set of (robot body, obstacle) pairs, built once at bind time, and
what both distance paths share (`DistanceJets`, the obstacle jets, the frame rows)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from invqp.constraints.base import CycleContext
from invqp.constraints.pairs.closest_points import ClosestPoints
from invqp.constraints.pairs.pair_features import PairClassifier
from invqp.constraints.pairs.shape_codes import body_bound_code
from invqp.exceptions import InvalidInput, UnknownName
from invqp.geometry import Capsule, Obstacle, RobotBody, Sphere
from invqp.invariance.cycle_policy import one_run
from invqp.robot.model import RobotModel

Array = NDArray[np.float64]

#: [m] a ball centre this close to a capsule's core has no direction to it: Coal decides
CORE_CONTACT = 1e-9


class DistanceJets(NamedTuple):
    """Centre distances of k pairs and their derivatives.

    Attributes:
        derivs: (k, v + 3) d, ḋ, …, d⁽ᵛ⁺²⁾ (the last one: its drift, u = 0) [m/sᵏ].
        rows: (k, n) ∂d⁽ᵛ⁺²⁾/∂u.
        radius: (k,) sum of both radii around the cores [m]: surfaces touch at d = radius.
    """

    derivs: Array
    rows: Array
    radius: Array


class WorldFeatures(NamedTuple):
    """The features holding the closest points of k feature pairs, in the world.

    Attributes:
        sel: (k,) the pairs (indices into all pairs).
        kind: (k, 2) the robot's and the obstacle's feature kinds (`EXACT_PAIRS`).
        circle: (k, 2) the circles' radii [m]; radius: (k,) both radii around the cores [m].
        offset_a, dir_a: (k, 3) the robot feature's point, as an offset from its frame's
            origin [m], and its direction (world).
        point_b, dir_b: (k, 3) the obstacle feature's point [m] and direction (world).
        sign: (k,) the line–line orientation (`line_line_sign`).
        body_rotation: (k, 3, 3) the robot bodies' orientations (world).
    """

    sel: NDArray[np.int_]
    kind: NDArray[np.int_]
    circle: Array
    radius: Array
    offset_a: Array
    dir_a: Array
    point_b: Array
    dir_b: Array
    sign: Array
    body_rotation: Array


class PairTables:
    """The index arrays and constant tables of the pairs (robot body, obstacle) of a
    distance-type constraint (`PairSet`, whose arguments these are)."""

    def __init__(
        self,
        bodies: Sequence[RobotBody],
        obstacle_names: Sequence[str] | None,
        switch_safe: bool = True,
        band: float = 0.03,
    ) -> None:
        self.switch_safe = bool(switch_safe)
        self.band = float(band)
        if not bodies:
            raise InvalidInput("bodies", list(bodies), "at least one robot body")
        self.bodies = list(bodies)
        self.obstacle_names = None if obstacle_names is None else list(obstacle_names)
        self.names: list[str] = []
        #: [cycle context, kernel selection, jets] of the last `jets` call; PairSets over
        #: the same pairs share the list (`ConstraintRows`: e.g. a distance and an
        #: approach-speed constraint), so that the jets are computed once per cycle
        self.memo: list[object] = [None, None, None]

    def bind(self, robot: RobotModel, obstacles: Mapping[str, Obstacle]) -> None:
        """Resolve frames and obstacle names; build the index arrays of the pairs.

        Bodies are anchored to the JOINT frame of their link, so bodies on one link share
        one frame jet; their centres are fixed offsets from it."""
        names = list(obstacles) if self.obstacle_names is None else self.obstacle_names
        for name in names:
            if name not in obstacles:
                raise UnknownName("obstacle", name, list(obstacles))
        if not names:
            raise InvalidInput("obstacles", names, "at least one obstacle to keep away from")
        self.obstacles = [obstacles[nm] for nm in names]
        anchors = [robot.joint_anchor(b.frame, b.offset) for b in self.bodies]
        centre = [a[0] for a in anchors]
        self.body_local = np.array([a[1] for a in anchors])
        # body orientation in its anchor (joint) frame: frame-in-joint times body-in-frame
        self.body_rotation = np.array(
            [
                a[2] @ np.asarray(b.rotation, float)
                for a, b in zip(anchors, self.bodies, strict=True)
            ]
        )
        self.frames = sorted(set(centre))
        pair_body, pair_obs = np.meshgrid(
            np.arange(len(self.bodies)), np.arange(len(self.obstacles)), indexing="ij"
        )
        self.pair_body = pair_body.ravel()
        self.pair_obstacle = pair_obs.ravel()
        self.pair_frame = np.array(centre)[self.pair_body]
        self.pair_local = self.body_local[self.pair_body]
        self.offset_free = not np.any(self.pair_local)
        self.body_radius = np.array([b.shape.swept_radius for b in self.bodies])
        self.pair_radius_body = self.body_radius[self.pair_body]
        self.pair_sphere = np.array([b.shape.point_core for b in self.bodies])[self.pair_body]
        self.all_spheres = bool(self.pair_sphere.all())
        sphere_obstacle = np.array([o.shape.point_core for o in self.obstacles])
        self.obstacle_radius = np.array(
            [o.shape.swept_radius if o.shape.point_core else 0.0 for o in self.obstacles]
        )
        # obstacles whose closest feature must be found each cycle (not a sphere centre)
        self._featured = [
            (j, np.nonzero(self.pair_obstacle == j)[0])
            for j in range(len(self.obstacles))
            if not sphere_obstacle[j]
        ]
        self.names = [
            f"{self.bodies[i].name}|{self.obstacles[j].name}"
            for i, j in zip(self.pair_body, self.pair_obstacle, strict=True)
        ]
        self._coal_bodies = [b.shape.to_coal() for b in self.bodies]
        self._coal_obstacles = [o.shape.to_coal() for o in self.obstacles]
        self._rows: Array | None = None
        self._rows_key: object = None  # the frame_rows mapping the rows were read from

        # robot spheres take the point path, every other body the feature path
        self.sphere_pairs = np.nonzero(self.pair_sphere)[0]
        self.feature_pairs = np.nonzero(~self.pair_sphere)[0]
        sphere_obs = self.pair_obstacle[self.sphere_pairs]
        self._featured = [(j, np.nonzero(sphere_obs == j)[0]) for j, _ in self._featured]
        self._featured = [(j, idx) for j, idx in self._featured if len(idx)]
        switching = np.array([o.shape.feature_switches for o in self.obstacles])
        self._switching = switching[sphere_obs] if len(sphere_obs) else np.zeros(0, bool)
        self._sphere_obstacle_pair = sphere_obstacle[self.pair_obstacle]
        self._body_planes = [b.shape.hull_planes() for b in self.bodies]
        self._body_is_mesh = [b.shape.coal_triangles for b in self.bodies]
        # capsule bodies against balls: the closest features follow from the ball centre's
        # height along the core, no Coal query needed (`_capsule_ball_features`)
        fb, fo = self.pair_body[self.feature_pairs], self.pair_obstacle[self.feature_pairs]
        self._capsule_ball = np.array(
            [
                type(self.bodies[b].shape) is Capsule and type(self.obstacles[o].shape) is Sphere
                for b, o in zip(fb, fo, strict=True)
            ],
            dtype=bool,
        )
        self._capsule_half = np.array(
            [
                0.5 * self.bodies[b].shape.length if type(self.bodies[b].shape) is Capsule else 0.0
                for b in fb
            ]
        )
        # the compiled capsule kernel's tables: core centre and axis in the anchor frame,
        # reach (capsule radius + ball radius), obstacle of each pair
        self._capsule_centre = np.ascontiguousarray(self.pair_local[self.feature_pairs])
        self._capsule_axis = np.ascontiguousarray(self.body_rotation[fb][:, :, 2])
        self._capsule_reach = self.body_radius[fb] + self.obstacle_radius[fo]
        self._capsule_obstacle = np.ascontiguousarray(fo, dtype=np.int64)
        self._obstacle_rotation = np.array([o.rotation for o in self.obstacles])
        self._obstacle_planes = [o.shape.hull_planes() for o in self.obstacles]
        self._classifier = PairClassifier(
            [b.shape for b in self.bodies],
            [o.shape for o in self.obstacles],
            self._body_planes,
            self._obstacle_planes,
        )
        self._closest_points = ClosestPoints(
            self._classifier, self._coal_bodies, self._coal_obstacles, self._body_is_mesh
        )
        # the compiled sphere kernel's constant tables
        self._sphere_local = np.ascontiguousarray(self.pair_local[self.sphere_pairs])
        self._sphere_obstacle = np.ascontiguousarray(
            self.pair_obstacle[self.sphere_pairs], dtype=np.int64
        )
        # the compiled kernel of spheres against closed-form obstacles (`sphere_features`):
        # the sphere pairs of such obstacles (`_closed_pairs`, indices into sphere_pairs)
        # take it, the others (triangle meshes: `_open_pairs`) the reference; an obstacle
        # of neither kind is given as a sphere (code 0), which no pair of the kernel reads
        # (convex meshes: the hull tables of the classifier, code CONVEX)
        first = self._classifier.first_b
        self._shape_code = self._classifier.code[first:]
        self._shape_size = self._classifier.size[first:]
        self._obstacle_mesh = self._classifier.mesh[first:]
        closed = ~self._classifier.open[first:][sphere_obs]
        self._closed_pairs = np.nonzero(closed)[0]
        self._open_pairs = np.nonzero(~closed)[0]
        self._closed_form = bool(len(self._closed_pairs))
        self._obstacle_orient = np.ascontiguousarray(self._obstacle_rotation, dtype=float)
        # the compiled kernel of the feature path's distances (`feature_pairs`)
        bound = [body_bound_code(b.shape) for b in self.bodies]
        fbodies = self.pair_body[self.feature_pairs]
        self._known_bodies = all(bound[b] is not None for b in fbodies)
        self._body_bound = np.array([c[0] if c else -1 for c in bound], dtype=np.int64)
        self._body_size = np.array([c[1] if c else np.zeros(4) for c in bound])
        # the feature_pairs kernel's constant tables of all feature pairs: body, ball
        # obstacle, body size, body centre in its anchor frame, obstacle
        self._distance_tables = self._distance_tables_of(self.feature_pairs)
        # the compiled closest features' tables (`feature_features`): each feature pair's
        # shapes, the body's orientation and place in its anchor frame, the obstacle (the
        # body, centre and obstacle arrays are feature_pairs' own)
        body, _, _, local, obstacle = self._distance_tables
        shape_b = np.ascontiguousarray(obstacle + self._classifier.first_b, dtype=np.int64)
        self._feature_tables = [
            body,
            shape_b,
            np.ascontiguousarray(self.body_rotation[body]),
            local,
            obstacle,
        ]
        #: feature pairs of two shapes the kernels know (no triangle mesh)
        self._feature_closed = ~(self._classifier.open[body] | self._classifier.open[shape_b])
        self._convex_features = bool(self._feature_closed.any())
        self._all_closed = bool(self._feature_closed.all())
        self._all_capsule_balls = bool(self._capsule_ball.all())
        self._every_feature = np.arange(len(self.feature_pairs))
        # the two paths' pairs as slices of the pair list when each is one run (bodies in
        # order: the usual case), else the index arrays (`PairSet._jets`)
        self._sphere_part = one_run(self.pair_sphere) or self.sphere_pairs
        self._feature_part = one_run(~self.pair_sphere) or self.feature_pairs
        self._clearance_margin: float | None = None
        #: (k, 2) feature kinds (robot, obstacle) of the feature pairs, last cycle
        self.feature_kinds: NDArray[np.int_] = np.zeros((len(self.feature_pairs), 2), int)
        self._obstacle_key: object = None  # the obstacle_rows mapping of _obstacle_rows
        self._every_obstacle = False  # _obstacle_rows is every row of the table, in order
        self._obstacle_rows = np.zeros(0, dtype=int)
        self._clearance_offset = np.zeros(0)
        self._sphere_radius = (
            self.pair_radius_body[self.sphere_pairs] + self.obstacle_radius[self._sphere_obstacle]
        )
        self._closed_local = np.ascontiguousarray(self._sphere_local[self._closed_pairs])
        self._closed_obstacle = np.ascontiguousarray(self._sphere_obstacle[self._closed_pairs])
        self._closed_body_radius = self.pair_radius_body[self.sphere_pairs[self._closed_pairs]]

    def _distance_tables_of(self, sel: NDArray[np.int_]) -> tuple[NDArray[Any], ...]:
        """The `feature_pairs` kernel's tables of the pairs sel: each pair's body, whether
        its obstacle is a ball, the body's size (`body_bound_code`), the body centre in its
        anchor frame [m] and the obstacle."""
        body = np.ascontiguousarray(self.pair_body[sel], dtype=np.int64)
        return (
            body,
            self._sphere_obstacle_pair[sel],
            self._body_size[body],
            np.ascontiguousarray(self.pair_local[sel]),
            np.ascontiguousarray(self.pair_obstacle[sel], dtype=np.int64),
        )

    def _obstacle_jets(self, ctx: CycleContext) -> Array:
        """Obstacle translations and derivatives (O, v + 3, 3): rows of the cycle's
        obstacle table when there is one (one indexing), else from the states."""
        v = ctx.degree
        if ctx.obstacle_jets is not None and ctx.obstacle_rows is not None and v <= 1:
            jets = ctx.obstacle_jets
            if self._obstacle_key is not ctx.obstacle_rows:
                self._obstacle_rows = np.array(
                    [ctx.obstacle_rows[o.name] for o in self.obstacles], dtype=int
                )
                self._obstacle_key = ctx.obstacle_rows
                # every obstacle of the table, in its order: the table itself serves
                self._every_obstacle = np.array_equal(self._obstacle_rows, np.arange(len(jets)))
            if self._every_obstacle and v + 3 == jets.shape[1] and jets.flags.c_contiguous:
                return jets  # read only by the pair kernels
            return jets[self._obstacle_rows, : v + 3]
        obs = np.zeros((len(self.obstacles), v + 3, 3))
        for j, o in enumerate(self.obstacles):
            st = ctx.obstacles[o.name]
            obs[j, 0], obs[j, 1], obs[j, 2] = st.position, st.velocity, st.acceleration
            if v >= 1:
                obs[j, 3] = st.jerk
        return obs

    def _frame_rows_of(self, ctx: CycleContext) -> Array:
        """Each pair's row in the cycle's frame jets (read again when the supervisor's
        frame_rows mapping is another one)."""
        if self._rows_key is not ctx.frame_rows or self._rows is None:
            self._rows = np.array([ctx.frame_rows[f] for f in self.pair_frame], dtype=np.int64)
            self._rows_key = ctx.frame_rows
        return self._rows

    @staticmethod
    def _blend(dd: Array, idx: Array, flat: Array, keep: Array, rate: Array) -> None:
        """d̈′ = flat + κK, K = d̈ − flat ≥ 0, and d⃛′ its derivative, into dd[idx, 2:4]."""
        curvature = dd[idx, 2] - flat[:, 0]
        curvature_rate = dd[idx, 3] - flat[:, 1]  # no input: K̇ has no u-term
        dd[idx, 2] = flat[:, 0] + keep * curvature
        dd[idx, 3] = flat[:, 1] + keep * curvature_rate + rate * curvature
