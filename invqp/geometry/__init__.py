"""The geometry: shapes (`shapes/`, each with its features, Coal and MJCF forms), their
features (`features.py`), obstacle motions (`motions.py`), obstacles and robot bodies
(`bodies.py`), the obstacle table of a cycle (`obstacle_table.py`) and checked values
(`values.py`)."""

from invqp.geometry.bodies import Obstacle, RobotBody
from invqp.geometry.motions import Circular, Linear, Motion, ObstacleState, Static, Waypoints
from invqp.geometry.shapes import (
    Box,
    Capsule,
    ConvexMesh,
    Cylinder,
    HalfSpace,
    Mesh,
    MjcfGeom,
    Shape,
    Sphere,
)
from invqp.geometry.values import numeric_array, positive, real, rpy_matrix, vector3

__all__ = [
    "Box",
    "Capsule",
    "Circular",
    "ConvexMesh",
    "Cylinder",
    "HalfSpace",
    "Linear",
    "Mesh",
    "MjcfGeom",
    "Motion",
    "Obstacle",
    "ObstacleState",
    "RobotBody",
    "Shape",
    "Sphere",
    "Static",
    "Waypoints",
    "numeric_array",
    "positive",
    "real",
    "rpy_matrix",
    "vector3",
]
