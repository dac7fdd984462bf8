"""Distances between robot bodies and obstacles, with their time derivatives (batched).

For a robot core point p(q) and the closest obstacle feature, e = p − ref and ê = P e
(`features.py`); the centre distance is d = ‖ê‖ (point, line) or nᵀe (plane) and, with
n = ê/d and κ = 0 for planes, 1 otherwise (docs/paper.md, (5)):

    ḋ = nᵀê̇,   d̈ = nᵀë̂ + κ(ê̇ᵀê̇ − ḋ²)/d,   d⃛ = nᵀê⃛ + 3κ(ê̇ᵀë̂ − ḋ d̈)/d.

The top derivative d⁽ᵛ⁺²⁾ is affine in the input: d⁽ᵛ⁺²⁾ = (nᵀB) u + drift, with B the
point's input map. Robot spheres are exact; for other robot shapes the core point is Coal's
witness point (minus the capsule radius along the normal), held fixed on the link for the
derivatives: exact at capsule end caps and box/mesh vertices, approximate where the closest
point slides along the body.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import NamedTuple

import coal
import numpy as np
from numpy.typing import NDArray

from invqp.constraints.constraint import Constraint, CycleContext
from invqp.constraints.features import closest_features
from invqp.exceptions import InvalidInput, UnknownName
from invqp.geometry import Capsule, Obstacle, RobotBody, Sphere
from invqp.kinematics import frame_points, point_jets
from invqp.model import RobotModel

Array = NDArray[np.float64]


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
    ) -> None:
        super().__init__(name, gamma, priority)
        self.pairs = PairSet(bodies, obstacles)

    def bind(self, robot: RobotModel, obstacles: Mapping[str, Obstacle]) -> None:
        self.pairs.bind(robot, obstacles)
        self.frames = self.pairs.frames
        self.row_names = [f"{self.name}:{p}" for p in self.pairs.names]


class PairSet:
    """All pairs (robot body, obstacle) of a distance-type constraint.

    Args:
        bodies: robot bodies.
        obstacle_names: obstacles paired with every body; None → all obstacles.
    """

    def __init__(self, bodies: Sequence[RobotBody], obstacle_names: Sequence[str] | None) -> None:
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
        self._rows_key: int | None = None

    def _core_offsets(self, ctx: CycleContext, rows: Array) -> Array:
        """Offsets (k, 3) [m], in the world, of each pair's robot core point from its anchor
        frame: the body centre for spheres; from Coal's witness point for other shapes."""
        rot = ctx.frames.rotation[rows]
        offsets = (rot @ self.pair_local[:, :, None])[:, :, 0]
        if self.all_spheres:
            return offsets
        pos = ctx.frames.position[rows] + offsets
        req = coal.DistanceRequest()
        for k in np.nonzero(~self.pair_sphere)[0]:
            bi, oi = self.pair_body[k], self.pair_obstacle[k]
            obst = self.obstacles[oi]
            tf_b = coal.Transform3s(rot[k] @ self.body_rotation[bi], pos[k])
            tf_o = coal.Transform3s(obst.rotation, ctx.obstacles[obst.name].position)
            res = coal.DistanceResult()  # fresh: Coal prunes with a reused result's distance
            coal.distance(self._coal_bodies[bi], tf_b, self._coal_obstacles[oi], tf_o, req, res)
            # Coal's normal points from the body to the obstacle; step back to the core
            core = res.getNearestPoint1() - self.body_radius[bi] * np.asarray(res.normal)
            offsets[k] = core - ctx.frames.position[rows[k]]
        return offsets

    def jets(self, ctx: CycleContext) -> DistanceJets:
        """Centre distances and derivatives of every pair (docs/paper.md, (5))."""
        v = ctx.degree
        if self._rows_key != id(ctx.frame_rows) or self._rows is None:
            self._rows = np.array([ctx.frame_rows[f] for f in self.pair_frame], dtype=int)
            self._rows_key = id(ctx.frame_rows)
        rows = self._rows
        if self.all_spheres and self.offset_free:
            pj = frame_points(ctx.frames, rows)
        else:
            pj = point_jets(ctx.frames, rows, self._core_offsets(ctx, rows))
        # obstacle translation and derivatives (O, v + 3, 3)
        obs = np.zeros((len(self.obstacles), v + 3, 3))
        for j, o in enumerate(self.obstacles):
            st = ctx.obstacles[o.name]
            obs[j, 0], obs[j, 1], obs[j, 2] = st.position, st.velocity, st.acceleration
            if v >= 1:
                obs[j, 3] = st.jerk
        e = pj.derivs - obs[self.pair_obstacle]
        r_obs = self.obstacle_radius[self.pair_obstacle]
        planar = None
        for j, idx in self._featured:  # closest features of non-sphere obstacles
            feat = closest_features(
                self.obstacles[j], obs[j, 0], pj.derivs[idx, 0], self._coal_obstacles[j]
            )
            e[idx, 0] = pj.derivs[idx, 0] - feat.ref
            e[idx] = e[idx] @ feat.projector  # P symmetric: rows of P e
            r_obs[idx] = feat.radius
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
        return DistanceJets(dd, input_rows, self.pair_radius_body + r_obs)
