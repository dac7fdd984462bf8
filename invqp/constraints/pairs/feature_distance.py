"""Distances between moving features (point, line, plane, circle) as exact time jets.

Each feature is given by world jets of a point and a unit direction (line direction, plane
normal, circle axis), so rotating robot features (a capsule's core, a box face or edge) and
translating obstacle features are treated alike; the formulas are written with the jet
operations of `jets.py`, which makes every derivative and the input row exact:

* point–point: d = ‖x − y‖;
* point–line: d = ‖c − (aᵀc) a‖, c = x − y (the foot of the perpendicular moves along the
  line and the line turns);
* point–plane: d = nᵀ(x − y) (signed; n the plane's outward normal);
* line–line: d = s mᵀc, m = a×b/‖a×b‖ (the common normal of two moving lines; s = ±1
  makes d the separation);
* point–circle: d = √((ρ − R)² + z²), z = aᵀc, ρ = ‖c − z a‖.

Pairs not in this list are parallel (line–plane, plane–plane, parallel lines: the closest
points are not unique and d has a kink where they stop being parallel) or have no closed
form (circle–line, circle–plane, circle–circle); `reduce_pair` replaces the feature of
higher dimension by its closest point, held fixed on its body (exact d and ḋ).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from invqp.constraints.pairs import jets
from invqp.constraints.pairs.jets import Jet
from invqp.geometry.features import CIRCLE, LINE, PLANE, POINT
from invqp.robot.kinematics import _cross

Array = NDArray[np.float64]

#: (kind a, kind b) with an exact closed form
EXACT_PAIRS = {
    (POINT, POINT),
    (POINT, LINE),
    (LINE, POINT),
    (POINT, PLANE),
    (PLANE, POINT),
    (LINE, LINE),
    (POINT, CIRCLE),
    (CIRCLE, POINT),
}

#: |a × b| below this: two lines are treated as parallel
PARALLEL = 1e-6
#: two lines' closed form holds where the closest points' gap is along their common normal
#: m: |mᵀgap| ≥ (1 − ALIGNED) ‖gap‖ (else the feet of the common perpendicular lie off the
#: segments — nearly parallel edges — and the lines' distance is too small)
ALIGNED = 1e-3


def reduce_pair(
    kind_a: int, kind_b: int, dir_a: Array, dir_b: Array, gap: Array | None = None
) -> tuple[bool, bool]:
    """Which of the two features to replace by its closest point: (reduce a, reduce b).

    Lines are reduced (a) when parallel, |a × b| < PARALLEL, or when `gap` (the closest
    points' difference b − a [m], world; None when the shapes overlap) is not along their
    common normal (ALIGNED): the distance of the infinite lines, never more than the
    segments', is then not theirs. Against a plane the other feature is reduced (a point
    against the plane keeps its normal); otherwise the circle."""
    pair = (kind_a, kind_b)
    if pair == (LINE, LINE):
        w = np.asarray(_cross(dir_a, dir_b), dtype=float)
        norm = float(np.linalg.norm(w))
        if norm < PARALLEL:
            return True, False
        if gap is not None:
            along = abs(float(w @ gap)) / norm
            return bool(along < (1.0 - ALIGNED) * float(np.linalg.norm(gap))), False
        return False, False
    if pair in EXACT_PAIRS:
        return False, False
    if kind_a == PLANE:
        return kind_b == PLANE, kind_b != PLANE
    if kind_b == PLANE:
        return True, False
    return kind_a == CIRCLE, kind_a != CIRCLE


def point_point(x: Jet, y: Jet) -> Jet:
    return jets.norm(jets.sub(x, y))


def point_line(x: Jet, y: Jet, a: Jet) -> Jet:
    c = jets.sub(x, y)
    perp = jets.sub(c, jets.mul(jets.dot(a, c), a))
    return jets.norm(perp)


def point_plane(x: Jet, y: Jet, n: Jet) -> Jet:
    return jets.dot(n, jets.sub(x, y))


def line_line(x: Jet, a: Jet, y: Jet, b: Jet, sign: Array) -> Jet:
    w = jets.cross(a, b)
    m = jets.mul(jets.reciprocal(jets.norm(w)), w)
    return jets.scale(sign, jets.dot(m, jets.sub(x, y)))


def point_circle(x: Jet, centre: Jet, axis: Jet, radius: Array) -> Jet:
    c = jets.sub(x, centre)
    z = jets.dot(axis, c)
    rho = jets.norm(jets.sub(c, jets.mul(z, axis)))
    rho.d[:, 0] -= radius  # ρ − R: a constant shift
    return jets.sqrt(jets.add(jets.mul(rho, rho), jets.mul(z, z)))


def line_line_sign(a: Array, b: Array, normal: Array) -> Array:
    """s (k,) of `line_line` for lines of directions a, b (k, 3): s m points from the
    second line towards the first, `normal` (k, 3) from the first towards the second."""
    m = _cross(a, b)
    return np.where((m * normal).sum(axis=1) <= 0.0, 1.0, -1.0)


def feature_distance(
    kind_a: int,
    kind_b: int,
    point_a: Jet,
    dir_a: Jet,
    point_b: Jet,
    dir_b: Jet,
    circle_a: Array,
    circle_b: Array,
    sign: Array,
) -> Jet:
    """Core distance jets of k pairs that all have the kinds (kind_a, kind_b).

    `sign`: line–line orientation (`line_line_sign`); `circle_a`, `circle_b`: circle radii."""
    pair = (kind_a, kind_b)
    if pair == (POINT, POINT):
        return point_point(point_a, point_b)
    if pair == (POINT, LINE):
        return point_line(point_a, point_b, dir_b)
    if pair == (LINE, POINT):
        return point_line(point_b, point_a, dir_a)
    if pair == (POINT, PLANE):
        return point_plane(point_a, point_b, dir_b)
    if pair == (PLANE, POINT):
        return point_plane(point_b, point_a, dir_a)
    if pair == (LINE, LINE):
        return line_line(point_a, dir_a, point_b, dir_b, sign)
    if pair == (POINT, CIRCLE):
        return point_circle(point_a, point_b, dir_b, circle_b)
    if pair == (CIRCLE, POINT):
        return point_circle(point_b, point_a, dir_a, circle_a)
    raise ValueError(f"no closed form for the feature pair {pair}")  # pragma: no cover


def normal_to_point(kind_a: int, point_a: Jet, dir_a: Jet, circle_a: Array, b: Jet) -> Jet:
    """Unit normal jets from the features (kind_a) of k pairs to points b: the gradient of
    their distance with respect to b."""
    if kind_a == PLANE:
        return dir_a
    c = jets.sub(b, point_a)
    if kind_a == LINE:
        c = jets.sub(c, jets.mul(jets.dot(dir_a, c), dir_a))
    elif kind_a == CIRCLE:
        z = jets.dot(dir_a, c)
        radial = jets.sub(c, jets.mul(z, dir_a))
        shrink = jets.scale(circle_a, jets.reciprocal(jets.norm(radial)))
        c = jets.sub(c, jets.mul(shrink, radial))
    return jets.mul(jets.reciprocal(jets.norm(c)), c)


def body_frame_curvature_free(
    normal: Jet, b: Jet, origin: Jet, axes: list[Jet]
) -> tuple[Array, Array]:
    """d̈′ and d⃛′ (k, 2) of a point b against a moving convex body, and the point's
    coordinates y (k, N + 1, 3) in the body's frame (y_i = r_iᵀ(b − o), r_i the body's
    axes): with n the unit normal, d̈′ = Σ (r_iᵀn) ÿ_i and d⃛′ its time derivative (the
    curvature term ẏᵀ∇²φẏ ≥ 0 of d̈ = ∇φᵀÿ + ẏᵀ∇²φẏ left out)."""
    rel = jets.sub(b, origin)
    out = np.zeros((b.d.shape[0], 2))
    y = np.empty(b.d.shape)
    for i, r in enumerate(axes):
        yi = jets.dot(r, rel)
        nb = jets.dot(r, normal)
        y[:, :, i] = yi.d
        out[:, 0] += nb.d[:, 0] * yi.d[:, 2]
        out[:, 1] += nb.d[:, 1] * yi.d[:, 2] + nb.d[:, 0] * yi.d[:, 3]
    return out, y
