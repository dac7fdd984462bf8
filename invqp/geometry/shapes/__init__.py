"""The shapes of robot bodies and obstacles, one kind per module behind `Shape`
(`base.py`): each knows its features, its Coal geometry and its MJCF geom."""

from invqp.geometry.shapes.base import MjcfGeom, Shape
from invqp.geometry.shapes.box import Box
from invqp.geometry.shapes.capsule import Capsule
from invqp.geometry.shapes.cylinder import Cylinder
from invqp.geometry.shapes.halfspace import HalfSpace
from invqp.geometry.shapes.mesh import ConvexMesh, Mesh
from invqp.geometry.shapes.sphere import Sphere

__all__ = [
    "Box",
    "Capsule",
    "ConvexMesh",
    "Cylinder",
    "HalfSpace",
    "Mesh",
    "MjcfGeom",
    "Shape",
    "Sphere",
]
