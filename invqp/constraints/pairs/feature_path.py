"""Other robot bodies: the pair of features holding Coal's closest points, both moving
(the feature path of `PairSet`): exact d, ḋ, d̈, d⃛ and input row (`feature_distance.py`);
capsule bodies against balls without Coal, in one compiled call when all are apart."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from invqp import kernels
from invqp.constraints.base import CycleContext
from invqp.constraints.pairs import jets
from invqp.constraints.pairs.feature_distance import (
    ALIGNED,
    PARALLEL,
    body_frame_curvature_free,
    feature_distance,
    line_line_sign,
    normal_to_point,
)
from invqp.constraints.pairs.jets import Jet
from invqp.constraints.pairs.pair_features import fill_rows
from invqp.constraints.pairs.switch_band import keep_weight
from invqp.constraints.pairs.tables import CORE_CONTACT, DistanceJets, PairTables, WorldFeatures
from invqp.geometry.features import LINE, POINT, TOLERANCE
from invqp.robot.kinematics import frame_points, point_jets

Array = NDArray[np.float64]
_NONE = np.zeros(0, dtype=np.intp)  # no pair left to the reference (meshes, touching shapes)


class FeaturePath(PairTables):
    """The distance jets of the pairs whose robot body is not a sphere."""

    def _feature_jets(self, ctx: CycleContext, rows: Array, obs: Array) -> DistanceJets:
        """Other robot bodies: the pair of features holding Coal's closest points, both
        moving (`feature_distance.py`): exact d, ḋ, d̈, d⃛ and input row. Capsule bodies
        against balls, all apart, take one compiled call (`capsule_balls`)."""
        kernel = self._all_capsule_balls and kernels.compiled_for(
            "capsule_balls", capsule_balls=True, degree=ctx.degree, switch_safe=self.switch_safe
        )
        if kernel:
            return self._capsule_ball_kernel(kernel, ctx, rows, obs)
        kernel = kernels.compiled_for(
            "feature_pairs", known_bodies=self._known_bodies, degree=ctx.degree, n=ctx.robot.n
        )
        if kernel is None:
            return self._feature_jets_reference(ctx, rows, obs)
        features = self._closest_features(ctx, rows, obs)
        return self._feature_distance_kernel(kernel, ctx, rows, obs, features)

    def _feature_distance_kernel(
        self,
        kernel: kernels.EntryPoint,
        ctx: CycleContext,
        rows: Array,
        obs: Array,
        features: WorldFeatures,
    ) -> DistanceJets:
        """The distance jets of Coal's features in one compiled call (`_kernel.c`,
        `feature_pairs`), the body-frame bound of balls included."""
        sel, k, v, n = features.sel, len(features.sel), ctx.degree, ctx.robot.n
        full = k == len(self.feature_pairs)  # every feature pair: the constant tables
        tables = self._distance_tables if full else self._distance_tables_of(sel)
        body, ball_pair, size, local, obstacle = tables
        bound = np.empty(k, dtype=np.int64)
        bound.fill(-1)
        if v >= 1 and self.switch_safe:
            ball = (features.kind[:, 1] == POINT) & ball_pair
            bound[ball] = self._body_bound[body[ball]]
        dd, input_rows = np.empty((k, v + 3)), np.empty((k, n))
        kernel(
            n,
            k,
            v,
            *ctx.frames,
            np.ascontiguousarray(rows, dtype=np.int64),
            np.ascontiguousarray(features.kind, dtype=np.int64),
            *(np.ascontiguousarray(a) for a in features[4:8]),
            np.ascontiguousarray(obs[obstacle, 1:]),
            np.ascontiguousarray(features.circle),
            features.sign,
            bound,
            size,
            local,  # the body's centre in its frame's axes (the kernel turns it)
            np.ascontiguousarray(features.body_rotation),
            self.band,
            dd,
            input_rows,
        )
        self.feature_kinds = features.kind  # of the last cycle (diagnostics)
        return DistanceJets(dd, input_rows, features.radius)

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
        features = self._closest_features(ctx, rows, obs, subset)
        return self._feature_distances_reference(ctx, rows, obs, features)

    def _closest_features(
        self,
        ctx: CycleContext,
        rows: Array,
        obs: Array,
        subset: NDArray[np.int_] | None = None,
    ) -> WorldFeatures:
        """The features holding the closest points of the feature pairs `subset` (all by
        default; rows: theirs), in the world (`WorldFeatures`): every pair of convex shapes
        that are apart in one compiled call (`feature_features`: GJK, each side's feature),
        the others (triangle meshes, touching shapes) by the reference in the same call."""
        c = self._classifier
        kernel = kernels.compiled_for("feature_features", convex=self._convex_features)
        if kernel is None:
            return self._closest_features_reference(ctx, rows, obs, subset)
        sub: NDArray[np.int_] = self._every_feature if subset is None else subset
        k = len(sub)
        kind, circle, radius = np.empty((k, 2), np.int64), np.empty((k, 2)), np.empty(k)
        offset_a, dir_a, point_b, dir_b = np.empty((4, k, 3))  # four C-contiguous (k, 3)
        sign, body_rot, found = np.empty(k), np.empty((k, 3, 3)), np.empty(k, bool)
        tables = self._feature_tables if subset is None else [t[sub] for t in self._feature_tables]
        kernel(
            k,
            ctx.frames.position,
            ctx.frames.rotation,
            np.ascontiguousarray(rows, dtype=np.int64),
            c.code,
            c.size,
            c.mesh,
            *tables,
            self._obstacle_orient,
            np.ascontiguousarray(obs[:, 0]),
            *c.hull_tables,
            TOLERANCE,
            PARALLEL,
            ALIGNED,
            kind,
            circle,
            radius,
            offset_a,
            dir_a,
            point_b,
            dir_b,
            sign,
            body_rot,
            found,
        )
        out = WorldFeatures(
            self.feature_pairs if subset is None else self.feature_pairs[sub], kind, circle,
            radius, offset_a, dir_a, point_b, dir_b,
            sign, body_rot,
        )  # fmt: skip
        every = subset is None and self._all_closed and np.count_nonzero(found) == k
        left = _NONE if every else np.nonzero(~(found & self._feature_closed[sub]))[0]
        fill_rows(  # every field but the pairs' indices, which are the same
            out[1:],
            left,
            lambda: self._closest_features_reference(ctx, rows[left], obs, sub[left])[1:],
        )
        return out

    def _closest_features_reference(
        self,
        ctx: CycleContext,
        rows: Array,
        obs: Array,
        subset: NDArray[np.int_] | None = None,
    ) -> WorldFeatures:
        """`_closest_features` pair by pair: the closest points (`closest_points.py`: GJK,
        or Coal), each side's feature (`pair_features.py`), then in the world (the NumPy
        reference of the `feature_features` kernel)."""
        frames = ctx.frames
        sub: NDArray[np.int_] = np.arange(len(self.feature_pairs)) if subset is None else subset
        sel = self.feature_pairs[sub]
        k = len(sel)
        kind = np.empty((k, 2), int)
        circle = np.zeros((k, 2))
        radius = np.empty(k)
        normal = np.empty((k, 3))
        # body poses of every pair
        rot = frames.rotation[rows]
        body_rot = rot @ self.body_rotation[self.pair_body[sel]]
        body_centre = frames.position[rows] + (rot @ self.pair_local[sel][:, :, None])[:, :, 0]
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
        if len(coal_pairs):  # the closest points of every other pair (`closest_points.py`)
            po = po_idx[coal_pairs]
            w = self._closest_points.find(
                pb_idx[coal_pairs],
                po,
                body_rot[coal_pairs],
                body_centre[coal_pairs],
                self._obstacle_rotation[po],
                obs[po, 0],
            )
            witness[coal_pairs], normal[coal_pairs] = w.points, w.normal
            apart[coal_pairs], triangles[coal_pairs] = w.apart, w.triangles
        # both witnesses in the body's and in the obstacle's frame (k, 2, 3)
        obst_rot = self._obstacle_rotation[po_idx]
        in_body = np.einsum("kwi,kij->kwj", witness - body_centre[:, None], body_rot)
        in_obst = np.einsum("kwi,kij->kwj", witness - obs[po_idx, 0][:, None], obst_rot)
        if len(coal_pairs):  # the feature of each side (`pair_features.py`)
            f = self._classifier.classify(
                pb_idx[coal_pairs],
                po_idx[coal_pairs],
                in_body[coal_pairs],
                in_obst[coal_pairs],
                apart[coal_pairs],
                triangles[coal_pairs],
                body_rot[coal_pairs],
                obst_rot[coal_pairs],
            )
            kind[coal_pairs], local_a[coal_pairs], local_b[coal_pairs] = f[:3]
            ldir_a[coal_pairs], ldir_b[coal_pairs] = f.dir_a, f.dir_b
            circle[coal_pairs], radius[coal_pairs] = f.circle, f.radius
        # features in the world: robot offsets from the anchor frame, obstacle points
        in_anchor = self.pair_local[sel] + np.einsum(
            "kij,kj->ki", self.body_rotation[pb_idx], local_a
        )
        offset_a = np.einsum("kij,kj->ki", rot, in_anchor)
        dir_a = np.einsum("kij,kj->ki", body_rot, ldir_a)
        point_b = obs[po_idx, 0] + np.einsum("kij,kj->ki", obst_rot, local_b)
        dir_b = np.einsum("kij,kj->ki", obst_rot, ldir_b)
        sign = line_line_sign(dir_a, dir_b, normal)
        return WorldFeatures(
            sel, kind, circle, radius, offset_a, dir_a, point_b, dir_b, sign, body_rot
        )

    def _feature_distances_reference(
        self, ctx: CycleContext, rows: Array, obs: Array, features: WorldFeatures
    ) -> DistanceJets:
        """The distance jets of the features (`feature_distance.py`, on the jets of
        `jets.py`), and with switch_safe at degree ≥ 1 the body-frame bound of balls: the
        NumPy reference of the `feature_pairs` kernel."""
        frames, n = ctx.frames, ctx.robot.n
        sel, kind, circle, radius = features.sel, features.kind, features.circle, features.radius
        offset_a, dir_a, point_b, dir_b = features[4:8]
        sign, k = features.sign, len(features.sel)
        # the feature's point and (as a point at the direction's tip minus the origin) its
        # direction, in one pass
        both = point_jets(frames, np.concatenate((rows, rows)), np.vstack((offset_a, dir_a)))
        origin = frame_points(frames, rows)
        pa = Jet(both.derivs[:k], both.input_map[:k])
        da = Jet(both.derivs[k:] - origin.derivs, both.input_map[k:] - origin.input_map)
        pb = jets.translating(point_b, obs[self.pair_obstacle[sel], 1:], n)
        db = jets.constant(dir_b, ctx.degree + 2, n)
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
