"""Distance between robot bodies and obstacles: h = r_robot + r_obstacle + margin − d ≤ 0."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from invqp.constraints.base import ConstraintTerms, CycleContext
from invqp.constraints.pairs import PairConstraint
from invqp.exceptions import InvalidInput
from invqp.geometry import RobotBody


class DistanceConstraint(PairConstraint):
    """Keep every (body, obstacle) pair at least `margin` [m] apart (relative degree 2).

    Args:
        bodies: robot bodies.
        obstacles: names of the obstacles; None → every obstacle of the supervisor.
        margin: extra clearance between the surfaces [m], ≥ 0.
        name, gamma, priority: see Constraint; γ in [m/sʳ].
        switch_safe: robot spheres against obstacles whose nearest feature can change
            (capsule, box, cylinder, mesh), and balls against robot bodies other than
            spheres, give the augmented supervisor the curvature-free d̈′ = nᵀë ≤ d̈,
            continuous where the feature changes (`pairs.py`, docs/geometry.md): no jump
            of Φ (default). False: the exact d̈, which jumps there (a ball sliding
            from a capsule's cap to its side: Φ −0.011 → +0.007 in one cycle, 10.6 mm).
        switch_band: width [m] of the band along the boundaries of a feature's region
            where the curvature term of d̈ is faded out (switch_safe only); beyond it
            d̈′ = d̈.
    """

    base_degree = 2

    def __init__(
        self,
        bodies: Sequence[RobotBody],
        obstacles: Sequence[str] | None = None,
        margin: float = 0.0,
        name: str = "distance",
        gamma: float | None = None,
        priority: int = 4,
        switch_safe: bool = True,
        switch_band: float = 0.03,
    ) -> None:
        super().__init__(bodies, obstacles, name, gamma, priority, switch_safe, switch_band)
        if not np.isfinite(margin) or margin < 0:
            raise InvalidInput(f"{name}.margin", margin, "must be >= 0")
        self.margin = float(margin)

    def terms(self, ctx: CycleContext) -> ConstraintTerms:
        compiled = self.pairs.clearance_terms(ctx, self.margin)
        if compiled is not None:
            return compiled
        jets = self.pairs.jets(ctx)
        r = ctx.degree + 2
        derivs = -jets.derivs[:, :r]
        derivs[:, 0] += jets.radius + self.margin
        return ConstraintTerms(derivs, -jets.rows, -jets.derivs[:, r])
