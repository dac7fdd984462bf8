"""What every part of a fuzz draw shares: numbers rounded as they are written, the seed of a
draw, the `Draft` of a scene, and the arm at q0 (`World`) with its bodies and distances.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import coal
import numpy as np
from numpy.typing import NDArray

from invqp.geometry import (
    Box,
    Capsule,
    ConvexMesh,
    Cylinder,
    HalfSpace,
    Shape,
    Sphere,
)
from invqp.robot.model import RobotModel
from invqp.sim.campaign.fuzz.robots import Segment
from invqp.sim.campaign.vary import sample_seed

Array = NDArray[np.float64]

REFERENCE_REACH = 1.2  # [m] sizes are drawn for an arm of this reach and scaled


# -- numbers as written -----------------------------------------------------------------


def rounded(x: float, digits: int = 4) -> float:
    """x rounded to `digits` decimals (positions: 0.1 mm), never -0.0."""
    v = round(float(x), digits)
    return 0.0 if v == 0 else v


def significant(x: float, digits: int = 4) -> float:
    """x rounded to `digits` significant digits (gains, limits)."""
    v = float(f"{float(x):.{digits}g}")
    return 0.0 if v == 0 else v


def rounded_list(x: Sequence[float] | Array, digits: int = 4) -> list[float]:
    """Each entry `rounded` (a list, as the TOML file holds it)."""
    return [rounded(v, digits) for v in np.asarray(x, float)]


def unit(v: Array) -> Array:
    """v / |v| (the z axis for a vector shorter than 1e-12)."""
    n = float(np.linalg.norm(v))
    return v / n if n > 1e-12 else np.array([0.0, 0.0, 1.0])


def random_direction(rng: np.random.Generator) -> Array:
    """A unit vector, uniform on the sphere."""
    return unit(rng.normal(size=3))


def rpy_of(R: Array) -> Array:
    """Roll-pitch-yaw [rad] of a rotation matrix (URDF convention, R = Rz Ry Rx)."""
    pitch = math.atan2(-R[2, 0], math.hypot(R[0, 0], R[1, 0]))
    if abs(math.cos(pitch)) < 1e-9:  # gimbal lock: put everything in yaw
        return np.array([0.0, pitch, math.atan2(-R[0, 1], R[1, 1])])
    return np.array([math.atan2(R[2, 1], R[2, 2]), pitch, math.atan2(R[1, 0], R[0, 0])])


def z_along(u: Array) -> Array:
    """A rotation whose z axis is the unit vector u."""
    z = unit(u)
    ref = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = unit(np.cross(ref, z))
    return np.column_stack([x, np.cross(z, x), z])


# -- the draw --------------------------------------------------------------------------------


def draw_seed(seed: int, index: int, attempt: int = 0) -> int:
    """The seed of a draw: the sweep's sample seed for attempt 0, then one per redraw."""
    if attempt == 0:
        return sample_seed(seed, index)
    return int(np.random.SeedSequence(seed, spawn_key=(index, attempt)).generate_state(1)[0])


@dataclass
class Draft:
    """A drawn scene, before it is written.

    Attributes:
        tables: the scene file's TOML tables.
        meshes: mesh files to write next to the scene, file name → OBJ text.
        robot: the robot's short name.
        plant: "ideal" or "realistic".
        seed: the draw's seed (also [plant] seed).
        features: a summary of what was drawn (for the report).
    """

    tables: dict[str, Any]
    meshes: dict[str, str]
    robot: str
    plant: str
    seed: int
    features: dict[str, Any] = field(default_factory=dict)


@dataclass
class DrawnBody:
    """A drawn robot body: its table and what the checks need."""

    table: dict[str, Any]
    joint: int
    shape: Shape
    offset: Array
    rotation: Array

    @property
    def name(self) -> str:
        return str(self.table["name"])


@dataclass
class World:
    """The arm at q0 as the draw sees it."""

    model: RobotModel
    ee_frame: str
    q0: Array
    scale: float  # reach / REFERENCE_REACH
    reach: float  # [m]
    segments: list[Segment]
    bodies: list[DrawnBody] = field(default_factory=list)

    def body_pose(self, body: DrawnBody, q: Array | None = None) -> tuple[Array, Array]:
        """(R, p) of a body in the world at q (default q0)."""
        q = self.q0 if q is None else q
        frame = body.table["frame"]
        p, R = self.model.frame_placement(q, frame)
        return R @ body.rotation, p + R @ body.offset


def shape_of(table: dict[str, Any], mesh_vertices: Array | None = None) -> Shape:
    kind = table["shape"]
    if kind == "sphere":
        return Sphere(table["radius"])
    if kind == "capsule":
        return Capsule(table["radius"], table["length"])
    if kind == "cylinder":
        return Cylinder(table["radius"], table["length"])
    if kind == "box":
        return Box(tuple(table["size"]))  # type: ignore[arg-type]
    if kind == "halfspace":
        return HalfSpace(tuple(table["normal"]), table.get("offset", 0.0))  # type: ignore[arg-type]
    assert mesh_vertices is not None
    return ConvexMesh(mesh_vertices)


def signed_distance(a: Shape, Ra: Array, pa: Array, b: Shape, Rb: Array, pb: Array) -> float:
    """Signed distance between two shapes' surfaces [m] (Coal)."""
    res = coal.DistanceResult()
    coal.distance(
        a.to_coal(),
        coal.Transform3s(Ra, pa),
        b.to_coal(),
        coal.Transform3s(Rb, pb),
        coal.DistanceRequest(),
        res,
    )
    return float(res.min_distance)


__all__ = [
    "REFERENCE_REACH",
    "Array",
    "Draft",
    "DrawnBody",
    "World",
    "draw_seed",
    "random_direction",
    "rounded",
    "rounded_list",
    "rpy_of",
    "shape_of",
    "signed_distance",
    "significant",
    "unit",
    "z_along",
]
