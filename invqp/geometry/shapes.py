"""Shapes of robot bodies and obstacles, obstacle motion η(t) with its derivatives.

Obstacles translate (their orientation is fixed); their position, velocity, acceleration and
jerk enter the drift b_i of (5) exactly. Every shape has a *core* and a radius: the distance
between a robot body and an obstacle is the distance between their cores minus both radii
(swept-sphere convention, exact for spheres and capsules).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

import coal
import numpy as np
from numpy.typing import ArrayLike, NDArray

from invqp.exceptions import InvalidInput

Array = NDArray[np.float64]


def numeric_array(value: object, what: str, expected: str) -> Array:
    """`value` as a float array if it holds numbers only (no strings, booleans, None),
    or InvalidInput naming `what` and `expected`."""
    try:
        raw = np.asarray(value)
    except (ValueError, TypeError):  # ragged nesting
        raise InvalidInput(what, value, expected) from None
    if raw.dtype.kind not in "iuf":
        raise InvalidInput(what, value, expected)
    return raw.astype(float)


def vector3(value: Sequence[float] | Array, what: str) -> Array:
    """A finite 3-vector, or InvalidInput naming `what`."""
    arr = numeric_array(value, what, "three finite numbers")
    if arr.shape != (3,) or not np.isfinite(arr).all():
        raise InvalidInput(what, value, "three finite numbers")
    return arr


def real(value: object, what: str) -> float:
    """A finite number (an int or float, not a string or a boolean), or InvalidInput."""
    if isinstance(value, bool | np.bool_) or not isinstance(value, int | float | np.number):
        raise InvalidInput(what, value, "a finite number")
    x = float(value)
    if not np.isfinite(x):
        raise InvalidInput(what, value, "a finite number")
    return x


def positive(value: float, what: str) -> float:
    """A finite number > 0, or InvalidInput naming `what`."""
    if isinstance(value, bool | np.bool_) or not isinstance(value, int | float | np.number):
        raise InvalidInput(what, value, "a number > 0")
    x = float(value)
    if not np.isfinite(x) or x <= 0.0:
        raise InvalidInput(what, value, "must be > 0")
    return x


def rpy_matrix(rpy: Sequence[float]) -> Array:
    """Rotation matrix of roll-pitch-yaw angles [rad] (URDF convention, R = Rz Ry Rx)."""
    r, p, y = vector3(rpy, "rpy")
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


# -- shapes ------------------------------------------------------------------------------


class Shape(ABC):
    """A convex shape in its own frame (z is the axis of capsules and cylinders)."""

    kind: str = ""

    @abstractmethod
    def to_coal(self) -> coal.CollisionGeometry:
        """The Coal geometry of the full shape."""


@dataclass(frozen=True)
class Sphere(Shape):
    """Sphere of radius [m] centred at the frame origin."""

    radius: float
    kind = "sphere"

    def __post_init__(self) -> None:
        positive(self.radius, "radius")

    def to_coal(self) -> coal.CollisionGeometry:
        return coal.Sphere(self.radius)


@dataclass(frozen=True)
class Capsule(Shape):
    """Capsule: segment of `length` [m] along z, centred, swept by a sphere of `radius` [m]."""

    radius: float
    length: float
    kind = "capsule"

    def __post_init__(self) -> None:
        positive(self.radius, "radius")
        positive(self.length, "length")

    def to_coal(self) -> coal.CollisionGeometry:
        return coal.Capsule(self.radius, self.length)


@dataclass(frozen=True)
class Box(Shape):
    """Box of full side lengths `size` [m], centred."""

    size: tuple[float, float, float]
    kind = "box"

    def __post_init__(self) -> None:
        for i, s in enumerate(vector3(self.size, "size")):
            positive(s, f"size[{i}]")

    def to_coal(self) -> coal.CollisionGeometry:
        return coal.Box(*map(float, self.size))

    @property
    def half(self) -> Array:
        return 0.5 * np.asarray(self.size, dtype=float)


@dataclass(frozen=True)
class Cylinder(Shape):
    """Cylinder of `radius` [m] and `length` [m] along z, centred."""

    radius: float
    length: float
    kind = "cylinder"

    def __post_init__(self) -> None:
        positive(self.radius, "radius")
        positive(self.length, "length")

    def to_coal(self) -> coal.CollisionGeometry:
        return coal.Cylinder(self.radius, self.length)


@dataclass(frozen=True)
class ConvexMesh(Shape):
    """Convex hull of `vertices` (k, 3) [m] in the shape frame (e.g. read from an STL)."""

    vertices: Array = field(repr=False)
    kind = "mesh"

    def __post_init__(self) -> None:
        v = numeric_array(self.vertices, "vertices", "at least 4 finite 3-D points")
        if v.ndim != 2 or v.shape[1] != 3 or v.shape[0] < 4 or not np.isfinite(v).all():
            raise InvalidInput("vertices", v.shape, "at least 4 finite 3-D points")

    @classmethod
    def from_file(cls, path: str | Path, scale: float = 1.0) -> ConvexMesh:
        """Vertices of a mesh file (STL, OBJ, … through Coal's assimp loader) [m]."""
        p = Path(path)
        if not p.is_file():
            raise InvalidInput("file", str(p), "an existing mesh file")
        loader = coal.MeshLoader()
        bvh = loader.load(str(p), np.full(3, float(scale)))
        return cls(np.array(bvh.vertices()))

    def to_coal(self) -> coal.CollisionGeometry:
        bvh = coal.BVHModelOBBRSS()
        verts = np.asarray(self.vertices, dtype=float)
        bvh.beginModel(0, len(verts))
        bvh.addVertices(verts)
        bvh.endModel()
        bvh.buildConvexHull(True, "Qt")
        return bvh.convex


@dataclass(frozen=True)
class Mesh(Shape):
    """Triangle mesh, convex or not (e.g. a shelf read from an STL or OBJ file).

    Args:
        vertices: (k, 3) [m] in the shape frame.
        triangles: (m, 3) vertex indices of each triangle.

    Distances go through Coal's BVH; the nearest triangle's face, edge or vertex is the
    feature (docs/geometry.md). Where another triangle becomes the nearest, d is
    continuous but its derivatives may jump (non-convex: the witness point can jump).
    """

    vertices: Array = field(repr=False)
    triangles: Array = field(repr=False)
    kind = "trimesh"

    def __post_init__(self) -> None:
        v = numeric_array(self.vertices, "vertices", "at least 3 finite 3-D points")
        t = np.asarray(self.triangles)
        if v.ndim != 2 or v.shape[1] != 3 or v.shape[0] < 3 or not np.isfinite(v).all():
            raise InvalidInput("vertices", v.shape, "at least 3 finite 3-D points")
        if t.ndim != 2 or t.shape[1] != 3 or t.shape[0] < 1:
            raise InvalidInput("triangles", t.shape, "(m, 3) vertex indices, m >= 1")
        if not np.issubdtype(t.dtype, np.integer) or t.min() < 0 or t.max() >= len(v):
            raise InvalidInput("triangles", "indices", f"integers in 0..{len(v) - 1}")

    @classmethod
    def from_file(cls, path: str | Path, scale: float = 1.0) -> Mesh:
        """Triangles of a mesh file (STL, OBJ, … through Coal's assimp loader) [m]."""
        p = Path(path)
        if not p.is_file():
            raise InvalidInput("file", str(p), "an existing mesh file")
        bvh = coal.MeshLoader().load(str(p), np.full(3, float(scale)))
        tris = [bvh.tri_indices(i) for i in range(bvh.num_tris)]
        triangles = np.array([[t[0], t[1], t[2]] for t in tris], dtype=int)
        return cls(np.array(bvh.vertices()), triangles)

    def to_coal(self) -> coal.CollisionGeometry:
        bvh = coal.BVHModelOBBRSS()
        verts = np.asarray(self.vertices, dtype=float)
        tris = np.asarray(self.triangles, dtype=int)
        bvh.beginModel(len(tris), len(verts))
        bvh.addVertices(verts)
        bvh.addTriangles(tris)
        bvh.endModel()
        return bvh


@dataclass(frozen=True)
class HalfSpace(Shape):
    """Half-space {x : n̂ᵀx ≤ offset} in the obstacle frame, n̂ = normal / ‖normal‖: the
    solid side; the normal points out of the solid, into free space; offset [m] along n̂."""

    normal: tuple[float, float, float]
    offset: float = 0.0
    kind = "halfspace"

    def __post_init__(self) -> None:
        nrm = float(np.linalg.norm(vector3(self.normal, "normal")))
        if nrm < 1e-12:
            raise InvalidInput("normal", self.normal, "a non-zero vector")
        real(self.offset, "offset")

    @property
    def unit_normal(self) -> Array:
        n = np.asarray(self.normal, dtype=float)
        return n / np.linalg.norm(n)

    def to_coal(self) -> coal.CollisionGeometry:
        return coal.Halfspace(self.unit_normal, float(self.offset))


# -- obstacle motion -----------------------------------------------------------------------


class ObstacleState(NamedTuple):
    """Translation of an obstacle frame and its time derivatives at one instant.

    Attributes:
        position: (3,) [m]; velocity: (3,) [m/s]; acceleration: (3,) [m/s²]; jerk: (3,) [m/s³].
    """

    position: Array
    velocity: Array
    acceleration: Array
    jerk: Array

    def derivatives(self, order: int) -> Array:
        """(order + 1, 3): position, velocity, … up to `order` (zeros beyond jerk)."""
        out = np.zeros((order + 1, 3))
        rows = (self.position, self.velocity, self.acceleration, self.jerk)
        for k in range(min(order + 1, 4)):
            out[k] = rows[k]
        return out


class Motion(ABC):
    """η(t): the obstacle's translation as a function of time."""

    @abstractmethod
    def state(self, t: float) -> ObstacleState:
        """Position and derivatives at time t [s]."""


_ZERO = np.zeros(3)


@dataclass(frozen=True)
class Static(Motion):
    """An obstacle that does not move."""

    position: ArrayLike

    def __post_init__(self) -> None:
        object.__setattr__(self, "_p", vector3(self.position, "position"))  # type: ignore[arg-type]

    def state(self, t: float) -> ObstacleState:
        return ObstacleState(self._p, _ZERO, _ZERO, _ZERO)  # type: ignore[attr-defined]


@dataclass(frozen=True)
class Linear(Motion):
    """Constant velocity from `start` [m] at t = 0 with `velocity` [m/s]."""

    start: ArrayLike
    velocity: ArrayLike

    def __post_init__(self) -> None:
        object.__setattr__(self, "_s", vector3(self.start, "start"))  # type: ignore[arg-type]
        object.__setattr__(self, "_v", vector3(self.velocity, "velocity"))  # type: ignore[arg-type]

    def state(self, t: float) -> ObstacleState:
        s, v = self._s, self._v  # type: ignore[attr-defined]
        return ObstacleState(s + t * v, v, _ZERO, _ZERO)


@dataclass(frozen=True)
class Circular(Motion):
    """Circle of `radius` [m] around `center` [m] in the plane ⟂ `axis`, at `angular_velocity`
    [rad/s], starting at `phase` [rad]."""

    center: ArrayLike
    radius: float
    angular_velocity: float
    axis: ArrayLike = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))
    phase: float = 0.0

    def __post_init__(self) -> None:
        vector3(self.center, "center")  # type: ignore[arg-type]
        positive(self.radius, "radius")
        real(self.angular_velocity, "angular_velocity")
        if np.linalg.norm(vector3(self.axis, "axis")) < 1e-12:  # type: ignore[arg-type]
            raise InvalidInput("axis", self.axis, "a non-zero vector")
        real(self.phase, "phase")

    def state(self, t: float) -> ObstacleState:
        axis = np.asarray(self.axis, float)
        axis = axis / np.linalg.norm(axis)
        ref = np.array([1.0, 0.0, 0.0]) if abs(axis[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        e1 = np.cross(axis, ref)
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(axis, e1)
        w, r = float(self.angular_velocity), float(self.radius)
        a = w * t + self.phase
        c, s = np.cos(a), np.sin(a)
        pos = np.asarray(self.center, float) + r * (c * e1 + s * e2)
        vel = r * w * (-s * e1 + c * e2)
        acc = -r * w**2 * (c * e1 + s * e2)
        jerk = r * w**3 * (s * e1 - c * e2)
        return ObstacleState(pos, vel, acc, jerk)


@dataclass(frozen=True)
class Waypoints(Motion):
    """Through `points` (k, 3) [m] at `times` (k,) [s], each segment a quintic with zero
    velocity and acceleration at the waypoints (C², bounded jerk); holds the ends."""

    points: ArrayLike
    times: ArrayLike

    def __post_init__(self) -> None:
        p = numeric_array(self.points, "points", "at least two 3-D points")
        t = numeric_array(self.times, "times", "increasing times, one per point")
        if p.ndim != 2 or p.shape[1] != 3 or p.shape[0] < 2 or not np.isfinite(p).all():
            raise InvalidInput("points", p.shape, "at least two 3-D points")
        if t.shape != (p.shape[0],) or not np.isfinite(t).all() or np.any(np.diff(t) <= 0):
            raise InvalidInput("times", self.times, "increasing times, one per point")

    def state(self, t: float) -> ObstacleState:
        p, ts = np.asarray(self.points, float), np.asarray(self.times, float)
        if t <= ts[0]:
            return ObstacleState(p[0].copy(), _ZERO, _ZERO, _ZERO)
        if t >= ts[-1]:
            return ObstacleState(p[-1].copy(), _ZERO, _ZERO, _ZERO)
        i = int(np.searchsorted(ts, t, side="right") - 1)
        T = ts[i + 1] - ts[i]
        x = (t - ts[i]) / T
        # s(x) = 10x³ − 15x⁴ + 6x⁵ and its derivatives in x
        s0 = x**3 * (10 - 15 * x + 6 * x**2)
        s1 = 30 * x**2 * (1 - x) ** 2
        s2 = 60 * x * (1 - x) * (1 - 2 * x)
        s3 = 60 * (1 - 6 * x + 6 * x**2)
        dp = p[i + 1] - p[i]
        return ObstacleState(p[i] + s0 * dp, s1 / T * dp, s2 / T**2 * dp, s3 / T**3 * dp)


@dataclass
class Obstacle:
    """A named obstacle: a shape whose frame follows `motion` with fixed `rotation`.

    Args:
        name: unique name.
        shape: its shape.
        motion: its translation η(t); a bare position means static.
        rotation: (3, 3) fixed orientation of the shape frame.
    """

    name: str
    shape: Shape
    motion: Motion
    rotation: Array = field(default_factory=lambda: np.eye(3))

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name.strip():
            raise InvalidInput("name", self.name, "a non-empty obstacle name")
        if not isinstance(self.shape, Shape):
            raise InvalidInput(
                f"{self.name}.shape", self.shape, "an invqp shape (invqp.Sphere, ...)"
            )
        if not isinstance(self.motion, Motion):
            self.motion = Static(vector3(self.motion, f"{self.name}.position"))  # type: ignore[arg-type]
        R = numeric_array(self.rotation, f"{self.name}.rotation", "a 3x3 rotation matrix")
        if R.shape != (3, 3) or not np.allclose(R @ R.T, np.eye(3), atol=1e-9):
            raise InvalidInput(f"{self.name}.rotation", R, "a 3x3 rotation matrix")
        self.rotation = R


@dataclass(frozen=True)
class RobotBody:
    """Safety geometry attached to a robot frame.

    Args:
        name: unique name.
        frame: Pinocchio frame it is attached to.
        shape: its shape (sphere, capsule, box, cylinder, mesh).
        offset: (3,) position in the frame [m].
        rotation: (3, 3) orientation in the frame.
    """

    name: str
    frame: str
    shape: Shape
    offset: Array = field(default_factory=lambda: np.zeros(3))
    rotation: Array = field(default_factory=lambda: np.eye(3))

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name.strip():
            raise InvalidInput("name", self.name, "a non-empty body name")
        if not isinstance(self.frame, str) or not self.frame.strip():
            raise InvalidInput(f"{self.name}.frame", self.frame, "a frame name")
        if not isinstance(self.shape, Shape):
            raise InvalidInput(
                f"{self.name}.shape", self.shape, "an invqp shape (invqp.Sphere, ...)"
            )
        if isinstance(self.shape, HalfSpace):
            raise InvalidInput(f"{self.name}.shape", "halfspace", "a bounded robot shape")
        vector3(self.offset, f"{self.name}.offset")
        R = numeric_array(self.rotation, f"{self.name}.rotation", "a 3x3 rotation matrix")
        if R.shape != (3, 3) or not np.allclose(R @ R.T, np.eye(3), atol=1e-9):
            raise InvalidInput(f"{self.name}.rotation", R, "a 3x3 rotation matrix")
