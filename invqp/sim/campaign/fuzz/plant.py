"""A fuzz draw's plant: ideal, or realistic (mass error, friction, delay, encoder noise) with
the estimation docs/estimation.md recommends for it.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from invqp.sim.campaign.fuzz.world import (
    World,
    rounded,
    significant,
)

PLANTS = ("ideal", "realistic")


# -- plant and estimation ----------------------------------------------------------------


def draw_plant(
    rng: np.random.Generator, world: World, realistic: bool, seed: int
) -> tuple[dict[str, Any], dict[str, Any]]:
    """([plant], [supervisor]): an ideal plant with default settings, or a realistic one
    with the estimation docs/estimation.md recommends for it."""
    if not realistic:
        return {"seed": seed}, {}
    model = world.model
    effort = np.where(model.effort_limit > 0, model.effort_limit, 1.0)
    friction = 0.005 * effort * rng.uniform(0.5, 2.0, model.n)
    from_positions = bool(rng.random() < 0.8)
    plant: dict[str, Any] = {
        "mass_scale": rounded(rng.uniform(0.85, 1.2), 3),
        "joint_friction": [significant(v, 3) for v in friction],
        "delay_cycles": int(rng.integers(0, 3)),
        "position_noise": significant(rng.uniform(0.0, 5e-5), 2),
        "velocity_from_positions": from_positions,
        "velocity_filter": float(rng.choice([0.0, 0.005])) if from_positions else 0.0,
        "seed": seed,
    }
    m = np.diag(model.inertia(world.q0))
    heavy = m >= 0.1 * m.max()
    supervisor: dict[str, Any] = {
        # q̇ from encoder positions: the extended-state observer; q̇ measured: momentum
        "observer": "extended_state" if from_positions else "momentum",
        "observer_gain": 60.0 if from_positions else 100.0,
        "disturbance_rate": from_positions,
        "compensate_sensing": True,
        # the friction the estimate cannot follow, on the heavy joints only
        "disturbance_margin": [
            significant(0.3 * f, 3) if h else 0.0
            for f, h in zip(plant["joint_friction"], heavy, strict=True)
        ],
    }
    return plant, supervisor


__all__ = [
    "PLANTS",
    "draw_plant",
]
