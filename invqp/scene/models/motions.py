"""[obstacles.motion]: one model per motion type."""

from __future__ import annotations

from typing import Annotated, Literal

import numpy as np
from pydantic import Field, Tag, ValidationInfo, field_validator

from invqp.geometry import Circular, Linear, Motion, Static, Waypoints
from invqp.scene.models.base import SceneModel, _tag, _union
from invqp.scene.models.context import check_length, fail
from invqp.scene.models.fields import AnyNumbers, NonZeroVec3, Positive, Real, Vec3


class StaticMotion(SceneModel):
    """[obstacles.motion] type = "static": the obstacle does not move."""

    type: Literal["static"]
    position: Vec3 = Field(description="position [x, y, z] of the obstacle frame [m]")

    def build(self) -> Motion:
        return Static(np.array(self.position))


class LinearMotion(SceneModel):
    """[obstacles.motion] type = "linear": constant velocity from `start` at t = 0."""

    type: Literal["linear"]
    start: Vec3 = Field(description="position at t = 0 [m]")
    velocity: Vec3 = Field(description="constant velocity [m/s]")

    def build(self) -> Motion:
        return Linear(np.array(self.start), np.array(self.velocity))


class WaypointsMotion(SceneModel):
    """[obstacles.motion] type = "waypoints": through `points` at `times`, each segment a
    quintic with zero velocity and acceleration at the waypoints; holds the ends."""

    type: Literal["waypoints"]
    points: list[Vec3] = Field(description="at least 2 points [x, y, z] [m]")
    times: AnyNumbers = Field(description="increasing times, one per point [s]")

    @field_validator("points")
    @classmethod
    def _two(cls, points: list[list[float]]) -> list[list[float]]:
        if len(points) < 2:
            fail(f"must hold at least 2 points, got {len(points)}")
        return points

    @field_validator("times")
    @classmethod
    def _increasing(cls, times: list[float], info: ValidationInfo) -> list[float]:
        points = info.data.get("points")
        if points is not None:
            check_length(times, len(points), " (one per point)")
        for i in range(1, len(times)):
            if times[i] <= times[i - 1]:
                fail(f"must be > times[{i - 1}] = {times[i - 1]:g}, got {times[i]:g}", i)
        return times

    def build(self) -> Motion:
        return Waypoints(np.array(self.points), np.array(self.times))


class CircularMotion(SceneModel):
    """[obstacles.motion] type = "circular": a circle around `center` in the plane
    perpendicular to `axis`, counter-clockwise about it at `angular_velocity`."""

    type: Literal["circular"]
    center: Vec3 = Field(description="centre of the circle [m]")
    radius: Positive = Field(description="radius of the circle [m]")
    angular_velocity: Real = Field(description="angular velocity about `axis` [rad/s]")
    axis: NonZeroVec3 = Field([0.0, 0.0, 1.0], description="axis of the circle's plane")
    phase: Real = Field(0.0, description="angle at t = 0 [rad]")

    def build(self) -> Motion:
        return Circular(
            np.array(self.center),
            self.radius,
            self.angular_velocity,
            np.array(self.axis),
            self.phase,
        )


MotionTable = _union(
    [
        Annotated[StaticMotion, Tag("static")],
        Annotated[LinearMotion, Tag("linear")],
        Annotated[WaypointsMotion, Tag("waypoints")],
        Annotated[CircularMotion, Tag("circular")],
    ],
    _tag("type", lambda v: v),
)
