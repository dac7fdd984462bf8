"""Every entry point of the compiled kernels (invqp/kernels/_kernel.c) refuses bad arguments with a
Python exception: a wrong arity, sizes, types or layouts, counts that overflow (2**61),
negative counts, more joints than the fixed buffers hold, non-finite floats, a γ that is not
finite and negative, out-of-range indices, read-only or overlapping outputs.

The calls run in a child process (this file run as a script, one process per entry point),
so that a crash of the kernel is a failing test naming the case, not a dead test run."""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

Args = list[Any]
# a case: (name, arguments, the exception types accepted, a text the message must contain)
Case = tuple[str, Args, tuple[str, ...], str]
HUGE = 2**61  # count * 8 bytes overflows Py_ssize_t: the size check must not wrap
VALUE = ("ValueError",)
OVERFLOW = ("OverflowError",)
TOO_LARGE = ("OverflowError", "ValueError")  # beyond memory, or beyond a count's bound


def _chain(n: int) -> Args:
    """parent, kind, jR, jt, axis of a serial chain of n revolute joints about z."""
    return [
        np.arange(-1, n - 1, dtype=np.int64),
        np.zeros(n, np.int64),
        np.tile(np.eye(3), (n, 1, 1)),
        np.tile([0.0, 0.0, 0.1], (n, 1)),
        np.tile([0.0, 0.0, 1.0], (n, 1)),
    ]


def _frames(F: int, n: int, degree: int) -> Args:
    """position, rotation, lin, ang, input_lin, input_ang of F frames (frame_jets' outputs)."""
    o = degree + 2
    rng = np.random.default_rng(1)
    return [
        rng.standard_normal((F, 3)),
        np.tile(np.eye(3), (F, 1, 1)),
        rng.standard_normal((F, o, 3)),
        rng.standard_normal((F, o, 3)),
        rng.standard_normal((F, 3, n)),
        rng.standard_normal((F, 3, n)),
    ]


def frame_jets(n: int = 3) -> Args:
    """Valid arguments of frame_jets (F = 2 frames, degree 1)."""
    F, degree = 2, 1
    q = np.linspace(0.1, 0.5, n)
    return [
        n, F, degree, q, q.copy(), q.copy(), q.copy(), *_chain(n),
        np.tril(np.ones((n, n))), np.array([0, n], np.int64), np.tile(np.eye(3), (F, 1, 1)),
        np.zeros((F, 3)), np.ones((F, n)), np.eye(n),
        *[np.empty_like(a) for a in _frames(F, n, degree)],
    ]  # fmt: skip


def frame_motion(n: int = 3) -> Args:
    """Valid arguments of frame_motion (F = 2 frames)."""
    F = 2
    q = np.linspace(0.1, 0.5, n)
    return [
        n, F, q, q.copy(), *_chain(n), np.array([1, n], np.int64), np.tile(np.eye(3), (F, 1, 1)),
        np.zeros((F, 3)), np.ones((F, n)), np.empty((F, 3)), np.empty((F, 3, n)),
        np.empty((F, 3, n)),
    ]  # fmt: skip


def sphere_pairs(n: int = 3) -> Args:
    """Valid arguments of sphere_pairs (k = 3 pairs, 2 frames, 2 obstacles, degree 1)."""
    k, degree, od = 3, 1, 4
    obs = np.random.default_rng(2).standard_normal((2, od, 3))
    return [
        n, k, degree, *_frames(2, n, degree), np.array([0, 1, 1], np.int64), np.zeros((k, 3)),
        obs, np.array([0, 1, 0], np.int64), np.empty((k, od)), np.empty((k, n)), np.ones(k),
    ]  # fmt: skip


def capsule_balls(n: int = 3) -> Args:
    """Valid arguments of capsule_balls (k = 3 pairs, 2 frames, 2 obstacles, degree 1)."""
    k, degree, od = 3, 1, 4
    obs = np.random.default_rng(3).standard_normal((2, od, 3))
    return [
        n, k, degree, *_frames(2, n, degree), np.array([0, 1, 1], np.int64), np.zeros((k, 3)),
        np.tile([0.0, 0.0, 1.0], (k, 1)), np.full(k, 0.1), np.full(k, 0.05), obs,
        np.array([0, 1, 0], np.int64), np.empty((k, od)), np.empty((k, n)),
        np.empty(k, np.int64),
    ]  # fmt: skip


def _tetra_hull() -> Args:
    """m, plane_range, p, normals, offsets, vertex_range, nv, vertices of one convex mesh
    (the unit tetrahedron's hull), as the pair kernels read them."""
    tetra = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    normals = np.array([[-1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 1.0, 1.0]])
    normals[3] /= np.sqrt(3.0)
    offsets = np.array([0.0, 0.0, 0.0, 1 / np.sqrt(3.0)])
    ranges = np.array([[0, 4]], np.int64)
    return [1, ranges, 4, normals, offsets, ranges.copy(), 4, tetra]


def sphere_features(n: int = 3) -> Args:
    """Valid arguments of sphere_features (k = 3 pairs, 2 frames, a box, a cylinder and a
    convex mesh, degree 1, switch-safe)."""
    k, degree, od = 3, 1, 4
    obs = np.random.default_rng(6).standard_normal((3, od, 3))
    return [
        n, k, degree, *_frames(2, n, degree), np.array([0, 1, 1], np.int64), np.zeros((k, 3)),
        obs, np.array([0, 1, 2], np.int64), np.array([2, 4, 5], np.int64),
        np.array([[0.1, 0.2, 0.3, 0.0], [0.2, 0.05, 0.0, 0.0], [0.0] * 4]),
        np.tile(np.eye(3), (3, 1, 1)), np.array([-1, -1, 0], np.int64), *_tetra_hull(), 1e-6,
        True, 0.03, np.empty((k, od)), np.empty((k, n)), np.empty(k),
    ]  # fmt: skip


def self_pairs(n: int = 3) -> Args:
    """Valid arguments of self_pairs (k = 2 pairs of a capsule and a sphere, 2 frames,
    degree 1)."""
    k, degree, od = 2, 1, 4
    axis = np.tile([0.0, 0.0, 1.0], (k, 1))
    return [
        n, k, degree, *_frames(2, n, degree), np.array([0, 1], np.int64), np.zeros((k, 3)), axis,
        np.full(k, 0.1), np.array([1, 0], np.int64), np.ones((k, 3)), axis.copy(), np.zeros(k),
        np.full(k, 0.05), np.empty((k, od)), np.empty((k, n)), np.empty((k, 2), np.int64),
    ]  # fmt: skip


def self_features(n: int = 3) -> Args:
    """Valid arguments of self_features (k = 3 pairs: line-point, plane-point, point-circle;
    2 frames, degree 1)."""
    k, degree = 3, 1
    unit = np.tile([0.0, 0.0, 1.0], (k, 1))
    return [
        n, k, degree, *_frames(2, n, degree), np.array([0, 1, 1], np.int64),
        np.array([1, 0, 0], np.int64), np.array([[1, 0], [2, 0], [0, 3]], np.int64),
        np.full((k, 3), 0.1), unit, np.ones((k, 3)), unit.copy(), np.full((k, 2), 0.05),
        np.ones(k), np.empty((k, degree + 3)), np.empty((k, n)),
    ]  # fmt: skip


def feature_pairs(n: int = 3) -> Args:
    """Valid arguments of feature_pairs (k = 3 pairs: line-point with a box's bound, plane-
    point, point-circle; 2 frames, degree 1)."""
    k, degree = 3, 1
    unit = np.tile([0.0, 0.0, 1.0], (k, 1))
    return [
        n, k, degree, *_frames(2, n, degree), np.array([0, 1, 1], np.int64),
        np.array([[1, 0], [2, 0], [0, 3]], np.int64), np.full((k, 3), 0.1), unit,
        np.ones((k, 3)), unit.copy(), np.zeros((k, degree + 2, 3)), np.full((k, 2), 0.05),
        np.ones(k), np.array([2, -1, 5], np.int64), np.full((k, 4), 0.1), np.zeros((k, 3)),
        np.tile(np.eye(3), (k, 1, 1)), 0.03, np.empty((k, degree + 3)), np.empty((k, n)),
    ]  # fmt: skip


def invariance_rows(k: int = 4) -> Args:
    """Valid arguments of invariance_rows (k rows of relative degree 2, lookahead on)."""
    r = 2
    d = np.random.default_rng(4).standard_normal((k, r))
    taylor = np.array([1.0, 2e-3, 2e-6])
    return [
        k, r, True, d, d.copy(), np.ones(k), np.full(k, -5.0), taylor, np.empty(k),
        np.empty(k, bool), np.empty(k),
    ]  # fmt: skip


def policy_blocks(n: int = 3) -> Args:
    """Valid arguments of policy_blocks (augmented, lookahead on, a margin: a constraint of
    relative degree 2 and one on the input, 2 rows each)."""
    rng = np.random.default_rng(5)
    terms = [
        (rng.standard_normal((2, 2)), rng.standard_normal((2, n)), rng.standard_normal(2)),
        (np.zeros((2, 0)), rng.standard_normal((2, n)), rng.standard_normal(2)),
    ]
    K = 4
    return [
        terms, np.array([[2, 0, 2], [0, 2, 4]], np.int64), n, 1, True, np.ones(n),
        np.full(K, -5.0), np.array([2e-3**i for i in range(8)]), np.full(n, 0.5),
        np.empty((K, n)), np.empty(K), np.empty(K), np.empty(K), np.empty(K, bool),
        np.empty(K), np.empty(K), np.empty(K, bool), np.empty(2, np.int64), 2.0, 1e-3,
    ]  # fmt: skip


def _policy_blocks_cases(args: Args) -> list[Case]:
    """terms that are not a sequence or not one per block, a block's rows beyond the K
    rows or reversed, a braking below 1 or a restoration scale not positive, γ not finite
    and negative, a Taylor coefficient not positive."""
    bad_blocks = [
        ("stop beyond K", [[2, 0, 2], [0, 2, 5]]),
        ("start negative", [[2, -1, 2], [0, 2, 4]]),
        ("stop before start", [[2, 2, 1], [0, 2, 4]]),
        ("r negative", [[-1, 0, 2], [0, 2, 4]]),
    ]
    out: list[Case] = [
        ("terms not a sequence", _with(args, 0, 3), ("TypeError",), "sequence"),
        ("one term too few", _with(args, 0, args[0][:1]), VALUE, "one per block"),
    ]
    for name, rows in bad_blocks:
        case = _with(args, 1, np.array(rows, np.int64))
        out.append((f"blocks: {name}", case, VALUE, "expected (r >= 0"))
    for name, at, bad in (("braking 0.5", 18, 0.5), ("restore scale 0", 19, 0.0)):
        out.append((name, _with(args, at, bad), VALUE, "expected a finite braking >= 1"))
    return out + _gamma_taylor_cases(args, 6, 7)


def _gamma_taylor_cases(args: Args, at_gamma: int, at_taylor: int) -> list[Case]:
    """γ (at `at_gamma`) not finite and negative, a Taylor coefficient not positive."""
    out: list[Case] = []
    for bad in (np.nan, np.inf, -np.inf, 0.0, 1.0):
        gamma = args[at_gamma].copy()
        gamma[-1] = bad
        out.append((f"gamma = {bad}", _with(args, at_gamma, gamma), VALUE, "gamma"))
    taylor = args[at_taylor].copy()
    taylor[1] = 0.0
    out.append(("taylor[1] = 0", _with(args, at_taylor, taylor), VALUE, "taylor"))
    return out


def impedance_at(n: int = 3) -> Args:
    """Valid arguments of impedance_at (order 1, null space on, inertial damping)."""
    q = np.linspace(0.1, 0.5, n)
    return [
        n, 1, True, 2.0, q, q.copy(), q.copy(), *_chain(n), n, np.array([0.0, 0.0, 0.1]),
        np.ones(n), np.array([0.3, 0.0, 0.5]), np.ones(n), np.ones(n), np.eye(n), np.zeros((n, n)),
        np.zeros(n), np.full(3, 100.0), np.full(3, 10.0), np.ones(n), np.ones(n), np.ones(n),
        np.empty((2, n)), np.empty((n, n)), np.empty((n, n)), np.empty(6 * n + 3),
    ]  # fmt: skip


def implicit_nominal(n: int = 3) -> Args:
    """Valid arguments of implicit_nominal."""
    return [n, 1.01, 0.002, np.eye(n), np.eye(n), np.ones(n), np.empty(n)]


def qp_fast(n: int = 8) -> Args:
    """Valid arguments of qp_fast (k = 2 rows, W⁻¹ read)."""
    k = 2
    G = np.random.default_rng(5).standard_normal((k, n))
    return [
        n, k, G, -np.ones(k), np.ones(n), np.eye(n), False, 1e-9, 1e-9, 1e-9, np.empty(k),
        np.empty(n),
    ]  # fmt: skip


def _bodies(n: int) -> Args:
    """body (n, 14) and gravity (3,) of the estimation kernels: 1 kg bodies, centre of mass
    5 cm along x, unit inertia, no armature."""
    body = np.zeros((n, 14))
    body[:, 0], body[:, 1], body[:, 4:13] = 1.0, 0.05, np.eye(3).ravel()
    return [body, np.array([0.0, 0.0, -9.81])]


def extended_state_step(n: int = 3) -> Args:
    """Valid arguments of extended_state_step."""
    q = np.linspace(0.1, 0.5, n)
    return [
        n, *_chain(n), *_bodies(n), np.zeros(n), np.array([0.3, 20.0, 500.0]), 0.002, q,
        np.ones(n), np.array([q, q, q]), np.zeros(n), np.zeros(n),
    ]  # fmt: skip


def momentum_step(n: int = 3) -> Args:
    """Valid arguments of momentum_step (a torque given: the full update, order 1)."""
    q = np.linspace(0.1, 0.5, n)
    return [
        n, *_chain(n), *_bodies(n), np.zeros(n), 100.0, 0.002, 1, q, np.ones(n), np.zeros(n),
        np.zeros((2, n)), np.zeros(n), np.zeros(n), np.zeros(n),
    ]  # fmt: skip


def sensing_predict(n: int = 3) -> Args:
    """Valid arguments of sensing_predict (k = 2 cycles of m = 2 coefficients, a new
    sample's acceleration, the lag added)."""
    k, m = 2, 2
    q = np.linspace(0.1, 0.5, n)
    return [
        n, k, m, *_chain(n), *_bodies(n), np.zeros(n), np.ones((k, m, n)), np.zeros(n), 0.002,
        0.3, 0.001, np.ones(n), True, np.zeros(n), q, q.copy(),
    ]  # fmt: skip


def pair_features() -> Args:
    """Valid arguments of pair_features (k = 3 pairs of 6 shapes, one a convex mesh: a
    tetrahedron's 4 planes and vertices)."""
    k = 3
    code = np.array([3, 2, 5, 0, 1, 4], np.int64)
    mesh = np.array([-1, -1, 0, -1, -1, -1], np.int64)
    witness = np.random.default_rng(6).standard_normal((k, 2, 3))
    return [
        k, code, np.full((6, 4), 0.1), mesh, np.array([0, 1, 2], np.int64),
        np.array([3, 4, 5], np.int64), witness, witness.copy(), np.ones(k, bool),
        np.tile(np.eye(3), (k, 1, 1)), np.tile(np.eye(3), (k, 1, 1)), *_tetra_hull(), 1e-6,
        1e-6, 1e-3, np.empty((k, 2), np.int64), np.empty((k, 3)), np.empty((k, 3)),
        np.empty((k, 3)), np.empty((k, 3)), np.empty((k, 2)), np.empty(k),
    ]  # fmt: skip


def convex_distance() -> Args:
    """Valid arguments of convex_distance (k = 3 pairs of 6 shapes: capsule-ball, box-half-
    space, mesh-cylinder)."""
    k = 3
    code = np.array([3, 2, 5, 0, 1, 4], np.int64)
    mesh = np.array([-1, -1, 0, -1, -1, -1], np.int64)
    size = np.full((6, 4), 0.1)
    size[4] = [0.0, 0.0, 1.0, -1.0]  # the half-space z <= -1
    centre = np.random.default_rng(7).standard_normal((k, 3))
    return [
        k, code, size, mesh, np.array([0, 1, 2], np.int64), np.array([3, 4, 5], np.int64),
        np.tile(np.eye(3), (k, 1, 1)), centre, np.tile(np.eye(3), (k, 1, 1)), centre + 3.0,
        *_tetra_hull(), np.empty((k, 2, 3)), np.empty((k, 3)), np.empty(k), np.empty(k, bool),
    ]  # fmt: skip


def feature_features() -> Args:
    """Valid arguments of feature_features (k = 3 pairs on 2 frames: capsule-ball, box-half-
    space, mesh-cylinder)."""
    k = 3
    shapes = convex_distance()[1:4]
    centre = np.random.default_rng(8).standard_normal((3, 3)) + 3.0
    return [
        k, np.zeros((2, 3)), np.tile(np.eye(3), (2, 1, 1)), np.array([0, 1, 1], np.int64),
        *shapes, np.array([0, 1, 2], np.int64), np.array([3, 4, 5], np.int64),
        np.tile(np.eye(3), (k, 1, 1)), np.zeros((k, 3)), np.array([0, 1, 2], np.int64),
        np.tile(np.eye(3), (3, 1, 1)), centre, *_tetra_hull(), 1e-6, 1e-6, 1e-3,
        np.empty((k, 2), np.int64), np.empty((k, 2)), np.empty(k), np.empty((k, 3)),
        np.empty((k, 3)), np.empty((k, 3)), np.empty((k, 3)), np.empty(k),
        np.empty((k, 3, 3)), np.empty(k, bool),
    ]  # fmt: skip


def relaxed_newton(n: int = 3) -> Args:
    """Valid arguments of relaxed_newton (k = 4 rows, two of them hard, bounds ±1)."""
    k = 4
    G = np.random.default_rng(9).standard_normal((k, n))
    return [
        n, k, np.eye(n), np.full(n, 2.0), G, -np.ones(k), np.full(k, 1e3),
        np.array([True, True, False, False]), -np.ones(n), np.ones(n), 25, np.empty(n),
    ]  # fmt: skip


def _relaxed_newton_cases(args: Args) -> list[Case]:
    """relaxed_newton: a lower bound above the upper one, a NaN bound, a weight ≤ 0, more
    steps than 1000."""
    out: list[Case] = []
    for name, value in (("above the upper one", 2.0), ("NaN", np.nan)):
        lo = args[8].copy()
        lo[-1] = value
        out.append((f"lower bound {name}", _with(args, 8, lo), VALUE, "lo <= hi"))
    rho = args[6].copy()
    rho[0] = 0.0
    out.append(("a weight 0", _with(args, 6, rho), VALUE, "expected finite and > 0"))
    out.append(("1001 steps", _with(args, 10, 1001), VALUE, "expected an integer"))
    return out


# entry point: (valid arguments, positions of the counts, of the floats, of the outputs)
ENTRIES: dict[str, tuple[Callable[..., Args], tuple[int, ...], tuple[int, ...], tuple[int, ...]]]
ENTRIES = {
    "frame_jets": (frame_jets, (0, 1), (), tuple(range(18, 24))),
    "frame_motion": (frame_motion, (0, 1), (), (13, 14, 15)),
    "sphere_pairs": (sphere_pairs, (0, 1), (), (13, 14)),
    "capsule_balls": (capsule_balls, (0, 1), (), (16, 17, 18)),
    "sphere_features": (sphere_features, (0, 1, 17, 19, 23), (25, 27), (28, 29, 30)),
    "self_pairs": (self_pairs, (0, 1), (), (18, 19, 20)),
    "feature_pairs": (feature_pairs, (0, 1), (22,), (23, 24)),
    "self_features": (self_features, (0, 1), (), (18, 19)),
    "invariance_rows": (invariance_rows, (0,), (), (8, 9, 10)),
    "policy_blocks": (policy_blocks, (2,), (18, 19), tuple(range(9, 18))),
    "impedance_at": (impedance_at, (0,), (3,), (26, 27, 28, 29)),
    "implicit_nominal": (implicit_nominal, (0,), (1, 2), (6,)),
    "qp_fast": (qp_fast, (0, 1), (7, 8, 9), (10, 11)),
    "extended_state_step": (extended_state_step, (0,), (10,), (13, 14, 15)),
    "momentum_step": (momentum_step, (0,), (9, 10), (15, 16, 17, 18)),
    "sensing_predict": (sensing_predict, (0, 1, 2), (13, 14, 15), (18, 19, 20)),
    "pair_features": (pair_features, (0, 11, 13, 17), (19, 20, 21), tuple(range(22, 29))),
    "convex_distance": (convex_distance, (0, 10, 12, 16), (), (18, 19, 20, 21)),
    "feature_features": (feature_features, (0, 14, 16, 20), (22, 23, 24), tuple(range(25, 35))),
    "relaxed_newton": (relaxed_newton, (0, 1), (), (11,)),
}
# (entry point, count position): the arrays whose size is a multiple of that count. With
# the count 2**61 their sizes in bytes are multiples of 2**64: a size check that wraps
# expects 0 bytes, so empty arrays pass it and the kernel runs 2**61 rows (a crash).
WRAPPED = {
    ("frame_jets", 1): (13, 14, 15, 16, 18, 19, 20, 21, 22, 23),
    ("frame_motion", 1): (9, 10, 11, 12, 13, 14, 15),
    ("sphere_pairs", 0): (7, 8, 14),
    ("sphere_pairs", 1): (9, 10, 12, 13, 14, 15),
    ("capsule_balls", 0): (7, 8, 17),
    ("capsule_balls", 1): (9, 10, 11, 12, 13, 15, 16, 17, 18),
    ("sphere_features", 1): (9, 10, 12, 28, 29, 30),
    ("sphere_features", 17): (18, 22),
    ("sphere_features", 19): (20, 21),
    ("sphere_features", 23): (24,),
    ("self_pairs", 1): tuple(range(9, 21)),
    ("feature_pairs", 1): (*range(9, 22), 23, 24),
    ("self_features", 1): tuple(range(9, 20)),
    ("invariance_rows", 0): (3, 4, 5, 6, 8, 9, 10),
    ("policy_blocks", 2): (5, 8, 9),
    ("qp_fast", 1): (2, 3, 10),
    ("sensing_predict", 1): (11,),
    ("pair_features", 0): (4, 5, 6, 7, 8, 9, 10, *range(22, 29)),
    ("pair_features", 11): (12, 16),
    ("pair_features", 13): (14, 15),
    ("pair_features", 17): (18,),
    ("convex_distance", 0): (4, 5, 6, 7, 8, 9, 18, 19, 20, 21),
    ("convex_distance", 10): (11, 15),
    ("convex_distance", 12): (13, 14),
    ("convex_distance", 16): (17,),
    ("feature_features", 0): (3, 7, 8, 9, 10, 11, *range(25, 35)),
    ("feature_features", 14): (15, 19),
    ("feature_features", 16): (17, 18),
    ("feature_features", 20): (21,),
    ("relaxed_newton", 1): (4, 5, 6, 7),
}
# (entry point, position) of the arrays for which None is valid: sphere_pairs' offset (the
# distances themselves), sensing_predict's disturbance (0) and acceleration (no new sample),
# momentum_step's torque (the first measurement: only its terms), policy_blocks' margin (none)
OPTIONAL_ARRAYS = {
    ("sphere_pairs", 15), ("policy_blocks", 8), ("sensing_predict", 12), ("sensing_predict", 16),
    ("momentum_step", 14),
}  # fmt: skip
# entry points with stack buffers of 64 joints
BOUNDED = (
    "frame_jets", "frame_motion", "impedance_at", "implicit_nominal", "qp_fast",
    "extended_state_step", "momentum_step", "sensing_predict", "self_pairs", "feature_pairs",
    "sphere_features", "relaxed_newton", "self_features",
)  # fmt: skip


def _with(args: Args, i: int, value: Any) -> Args:
    """args with argument i replaced."""
    return [*args[:i], value, *args[i + 1 :]]


def _other_dtype(a: np.ndarray) -> np.ndarray:
    """An array of a's shape in a dtype of the same item size the kernel does not read as
    a's (float64 ↔ int64, bool → int8)."""
    other = {np.dtype(np.float64): np.int64, np.dtype(np.int64): np.float64}
    return np.zeros(a.shape, other.get(a.dtype, np.int8))


def _readonly(a: np.ndarray) -> np.ndarray:
    """A read-only copy of a."""
    b = a.copy()
    b.flags.writeable = False
    return b


def cases(entry: str) -> list[Case]:
    """The bad calls of one entry point, each with the exceptions that may refuse it."""
    make, counts, floats, outputs = ENTRIES[entry]
    args = make()
    out: list[Case] = [
        ("one argument too few", args[:-1], ("TypeError",), "arguments"),
        ("one argument too many", [*args, 0], ("TypeError",), "arguments"),
    ]
    for i in counts:
        out += [
            (f"count {i} = 2**61", _with(args, i, HUGE), TOO_LARGE, ""),
            (f"count {i} = 2**64", _with(args, i, 2**64), OVERFLOW, ""),
            (f"count {i} = 2**63 - 1", _with(args, i, 2**63 - 1), TOO_LARGE, ""),
            (f"count {i} = -1", _with(args, i, -1), VALUE, "expected an integer"),
            (f"count {i} + 1", _with(args, i, args[i] + 1), VALUE, ""),
            (f"count {i} a float", _with(args, i, float(args[i])), ("TypeError",), ""),
        ]
        if (entry, i) in WRAPPED:
            wrapped = _with(args, i, HUGE)
            for j in WRAPPED[entry, i]:
                wrapped[j] = np.empty(0, args[j].dtype)
            out.append((f"count {i} = 2**61, arrays of size 0", wrapped, OVERFLOW, "bytes"))
    if entry in BOUNDED:  # sized for 65 joints: refused by the bound, not by the sizes
        out.append(("65 joints", make(65), VALUE, "1..64"))
    for i in floats:
        for bad in (np.nan, np.inf):
            out.append((f"float {i} = {bad}", _with(args, i, bad), VALUE, "finite"))
    for i, a in enumerate(args):
        if not isinstance(a, np.ndarray):
            continue
        longer = np.append(a.ravel(), a.ravel()[:1])
        out += [
            (f"array {i} one item longer", _with(args, i, longer), VALUE, "expected"),
            (f"array {i} one item shorter", _with(args, i, a.ravel()[:-1]), VALUE, "expected"),
            (f"array {i} of another dtype", _with(args, i, _other_dtype(a)), VALUE, "expected"),
        ]
        if (entry, i) not in OPTIONAL_ARRAYS:
            out.append((f"array {i} None", _with(args, i, None), ("TypeError",), ""))
        if a.ndim == 2 and a.shape[1] > 1:  # a strided view
            wide = np.zeros((a.shape[0], 2 * a.shape[1]), a.dtype)[:, ::2]
            out.append((f"array {i} strided", _with(args, i, wide), VALUE, "contiguous"))
        if i in outputs:
            out.append((f"output {i} read-only", _with(args, i, _readonly(a)), VALUE, "read-only"))
            twin = next((j for j, b in enumerate(args) if j != i and _same_layout(a, b)), None)
            if twin is not None:
                same = _with(args, i, args[twin])
                out.append((f"output {i} is argument {twin}", same, VALUE, "overlaps"))
    return out + SPECIFIC.get(entry, lambda _: [])(args)


def _same_layout(a: np.ndarray, b: Any) -> bool:
    """b is an array the kernel would accept in a's place."""
    return isinstance(b, np.ndarray) and b.dtype == a.dtype and b.size == a.size


def _invariance_cases(args: Args) -> list[Case]:
    """γ not finite and negative, a Taylor coefficient not positive, r beyond 1..3."""
    out = _gamma_taylor_cases(args, 6, 7)
    for r in (0, 4):
        out.append((f"r = {r}", _with(args, 1, r), VALUE, "expected an integer"))
    return out


def _chain_cases(first: int) -> Callable[[Args], list[Case]]:
    """A joint's parent after it, a joint kind beyond 0 and 1."""

    def make(args: Args) -> list[Case]:
        parent = args[first].copy()
        parent[1] = 2
        kind = args[first + 1].copy()
        kind[0] = 2
        return [
            ("parent after its child", _with(args, first, parent), VALUE, "parent-first"),
            ("joint kind 2", _with(args, first + 1, kind), VALUE, "parent-first"),
        ]

    return make


def _index_cases(*positions: int) -> Callable[[Args], list[Case]]:
    """Index arrays (frame rows, obstacle indices) out of range, high and negative."""

    def make(args: Args) -> list[Case]:
        out: list[Case] = []
        for i in positions:
            for bad in (-1, 10**6):
                idx = args[i].copy()
                idx[-1] = bad
                case = _with(args, i, idx)
                out.append((f"index array {i} entry {bad}", case, ("IndexError",), "expected"))
        return out

    return make


def _impedance_cases(args: Args) -> list[Case]:
    """The frame's joint row beyond 0..n, a non-finite inertial damping, the chain."""
    n = args[0]
    return [
        ("row n + 1", _with(args, 12, n + 1), VALUE, "row"),
        ("row -1", _with(args, 12, -1), VALUE, "row"),
        ("order 2", _with(args, 1, 2), VALUE, "order"),
        *_chain_cases(7)(args),
    ]


def _qp_cases(args: Args) -> list[Case]:
    """The issue's call qp_fast(8, 2**61, …) with small arrays; W⁻¹ not read if identity."""
    n = args[0]
    return [
        ("qp_fast(8, 2**61, ...)", _with(args, 1, HUGE), OVERFLOW, "bytes"),
        ("k = 2**62 / n", _with(args, 1, 2**62 // n), OVERFLOW, "bytes"),
    ]


def _shape_cases(args: Args) -> list[Case]:
    """sphere_features: an obstacle shape code beyond 0..5, a convex mesh without a mesh,
    hull ranges that are empty or leave the tables."""
    out: list[Case] = []
    for bad in (-1, 6):
        shape = args[13].copy()
        shape[-1] = bad
        out.append((f"shape code {bad}", _with(args, 13, shape), VALUE, "shape"))
    mesh = args[16].copy()
    mesh[-1] = -1
    out.append(("convex mesh without a mesh", _with(args, 16, mesh), VALUE, "shape"))
    out += _hull_range_cases(args, (18, 22))
    return out


def _hull_range_cases(args: Args, positions: tuple[int, int]) -> list[Case]:
    """Hull plane and vertex ranges (at `positions`) that are empty or leave the tables."""
    out: list[Case] = []
    for i in positions:
        for name, bad in (("empty", [0, 0]), ("beyond", [1, 4]), ("negative", [-1, 2])):
            ranges = np.array([bad], np.int64)
            out.append((f"range {i} {name}", _with(args, i, ranges), VALUE, "ranges"))
    return out


def _extended_state_cases(args: Args) -> list[Case]:
    """A period that is not > 0, the chain."""
    return [
        *[(f"dt = {dt}", _with(args, 10, dt), VALUE, "period > 0") for dt in (0.0, -0.002)],
        *_chain_cases(1)(args),
    ]


def _momentum_cases(args: Args) -> list[Case]:
    """A gain or (with a torque) a period that is not > 0, an order beyond 1..2, the chain."""
    return [
        *[(f"gain = {k}", _with(args, 9, k), VALUE, "bandwidth > 0") for k in (0.0, -100.0)],
        *[(f"dt = {dt}", _with(args, 10, dt), VALUE, "period > 0") for dt in (0.0, -0.002)],
        *[(f"order {k}", _with(args, 11, k), VALUE, "expected an integer") for k in (0, 3)],
        ("order a float", _with(args, 11, 1.0), ("TypeError",), "order"),
        *_chain_cases(1)(args),
    ]


def _sensing_cases(args: Args) -> list[Case]:
    """No coefficient (m = 0), more than 16, the chain."""
    return [
        ("m = 0", _with(args, 2, 0), VALUE, "expected an integer"),
        ("m = 17", _with(args, 2, 17), VALUE, "expected an integer"),
        *_chain_cases(3)(args),
    ]


def _feature_cases(args: Args) -> list[Case]:
    """feature_pairs: a pair of features without a closed form (plane-plane, a kind 4), a
    bound code beyond -1 and 2..5."""
    out: list[Case] = []
    for name, pair in (("plane-plane", [2, 2]), ("kind 4", [4, 0])):
        kind = args[10].copy()
        kind[-1] = pair
        out.append((f"features {name}", _with(args, 10, kind), VALUE, "closed form"))
    for bad in (0, 6):
        bound = args[18].copy()
        bound[-1] = bad
        out.append((f"bound {bad}", _with(args, 18, bound), VALUE, "bound"))
    return out


def _self_feature_cases(args: Args) -> list[Case]:
    """self_features: a pair of features without a closed form (plane-plane, a kind 4)."""
    out: list[Case] = []
    for name, pair in (("plane-plane", [2, 2]), ("kind 4", [4, 0])):
        kind = args[11].copy()
        kind[-1] = pair
        out.append((f"features {name}", _with(args, 11, kind), VALUE, "closed form"))
    return out


def _pair_feature_cases(
    args: Args, ranges: tuple[int, int] = (12, 16), shapes: tuple[int, int] = (1, 3)
) -> list[Case]:
    """pair_features, convex_distance, feature_features: a shape code (at shapes[0]) beyond
    0..5, a convex mesh without a mesh (at shapes[1]), plane and vertex ranges (at `ranges`)
    that are empty or leave the tables."""
    out: list[Case] = []
    at_code, at_mesh = shapes
    for name, code, mesh in (("code 6", 6, -1), ("code -1", -1, -1), ("mesh -1", 5, -1)):
        codes, meshes = args[at_code].copy(), args[at_mesh].copy()
        codes[-1], meshes[-1] = code, mesh
        case = _with(_with(args, at_code, codes), at_mesh, meshes)
        out.append((f"shape {name}", case, VALUE, "code"))
    return out + _hull_range_cases(args, ranges)


SPECIFIC: dict[str, Callable[[Args], list[Case]]] = {
    "invariance_rows": _invariance_cases,
    "policy_blocks": _policy_blocks_cases,
    "impedance_at": _impedance_cases,
    "qp_fast": _qp_cases,
    "frame_jets": lambda a: [*_chain_cases(7)(a), *_index_cases(13)(a)],
    "frame_motion": lambda a: [*_chain_cases(4)(a), *_index_cases(9)(a)],
    "sphere_pairs": _index_cases(9, 12),
    "capsule_balls": _index_cases(9, 15),
    "extended_state_step": _extended_state_cases,
    "momentum_step": _momentum_cases,
    "sensing_predict": _sensing_cases,
    "sphere_features": lambda a: [*_index_cases(9, 12)(a), *_shape_cases(a)],
    "self_pairs": _index_cases(9, 13),
    "feature_pairs": lambda a: [*_index_cases(9)(a), *_feature_cases(a)],
    "self_features": lambda a: [*_index_cases(9, 10)(a), *_self_feature_cases(a)],
    "pair_features": lambda a: [*_index_cases(4, 5)(a), *_pair_feature_cases(a)],
    "convex_distance": lambda a: [
        *_index_cases(4, 5)(a),
        *_pair_feature_cases(a, (11, 15)),
        (
            "a half-space first",
            _with(a, 4, np.array([0, 1, 4], np.int64)),
            ("IndexError",),
            "not a half-space",
        ),
    ],
    "relaxed_newton": _relaxed_newton_cases,
    "feature_features": lambda a: [
        *_index_cases(3, 7, 8, 11)(a),
        *_pair_feature_cases(a, (15, 19), (4, 6)),
        (
            "a half-space first",
            _with(a, 7, np.array([0, 1, 4], np.int64)),
            ("IndexError",),
            "not a half-space",
        ),
    ],
}


def run_entry(kernel: Any, entry: str) -> None:
    """Child process: the valid call, then every case, one JSON line per call on stdout
    (the name first, flushed, so that a crash leaves the case it died in)."""
    make = ENTRIES[entry][0]
    calls: list[tuple[str, Args]] = [("valid", make())]
    if entry == "qp_fast":  # W⁻¹ is not read with identity: None is fine then
        calls.append(("valid, identity", _with(_with(make(), 5, None), 6, True)))
    if entry == "sphere_pairs":  # offset None: the distances themselves
        calls.append(("valid, no offset", _with(make(), 15, None)))
    if entry == "sensing_predict":  # no disturbance, no new sample
        calls.append(("valid, no disturbance nor sample", _with(_with(make(), 12, None), 16, None)))
    if entry == "momentum_step":  # no torque (the first measurement): dt is not read
        calls.append(("valid, no torque", _with(_with(make(), 14, None), 10, 0.0)))
        calls.append(("valid, order 2", _with(make(), 11, 2)))
    calls += [(name, args) for name, args, _, _ in cases(entry)]
    for name, args in calls:
        print(json.dumps({"case": name}), flush=True)
        try:
            value = getattr(kernel, entry)(*args)
        except Exception as exc:  # noqa: BLE001 - reported to the parent
            result = {"raised": type(exc).__name__, "message": str(exc)}
        else:
            result = {"raised": None, "returned": repr(value)}
        print(json.dumps({"case": name, **result}), flush=True)


def _child(entry: str) -> dict[str, dict[str, Any]]:
    """Run the cases of entry in a child process against the kernel invqp imports."""
    from invqp import kernels

    assert kernels.compiled is not None, "the compiled kernels are not built"
    path = kernels.compiled.__file__
    proc = subprocess.run(
        [sys.executable, __file__, entry, str(path)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    results: dict[str, dict[str, Any]] = {}
    last = None
    for line in proc.stdout.splitlines():
        record = json.loads(line)
        last = record["case"]
        if len(record) > 1:
            results[last] = record
    assert proc.returncode == 0, (
        f"{entry}: the child process died (exit {proc.returncode}) in case {last!r}:\n"
        f"{proc.stderr[-3000:]}"
    )
    return results


@pytest.mark.parametrize("entry", list(ENTRIES))
def test_the_entry_point_refuses_every_bad_call_with_an_exception(entry: str) -> None:
    """Each bad call raises the expected exception with a message naming the problem (never
    a crash, never accepted), and the valid calls are accepted."""
    results = _child(entry)
    expected = cases(entry)
    assert len({name for name, *_ in expected}) == len(expected)  # names are unique
    assert len(results) >= len(expected) + 1  # every case ran
    valid = [name for name in results if name.startswith("valid")]
    for name in valid:
        assert results[name]["raised"] is None, (name, results[name])
    for name, _, accepted, text in expected:
        got = results[name]
        assert got["raised"] in accepted, (entry, name, got)
        assert text in got["message"], (entry, name, got)
        assert got["message"].startswith(f"invqp.kernels._kernel.{entry}"), (entry, name, got)


def test_the_refusals_cover_every_entry_point_of_the_module() -> None:
    """Every function the extension exports, and every kernel of the table, has refusal
    cases here."""
    from invqp import kernels

    assert kernels.compiled is not None
    exported = {name for name in dir(kernels.compiled) if not name.startswith("_")}
    assert exported == set(ENTRIES) == set(kernels.KERNELS)


if __name__ == "__main__":  # the child: python test_kernel_refusals.py ENTRY PATH
    import importlib.util

    spec = importlib.util.spec_from_file_location("invqp.kernels._kernel", sys.argv[2])
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    run_entry(module, sys.argv[1])
