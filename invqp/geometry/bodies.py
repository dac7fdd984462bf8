"""What the supervisor keeps apart: obstacles (a shape following a motion) and the robot
bodies (a shape attached to a robot frame)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from invqp.exceptions import InvalidInput
from invqp.geometry.motions import Motion, Static
from invqp.geometry.shapes import Shape
from invqp.geometry.values import numeric_array, vector3

Array = NDArray[np.float64]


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
        if not self.shape.bounded:
            raise InvalidInput(f"{self.name}.shape", "halfspace", "a bounded robot shape")
        vector3(self.offset, f"{self.name}.offset")
        R = numeric_array(self.rotation, f"{self.name}.rotation", "a 3x3 rotation matrix")
        if R.shape != (3, 3) or not np.allclose(R @ R.T, np.eye(3), atol=1e-9):
            raise InvalidInput(f"{self.name}.rotation", R, "a 3x3 rotation matrix")
