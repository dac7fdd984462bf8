"""The features holding the closest points of two shapes, as Coal found them (the feature
path's robot body a against obstacle b, `FeaturePath._closest_features`): each side's
`Shape.classify` (the other point's Voronoi region when the shapes are apart), then
`reduce_pair` where the pair has no closed form. Every convex shape is classified in one
compiled call (`pair_features`); the pairs with a triangle mesh keep the reference in the
same call."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from invqp import kernels
from invqp.constraints.pairs.feature_distance import ALIGNED, EXACT_PAIRS, PARALLEL, reduce_pair
from invqp.constraints.pairs.shape_codes import shape_code
from invqp.geometry import ConvexMesh, Shape
from invqp.geometry.features import LINE, POINT, TOLERANCE, LocalFeature, MeshPlanes, core_point

Array = NDArray[np.float64]

#: the kernel's code of a convex mesh (after shape_codes' closed-form shapes)
CONVEX = 5


class PairFeatures(NamedTuple):
    """The two features of k pairs, each in its shape's frame.

    Attributes:
        kind: (k, 2) the features' kinds (a, b): POINT, LINE, PLANE or CIRCLE.
        point_a, point_b: (k, 3) a point of each core [m] (`LocalFeature.point`).
        dir_a, dir_b: (k, 3) each line's direction, plane's normal or circle's axis (0 for
            a point).
        circle: (k, 2) the circles' radii [m] (0 for other kinds).
        radius: (k,) the two radii around the cores, summed [m].
    """

    kind: NDArray[np.int64]
    point_a: Array
    point_b: Array
    dir_a: Array
    dir_b: Array
    circle: Array
    radius: Array


def empty_pair_features(k: int) -> PairFeatures:
    """Room for the features of k pairs (directions and circles zero)."""
    return PairFeatures(
        np.empty((k, 2), np.int64),
        np.empty((k, 3)),
        np.empty((k, 3)),
        np.zeros((k, 3)),
        np.zeros((k, 3)),
        np.zeros((k, 2)),
        np.empty(k),
    )


def fill_rows(
    outputs: Sequence[NDArray[np.generic]],
    rows: NDArray[np.int_],
    reference: Callable[[], Sequence[NDArray[np.generic]]],
) -> None:
    """Where a kernel left `rows` to its reference (triangle meshes, touching shapes):
    each output's rows set to the reference's answer for them (`reference()`, called
    only when there are rows to fill)."""
    if len(rows):
        for mine, theirs in zip(outputs, reference(), strict=True):
            mine[rows] = theirs


def _ranges(counts: NDArray[np.int64]) -> NDArray[np.int64]:
    """(first, count) of consecutive blocks of the given sizes, (m, 2)."""
    first = np.concatenate(([0], np.cumsum(counts)[:-1])) if len(counts) else counts
    return np.ascontiguousarray(np.column_stack((first, counts)), dtype=np.int64)


def _stacked(blocks: list[Array], empty: tuple[int, ...]) -> Array:
    """The blocks one after the other (C-contiguous), or an empty array of shape `empty`."""
    return np.ascontiguousarray(np.concatenate(blocks) if blocks else np.zeros(empty))


class PairClassifier:
    """Classifies the closest points of pairs of the shapes `shapes_a` (robot bodies) and
    `shapes_b` (obstacles); `planes_a`, `planes_b`: their hull planes (convex meshes, else
    None)."""

    def __init__(
        self,
        shapes_a: Sequence[Shape],
        shapes_b: Sequence[Shape],
        planes_a: Sequence[MeshPlanes | None],
        planes_b: Sequence[MeshPlanes | None],
    ) -> None:
        self.shapes = [*shapes_a, *shapes_b]
        self.planes = [*planes_a, *planes_b]
        self.first_b = len(shapes_a)
        S = len(self.shapes)
        #: the shapes as the kernels read them (a's, then b's): the codes of `shape_code`
        #: and CONVEX, their sizes, and the convex meshes' indices into `hull_tables` (-1)
        self.code = np.zeros(S, np.int64)
        self.size = np.zeros((S, 4))
        self.mesh = np.full(S, -1, np.int64)
        #: shapes the kernels do not know (triangle meshes): their pairs take the reference
        self.open = np.zeros(S, bool)
        hulls: list[MeshPlanes] = []  # the convex meshes' planes, by the kernel's mesh index
        for s, (shape, planes) in enumerate(zip(self.shapes, self.planes, strict=True)):
            code = shape_code(shape)
            if code is not None:
                self.code[s], self.size[s] = code
            elif type(shape) is ConvexMesh and planes is not None:
                self.code[s], self.mesh[s] = CONVEX, len(hulls)
                hulls.append(planes)
            else:
                self.open[s] = True
        plane_count = np.array([len(h.offsets) for h in hulls], np.int64)
        vertex_count = np.array([len(h.vertices) for h in hulls], np.int64)
        #: the convex meshes' hulls as the kernels read them: m, plane_range, p, normals,
        #: offsets, vertex_range, nv, vertices (invqp/kernels/_kernel.c, `Hulls`)
        self.hull_tables = (
            len(hulls),
            _ranges(plane_count),
            int(plane_count.sum()),
            _stacked([h.normals for h in hulls], (0, 3)),
            _stacked([h.offsets for h in hulls], (0,)),
            _ranges(vertex_count),
            int(vertex_count.sum()),
            _stacked([h.vertices for h in hulls], (0, 3)),
        )

    def classify(
        self,
        a: NDArray[np.int_],
        b: NDArray[np.int_],
        witness_a: Array,
        witness_b: Array,
        apart: NDArray[np.bool_],
        triangles: NDArray[np.int_],
        rotation_a: Array,
        rotation_b: Array,
    ) -> PairFeatures:
        """The features of the k pairs (shape a[i] of shapes_a, b[i] of shapes_b).

        Args:
            witness_a: (k, 2, 3) both closest points (a's, b's) in a's frame [m].
            witness_b: (k, 2, 3) the same points in b's frame [m].
            apart: (k,) the shapes do not overlap.
            triangles: (k, 2) the triangle of each side a triangle mesh's point lies on
                (Coal's b1, b2; read for triangle meshes only).
            rotation_a, rotation_b: (k, 3, 3) the shapes' world orientations.
        """
        args: tuple[Any, ...] = (
            a, b, witness_a, witness_b, apart, triangles, rotation_a, rotation_b,
        )  # fmt: skip
        shape_b = np.asarray(b, np.int64) + self.first_b
        open_pair = self.open[a] | self.open[shape_b]
        kernel = kernels.compiled_for("pair_features", convex=not bool(open_pair.all()))
        if kernel is None:
            return self.classify_reference(*args)
        out = empty_pair_features(len(a))
        kernel(
            len(a),
            self.code,
            self.size,
            self.mesh,
            np.ascontiguousarray(a, np.int64),
            shape_b,
            np.ascontiguousarray(witness_a),
            np.ascontiguousarray(witness_b),
            np.ascontiguousarray(apart, bool),
            np.ascontiguousarray(rotation_a),
            np.ascontiguousarray(rotation_b),
            *self.hull_tables,
            TOLERANCE,
            PARALLEL,
            ALIGNED,
            *out,
        )
        left = np.nonzero(open_pair)[0]  # triangle meshes: the reference, in the same call
        fill_rows(out, left, lambda: self.classify_reference(*(x[left] for x in args)))
        return out

    def classify_reference(
        self,
        a: NDArray[np.int_],
        b: NDArray[np.int_],
        witness_a: Array,
        witness_b: Array,
        apart: NDArray[np.bool_],
        triangles: NDArray[np.int_],
        rotation_a: Array,
        rotation_b: Array,
    ) -> PairFeatures:
        """`classify` by each shape's `classify` and `reduce_pair` (the NumPy reference of
        the `pair_features` kernel; every shape)."""
        out = empty_pair_features(len(a))
        kind, point_a, point_b, dir_a, dir_b, circle, radius = out
        pairs = zip(np.asarray(a).tolist(), np.asarray(b).tolist(), strict=True)
        for i, (sa, bi) in enumerate(pairs):
            sb = self.first_b + bi
            x_a, x_b = witness_a[i, 0], witness_b[i, 1]
            is_apart = bool(apart[i])
            fa = self.shapes[sa].classify(
                x_a,
                self.planes[sa],
                witness_a[i, 1] if is_apart else None,
                triangle=int(triangles[i, 0]),
            )
            fb = self.shapes[sb].classify(
                x_b,
                self.planes[sb],
                witness_b[i, 0] if is_apart else None,
                triangle=int(triangles[i, 1]),
            )
            if fa.kind == LINE or (fa.kind, fb.kind) not in EXACT_PAIRS:
                gap = rotation_a[i] @ (witness_a[i, 1] - witness_a[i, 0]) if is_apart else None
                red_a, red_b = reduce_pair(
                    fa.kind,
                    fb.kind,
                    rotation_a[i] @ fa.direction,
                    rotation_b[i] @ fb.direction,
                    gap,
                )
                if red_a:
                    fa = LocalFeature(POINT, core_point(fa, x_a), fa.direction, fa.radius)
                if red_b:
                    fb = LocalFeature(POINT, core_point(fb, x_b), fb.direction, fb.radius)
            kind[i] = fa.kind, fb.kind
            point_a[i], point_b[i] = fa.point, fb.point
            if fa.kind != POINT:
                dir_a[i] = fa.direction
            if fb.kind != POINT:
                dir_b[i] = fb.direction
            circle[i] = fa.circle_radius, fb.circle_radius
            radius[i] = fa.radius + fb.radius
        return out
