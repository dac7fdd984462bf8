"""Distances between robot bodies and obstacles, with their time derivatives (batched).

For a robot core point p(q) and the closest obstacle feature, e = p − ref and ê = P e
(`features.py`); the centre distance is d = ‖ê‖ (point, line) or nᵀe (plane) and, with
n = ê/d and κ = 0 for planes, 1 otherwise (DESIGN §3):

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

from invqp.constraints.constraint import CycleContext
from invqp.constraints.features import closest_features
from invqp.exceptions import InvalidInput, UnknownName
from invqp.geometry import Capsule, Obstacle, RobotBody, Sphere
from invqp.kinematics import point_jets
from invqp.model import RobotModel

Array = NDArray[np.float64]


class DistanceJets(NamedTuple):
    """Centre distances of k pairs and their derivatives.

    Attributes:
        derivs: (k, v + 3) d, ḋ, …, d⁽ᵛ⁺²⁾ (the last one: its drift, u = 0) [m/sᵏ].
        rows: (k, n) ∂d⁽ᵛ⁺²⁾/∂u.
        radius: (k,) sum of both radii around the cores [m]: surfaces touch at d = radius.
        normal: (k, 3) unit direction from the obstacle feature to the robot point.
    """

    derivs: Array
    rows: Array
    radius: Array
    normal: Array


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
        """Resolve frames and obstacle names; build the index arrays of the pairs."""
        names = list(obstacles) if self.obstacle_names is None else self.obstacle_names
        for name in names:
            if name not in obstacles:
                raise UnknownName("obstacle", name, list(obstacles))
        if not names:
            raise InvalidInput("obstacles", names, "at least one obstacle to keep away from")
        self.obstacles = [obstacles[nm] for nm in names]
        self.frames = sorted({robot.frame_id(b.frame) for b in self.bodies})
        body_frame, body_offset, body_radius, body_rot = [], [], [], []
        for b in self.bodies:
            body_frame.append(robot.frame_id(b.frame))
            body_offset.append(np.asarray(b.offset, float))
            body_rot.append(np.asarray(b.rotation, float))
            radius = b.shape.radius if isinstance(b.shape, Sphere | Capsule) else 0.0
            body_radius.append(radius)
        pair_body, pair_obs = np.meshgrid(
            np.arange(len(self.bodies)), np.arange(len(self.obstacles)), indexing="ij"
        )
        self.pair_body = pair_body.ravel()
        self.pair_obstacle = pair_obs.ravel()
        self.pair_frame = np.array(body_frame)[self.pair_body]
        self.body_offset = np.array(body_offset)
        self.body_rotation = np.array(body_rot)
        self.body_radius = np.array(body_radius)
        self.sphere = np.array([isinstance(b.shape, Sphere) for b in self.bodies])
        self.names = [
            f"{self.bodies[i].name}|{self.obstacles[j].name}"
            for i, j in zip(self.pair_body, self.pair_obstacle, strict=True)
        ]
        self._coal_bodies = [b.shape.to_coal() for b in self.bodies]
        self._coal_obstacles = [o.shape.to_coal() for o in self.obstacles]
        self._by_obstacle = [np.nonzero(self.pair_obstacle == j)[0] for j in range(len(names))]

    def _core_points(self, ctx: CycleContext, rows: Array, rot: Array, pos: Array) -> Array:
        """World core points (k, 3) of every pair's robot body [m]."""
        pts = pos + np.einsum("kij,kj->ki", rot, self.body_offset[self.pair_body])
        if self.sphere.all():
            return pts
        req = coal.DistanceRequest()
        for k in np.nonzero(~self.sphere[self.pair_body])[0]:
            bi, oi = self.pair_body[k], self.pair_obstacle[k]
            obst = self.obstacles[oi]
            tf_b = coal.Transform3s(rot[k] @ self.body_rotation[bi], pts[k])
            tf_o = coal.Transform3s(obst.rotation, ctx.obstacles[obst.name].position)
            res = coal.DistanceResult()
            coal.distance(self._coal_bodies[bi], tf_b, self._coal_obstacles[oi], tf_o, req, res)
            # Coal's normal points from the body to the obstacle; step back to the core
            pts[k] = res.getNearestPoint1() - self.body_radius[bi] * np.asarray(res.normal)
        return pts

    def jets(self, ctx: CycleContext) -> DistanceJets:
        """Centre distances and derivatives of every pair (DESIGN §3)."""
        v = ctx.degree
        rows = np.fromiter((ctx.frame_rows[f] for f in self.pair_frame), int, len(self.pair_frame))
        rot = ctx.frames.rotation[rows]
        pos = ctx.frames.position[rows]
        core = self._core_points(ctx, rows, rot, pos)
        pj = point_jets(ctx.frames, rows, core - pos)
        k = len(rows)
        ref = np.empty((k, 3))
        proj = np.empty((k, 3, 3))
        planar = np.empty(k, bool)
        plane_n = np.empty((k, 3))
        r_obs = np.empty(k)
        obs_derivs = np.empty((k, v + 3, 3))
        for j, idx in enumerate(self._by_obstacle):
            obst = self.obstacles[j]
            state = ctx.obstacles[obst.name]
            feat = closest_features(obst, state.position, core[idx])
            ref[idx], proj[idx], planar[idx] = feat.ref, feat.projector, feat.planar
            plane_n[idx], r_obs[idx] = feat.normal, feat.radius
            obs_derivs[idx] = state.derivatives(v + 2)
        e = pj.derivs - obs_derivs
        e[:, 0] = pj.derivs[:, 0] - ref
        eh = np.einsum("kij,kmj->kmi", proj, e)
        d_free = np.sqrt(np.einsum("ki,ki->k", eh[:, 0], eh[:, 0]))
        free = ~planar
        normal = np.where(free[:, None], eh[:, 0] / np.maximum(d_free, 1e-12)[:, None], plane_n)
        d = np.where(free, d_free, np.einsum("ki,ki->k", plane_n, e[:, 0]))
        kappa = free.astype(float)
        dd = np.empty((k, v + 3))
        dd[:, 0] = d
        dd[:, 1] = np.einsum("ki,ki->k", normal, eh[:, 1])
        safe_d = np.where(free, np.maximum(d, 1e-12), 1.0)
        e1e1 = np.einsum("ki,ki->k", eh[:, 1], eh[:, 1])
        dd[:, 2] = np.einsum("ki,ki->k", normal, eh[:, 2]) + kappa * (e1e1 - dd[:, 1] ** 2) / safe_d
        if v >= 1:
            e1e2 = np.einsum("ki,ki->k", eh[:, 1], eh[:, 2])
            dd[:, 3] = (
                np.einsum("ki,ki->k", normal, eh[:, 3])
                + 3.0 * kappa * (e1e2 - dd[:, 1] * dd[:, 2]) / safe_d
            )
        input_rows = np.einsum("ki,kin->kn", normal, pj.input_map)
        radius = self.body_radius[self.pair_body] + r_obs
        return DistanceJets(dd, input_rows, radius, normal)
