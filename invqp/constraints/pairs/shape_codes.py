"""Shapes as the compiled pair kernels read them (invqp/kernels/_kernel.c): a code and four
numbers per shape — the obstacles whose closest feature to a point has a closed form
(`sphere_features`), the robot bodies of the feature path (`feature_pairs`)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from invqp.geometry import Box, Capsule, ConvexMesh, Cylinder, HalfSpace, Mesh, Shape, Sphere

Array = NDArray[np.float64]

#: the kernel's shape codes
SPHERE, HALFSPACE, BOX, CAPSULE, CYLINDER = 0, 1, 2, 3, 4


def shape_code(shape: Shape) -> tuple[int, Array] | None:
    """(code, size (4,)) of a closed-form obstacle shape, None for the others (meshes:
    the reference path). size: a sphere's radius [m]; a half-space's unit normal (its
    frame) and offset [m]; a box's half sides [m]; a capsule's core or a cylinder's
    half-length and radius [m]."""
    size = np.zeros(4)
    if type(shape) is Sphere:
        size[0] = shape.radius
        return SPHERE, size
    if type(shape) is HalfSpace:
        size[:3], size[3] = shape.unit_normal, float(shape.offset)
        return HALFSPACE, size
    if type(shape) is Box:
        size[:3] = shape.half
        return BOX, size
    if type(shape) is Capsule or type(shape) is Cylinder:
        size[0], size[1] = 0.5 * shape.length, shape.radius
        return (CAPSULE if type(shape) is Capsule else CYLINDER), size
    return None


#: the robot body shapes of the switch-safe bound of balls (`feature_pairs`' bound codes)
BODY_BOX, BODY_CAPSULE, BODY_CYLINDER, BODY_MESH = 2, 3, 4, 5


def body_bound_code(shape: Shape) -> tuple[int, Array] | None:
    """(code, size (4,)) of a robot body shape of the feature path, as `feature_pairs`
    reads it for the band weight κ of a ball's switch-safe bound (`Shape.region_boundaries`):
    a box's half sides [m]; a capsule's or cylinder's half-length and radius [m]; a mesh
    (κ = 0). None for another shape (the reference path)."""
    size = np.zeros(4)
    if type(shape) is Box:
        size[:3] = shape.half
        return BODY_BOX, size
    if type(shape) is Capsule or type(shape) is Cylinder:
        size[0], size[1] = 0.5 * shape.length, shape.radius
        return (BODY_CAPSULE if type(shape) is Capsule else BODY_CYLINDER), size
    if type(shape) is ConvexMesh or type(shape) is Mesh:
        return BODY_MESH, size
    return None
