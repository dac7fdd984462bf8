"""The obstacle shapes whose closest feature to a point has a closed form, as the compiled
pair kernels read them (`sphere_features` in invqp/kernels/_kernel.c): a code and four
numbers per shape."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from invqp.geometry import Box, Capsule, HalfSpace, Shape, Sphere

Array = NDArray[np.float64]

#: the kernel's shape codes
SPHERE, HALFSPACE, BOX, CAPSULE = 0, 1, 2, 3


def shape_code(shape: Shape) -> tuple[int, Array] | None:
    """(code, size (4,)) of a closed-form obstacle shape, None for the others (cylinders,
    meshes: the reference path). size: a sphere's radius [m]; a half-space's unit normal
    (its frame) and offset [m]; a box's half sides [m]; a capsule's core half-length and
    radius [m]."""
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
    if type(shape) is Capsule:
        size[0], size[1] = 0.5 * shape.length, shape.radius
        return CAPSULE, size
    return None
