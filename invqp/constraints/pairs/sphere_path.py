"""Robot spheres: the centre against the obstacle's closest feature (the point path of
`PairSet`, docs/paper.md): a compiled kernel against sphere obstacles, else the NumPy
reference, with the exact point–circle distance at a cylinder's rim."""

from __future__ import annotations

import coal
import numpy as np
from numpy.typing import NDArray

from invqp import kernels
from invqp.constraints.base import ConstraintTerms, CycleContext
from invqp.constraints.pairs import jets
from invqp.constraints.pairs.feature_distance import point_circle
from invqp.constraints.pairs.jets import Jet
from invqp.constraints.pairs.switch_band import keep_weight
from invqp.constraints.pairs.tables import DistanceJets, PairTables
from invqp.geometry import Obstacle
from invqp.geometry.features import CIRCLE, TOLERANCE, Features, MeshPlanes
from invqp.robot.kinematics import PointJets, frame_points, point_jets

Array = NDArray[np.float64]


def closest_features(
    obstacle: Obstacle,
    center: Array,
    x: Array,
    geometry: coal.CollisionGeometry | None = None,
    planes: MeshPlanes | None = None,
) -> Features:
    """Closest features of `obstacle` (frame at `center`) to the points x (k, 3) [m]
    (`Shape.closest_features`). `geometry`, `planes`: the obstacle's Coal geometry and hull
    planes (meshes only; built here when None)."""
    return obstacle.shape.closest_features(obstacle.rotation, center, x, geometry, planes)


class SpherePath(PairTables):
    """The distance jets of the robot-sphere pairs."""

    def _sphere_jets(self, ctx: CycleContext, rows: Array, obs: Array) -> DistanceJets:
        """Robot spheres: the centre against the obstacle's closest feature (`features.py`).

        Against sphere obstacles only (no feature to find), one compiled kernel
        (`invqp.kernels`) computes every pair; against obstacles whose closest feature has a
        closed form (spheres, half-spaces, boxes, capsules, cylinders) another one, features
        and switch band included (convex meshes: their hull's nearest point too), and the
        pairs of other obstacles (triangle meshes) take the
        reference; `_sphere_jets_reference` is the NumPy reference of both."""
        if not self._featured:  # (the point kernel reads no obstacle feature)
            kernel = kernels.compiled_for(
                "sphere_pairs", spheres=True, featured=False, degree=ctx.degree
            )
            if kernel is not None:
                return self._sphere_point_kernel(kernel, ctx, rows, obs)
        kernel = kernels.compiled_for(
            "sphere_features",
            spheres=True,
            closed_form=self._closed_form,
            degree=ctx.degree,
            n=ctx.robot.n,
        )
        if kernel is None:
            return self._sphere_jets_reference(ctx, rows, obs)
        if not len(self._open_pairs):
            return self._sphere_feature_kernel(kernel, ctx, rows, obs)
        closed, other = self._closed_pairs, self._open_pairs
        k, v, n = len(rows), ctx.degree, ctx.robot.n
        out = DistanceJets(np.empty((k, v + 3)), np.empty((k, n)), np.empty(k))
        for sub, part in (
            (closed, self._sphere_feature_kernel(kernel, ctx, rows[closed], obs)),
            (other, self._sphere_jets_reference(ctx, rows[other], obs, other)),
        ):
            out.derivs[sub], out.rows[sub], out.radius[sub] = part
        return out

    def _sphere_feature_kernel(
        self, kernel: kernels.EntryPoint, ctx: CycleContext, rows: Array, obs: Array
    ) -> DistanceJets:
        """The compiled kernel of robot spheres against the closest features of closed-form
        obstacles (`_kernel.c`, `sphere_features`), for the sphere pairs of such obstacles
        (`_closed_pairs`; rows: theirs): d, its derivatives (the switch-safe blend of boxes
        and capsules at degree 1), the input rows and the radii."""
        frames, n = ctx.frames, ctx.robot.n
        k, v = len(rows), ctx.degree
        dd, input_rows, radius = np.empty((k, v + 3)), np.empty((k, n)), np.empty(k)
        kernel(
            n,
            k,
            v,
            *frames,
            np.ascontiguousarray(rows, dtype=np.int64),
            self._closed_local,
            np.ascontiguousarray(obs),
            self._closed_obstacle,
            self._shape_code,
            self._shape_size,
            self._obstacle_orient,
            self._obstacle_mesh,
            *self._classifier.hull_tables,
            TOLERANCE,
            self.switch_safe,
            self.band,
            dd,
            input_rows,
            radius,
        )
        radius += self._closed_body_radius
        return DistanceJets(dd, input_rows, radius)

    def clearance_terms(self, ctx: CycleContext, margin: float) -> ConstraintTerms | None:
        """h = radius + margin − d of every pair with its derivatives, row and drift in one
        compiled call, when every pair is a robot sphere against a sphere obstacle (else
        None: the caller negates `jets`)."""
        if not self.all_spheres or self._featured:  # (where the kernel cannot apply)
            return None
        kernel = kernels.compiled_for(
            "sphere_pairs", spheres=True, featured=False, degree=ctx.degree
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

    def _sphere_jets_reference(
        self,
        ctx: CycleContext,
        rows: Array,
        obs: Array,
        subset: NDArray[np.int_] | None = None,
    ) -> DistanceJets:
        """NumPy reference of the sphere path (and the path for featured obstacles);
        `subset`: indices into the sphere pairs to compute (rows: theirs), all by default."""
        v = ctx.degree
        featured, switching = self._featured, self._switching
        sel = self.sphere_pairs
        if subset is not None:
            sel = sel[subset]
            sub_obstacle = self._sphere_obstacle[subset]
            featured = [(j, np.nonzero(sub_obstacle == j)[0]) for j, _ in featured]
            featured = [(j, idx) for j, idx in featured if len(idx)]
            switching = switching[subset]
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
        for j, idx in featured:  # closest features of non-sphere obstacles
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
        safe = v >= 1 and self.switch_safe and switching.any()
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
            for j, idx in featured:
                sw = idx[switching[idx]]
                if not len(sw):
                    continue
                obst = self.obstacles[j]
                rel = (pj.derivs[sw, :2] - obs[j, None, :2]) @ obst.rotation  # Rᵀ(p − c)
                keep, rate = keep_weight(obst.shape, kinds[sw], rel[:, 0], rel[:, 1], self.band)
                self._blend(dd, sw, flat[sw], keep, rate)
        return DistanceJets(dd, input_rows, self.pair_radius_body[sel] + r_obs)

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
