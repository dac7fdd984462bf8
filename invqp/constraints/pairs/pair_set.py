"""Distances between robot bodies and obstacles, with their time derivatives (batched).

Robot spheres (the point path). For the sphere centre p(q) and the closest obstacle
feature, e = p − ref and ê = P e (`invqp.geometry.features`); the centre distance is d = ‖ê‖ (point,
line) or nᵀe (plane) and, with n = ê/d and κ = 0 for planes, 1 otherwise (docs/paper.md):

    ḋ = nᵀê̇,   d̈ = nᵀë̂ + κ(ê̇ᵀê̇ − ḋ²)/d,   d⃛ = nᵀê⃛ + 3κ(ê̇ᵀë̂ − ḋ d̈)/d.

Other robot bodies (the feature path). Coal's closest points name one feature on each
shape (`Shape.classify`: a capsule's core line or end point, a box face, edge or vertex,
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

import numpy as np
from numpy.typing import NDArray

from invqp import kernels
from invqp.constraints.base import Constraint, CycleContext
from invqp.constraints.pairs.feature_path import FeaturePath
from invqp.constraints.pairs.sphere_path import SpherePath
from invqp.constraints.pairs.tables import DistanceJets
from invqp.exceptions import InvalidInput
from invqp.geometry import Obstacle, RobotBody
from invqp.robot.model import RobotModel

Array = NDArray[np.float64]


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


class PairSet(SpherePath, FeaturePath):
    """All pairs (robot body, obstacle) of a distance-type constraint.

    Args:
        bodies: robot bodies.
        obstacle_names: obstacles paired with every body; None → all obstacles.
        switch_safe: give the augmented supervisor the switch-safe d̈′ where features
            switch (module docstring).
        band: width [m] of the band along region boundaries where the curvature term
            is faded out (`switch_band.py`).
    """

    def jets(self, ctx: CycleContext) -> DistanceJets:
        """Centre distances and derivatives of every pair (docs/paper.md, (5)); computed
        once per cycle context and kernel selection for every PairSet sharing `memo` (the
        consumers do not write to them)."""
        memo, selection = self.memo, kernels.current()
        if memo[0] is ctx and memo[1] == selection:
            jets: DistanceJets = memo[2]  # type: ignore[assignment]
            return jets
        out = self._jets(ctx)
        memo[:] = [ctx, selection, out]
        return out

    def memo_key(self) -> tuple[object, ...]:
        """What the jets depend on besides the cycle: the same bodies (objects), the same
        obstacles, switch_safe and the band. PairSets of equal keys may share `memo`."""
        return (
            tuple(id(b) for b in self.bodies),
            tuple(o.name for o in self.obstacles),
            self.switch_safe,
            self.band,
        )

    def _jets(self, ctx: CycleContext) -> DistanceJets:
        rows = self._frame_rows_of(ctx)
        obs = self._obstacle_jets(ctx)
        if self.all_spheres:
            return self._sphere_jets(ctx, rows, obs)
        k, n = len(rows), ctx.robot.n
        derivs = np.empty((k, ctx.degree + 3))
        input_rows = np.empty((k, n))
        radius = np.empty(k)
        for pairs, sel, part in (
            (self.sphere_pairs, self._sphere_part, self._sphere_jets),
            (self.feature_pairs, self._feature_part, self._feature_jets),
        ):
            if len(pairs):  # sel: a slice of the pairs when they are one run
                out = part(ctx, rows[sel], obs)
                derivs[sel], input_rows[sel], radius[sel] = out
        return DistanceJets(derivs, input_rows, radius)
