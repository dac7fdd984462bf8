"""A fuzz draw's robot part: q0 near the arm's home, and 1–4 safety bodies (one on the
controlled frame, the others on links past the first two joints).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from invqp.geometry import (
    Box,
    Capsule,
    Shape,
    Sphere,
    rpy_matrix,
)
from invqp.robot.model import RobotModel
from invqp.sim.campaign.fuzz.robots import ROBOTS, Segment, chain
from invqp.sim.campaign.fuzz.world import (
    Array,
    DrawnBody,
    World,
    rounded,
    rounded_list,
    rpy_of,
    z_along,
)

BODY_SHAPES = ("sphere", "capsule", "box")


# -- robot, q0, bodies -------------------------------------------------------------------


def draw_q0(rng: np.random.Generator, name: str, model: RobotModel) -> Array:
    """q0 near the robot's home: inside the limits by 0.2 rad, the controlled frame away
    from a singularity and above the base."""
    spec = ROBOTS[name]
    home = np.array(spec.home, float)
    lo, hi = model.lower + 0.2, model.upper - 0.2
    reach = sum(s.length for s in chain(model, home, spec.ee_frame))
    q = home
    for _ in range(100):
        q = home + rng.uniform(-spec.spread, spec.spread, model.n)
        q = np.where(hi > lo, np.clip(q, lo, hi), 0.5 * (model.lower + model.upper))
        q = np.array(rounded_list(q))
        J = model.frame_jacobian(q, spec.ee_frame)[:3]
        p = model.frame_placement(q, spec.ee_frame)[0]
        if np.linalg.svd(J, compute_uv=False)[-1] > 0.05 * reach and p[2] > 0.1 * reach:
            return q
    return np.array(rounded_list(np.clip(home, model.lower, model.upper)))


def _body_on(
    rng: np.random.Generator, name: str, seg: Segment, scale: float, shape: str
) -> tuple[dict[str, Any], Shape, Array, Array]:
    """A body on a link segment: (table, shape, offset, rotation in the link frame)."""
    a, b, L = seg.start, seg.end, seg.length
    if seg.length < 0.04 * scale:
        shape = "sphere"
    table: dict[str, Any] = {"name": name, "frame": seg.frame, "shape": shape}
    R = np.eye(3)
    if shape == "sphere":
        r = rounded(np.clip(rng.uniform(0.25, 0.5) * L, 0.03 * scale, 0.12 * scale), 3)
        centre = a + rng.uniform(0.2, 1.0) * (b - a)
        table["radius"] = r
        shp: Shape = Sphere(r)
    else:
        length = rng.uniform(0.4, 0.9) * L
        r = float(np.clip(rng.uniform(0.15, 0.35) * L, 0.025 * scale, 0.1 * scale))
        centre = 0.5 * (a + b)
        rpy = rounded_list(rpy_of(z_along(b - a)))
        R = rpy_matrix(rpy)
        if shape == "capsule":
            table.update(radius=rounded(r, 3), length=rounded(length, 3))
            shp = Capsule(table["radius"], table["length"])
        else:
            size = [rounded(2 * r * rng.uniform(0.8, 1.2), 3) for _ in range(2)]
            size.append(rounded(length + 2 * r, 3))
            table["size"] = size
            shp = Box(tuple(size))  # type: ignore[arg-type]
        table["rpy"] = rpy
    table["offset"] = rounded_list(centre)
    return table, shp, np.array(table["offset"]), R


def draw_bodies(rng: np.random.Generator, world: World) -> None:
    """1–4 bodies: one on the controlled frame, the others on random links (not the first
    two joints' links, where nothing can get out of the way)."""
    n = world.model.n
    scale = world.scale
    # the end effector: at the controlled frame, along its z axis (the tool axis)
    shape = str(rng.choice(BODY_SHAPES, p=[0.5, 0.3, 0.2]))
    ee: dict[str, Any] = {"name": "ee", "frame": world.ee_frame, "shape": shape}
    R = np.eye(3)
    if shape == "sphere":
        ee["radius"] = rounded(rng.uniform(0.04, 0.1) * scale, 3)
        ee["offset"] = [0.0, 0.0, rounded(rng.uniform(0.0, 0.05) * scale)]
        shp: Shape = Sphere(ee["radius"])
    else:
        length, r = rng.uniform(0.05, 0.15) * scale, rng.uniform(0.02, 0.05) * scale
        ee["offset"] = [0.0, 0.0, rounded(0.5 * length + r)]
        if shape == "capsule":
            ee.update(radius=rounded(r, 3), length=rounded(length, 3))
            shp = Capsule(ee["radius"], ee["length"])
        else:
            ee["size"] = [rounded(2 * r, 3), rounded(2 * r, 3), rounded(length + 2 * r, 3)]
            shp = Box(tuple(ee["size"]))  # type: ignore[arg-type]
    world.bodies.append(DrawnBody(ee, n - 1, shp, np.array(ee["offset"]), R))
    links = [s for s in world.segments if s.joint >= 2]
    for i in range(int(rng.integers(0, 4))):
        seg = links[int(rng.integers(len(links)))]
        shape = str(rng.choice(BODY_SHAPES, p=[0.4, 0.4, 0.2]))
        table, shp, offset, R = _body_on(rng, f"b{i + 1}_{seg.frame}", seg, scale, shape)
        world.bodies.append(DrawnBody(table, seg.joint, shp, offset, R))


__all__ = [
    "BODY_SHAPES",
    "draw_bodies",
    "draw_q0",
]
