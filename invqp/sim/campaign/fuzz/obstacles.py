"""A fuzz draw's obstacles: 1–5 shapes (a half-space at most once, convex meshes as OBJ files)
with static, linear, circular or waypoint motions, aimed at points the nominal reaches, each
clear of the arm at the start (START_CLEARANCE over CLEAR_TIME) and of its first two joints.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from invqp.geometry import (
    Box,
    Capsule,
    Circular,
    ConvexMesh,
    Cylinder,
    Linear,
    Shape,
    Sphere,
    Waypoints,
    rpy_matrix,
)
from invqp.sim.campaign.fuzz.robots import joint_origins
from invqp.sim.campaign.fuzz.world import (
    Array,
    World,
    random_direction,
    rounded,
    rounded_list,
    shape_of,
    signed_distance,
    unit,
)

OBSTACLE_SHAPES = ("sphere", "box", "capsule", "cylinder", "halfspace", "mesh")
MOTIONS = ("static", "linear", "circular", "waypoints")
MAX_OBSTACLE_SPEED = 0.5  # [m/s]
START_CLEARANCE = 0.03  # [m] (× the arm's size) between bodies and obstacles at the start
CLEAR_TIME = 0.5  # [s] the start clearance holds this long for the arm at rest


# -- obstacles ---------------------------------------------------------------------------


def icosahedron() -> tuple[Array, list[tuple[int, int, int]]]:
    t = (1.0 + 5**0.5) / 2
    v = np.array(
        [
            [-1, t, 0],
            [1, t, 0],
            [-1, -t, 0],
            [1, -t, 0],
            [0, -1, t],
            [0, 1, t],
            [0, -1, -t],
            [0, 1, -t],
            [t, 0, -1],
            [t, 0, 1],
            [-t, 0, -1],
            [-t, 0, 1],
        ],
        float,
    )
    faces = [
        (0, 11, 5),
        (0, 5, 1),
        (0, 1, 7),
        (0, 7, 10),
        (0, 10, 11),
        (1, 5, 9),
        (5, 11, 4),
        (11, 10, 2),
        (10, 7, 6),
        (7, 1, 8),
        (3, 9, 4),
        (3, 4, 2),
        (3, 2, 6),
        (3, 6, 8),
        (3, 8, 9),
        (4, 9, 5),
        (2, 4, 11),
        (6, 2, 10),
        (8, 6, 7),
        (9, 8, 1),
    ]
    return v / np.linalg.norm(v[0]), faces


def mesh_obj(vertices: Array, faces: Sequence[tuple[int, int, int]]) -> str:
    """A Wavefront OBJ of a triangle mesh (vertices [m], 1-based faces)."""
    lines = ["# convex mesh drawn by invqp fuzz"]
    lines += [f"v {x!r} {y!r} {z!r}" for x, y, z in (map(float, p) for p in vertices)]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in faces]
    return "\n".join(lines) + "\n"


@dataclass
class DrawnObstacle:
    table: dict[str, Any]
    shape: Shape
    rotation: Array
    bound: float  # radius of a ball around the frame origin holding the shape [m]
    speed: float  # largest speed of its motion [m/s]
    motion_kind: str
    aim: str
    mesh: str | None = None


def _obstacle_shape(
    rng: np.random.Generator, kind: str, scale: float
) -> tuple[dict[str, Any], Shape, float, Array | None]:
    """(shape keys, shape, bounding radius, mesh vertices or None)."""
    u = lambda a, b: rounded(rng.uniform(a, b) * scale, 3)  # noqa: E731
    if kind == "sphere":
        r = u(0.05, 0.2)
        return {"shape": "sphere", "radius": r}, Sphere(r), r, None
    if kind == "box":
        sx, sy, sz = (u(0.05, 0.4) for _ in range(3))
        size = [sx, sy, sz]
        return {"shape": "box", "size": size}, Box((sx, sy, sz)), 0.5 * math.hypot(*size), None
    if kind == "capsule":
        r, length = u(0.03, 0.12), u(0.05, 0.4)
        return (
            {"shape": "capsule", "radius": r, "length": length},
            Capsule(r, length),
            r + length / 2,
            None,
        )
    if kind == "cylinder":
        r, length = u(0.03, 0.15), u(0.05, 0.4)
        bound = math.hypot(r, length / 2)
        return (
            {"shape": "cylinder", "radius": r, "length": length},
            Cylinder(r, length),
            bound,
            None,
        )
    ico, _ = icosahedron()
    axes = np.array([u(0.05, 0.2) for _ in range(3)])
    verts = np.array([rounded_list(p * axes) for p in ico])
    bound = float(np.linalg.norm(verts, axis=1).max())
    return {"shape": "mesh", "file": "", "scale": 1.0}, ConvexMesh(verts), bound, verts


def _motion(
    rng: np.random.Generator, kind: str, P: Array, T: float, duration: float, scale: float
) -> tuple[dict[str, Any], float]:
    """A motion through P at time T [s]: (its table, its largest speed [m/s])."""
    v = float(rng.uniform(0.05, MAX_OBSTACLE_SPEED))
    if kind == "static":
        return {"type": "static", "position": rounded_list(P)}, 0.0
    if kind == "linear":
        d = random_direction(rng)
        return {
            "type": "linear",
            "start": rounded_list(P - d * v * T),
            "velocity": rounded_list(d * v),
        }, v
    if kind == "circular":
        axis = random_direction(rng)
        rho = float(rng.uniform(0.1, 0.35) * scale)
        w = v / rho * (1.0 if rng.random() < 0.5 else -1.0)
        ref = np.array([1.0, 0.0, 0.0]) if abs(axis[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        e1 = unit(np.cross(axis, ref))
        e2 = np.cross(axis, e1)
        alpha = float(rng.uniform(-np.pi, np.pi))
        centre = P - rho * (np.cos(alpha) * e1 + np.sin(alpha) * e2)
        table = {
            "type": "circular",
            "center": rounded_list(centre),
            "radius": rounded(rho),
            "angular_velocity": rounded(w),
            "axis": rounded_list(axis),
            "phase": rounded(math.remainder(alpha - w * T, 2 * math.pi)),
        }
        return table, abs(table["radius"] * table["angular_velocity"])  # type: ignore[operator]
    # waypoints: in from afar to P at T (quintic: peak speed 1.875 distance / time), a
    # pause, then out to another point
    d = random_direction(rng)
    dist = float(rng.uniform(0.2, 0.6) * scale)
    t_in = 1.875 * dist / v
    if t_in > T:
        t_in, dist = T, v * T / 1.875
    hold = float(rng.uniform(0.2, 1.0))
    out = random_direction(rng)
    times = [T - t_in, T, T + hold, T + hold + t_in]
    points = [P - d * dist, P, P, P + out * dist]
    if times[0] <= 0.0:
        times, points = times[1:], points[1:]
        times[0] = max(times[0], 1e-3)
    table = {
        "type": "waypoints",
        "points": [rounded_list(p) for p in points],
        "times": [rounded(t, 3) for t in times],
    }
    pts, ts = np.asarray(table["points"]), np.asarray(table["times"])
    speed = float((1.875 * np.linalg.norm(np.diff(pts, axis=0), axis=1) / np.diff(ts)).max())
    return table, speed


def _position(motion: dict[str, Any], t: float) -> Array:
    """The obstacle frame's position at t [s] from its motion table."""
    if motion["type"] == "static":
        return np.array(motion["position"], float)
    if motion["type"] == "linear":
        return Linear(motion["start"], motion["velocity"]).state(t).position
    if motion["type"] == "circular":
        keys = ("center", "radius", "angular_velocity", "axis", "phase")
        return Circular(*(motion[k] for k in keys)).state(t).position
    return Waypoints(motion["points"], motion["times"]).state(t).position


def _clear(
    world: World, ob: DrawnObstacle, margin: float, duration: float, base_points: Array
) -> bool:
    """Start clearance of every body over the first CLEAR_TIME s and the base clearance of
    the obstacle's path."""
    need = margin + START_CLEARANCE * world.scale
    motion: dict[str, Any] = ob.table["motion"]
    times = np.linspace(0.0, CLEAR_TIME, 6) if ob.speed > 0 else np.zeros(1)
    for t in times:
        pos = _position(motion, float(t))
        for body in world.bodies:
            R, p = world.body_pose(body)
            if signed_distance(body.shape, R, p, ob.shape, ob.rotation, pos) < need:
                return False
    if not ob.shape.bounded or ob.speed == 0.0:
        far = ob.bound + 0.1 * world.reach if ob.shape.bounded else 0.0
        if far:
            pos = np.array(motion["position"], float)
            if np.linalg.norm(base_points - pos, axis=1).min() < far:
                return False
        return True
    for t in np.linspace(0.0, duration, max(2, int(duration / 0.05) + 1)):
        pos = _position(motion, float(t))
        if np.linalg.norm(base_points - pos, axis=1).min() < ob.bound + 0.1 * world.reach:
            return False
    return True


def draw_obstacles(
    rng: np.random.Generator,
    world: World,
    aims: list[tuple[str, Array]],
    margin: float,
    duration: float,
    stem: str,
) -> list[DrawnObstacle]:
    """1–5 obstacles, the first aimed at a point the nominal reaches, the others aimed
    with probability 1/2; any that cannot start clear is drawn again, and again unaimed."""
    count = int(rng.integers(1, 6))
    base_points = joint_origins(world.model, world.q0)[:2]
    out: list[DrawnObstacle] = []
    halfspace_taken = False
    for j in range(count):
        aimed = j == 0 or rng.random() < 0.5
        choices = [s for s in OBSTACLE_SHAPES if not (s == "halfspace" and halfspace_taken)]
        kind = str(rng.choice(choices))
        name = f"o{j}_{kind}"
        for attempt in range(24):
            if attempt >= 12:
                aimed = False
            if aimed:
                label, P = aims[int(rng.integers(len(aims)))]
                T = float(
                    rng.uniform(0.5, 0.9) * duration
                    if label == "target"
                    else rng.uniform(0.3, 0.85) * duration
                )
                T = max(T, min(0.5, 0.9 * duration))
            else:
                label = "none"
                d = random_direction(rng)
                d[2] = abs(d[2])
                P = d * rng.uniform(0.5, 1.1) * world.reach
                T = float(rng.uniform(0.0, duration))
            rotation = np.eye(3)
            if kind == "halfspace":
                ee = world.model.frame_placement(world.q0, world.ee_frame)[0]
                towards = unit(ee - P) if np.linalg.norm(ee - P) > 1e-3 else random_direction(rng)
                normal = unit(towards + 0.5 * random_direction(rng))
                if not aimed:  # a wall beyond the arm's start, facing it
                    P = ee - normal * rng.uniform(0.3, 0.8) * world.reach
                shape_keys: dict[str, Any] = {
                    "shape": "halfspace",
                    "normal": rounded_list(normal),
                    "offset": rounded(rng.uniform(-0.05, 0.05) * world.scale),
                }
                shape: Shape = shape_of(shape_keys)
                bound, verts, motion_kind = 0.0, None, "static"
                motion, speed = {"type": "static", "position": rounded_list(P)}, 0.0
            else:
                shape_keys, shape, bound, verts = _obstacle_shape(rng, kind, world.scale)
                if kind != "sphere":
                    rpy = rounded_list(rng.uniform(-np.pi, np.pi, 3))
                    shape_keys["rpy"] = rpy
                    rotation = rpy_matrix(rpy)
                motion_kind = str(rng.choice(MOTIONS))
                if motion_kind == "static" and aimed:  # touch the aim point, do not bury it
                    P = P + random_direction(rng) * rng.uniform(0.0, 0.8) * bound
                motion, speed = _motion(rng, motion_kind, P, T, duration, world.scale)
            table = {"name": name, **shape_keys, "motion": motion}
            mesh = None
            if verts is not None:
                mesh = f"{stem}_{name}.obj"
                table["file"] = mesh
            ob = DrawnObstacle(table, shape, rotation, bound, speed, motion_kind, label, mesh)
            if _clear(world, ob, margin, duration, base_points):
                out.append(ob)
                halfspace_taken |= kind == "halfspace"
                break
    if not out:  # nothing started clear: a ball far from the arm
        r = 0.1 * world.scale
        P = np.array([0.0, 0.0, 1.0]) * (world.reach + 0.5) + np.array([world.reach, 0, 0])
        table = {
            "name": "o0_sphere",
            "shape": "sphere",
            "radius": rounded(r, 3),
            "motion": {"type": "static", "position": rounded_list(P)},
        }
        out.append(
            DrawnObstacle(table, Sphere(table["radius"]), np.eye(3), r, 0.0, "static", "none")
        )
    return out


__all__ = [
    "CLEAR_TIME",
    "MAX_OBSTACLE_SPEED",
    "MOTIONS",
    "OBSTACLE_SHAPES",
    "START_CLEARANCE",
    "DrawnObstacle",
    "draw_obstacles",
    "icosahedron",
    "mesh_obj",
]
