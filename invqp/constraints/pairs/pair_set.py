"""Distances between robot bodies and obstacles, with their time derivatives (batched).

Robot spheres (the point path). For the sphere centre p(q) and the closest obstacle
feature, e = p − ref and ê = P e (`features.py`); the centre distance is d = ‖ê‖ (point,
line) or nᵀe (plane) and, with n = ê/d and κ = 0 for planes, 1 otherwise (docs/paper.md):

    ḋ = nᵀê̇,   d̈ = nᵀë̂ + κ(ê̇ᵀê̇ − ḋ²)/d,   d⃛ = nᵀê⃛ + 3κ(ê̇ᵀë̂ − ḋ d̈)/d.

Other robot bodies (the feature path). Coal's closest points name one feature on each
shape (`shape_features.py`: a capsule's core line or end point, a box face, edge or vertex,
a cylinder's side, cap or rim, a mesh face, edge or vertex); the robot feature turns and
moves with its link (ω, ω̇, ω̈ from the frame jets), the obstacle feature translates, and
`feature_distance.py` differentiates their distance exactly: the closest points slide.

The top derivative d⁽ᵛ⁺²⁾ is affine in the input: d⁽ᵛ⁺²⁾ = (row) u + drift.

Feature switches (docs/geometry.md). Where the nearest feature changes (a box's face →
edge → vertex, a capsule's core → end), d is C¹ but d̈ jumps by the change of the
curvature term (≥ 0 for a point against a convex obstacle), and the augmented invariance
function, which uses ḧ, jumps with it. For robot spheres against obstacles that have such
switches (capsule, box, cylinder, mesh), and balls against other robot bodies (in the
body's frame), the augmented supervisor (v ≥ 1) is given, with `switch_safe` (default),
the curvature-free second derivative d̈′ = nᵀë ≤ d̈, continuous across
switches, and its exact time derivative d⃛′ = nᵀe⃛ + ṅᵀë as the top one: h̄ = h, ḣ and
ḧ′ = −d̈′ ≥ ḧ. Since ∂Φ/∂ḣ ≥ 0, Φ(h, ḣ, ḧ′) ≥ Φ(h, ḣ, ḧ) decreases along the real motion
whenever the QP makes it decrease along the model, so invariance holds with no jump. The
plain supervisor (v = 0) uses the exact d̈ (its invariance function does not contain it).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import NamedTuple

import coal
import numpy as np
from numpy.typing import NDArray

from invqp import kernels
from invqp.constraints import jets
from invqp.constraints.constraint import Constraint, ConstraintTerms, CycleContext
from invqp.constraints.feature_distance import (
    EXACT_PAIRS,
    body_frame_curvature_free,
    feature_distance,
    line_line_sign,
    normal_to_point,
    point_circle,
    reduce_pair,
)
from invqp.constraints.features import Features, closest_features
from invqp.constraints.jets import Jet
from invqp.constraints.shape_features import (
    CIRCLE,
    LINE,
    POINT,
    TOLERANCE,
    LocalFeature,
    classify,
    core_point,
    mesh_planes,
)
from invqp.constraints.switch_band import keep_weight
from invqp.exceptions import InvalidInput, UnknownName
from invqp.geometry.shapes import (
    Box,
    Capsule,
    ConvexMesh,
    Cylinder,
    Mesh,
    Obstacle,
    RobotBody,
    Sphere,
)
from invqp.robot.kinematics import PointJets, frame_points, point_jets
from invqp.robot.model import RobotModel

Array = NDArray[np.float64]

#: [m] a ball centre this close to a capsule's core has no direction to it: Coal decides
CORE_CONTACT = 1e-9
#: obstacle shapes whose nearest feature to a point can change (feature switches)
SWITCHING = (Capsule, Box, Cylinder, ConvexMesh, Mesh)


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


class PairConstraint(Constraint):
    """Base of constraints on (robot body, obstacle) pairs: binds a PairSet; subclasses
    implement `terms` from `self.pairs.jets(ctx)`."""

    def __init__(
        self,
        bodies: Sequence[RobotBody],
        obstacles: Sequence[str] | None,
        name: str,
        gamma: float | None,
        priority: int,
        switch_safe: bool = True,
        switch_band: float = 0.03,
    ) -> None:
        super().__init__(name, gamma, priority)
        if not np.isfinite(switch_band) or switch_band < 0:
            raise InvalidInput(f"{name}.switch_band", switch_band, "a width >= 0 [m]")
        self.pairs = PairSet(bodies, obstacles, switch_safe, switch_band)

    def bind(self, robot: RobotModel, obstacles: Mapping[str, Obstacle]) -> None:
        self.pairs.bind(robot, obstacles)
        self.frames = self.pairs.frames
        self.row_names = [f"{self.name}:{p}" for p in self.pairs.names]


class PairSet:
    """All pairs (robot body, obstacle) of a distance-type constraint.

    Args:
        bodies: robot bodies.
        obstacle_names: obstacles paired with every body; None → all obstacles.
        switch_safe: give the augmented supervisor the switch-safe d̈′ where features
            switch (module docstring).
        band: width [m] of the band along region boundaries where the curvature term
            is faded out (`switch_band.py`).
    """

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
        self.body_radius = np.array(
            [b.shape.radius if isinstance(b.shape, Sphere | Capsule) else 0.0 for b in self.bodies]
        )
        self.pair_radius_body = self.body_radius[self.pair_body]
        self.pair_sphere = np.array([isinstance(b.shape, Sphere) for b in self.bodies])[
            self.pair_body
        ]
        self.all_spheres = bool(self.pair_sphere.all())
        sphere_obstacle = np.array([isinstance(o.shape, Sphere) for o in self.obstacles])
        self.obstacle_radius = np.array(
            [o.shape.radius if isinstance(o.shape, Sphere) else 0.0 for o in self.obstacles]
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
        switching = np.array([isinstance(o.shape, SWITCHING) for o in self.obstacles])
        self._switching = switching[sphere_obs] if len(sphere_obs) else np.zeros(0, bool)
        self._sphere_obstacle_pair = sphere_obstacle[self.pair_obstacle]
        self._body_planes = [mesh_planes(b.shape) for b in self.bodies]
        self._body_is_mesh = [isinstance(b.shape, Mesh) for b in self.bodies]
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
        self._obstacle_planes = [mesh_planes(o.shape) for o in self.obstacles]
        # the compiled sphere kernel's constant tables
        self._sphere_local = np.ascontiguousarray(self.pair_local[self.sphere_pairs])
        self._sphere_obstacle = np.ascontiguousarray(
            self.pair_obstacle[self.sphere_pairs], dtype=np.int64
        )
        self._clearance_margin: float | None = None
        #: (k, 2) feature kinds (robot, obstacle) of the feature pairs, last cycle
        self.feature_kinds: NDArray[np.int_] = np.zeros((len(self.feature_pairs), 2), int)
        self._obstacle_key: object = None  # the obstacle_rows mapping of _obstacle_rows
        self._obstacle_rows = np.zeros(0, dtype=int)
        self._clearance_offset = np.zeros(0)
        self._sphere_radius = (
            self.pair_radius_body[self.sphere_pairs] + self.obstacle_radius[self._sphere_obstacle]
        )

    def _obstacle_jets(self, ctx: CycleContext) -> Array:
        """Obstacle translations and derivatives (O, v + 3, 3): rows of the cycle's
        obstacle table when there is one (one indexing), else from the states."""
        v = ctx.degree
        if ctx.obstacle_jets is not None and ctx.obstacle_rows is not None and v <= 1:
            if self._obstacle_key is not ctx.obstacle_rows:
                self._obstacle_rows = np.array(
                    [ctx.obstacle_rows[o.name] for o in self.obstacles], dtype=int
                )
                self._obstacle_key = ctx.obstacle_rows
            return ctx.obstacle_jets[self._obstacle_rows, : v + 3]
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

    def jets(self, ctx: CycleContext) -> DistanceJets:
        """Centre distances and derivatives of every pair (docs/paper.md, (5))."""
        rows = self._frame_rows_of(ctx)
        obs = self._obstacle_jets(ctx)
        if self.all_spheres:
            return self._sphere_jets(ctx, rows, obs)
        k, n = len(rows), ctx.robot.n
        derivs = np.empty((k, ctx.degree + 3))
        input_rows = np.empty((k, n))
        radius = np.empty(k)
        for sel, part in (
            (self.sphere_pairs, self._sphere_jets),
            (self.feature_pairs, self._feature_jets),
        ):
            if len(sel):
                out = part(ctx, rows[sel], obs)
                derivs[sel], input_rows[sel], radius[sel] = out
        return DistanceJets(derivs, input_rows, radius)

    def _sphere_jets(self, ctx: CycleContext, rows: Array, obs: Array) -> DistanceJets:
        """Robot spheres: the centre against the obstacle's closest feature (`features.py`).

        Against sphere obstacles only (no feature to find), one compiled kernel
        (`invqp.kernels`) computes every pair; the code below is its NumPy reference."""
        kernel = kernels.compiled_for(
            "sphere_pairs", spheres=True, featured=bool(self._featured), degree=ctx.degree
        )
        if kernel is not None:
            return self._sphere_point_kernel(kernel, ctx, rows, obs)
        return self._sphere_jets_reference(ctx, rows, obs)

    def clearance_terms(self, ctx: CycleContext, margin: float) -> ConstraintTerms | None:
        """h = radius + margin − d of every pair with its derivatives, row and drift in one
        compiled call, when every pair is a robot sphere against a sphere obstacle (else
        None: the caller negates `jets`)."""
        kernel = kernels.compiled_for(
            "sphere_pairs",
            spheres=self.all_spheres,
            featured=bool(self._featured),
            degree=ctx.degree,
        )
        if kernel is None:
            return None
        rows = self._frame_rows_of(ctx)
        if self._clearance_margin != margin:
            self._clearance_offset = self._sphere_radius + margin
            self._clearance_margin = margin
        out = self._sphere_point_kernel(
            kernel, ctx, rows, self._obstacle_jets(ctx), self._clearance_offset
        )
        r = ctx.degree + 2
        return ConstraintTerms(out.derivs[:, :r], out.rows, out.derivs[:, r])

    def _sphere_point_kernel(
        self,
        kernel: kernels.EntryPoint,
        ctx: CycleContext,
        rows: Array,
        obs: Array,
        offset: Array | None = None,
    ) -> DistanceJets:
        """The compiled sphere–point kernel (`_kernel.c`, `sphere_pairs`); with `offset`,
        the clearance offset − d instead of d."""
        sel, frames, n = self.sphere_pairs, ctx.frames, ctx.robot.n
        k, v = len(sel), ctx.degree
        dd, input_rows = np.empty((k, v + 3)), np.empty((k, n))
        kernel(
            n,
            k,
            v,
            *frames,
            np.ascontiguousarray(rows, dtype=np.int64),
            self._sphere_local,
            obs,
            self._sphere_obstacle,
            dd,
            input_rows,
            offset,
        )
        return DistanceJets(dd, input_rows, self._sphere_radius)

    def _sphere_jets_reference(self, ctx: CycleContext, rows: Array, obs: Array) -> DistanceJets:
        """NumPy reference of the sphere path (and the path for featured obstacles)."""
        v = ctx.degree
        sel = self.sphere_pairs
        pair_obstacle = self.pair_obstacle[sel]
        if self.offset_free:
            pj = frame_points(ctx.frames, rows)
        else:
            offsets = (ctx.frames.rotation[rows] @ self.pair_local[sel][:, :, None])[:, :, 0]
            pj = point_jets(ctx.frames, rows, offsets)
        e = pj.derivs - obs[pair_obstacle]
        r_obs = self.obstacle_radius[pair_obstacle]
        planar = None
        circles = []
        for j, idx in self._featured:  # closest features of non-sphere obstacles
            feat = closest_features(
                self.obstacles[j],
                obs[j, 0],
                pj.derivs[idx, 0],
                self._coal_obstacles[j],
                self._obstacle_planes[j],
            )
            e[idx, 0] = pj.derivs[idx, 0] - feat.ref
            e[idx] = e[idx] @ feat.projector  # P symmetric: rows of P e
            r_obs[idx] = feat.radius
            if feat.circle.any():
                circles.append((idx[feat.circle], feat, feat.circle))
            if feat.planar.any():
                if planar is None:
                    planar, plane_n = np.zeros(len(rows), bool), np.zeros((len(rows), 3))
                planar[idx], plane_n[idx] = feat.planar, feat.normal
        e0 = e[:, 0]
        d = np.sqrt((e0 * e0).sum(axis=1))
        normal = e0 / np.maximum(d, 1e-12)[:, None]
        kappa: Array | float = 1.0
        if planar is not None:  # planes: signed distance nᵀe, no curvature terms
            normal[planar] = plane_n[planar]
            d[planar] = (plane_n[planar] * e0[planar]).sum(axis=1)
            kappa = (~planar).astype(float)
        inv_d = kappa / np.where(d > 1e-12, d, 1.0)
        dots = (e @ normal[:, :, None])[:, :, 0]  # nᵀe⁽ᵐ⁾, m = 0 … v + 2
        e1 = e[:, 1]
        dd = np.empty((len(rows), v + 3))
        dd[:, 0] = d
        dd[:, 1] = dots[:, 1]
        dd[:, 2] = dots[:, 2] + ((e1 * e1).sum(axis=1) - dots[:, 1] ** 2) * inv_d
        if v >= 1:
            e1e2 = (e1 * e[:, 2]).sum(axis=1)
            dd[:, 3] = dots[:, 3] + 3.0 * (e1e2 - dd[:, 1] * dd[:, 2]) * inv_d
        input_rows = (normal[:, None, :] @ pj.input_map)[:, 0]
        safe = v >= 1 and self.switch_safe and self._switching.any()
        if safe:  # curvature-free d̈′ = nᵀë (≤ the true d̈) and its derivative
            flat = np.column_stack(
                (dots[:, 2], dots[:, 3] + (e1e2 - dd[:, 1] * dots[:, 2]) * inv_d)
            )
        kinds = np.zeros(len(rows), int)
        for idx, feat, mask in circles:  # cylinder rims: the exact point–circle distance
            rim_flat = self._rim_jets(
                ctx, pj, obs[pair_obstacle[idx]], idx, feat, mask, dd, input_rows
            )
            kinds[idx] = CIRCLE
            if safe:
                flat[idx] = rim_flat
        if safe:
            for j, idx in self._featured:
                sw = idx[self._switching[idx]]
                if not len(sw):
                    continue
                obst = self.obstacles[j]
                rel = (pj.derivs[sw, :2] - obs[j, None, :2]) @ obst.rotation  # Rᵀ(p − c)
                keep, rate = keep_weight(obst.shape, kinds[sw], rel[:, 0], rel[:, 1], self.band)
                self._blend(dd, sw, flat[sw], keep, rate)
        return DistanceJets(dd, input_rows, self.pair_radius_body[sel] + r_obs)

    def _capsule_ball_features(
        self,
        obs: Array,
        body_rot: Array,
        body_centre: Array,
        kind: NDArray[np.int_],
        circle: Array,
        radius: Array,
        normal: Array,
        subset: NDArray[np.int_],
    ) -> NDArray[np.bool_]:
        """Closest features of the capsule-body / ball pairs that are apart, without Coal:
        the ball centre c in the capsule frame lies beside the core (|c_z| < half − tol: the
        core LINE) or beyond an end (that end's POINT), the Voronoi regions `classify` uses
        for Coal's witness points (the witness on the ball lies between c and the core, at
        the same height; when the shapes overlap, the exact distance is still the core's).
        Fills kind, circle, radius and normal for them (and `_end_height`: ±half of each
        end point); returns which pairs it did. Only a ball centre on the core itself
        (within CORE_CONTACT) keeps Coal's witnesses. `subset`: the feature pairs (indices)
        the arrays are of."""
        sel = self.feature_pairs[subset]
        mask = self._capsule_ball[subset]
        self._end_height = np.zeros(len(sel))
        if not mask.any():
            return mask
        po = self.pair_obstacle[sel]
        local = np.einsum("ki,kij->kj", obs[po, 0] - body_centre, body_rot)
        half = self._capsule_half[subset]
        core_z = np.clip(local[:, 2], -half, half)
        gap = local.copy()
        gap[:, 2] -= core_z
        dist = np.sqrt((gap * gap).sum(axis=1))
        mask &= dist > CORE_CONTACT  # the ball centre off the core: a direction to it
        line = np.abs(local[:, 2]) < half - TOLERANCE
        kind[mask, 0] = np.where(line[mask], LINE, POINT)
        kind[mask, 1] = POINT
        circle[mask] = 0.0
        radius[mask] = self._capsule_reach[subset][mask]
        world_gap = np.einsum("kij,kj->ki", body_rot, gap)
        normal[mask] = world_gap[mask] / np.maximum(dist[mask], 1e-300)[:, None]
        self._end_height = np.copysign(half, local[:, 2])
        return mask

    @staticmethod
    def _blend(dd: Array, idx: Array, flat: Array, keep: Array, rate: Array) -> None:
        """d̈′ = flat + κK, K = d̈ − flat ≥ 0, and d⃛′ its derivative, into dd[idx, 2:4]."""
        curvature = dd[idx, 2] - flat[:, 0]
        curvature_rate = dd[idx, 3] - flat[:, 1]  # no input: K̇ has no u-term
        dd[idx, 2] = flat[:, 0] + keep * curvature
        dd[idx, 3] = flat[:, 1] + keep * curvature_rate + rate * curvature

    def _rim_jets(
        self,
        ctx: CycleContext,
        pj: PointJets,
        motion: Array,
        idx: NDArray[np.int_],
        feat: Features,
        mask: NDArray[np.bool_],
        dd: Array,
        input_rows: Array,
    ) -> Array:
        """Overwrite the rows idx (sphere centres nearest a cylinder's rim) with the exact
        point–circle distance jets; returns the curvature-free d̈′, d⃛′ (k, 2) (degree ≥ 1)."""
        n = ctx.robot.n
        x = Jet(pj.derivs[idx], pj.input_map[idx])
        centre = jets.translating(feat.circle_center[mask], motion[:, 1:], n)
        axis = jets.constant(feat.normal[mask], ctx.degree + 2, n)
        d = point_circle(x, centre, axis, feat.circle_radius[mask])
        dd[idx], input_rows[idx] = d.d, d.u
        flat = np.zeros((len(idx), 2))
        if ctx.degree >= 1:
            # the gradient n = q/d, q = c − (R/ρ)·(c − z a): d̈′ = nᵀc̈, d⃛′ = ṅᵀc̈ + nᵀc⃛
            c = jets.sub(x, centre)
            z = jets.dot(axis, c)
            radial = jets.sub(c, jets.mul(z, axis))
            shrink = jets.scale(feat.circle_radius[mask], jets.reciprocal(jets.norm(radial)))
            q = jets.sub(c, jets.mul(shrink, radial))
            nrm = jets.mul(jets.reciprocal(d), q)
            n0, n1 = nrm.d[:, 0], nrm.d[:, 1]
            flat[:, 0] = (n0 * c.d[:, 2]).sum(axis=1)
            flat[:, 1] = (n1 * c.d[:, 2] + n0 * c.d[:, 3]).sum(axis=1)
        return flat

    def _body_frame_bound(
        self,
        ctx: CycleContext,
        rows: Array,
        kind_a: int,
        idx: Array,
        pa: Jet,
        da: Jet,
        pb: Jet,
        circle: Array,
        derivs: Array,
    ) -> None:
        """Curvature-free d̈′, d⃛′ of the rows idx (a ball's centre against the robot body's
        feature kind_a), in the body's frame (module docstring)."""
        frames = ctx.frames
        sel = self.feature_pairs[idx]
        rot = frames.rotation[rows[idx]]
        r_fb = rot @ self.body_rotation[self.pair_body[sel]]
        origin_off = (rot @ self.body_local[self.pair_body[sel]][:, :, None])[:, :, 0]
        pj = point_jets(frames, rows[idx], origin_off)
        origin = Jet(pj.derivs, pj.input_map)
        base = frame_points(frames, rows[idx])
        axes = []
        for i in range(3):
            aj = point_jets(frames, rows[idx], r_fb[:, :, i])
            axes.append(Jet(aj.derivs - base.derivs, aj.input_map - base.input_map))
        b = pb.take(idx)
        normal = normal_to_point(kind_a, pa.take(idx), da.take(idx), circle[idx, 0], b)
        flat, y = body_frame_curvature_free(normal, b, origin, axes)
        for bi in np.unique(self.pair_body[sel]):
            m = self.pair_body[sel] == bi
            keep, rate = keep_weight(
                self.bodies[bi].shape, np.full(int(m.sum()), kind_a), y[m, 0], y[m, 1], self.band
            )
            self._blend(derivs, idx[m], flat[m], keep, rate)

    def _feature_jets(self, ctx: CycleContext, rows: Array, obs: Array) -> DistanceJets:
        """Other robot bodies: the pair of features holding Coal's closest points, both
        moving (`feature_distance.py`): exact d, ḋ, d̈, d⃛ and input row. Capsule bodies
        against balls, all apart, take one compiled call (`capsule_balls`)."""
        kernel = kernels.compiled_for(
            "capsule_balls",
            capsule_balls=bool(self._capsule_ball.all()),
            degree=ctx.degree,
            switch_safe=self.switch_safe,
        )
        if kernel is not None:
            return self._capsule_ball_kernel(kernel, ctx, rows, obs)
        return self._feature_jets_reference(ctx, rows, obs)

    def _capsule_ball_kernel(
        self, kernel: kernels.EntryPoint, ctx: CycleContext, rows: Array, obs: Array
    ) -> DistanceJets:
        """Capsule bodies against ball centres in one compiled call; a pair whose ball
        centre is on the core (within CORE_CONTACT) is redone by the reference (Coal)."""
        sel, n, v = self.feature_pairs, ctx.robot.n, ctx.degree
        k = len(sel)
        dd, input_rows, kind = np.empty((k, v + 3)), np.empty((k, n)), np.empty(k, np.int64)
        kernel(
            n,
            k,
            v,
            *ctx.frames,
            np.ascontiguousarray(rows, dtype=np.int64),
            self._capsule_centre,
            self._capsule_axis,
            self._capsule_half,
            self._capsule_reach,
            obs,
            self._capsule_obstacle,
            dd,
            input_rows,
            kind,
        )
        kinds = np.column_stack((np.where(kind == 1, LINE, POINT), np.full(k, POINT)))
        touching = np.nonzero(kind < 0)[0]
        if len(touching):  # centres on the core: Coal's witness points decide
            ref = self._feature_jets_reference(ctx, rows[touching], obs, touching)
            dd[touching], input_rows[touching] = ref.derivs, ref.rows
            kinds[touching] = self.feature_kinds  # the reference's, of these pairs
        self.feature_kinds = kinds
        return DistanceJets(dd, input_rows, self._capsule_reach)

    def _feature_jets_reference(
        self,
        ctx: CycleContext,
        rows: Array,
        obs: Array,
        subset: NDArray[np.int_] | None = None,
    ) -> DistanceJets:
        """The NumPy and Coal path of `_feature_jets` (every shape); `subset`: indices into
        the feature pairs to compute (rows: theirs), all by default (with switch_safe, all
        must be given)."""
        frames, n = ctx.frames, ctx.robot.n
        sub: NDArray[np.int_] = np.arange(len(self.feature_pairs)) if subset is None else subset
        sel = self.feature_pairs[sub]
        k = len(sel)
        kind = np.empty((k, 2), int)
        circle = np.zeros((k, 2))
        radius = np.empty(k)
        normal = np.empty((k, 3))
        req = coal.DistanceRequest()
        # body poses of every pair and obstacle transforms, batched before the Coal loop
        rot = frames.rotation[rows]
        body_rot = rot @ self.body_rotation[self.pair_body[sel]]
        body_centre = frames.position[rows] + (rot @ self.pair_local[sel][:, :, None])[:, :, 0]
        obstacle_tf = [
            coal.Transform3s(o.rotation, obs[j, 0]) for j, o in enumerate(self.obstacles)
        ]
        pb_idx, po_idx = self.pair_body[sel], self.pair_obstacle[sel]
        witness = np.zeros((k, 2, 3))
        apart = np.empty(k, bool)
        triangles = np.empty((k, 2), int)
        analytic = self._capsule_ball_features(
            obs, body_rot, body_centre, kind, circle, radius, normal, sub
        )
        local_a, local_b = np.zeros((k, 3)), np.zeros((k, 3))
        ldir_a, ldir_b = np.zeros((k, 3)), np.zeros((k, 3))
        if analytic.any():
            line = kind[:, 0] == LINE
            ldir_a[analytic & line, 2] = 1.0
            ends = analytic & ~line
            local_a[ends, 2] = self._end_height[ends]
        coal_pairs = np.nonzero(~analytic)[0]
        for i in coal_pairs:  # Coal only: the closest points of every other pair
            bi, oi = pb_idx[i], po_idx[i]
            res = coal.DistanceResult()  # fresh: Coal prunes with a reused result's distance
            coal.distance(
                self._coal_bodies[bi],
                coal.Transform3s(body_rot[i], body_centre[i]),
                self._coal_obstacles[oi],
                obstacle_tf[oi],
                req,
                res,
            )
            witness[i, 0], witness[i, 1] = res.getNearestPoint1(), res.getNearestPoint2()
            normal[i] = res.normal
            apart[i] = res.min_distance > 0.0  # then each point's Voronoi region names the other's
            # Coal reports one BVH's triangle in b1, wherever it sits
            triangles[i] = res.b1, res.b2 if self._body_is_mesh[bi] else res.b1
        # both witnesses in the body's and in the obstacle's frame (k, 2, 3)
        obst_rot = self._obstacle_rotation[po_idx]
        in_body = np.einsum("kwi,kij->kwj", witness - body_centre[:, None], body_rot)
        in_obst = np.einsum("kwi,kij->kwj", witness - obs[po_idx, 0][:, None], obst_rot)
        for i in coal_pairs:  # the feature of each side
            bi, oi = pb_idx[i], po_idx[i]
            x_a, x_b = in_body[i, 0], in_obst[i, 1]
            fa = classify(
                self.bodies[bi].shape,
                x_a,
                self._body_planes[bi],
                in_body[i, 1] if apart[i] else None,
                triangle=triangles[i, 0],
            )
            fb = classify(
                self.obstacles[oi].shape,
                x_b,
                self._obstacle_planes[oi],
                in_obst[i, 0] if apart[i] else None,
                triangle=triangles[i, 1],
            )
            if fa.kind == LINE or (fa.kind, fb.kind) not in EXACT_PAIRS:
                red_a, red_b = reduce_pair(
                    fa.kind, fb.kind, body_rot[i] @ fa.direction, obst_rot[i] @ fb.direction
                )
                if red_a:
                    fa = LocalFeature(POINT, core_point(fa, x_a), fa.direction, fa.radius)
                if red_b:
                    fb = LocalFeature(POINT, core_point(fb, x_b), fb.direction, fb.radius)
            kind[i] = fa.kind, fb.kind
            local_a[i], local_b[i] = fa.point, fb.point
            if fa.kind != POINT:
                ldir_a[i] = fa.direction
            if fb.kind != POINT:
                ldir_b[i] = fb.direction
            circle[i] = fa.circle_radius, fb.circle_radius
            radius[i] = fa.radius + fb.radius
        # features in the world: robot offsets from the anchor frame, obstacle points
        in_anchor = self.pair_local[sel] + np.einsum(
            "kij,kj->ki", self.body_rotation[pb_idx], local_a
        )
        offset_a = np.einsum("kij,kj->ki", rot, in_anchor)
        dir_a = np.einsum("kij,kj->ki", body_rot, ldir_a)
        point_b = obs[po_idx, 0] + np.einsum("kij,kj->ki", obst_rot, local_b)
        dir_b = np.einsum("kij,kj->ki", obst_rot, ldir_b)
        # the feature's point and (as a point at the direction's tip minus the origin) its
        # direction, in one pass
        both = point_jets(frames, np.concatenate((rows, rows)), np.vstack((offset_a, dir_a)))
        origin = frame_points(frames, rows)
        pa = Jet(both.derivs[:k], both.input_map[:k])
        da = Jet(both.derivs[k:] - origin.derivs, both.input_map[k:] - origin.input_map)
        pb = jets.translating(point_b, obs[self.pair_obstacle[sel], 1:], n)
        db = jets.constant(dir_b, ctx.degree + 2, n)
        sign = line_line_sign(dir_a, dir_b, normal)
        derivs = np.empty((k, ctx.degree + 3))
        input_rows = np.empty((k, n))
        for ka, kb in {tuple(x) for x in kind.tolist()}:
            idx = np.nonzero((kind[:, 0] == ka) & (kind[:, 1] == kb))[0]
            d = feature_distance(
                ka,
                kb,
                pa.take(idx),
                da.take(idx),
                pb.take(idx),
                db.take(idx),
                circle[idx, 0],
                circle[idx, 1],
                sign[idx],
            )
            derivs[idx], input_rows[idx] = d.d, d.u
            if kb == POINT and ctx.degree >= 1 and self.switch_safe:
                ball = idx[self._sphere_obstacle_pair[sel[idx]]]
                if len(ball):  # a ball against a body with feature switches: body frame
                    self._body_frame_bound(ctx, rows, ka, ball, pa, da, pb, circle, derivs)
        self.feature_kinds = kind  # of the last cycle (diagnostics)
        return DistanceJets(derivs, input_rows, radius)
