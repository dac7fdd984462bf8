"""Self-collision: pairs of robot bodies kept apart, h = r_a + r_b + margin − d ≤ 0.

Both bodies move with their links, so both features of a pair are robot features
(`feature_distance.py`, as for a robot body against an obstacle, docs/geometry.md): the
derivatives are exact and the row ∂d⁽ʳ⁾/∂u carries both Jacobians (the input maps of both
features' jets). The default pairs are every pair of bodies on links that are neither the
same nor adjacent in the kinematic tree (parent and child overlap at their joint).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from invqp import kernels
from invqp.constraints.base import Constraint, ConstraintTerms, CycleContext
from invqp.constraints.pairs.closest_points import ClosestPoints
from invqp.constraints.pairs.feature_distance import (
    ALIGNED,
    PARALLEL,
    feature_distance,
    line_line_sign,
)
from invqp.constraints.pairs.jets import Jet
from invqp.constraints.pairs.pair_features import PairClassifier, fill_rows
from invqp.exceptions import InvalidInput, UnknownName
from invqp.geometry import Capsule, Obstacle, RobotBody, Sphere
from invqp.geometry.features import TOLERANCE
from invqp.robot.kinematics import FrameJets, frame_points, point_jets
from invqp.robot.model import RobotModel

Array = NDArray[np.float64]


class SelfFeatures(NamedTuple):
    """The features of k self-collision pairs, as `self_features` reads them.

    Attributes:
        rows_a, rows_b: (k,) each side's frame row in the cycle's frame jets.
        kind: (k, 2) the features' kinds (POINT, LINE, PLANE, CIRCLE).
        offset_a, dir_a, offset_b, dir_b: (k, 3) each side's feature point as a world
            offset from its frame's origin [m], and its direction.
        circle: (k, 2) the circles' radii [m]; sign: (k,) of line–line (`line_line_sign`).
        radius: (k,) the radii around the cores, summed [m].
    """

    rows_a: NDArray[np.int64]
    rows_b: NDArray[np.int64]
    kind: NDArray[np.int64]
    offset_a: Array
    dir_a: Array
    offset_b: Array
    dir_b: Array
    circle: Array
    sign: Array
    radius: Array


class SelfCollisionConstraint(Constraint):
    """Keep pairs of robot bodies at least `margin` [m] apart (relative degree 2).

    Args:
        bodies: the robot bodies.
        pairs: (name_a, name_b) body pairs; None → every pair on links that are neither
            the same nor adjacent in the kinematic tree.
        margin: clearance between the surfaces [m], ≥ 0.
        name, gamma, priority: see Constraint; γ in [m/sʳ].
    """

    base_degree = 2

    def __init__(
        self,
        bodies: Sequence[RobotBody],
        pairs: Sequence[tuple[str, str]] | None = None,
        margin: float = 0.0,
        name: str = "self_collision",
        gamma: float | None = None,
        priority: int = 4,
    ) -> None:
        super().__init__(name, gamma, priority)
        if len(bodies) < 2:
            raise InvalidInput(f"{name}.bodies", len(bodies), "at least two robot bodies")
        if not np.isfinite(margin) or margin < 0:
            raise InvalidInput(f"{name}.margin", margin, "must be >= 0")
        self.bodies = list(bodies)
        self.margin = float(margin)
        self._pair_names = None if pairs is None else [tuple(p) for p in pairs]

    def bind(self, robot: RobotModel, obstacles: Mapping[str, Obstacle]) -> None:
        index = {b.name: i for i, b in enumerate(self.bodies)}
        anchors = [robot.joint_anchor(b.frame, b.offset) for b in self.bodies]
        joint = [robot.model.frames[a[0]].parentJoint for a in anchors]
        parents = robot.model.parents
        if self._pair_names is None:
            pairs = [
                (i, j)
                for i in range(len(self.bodies))
                for j in range(i + 1, len(self.bodies))
                if joint[i] != joint[j]
                and parents[joint[i]] != joint[j]
                and parents[joint[j]] != joint[i]
            ]
        else:
            pairs = []
            for a, b in self._pair_names:
                for nm in (a, b):
                    if nm not in index:
                        raise UnknownName("robot body", nm, list(index))
                if a == b:
                    raise InvalidInput(f"{self.name}.pairs", [a, b], "two different bodies")
                pairs.append((index[a], index[b]))
        if not pairs:
            raise InvalidInput(f"{self.name}.pairs", [], "at least one pair of bodies")
        self.pair_a = np.array([p[0] for p in pairs])
        self.pair_b = np.array([p[1] for p in pairs])
        self.anchor = np.array([a[0] for a in anchors])
        self.local = np.array([a[1] for a in anchors])
        self.rotation = np.array(
            [
                a[2] @ np.asarray(b.rotation, float)
                for a, b in zip(anchors, self.bodies, strict=True)
            ]
        )
        used = set(self.anchor[self.pair_a].tolist()) | set(self.anchor[self.pair_b].tolist())
        self.frames = sorted(int(f) for f in used)
        self.row_names = [
            f"{self.name}:{self.bodies[i].name}|{self.bodies[j].name}" for i, j in pairs
        ]
        self._coal = [b.shape.to_coal() for b in self.bodies]
        self._planes = [b.shape.hull_planes() for b in self.bodies]
        shapes = [b.shape for b in self.bodies]
        self._classifier = PairClassifier(shapes, shapes, self._planes, self._planes)
        self._closest = ClosestPoints(
            self._classifier, self._coal, self._coal, [s.coal_triangles for s in shapes]
        )
        self._rows: NDArray[np.int64] | None = None
        self._rows_key: object = None  # the frame_rows mapping the rows were read from
        # the compiled kernel's tables (`self_pairs`): sphere and capsule bodies' cores
        kinds = {type(self.bodies[i].shape) for i in (*self.pair_a, *self.pair_b)}
        self._cores = kinds <= {Sphere, Capsule}
        half = np.array([0.5 * getattr(b.shape, "length", 0.0) for b in self.bodies])
        sides = (self.pair_a, self.pair_b)
        self._core_centre = [np.ascontiguousarray(self.local[p]) for p in sides]
        self._core_axis = [np.ascontiguousarray(self.rotation[p][:, :, 2]) for p in sides]
        self._core_half = [np.ascontiguousarray(half[p]) for p in sides]
        swept = np.array([b.shape.swept_radius for b in self.bodies])
        self._reach = swept[self.pair_a] + swept[self.pair_b]
        # the compiled features' tables (`feature_features`, body b posed as an obstacle)
        c = self._classifier
        self._closed = ~(c.open[self.pair_a] | c.open[self.pair_b + c.first_b])
        self._convex = bool(self._closed.any())
        self._kernel_tables = [
            np.ascontiguousarray(self.pair_a, dtype=np.int64),
            np.ascontiguousarray(self.pair_b + c.first_b, dtype=np.int64),
            np.ascontiguousarray(self.rotation[self.pair_a]),
            np.ascontiguousarray(self.local[self.pair_a]),
            np.ascontiguousarray(self.pair_b, dtype=np.int64),
        ]

    def terms(self, ctx: CycleContext) -> ConstraintTerms:
        """h = r_a + r_b + margin − d of every pair, its derivatives, row and drift: sphere
        and capsule bodies in one compiled call (`self_pairs`), the pairs it leaves (the
        cores touching, parallel core lines) by the reference; other shapes by their
        closest points and features, then the features' distance jets in one compiled call
        (`self_features`)."""
        v = ctx.degree
        kernel = kernels.compiled_for("self_pairs", cores=self._cores, degree=v, n=ctx.robot.n)
        if kernel is None:  # other shapes: their features, then their jets in one call
            jets = kernels.compiled_for("self_features", degree=v, n=ctx.robot.n)
            find = kernels.compiled_for("feature_features", convex=self._convex)
            every = np.arange(len(self.pair_a))
            features = (
                self._features_reference(ctx, every)
                if find is None
                else self._features_kernel(ctx, find)
            )
            d, u, radius, kind = self._jets_of(ctx, features, jets)
        else:
            d, u, radius, kind = self._distances_kernel(kernel, ctx)
        self.feature_kinds = kind  # of the last cycle (diagnostics)
        r = v + 2
        derivs = -d[:, :r]
        derivs[:, 0] += radius + self.margin
        return ConstraintTerms(derivs, -u, -d[:, r])

    def _body_rows(self, ctx: CycleContext) -> NDArray[np.int64]:
        """Each body's row in the cycle's frame jets (read again for another mapping)."""
        if self._rows_key is not ctx.frame_rows or self._rows is None:
            self._rows = np.array([ctx.frame_rows[int(f)] for f in self.anchor], dtype=np.int64)
            self._rows_key = ctx.frame_rows
        return self._rows

    def _distances_kernel(
        self, kernel: kernels.EntryPoint, ctx: CycleContext
    ) -> tuple[Array, Array, Array, NDArray[np.int_]]:
        """The compiled path (`_kernel.c`, `self_pairs`): d, …, d⁽ᵛ⁺²⁾ (k, v + 3), the rows
        (k, n), the radii and the feature kinds; the pairs it leaves go to the reference."""
        n, v, k = ctx.robot.n, ctx.degree, len(self.pair_a)
        row = self._body_rows(ctx)
        d, u, kind = np.empty((k, v + 3)), np.empty((k, n)), np.empty((k, 2), np.int64)
        kernel(
            n,
            k,
            v,
            *ctx.frames,
            np.ascontiguousarray(row[self.pair_a]),
            self._core_centre[0],
            self._core_axis[0],
            self._core_half[0],
            np.ascontiguousarray(row[self.pair_b]),
            self._core_centre[1],
            self._core_axis[1],
            self._core_half[1],
            self._reach,
            d,
            u,
            kind,
        )
        radius = self._reach.copy()
        left = np.nonzero(kind[:, 0] < 0)[0]
        if len(left):  # touching cores, parallel core lines: Coal's witnesses decide
            d[left], u[left], radius[left], kind[left] = self._distances_reference(ctx, left)
        return d, u, radius, kind

    def _distances_reference(
        self, ctx: CycleContext, index: NDArray[np.int_]
    ) -> tuple[Array, Array, Array, NDArray[np.int_]]:
        """The path of the pairs `index` for every shape: their closest points (GJK, Coal
        for triangle meshes and touching bodies) name each side's feature, and
        `feature_distance` differentiates their distance. Returns d, …,
        d⁽ᵛ⁺²⁾ (k, v + 3) [m/sᵐ] (the last one its drift), the rows (k, n), the radii
        r_a + r_b (k,) [m] and the feature kinds (k, 2)."""
        return self._jets_of(ctx, self._features_reference(ctx, index), None)

    def _jets_of(
        self, ctx: CycleContext, f: SelfFeatures, jets: kernels.EntryPoint | None
    ) -> tuple[Array, Array, Array, NDArray[np.int_]]:
        """d, …, d⁽ᵛ⁺²⁾, the rows, the radii and the kinds of the pairs of features `f`:
        by the compiled `self_features` when `jets` is it, else the reference."""
        frames, v, n, k = ctx.frames, ctx.degree, ctx.robot.n, len(f.kind)
        args = (f.rows_a, f.rows_b, f.kind, f.offset_a, f.dir_a, f.offset_b, f.dir_b)
        if jets is None:
            d, u = self_feature_jets_reference(
                n, k, v, *frames, f.rows_a, f.rows_b, f.kind, f.offset_a, f.dir_a, f.offset_b,
                f.dir_b, f.circle, f.sign,
            )  # fmt: skip
        else:
            d, u = np.empty((k, v + 3)), np.empty((k, n))
            jets(n, k, v, *frames, *args, f.circle, f.sign, d, u)
        return d, u, f.radius, f.kind

    def _features_reference(self, ctx: CycleContext, index: NDArray[np.int_]) -> SelfFeatures:
        """The features of the pairs `index`: their closest points (GJK, Coal for triangle
        meshes and touching bodies) name each side's feature (`pairs/`), as world offsets
        from each side's frame origin."""
        pair_a, pair_b = self.pair_a[index], self.pair_b[index]
        k = len(index)
        row, rot, world_rot, centre = self._body_poses(ctx)
        offset = np.empty((2, k, 3))
        direction = np.zeros((2, k, 3))
        # the closest points (GJK, or Coal) and each side's feature (`pairs/`), batched
        ra, rb = world_rot[pair_a], world_rot[pair_b]
        w = self._closest.find(pair_a, pair_b, ra, centre[pair_a], rb, centre[pair_b])
        in_a = np.einsum("kwi,kij->kwj", w.points - centre[pair_a][:, None], ra)
        in_b = np.einsum("kwi,kij->kwj", w.points - centre[pair_b][:, None], rb)
        f = self._classifier.classify(pair_a, pair_b, in_a, in_b, w.apart, w.triangles, ra, rb)
        for s, (bodies, point_s, dir_s) in enumerate(
            ((pair_a, f.point_a, f.dir_a), (pair_b, f.point_b, f.dir_b))
        ):
            in_anchor = self.local[bodies] + np.einsum("kij,kj->ki", self.rotation[bodies], point_s)
            offset[s] = np.einsum("kij,kj->ki", rot[bodies], in_anchor)
            direction[s] = np.einsum("kij,kj->ki", world_rot[bodies], dir_s)
        c = np.ascontiguousarray
        return SelfFeatures(
            c(row[pair_a]), c(row[pair_b]), c(f.kind, dtype=np.int64), c(offset[0]),
            c(direction[0]), c(offset[1]), c(direction[1]), c(f.circle),
            line_line_sign(direction[0], direction[1], w.normal), f.radius,
        )  # fmt: skip

    def _features_kernel(self, ctx: CycleContext, kernel: kernels.EntryPoint) -> SelfFeatures:
        """`_features_reference` of every pair in one compiled call (`feature_features`:
        GJK's closest points and each side's feature, body b posed as the kernel poses an
        obstacle); the pairs it leaves (touching bodies, triangle meshes) by the reference."""
        frames, c, k = ctx.frames, self._classifier, len(self.pair_a)
        row, _, world_rot, centre = self._body_poses(ctx)  # body b's pose, as an obstacle's
        kind, circle, radius = np.empty((k, 2), np.int64), np.empty((k, 2)), np.empty(k)
        offset_a, dir_a, point_b, dir_b = np.empty((4, k, 3))
        sign, body_rot, found = np.empty(k), np.empty((k, 3, 3)), np.empty(k, bool)
        rows_a = np.ascontiguousarray(row[self.pair_a])
        kernel(
            k, frames.position, frames.rotation, rows_a, c.code, c.size, c.mesh,
            *self._kernel_tables, world_rot, centre, *c.hull_tables, TOLERANCE, PARALLEL,
            ALIGNED, kind, circle, radius, offset_a, dir_a, point_b, dir_b, sign, body_rot,
            found,
        )  # fmt: skip
        rows_b = np.ascontiguousarray(row[self.pair_b])
        out = SelfFeatures(
            rows_a, rows_b, kind, offset_a, dir_a, point_b - frames.position[rows_b], dir_b,
            circle, sign, radius,
        )  # fmt: skip
        left = np.nonzero(~(found & self._closed))[0]  # touching bodies, triangle meshes
        fill_rows(out[2:], left, lambda: self._features_reference(ctx, left)[2:])
        return out

    def _body_poses(self, ctx: CycleContext) -> tuple[NDArray[np.int64], Array, Array, Array]:
        """Each body's frame row, its frame's rotation, the body's world rotation (bodies,
        3, 3) and its centre in the world (bodies, 3) [m]."""
        frames = ctx.frames
        row = self._body_rows(ctx)
        rot = frames.rotation[row]
        world_rot = rot @ self.rotation
        centre = frames.position[row] + (rot @ self.local[:, :, None])[:, :, 0]
        return row, rot, world_rot, centre


def self_feature_jets_reference(
    n: int,
    k: int,
    degree: int,
    position: Array,
    rotation: Array,
    lin: Array,
    ang: Array,
    input_lin: Array,
    input_ang: Array,
    rows_a: NDArray[np.int_],
    rows_b: NDArray[np.int_],
    kind: NDArray[np.int_],
    offset_a: Array,
    dir_a: Array,
    offset_b: Array,
    dir_b: Array,
    circle: Array,
    sign: Array,
) -> tuple[Array, Array]:
    """The NumPy reference of the compiled ``self_features`` (its arguments but the
    outputs): k self-collision feature pairs of kinds (k, 2) (`feature_distance`), each
    side's feature point and direction as world offsets (k, 3) [m] from the origin of its
    frame (rows_a, rows_b into the frame jets position … input_ang of degree `degree`),
    the circles' radii (k, 2) [m] and the line–line signs (k,). Returns d, …, d⁽ᵛ⁺²⁾
    (k, degree + 3) [m/sᵐ] (the last one its drift) and the rows (k, n)."""
    frames = FrameJets(position, rotation, lin, ang, input_lin, input_ang)
    point, axis = [], []
    for rows, offset, direction in ((rows_a, offset_a, dir_a), (rows_b, offset_b, dir_b)):
        pj = point_jets(frames, rows, offset)
        point.append(Jet(pj.derivs, pj.input_map))
        origin = frame_points(frames, rows)
        dj = point_jets(frames, rows, direction)
        axis.append(Jet(dj.derivs - origin.derivs, dj.input_map - origin.input_map))
    d = np.empty((k, degree + 3))
    u = np.empty((k, n))
    for ka, kb in {tuple(x) for x in kind.tolist()}:
        idx = np.nonzero((kind[:, 0] == ka) & (kind[:, 1] == kb))[0]
        dist = feature_distance(
            ka,
            kb,
            point[0].take(idx),
            axis[0].take(idx),
            point[1].take(idx),
            axis[1].take(idx),
            circle[idx, 0],
            circle[idx, 1],
            sign[idx],
        )
        d[idx], u[idx] = dist.d, dist.u
    return d, u
