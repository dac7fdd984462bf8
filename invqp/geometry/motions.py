"""Obstacle motion η(t) with its derivatives: `ObstacleState` and the kinds of `Motion`.

Obstacles translate (their orientation is fixed); their position, velocity, acceleration and
jerk enter the drift b_i of (5) exactly.
"""

from __future__ import annotations

import bisect
import math
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from invqp.exceptions import InvalidInput
from invqp.geometry.values import numeric_array, positive, real, vector3

Array = NDArray[np.float64]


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

    def jet(self, t: float) -> Array:
        """(4, 3) position, velocity, acceleration and jerk at time t [s]: `state`'s (a
        motion with a faster form overrides this with the same values, bit for bit)."""
        return np.array(self.state(t))

    def jets(self, ts: NDArray[np.float64]) -> NDArray[np.float64]:
        """(M, 4, 3) position, velocity, acceleration and jerk at the times `ts` (M,) [s]:
        `state` at each (a motion with a batch form overrides this with the same values,
        bit for bit)."""
        out = np.zeros((ts.size, 4, 3))
        for k, t in enumerate(ts.tolist()):
            out[k, 0], out[k, 1], out[k, 2], out[k, 3] = self.state(t)
        return out

    def _moves_as(self, cls: type) -> bool:
        """Whether this motion's `state` is `cls`'s own (a subclass that overrides it moves
        otherwise, and its batch form must not be `cls`'s)."""
        return type(self).state is cls.state  # type: ignore[attr-defined]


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
        # the circle's plane, computed once (two np.cross calls cost more than the rest)
        axis = np.asarray(self.axis, float)
        axis = axis / np.linalg.norm(axis)
        ref = np.array([1.0, 0.0, 0.0]) if abs(axis[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        e1 = np.cross(axis, ref)
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(axis, e1)
        object.__setattr__(self, "_plane", (e1, e2))
        # the same as Python floats for `state` (a 3-vector's NumPy operation costs more
        # than its three float operations, which round alike)
        center = np.asarray(self.center, float).tolist()
        object.__setattr__(self, "_scalars", (center, e1.tolist(), e2.tolist()))

    def state(self, t: float) -> ObstacleState:
        out = self._jet(t)
        return ObstacleState(out[0], out[1], out[2], out[3])

    def jet(self, t: float) -> Array:
        return self._jet(t) if self._moves_as(Circular) else super().jet(t)

    def _jet(self, t: float) -> Array:
        """`state` as one (4, 3) array."""
        center, e1, e2 = self._scalars  # type: ignore[attr-defined]
        w, r = float(self.angular_velocity), float(self.radius)
        a = w * t + self.phase
        c, s = float(np.cos(a)), float(np.sin(a))
        rw, rw2, rw3 = r * w, -r * w**2, r * w**3
        (x1, y1, z1), (x2, y2, z2) = e1, e2
        u = (c * x1 + s * x2, c * y1 + s * y2, c * z1 + s * z2)  # c e1 + s e2
        out = np.array(
            (
                (center[0] + r * u[0], center[1] + r * u[1], center[2] + r * u[2]),
                (rw * (-s * x1 + c * x2), rw * (-s * y1 + c * y2), rw * (-s * z1 + c * z2)),
                (rw2 * u[0], rw2 * u[1], rw2 * u[2]),
                (rw3 * (s * x1 - c * x2), rw3 * (s * y1 - c * y2), rw3 * (s * z1 - c * z2)),
            )
        )
        return out

    def jets(self, ts: NDArray[np.float64]) -> NDArray[np.float64]:
        """`state`'s arithmetic on arrays of times, elementwise in its order (the same bits)."""
        if not self._moves_as(Circular):
            return super().jets(ts)
        out = np.zeros((ts.size, 4, 3))
        e1, e2 = self._plane  # type: ignore[attr-defined]
        w, r = float(self.angular_velocity), float(self.radius)
        a = w * ts + self.phase
        c, s = np.cos(a)[:, None], np.sin(a)[:, None]
        out[:, 0] = np.array(self._scalars[0]) + r * (c * e1 + s * e2)  # type: ignore[attr-defined]
        out[:, 1] = r * w * (-s * e1 + c * e2)
        out[:, 2] = -r * w**2 * (c * e1 + s * e2)
        out[:, 3] = r * w**3 * (s * e1 - c * e2)
        return out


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
        # as Python floats for `state` (their operations round as NumPy's scalar ones do)
        object.__setattr__(self, "_scalars", (p.astype(float).tolist(), t.astype(float).tolist()))

    def state(self, t: float) -> ObstacleState:
        out = self._jet(t)
        return ObstacleState(out[0], out[1], out[2], out[3])

    def jet(self, t: float) -> Array:
        return self._jet(t) if self._moves_as(Waypoints) else super().jet(t)

    def _jet(self, t: float) -> Array:
        """`state` as one (4, 3) array."""
        p, ts = self._scalars  # type: ignore[attr-defined]
        if t <= ts[0] or t >= ts[-1]:
            out = np.zeros((4, 3))
            out[0] = p[0] if t <= ts[0] else p[-1]
            return out
        i = bisect.bisect_right(ts, t) - 1
        T = ts[i + 1] - ts[i]
        x = (t - ts[i]) / T
        # s(x) = 10x³ − 15x⁴ + 6x⁵ and its derivatives in x
        s0 = x**3 * (10 - 15 * x + 6 * x**2)
        s1 = 30 * x**2 * (1 - x) ** 2
        s2 = 60 * x * (1 - x) * (1 - 2 * x)
        s3 = 60 * (1 - 6 * x + 6 * x**2)
        (ax, ay, az), (bx, by, bz) = p[i], p[i + 1]
        dx, dy, dz = bx - ax, by - ay, bz - az
        f1, f2, f3 = s1 / T, s2 / T**2, s3 / T**3
        out = np.array(
            (
                (ax + s0 * dx, ay + s0 * dy, az + s0 * dz),
                (f1 * dx, f1 * dy, f1 * dz),
                (f2 * dx, f2 * dy, f2 * dz),
                (f3 * dx, f3 * dy, f3 * dz),
            )
        )
        return out

    def jets(self, ts: NDArray[np.float64]) -> NDArray[np.float64]:
        """`state`'s arithmetic on arrays of times, elementwise in its order (the same bits;
        its scalar powers through `math.pow`, as NumPy's scalar powers are: an array's power
        may round otherwise)."""
        if not self._moves_as(Waypoints):
            return super().jets(ts)
        out = np.zeros((ts.size, 4, 3))
        p, knots = (np.array(x) for x in self._scalars)  # type: ignore[attr-defined]
        out[:, 0] = p[0]
        out[ts >= knots[-1], 0] = p[-1]
        inside = np.flatnonzero((ts > knots[0]) & (ts < knots[-1]))
        if not inside.size:
            return out
        t = ts[inside]
        i = np.searchsorted(knots, t, side="right") - 1
        T = knots[i + 1] - knots[i]
        x = (t - knots[i]) / T

        def power(v: NDArray[np.float64], e: float) -> NDArray[np.float64]:
            return np.array([math.pow(u, e) for u in v.tolist()])

        x2, x3, y2 = power(x, 2.0), power(x, 3.0), power(1 - x, 2.0)
        s0 = x3 * (10 - 15 * x + 6 * x2)
        s1 = 30 * x2 * y2
        s2 = 60 * x * (1 - x) * (1 - 2 * x)
        s3 = 60 * (1 - 6 * x + 6 * x2)
        dp = p[i + 1] - p[i]
        out[inside, 0] = p[i] + s0[:, None] * dp
        out[inside, 1] = (s1 / T)[:, None] * dp
        out[inside, 2] = (s2 / power(T, 2.0))[:, None] * dp
        out[inside, 3] = (s3 / power(T, 3.0))[:, None] * dp
        return out
