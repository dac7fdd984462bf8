"""A fuzz draw's constraints: distance always, each other kind with probability about 1/2,
sized so that the start is feasible (torque limits above gravity, joint ranges around q0,
approach speeds above the obstacles' speed).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from invqp.sim.campaign.fuzz.world import (
    Array,
    World,
    rounded,
    rounded_list,
    signed_distance,
    significant,
)

KINDS = (
    "distance",
    "self_collision",
    "joint_position",
    "joint_velocity",
    "cartesian_speed",
    "approach_speed",
    "torque",
    "torque_rate",
)


# -- constraints -------------------------------------------------------------------------


def _self_pairs(world: World, margin: float) -> list[list[str]]:
    """Body pairs on links two or more joints apart, clear at q0."""
    pairs = []
    bodies = world.bodies
    for i, a in enumerate(bodies):
        for b in bodies[i + 1 :]:
            if abs(a.joint - b.joint) < 2:
                continue
            Ra, pa = world.body_pose(a)
            Rb, pb = world.body_pose(b)
            if signed_distance(a.shape, Ra, pa, b.shape, Rb, pb) > margin + 0.02 * world.scale:
                pairs.append([a.name, b.name])
    return pairs


def draw_constraints(
    rng: np.random.Generator,
    world: World,
    margin: float,
    q_target: Array | None,
    obstacle_speed: float,
) -> list[dict[str, Any]]:
    """distance always; each other kind with probability ~1/2, sized to a feasible start."""
    model, q0 = world.model, world.q0
    out: list[dict[str, Any]] = [{"type": "distance", "name": "distance", "margin": margin}]
    sc_margin = rounded(rng.uniform(0.0, 0.01))
    pairs = _self_pairs(world, sc_margin)
    if pairs and rng.random() < 0.6:
        out.append(
            {
                "type": "self_collision",
                "name": "self_collision",
                "pairs": pairs,
                "margin": sc_margin,
            }
        )
    if rng.random() < 0.5:
        room_lo, room_hi = rng.uniform(0.3, 1.5, model.n), rng.uniform(0.3, 1.5, model.n)
        lower = np.maximum(model.lower, q0 - room_lo)
        upper = np.minimum(model.upper, q0 + room_hi)
        lower = np.minimum(lower, q0 - 0.1)
        upper = np.maximum(upper, q0 + 0.1)
        out.append(
            {
                "type": "joint_position",
                "name": "joint_position",
                "lower": rounded_list(np.floor(lower * 1e4) / 1e4),
                "upper": rounded_list(np.ceil(upper * 1e4) / 1e4),
            }
        )
    if rng.random() < 0.5:
        out.append(
            {
                "type": "joint_velocity",
                "name": "joint_velocity",
                "max_velocity": rounded(rng.uniform(0.5, 1.5), 3),
            }
        )
    if rng.random() < 0.4:
        out.append(
            {
                "type": "cartesian_speed",
                "name": "cartesian_speed",
                "frame": world.ee_frame,
                "max_speed": rounded(rng.uniform(0.25, 1.0), 3),
            }
        )
    if rng.random() < 0.4:
        out.append(
            {
                "type": "approach_speed",
                "name": "approach_speed",
                "max_speed": rounded(obstacle_speed + rng.uniform(0.1, 0.5), 3),
            }
        )
    effort = np.where(model.effort_limit > 0, model.effort_limit, 1.0)
    gravity = np.abs(model.gravity(q0))
    if q_target is not None:
        gravity = np.maximum(gravity, np.abs(model.gravity(q_target)))
    floor = 2.0 * 1.2 * gravity + 0.05 * effort  # masses up to ×1.2 on a realistic plant
    # never above what the drive delivers (the URDF's effort)
    max_torque = np.minimum(np.maximum(effort * rng.uniform(0.4, 1.0, model.n), floor), effort)
    if rng.random() < 0.5:
        out.append(
            {
                "type": "torque",
                "name": "torque",
                "max_torque": [significant(v, 3) for v in max_torque],
            }
        )
    if rng.random() < 0.4:
        rate = effort * rng.uniform(10.0, 60.0)
        out.append(
            {
                "type": "torque_rate",
                "name": "torque_rate",
                "max_rate": [significant(v, 3) for v in rate],
            }
        )
    return out


__all__ = [
    "KINDS",
    "draw_constraints",
]
