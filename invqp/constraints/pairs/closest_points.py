"""The closest points of the feature path's pairs (robot body a, obstacle b): GJK in one
compiled call for every pair of convex shapes that are apart (`convex_distance`), Coal
for the rest (triangle meshes, overlapping shapes) and as the reference."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, NamedTuple

import coal
import numpy as np
from numpy.typing import NDArray

from invqp import kernels
from invqp.constraints.pairs.pair_features import PairClassifier, fill_rows

Array = NDArray[np.float64]


class Witnesses(NamedTuple):
    """The closest points of k pairs.

    Attributes:
        points: (k, 2, 3) the point on a and the point on b, in the world [m].
        normal: (k, 3) the unit normal from a towards b.
        apart: (k,) the shapes do not touch (distance > 0).
        triangles: (k, 2) each side's triangle holding its point (triangle meshes, Coal's
            b1 and b2; 0 for the other shapes).
    """

    points: Array
    normal: Array
    apart: NDArray[np.bool_]
    triangles: NDArray[np.int64]


class ClosestPoints:
    """Finds the closest points of pairs of the classifier's shapes (a: robot bodies, b:
    obstacles); `coal_a`, `coal_b`: their Coal geometries; `triangles_a`: which a's are
    triangle meshes (Coal reports their triangle in b2, else b1)."""

    def __init__(
        self,
        classifier: PairClassifier,
        coal_a: Sequence[coal.CollisionGeometry],
        coal_b: Sequence[coal.CollisionGeometry],
        triangles_a: Sequence[bool],
    ) -> None:
        self.classifier = classifier
        self.coal_a, self.coal_b = list(coal_a), list(coal_b)
        self.triangles_a = list(triangles_a)

    def find(
        self,
        a: NDArray[np.int_],
        b: NDArray[np.int_],
        rotation_a: Array,
        centre_a: Array,
        rotation_b: Array,
        centre_b: Array,
    ) -> Witnesses:
        """The closest points of the k pairs (shape a[i] of the a's placed at rotation_a[i]
        (3, 3), centre_a[i] [m]; b[i] of the b's at rotation_b[i], centre_b[i])."""
        c = self.classifier
        args: tuple[Any, ...] = (a, b, rotation_a, centre_a, rotation_b, centre_b)
        shape_b = np.asarray(b, np.int64) + c.first_b
        convex = ~(c.open[a] | c.open[shape_b])
        kernel = kernels.compiled_for("convex_distance", convex=bool(convex.any()))
        if kernel is None:
            return self.find_reference(*args)
        k = len(a)
        points, normal = np.empty((k, 2, 3)), np.empty((k, 3))
        distance, found = np.empty(k), np.empty(k, bool)
        kernel(
            k,
            c.code,
            c.size,
            c.mesh,
            np.ascontiguousarray(a, np.int64),
            shape_b,
            np.ascontiguousarray(rotation_a),
            np.ascontiguousarray(centre_a),
            np.ascontiguousarray(rotation_b),
            np.ascontiguousarray(centre_b),
            *c.hull_tables,
            points,
            normal,
            distance,
            found,
        )
        out = Witnesses(points, normal, found.copy(), np.zeros((k, 2), np.int64))
        left = np.nonzero(~(convex & found))[0]  # triangle meshes, touching shapes: Coal
        fill_rows(out, left, lambda: self.find_reference(*(x[left] for x in args)))
        return out

    def find_reference(
        self,
        a: NDArray[np.int_],
        b: NDArray[np.int_],
        rotation_a: Array,
        centre_a: Array,
        rotation_b: Array,
        centre_b: Array,
    ) -> Witnesses:
        """`find` by one Coal query per pair (every shape; the reference of the
        `convex_distance` kernel)."""
        req = coal.DistanceRequest()
        found: list[tuple[object, object, object, bool, tuple[int, int]]] = []
        pairs = zip(np.asarray(a).tolist(), np.asarray(b).tolist(), strict=True)
        for i, (ai, bi) in enumerate(pairs):
            res = coal.DistanceResult()  # fresh: Coal prunes with a reused result's distance
            coal.distance(
                self.coal_a[ai],
                coal.Transform3s(rotation_a[i], centre_a[i]),
                self.coal_b[bi],
                coal.Transform3s(rotation_b[i], centre_b[i]),
                req,
                res,
            )
            found.append(
                (
                    res.getNearestPoint1(),
                    res.getNearestPoint2(),
                    res.normal,
                    res.min_distance > 0.0,  # then each point's Voronoi region names the other's
                    # Coal reports one BVH's triangle in b1, wherever it sits
                    (res.b1, res.b2 if self.triangles_a[ai] else res.b1),
                )
            )
        k = len(found)
        out = Witnesses(
            np.empty((k, 2, 3)), np.empty((k, 3)), np.empty(k, bool), np.empty((k, 2), np.int64)
        )
        if found:
            w1, w2, nrm, apart, tri = zip(*found, strict=True)
            out.points[:, 0], out.points[:, 1] = w1, w2
            out.normal[:], out.apart[:], out.triangles[:] = nrm, apart, tri
        return out
