"""Feature switches: where the nearest feature changes, the exact d̈ jumps; the switch-safe
second derivative d̈′ given to the augmented supervisor is continuous, never above d̈, and
its own derivative d⃛′ (the top row aᵀu + b) matches FD of d̈′(t).

Cases: a robot sphere crossing a box's face → edge and edge → vertex boundaries, and a
ball crossing a robot capsule's core → end boundary (the body's own feature switch), each
placed exactly on the boundary at T0 (as in test_robot_features_fd), static and moving.
"""

from __future__ import annotations

import numpy as np
import pytest
import test_robot_features_fd as F  # noqa: N812
from test_constraints_fd import T0, TOL, evaluate, fd, grid, motion_at, note, rel_err, robot, traj

import invqp

__all__ = ["robot", "traj"]  # fixtures

EPS = 2e-5  # [s] either side of the switch

#: name → (body shape, body region (x, n), obstacle shape, obstacle region (x, n))
BOX = invqp.Box((0.3, 0.2, 0.25))
_h = BOX.half
CAPSULE = invqp.Capsule(0.04, 0.2)
_u = F._unit([0.6, 0.8, 0.0])
BOUNDARIES = {
    "sphere|box face-edge": (
        invqp.Sphere(0.05),
        F.regions(invqp.Sphere(0.05))["point"][:2],
        BOX,
        (np.array([_h[0], 0.25 * _h[1], _h[2]]), np.array([0.0, 0.0, 1.0])),
    ),
    "sphere|box edge-vertex": (
        invqp.Sphere(0.05),
        F.regions(invqp.Sphere(0.05))["point"][:2],
        BOX,
        (_h.copy(), F._unit([1.0, 0.0, 1.0])),
    ),
    "capsule core-end|ball": (
        CAPSULE,
        (np.array([0.0, 0.0, 0.1]) + 0.04 * _u, _u),
        invqp.Sphere(0.1),
        F.regions(invqp.Sphere(0.1))["point"][:2],
    ),
}


def _placed(
    robot: invqp.RobotModel, traj: F.Trajectory, name: str, motion: str
) -> tuple[invqp.RobotBody, invqp.Obstacle]:
    bshape, (xa, na), oshape, (xb, nb) = BOUNDARIES[name]
    body = invqp.RobotBody("body", F.BODY_FRAME, bshape, F.BODY_OFFSET, F.BODY_ROT)
    o, R = robot.frame_placement(traj.state(T0)[0], F.BODY_FRAME)
    Rb = R @ F.BODY_ROT
    pa, nw = o + R @ F.BODY_OFFSET + Rb @ xa, Rb @ na
    Ro = F._axis_rotation(-nw, 0.7) @ F._rotation_between(nb, -nw)
    centre = pa + F.GAP * nw - Ro @ xb
    return body, invqp.Obstacle("obs", oshape, motion_at(motion, centre), Ro)


def _terms(c, robot, traj, t, obstacles):
    terms = evaluate(c, robot, traj, t, 1, obstacles)
    top = terms.rows @ traj.input(t, 1) + terms.drifts
    return np.concatenate((terms.derivatives[0], top))  # h, ḣ, ḧ, h⃛


@pytest.mark.parametrize("motion", ["static", "waypoints"])
@pytest.mark.parametrize("name", list(BOUNDARIES))
def test_switch_safe_second_derivative_is_continuous_where_exact_jumps(robot, traj, name, motion):
    """Across the boundary the exact ḧ jumps; the switch-safe ḧ′ (≥ ḧ) does not; h, ḣ agree."""
    body, obs = _placed(robot, traj, name, motion)
    obstacles = {"obs": obs}
    exact = invqp.DistanceConstraint([body], switch_safe=False)
    safe = invqp.DistanceConstraint([body], switch_safe=True)
    for c in (exact, safe):
        c.bind(robot, obstacles)
    before_e, after_e = (_terms(exact, robot, traj, T0 + s * EPS, obstacles) for s in (-1, 1))
    before_s, after_s = (_terms(safe, robot, traj, T0 + s * EPS, obstacles) for s in (-1, 1))
    jump_exact = abs(after_e[2] - before_e[2])
    jump_safe = abs(after_s[2] - before_s[2])
    note(f"switch {name} exact ḧ jump", jump_exact)
    note(f"switch {name} safe ḧ′ jump", jump_safe)
    # continuous: a change no larger than its derivative h⃛′ allows over 2ε
    bound = 1.5 * 2 * EPS * max(abs(before_s[3]), abs(after_s[3])) + 1e-9
    assert jump_safe <= bound
    assert jump_exact > 20 * bound  # the curvature term appears or vanishes
    for e, s in ((before_e, before_s), (after_e, after_s)):
        np.testing.assert_allclose(s[:2], e[:2], atol=1e-12)  # h and ḣ are the exact ones
        assert s[2] >= e[2] - 1e-9  # ḧ′ ≥ ḧ: the conservative side


@pytest.mark.parametrize("side", [-1, 1])
@pytest.mark.parametrize("motion", ["static", "waypoints"])
@pytest.mark.parametrize("name", list(BOUNDARIES))
def test_both_sides_of_a_switch_match_fd(robot, traj, name, motion, side):
    """30 ms either side of the boundary: exact terms match FD of h (orders 0–3); switch-safe
    h, ḣ match FD of h and its top h⃛′ = aᵀu + b matches FD of the reported ḧ′."""
    body, obs = _placed(robot, traj, name, motion)
    obstacles = {"obs": obs}
    t0 = T0 + side * 0.03
    exact = invqp.DistanceConstraint([body], switch_safe=False)
    # a band wider than the stencil's reach: κ is smooth over it (its edge is only C³)
    safe = invqp.DistanceConstraint([body], switch_safe=True, switch_band=0.2)
    for c in (exact, safe):
        c.bind(robot, obstacles)
    E = np.array([_terms(exact, robot, traj, t, obstacles) for t in grid(t0)])
    S = np.array([_terms(safe, robot, traj, t, obstacles) for t in grid(t0)])
    mid = E.shape[0] // 2
    for k in range(4):
        err = rel_err(E[mid, k], fd(E[:, 0], k), 0.01 * 10.0**k)
        note(f"switch {name} side {side} exact d{k}", err)
        assert err <= TOL, (k, err)
    for k in range(2):
        err = rel_err(S[mid, k], fd(S[:, 0], k), 0.01 * 10.0**k)
        assert err <= TOL, (k, err)
    err = rel_err(S[mid, 3], fd(S[:, 2], 1), 0.01 * 10.0**3)
    note(f"switch {name} side {side} safe h⃛′ vs FD of ḧ′", err)
    assert err <= TOL, err
    assert S[mid, 2] >= E[mid, 2] - 1e-9


@pytest.mark.parametrize("motion", ["static", "waypoints"])
@pytest.mark.parametrize("case", F.CASES, ids=["-".join(c) for c in F.CASES])
def test_switch_safe_terms_are_consistent_in_every_region(robot, traj, case, motion):
    """Every body × obstacle region, augmented: switch-safe h, ḣ are exact, ḧ′ ≥ ḧ, and
    h⃛′ = aᵀu + b is the time derivative of ḧ′ (so the supervisor's model is consistent)."""
    body, obs = F.placed(robot, traj, case, motion)
    obstacles = {"obs": obs}
    exact = invqp.DistanceConstraint([body], switch_safe=False)
    safe = invqp.DistanceConstraint([body], switch_safe=True)
    for c in (exact, safe):
        c.bind(robot, obstacles)
    S = np.array([_terms(safe, robot, traj, t, obstacles) for t in grid()])
    e = _terms(exact, robot, traj, T0, obstacles)
    mid = S.shape[0] // 2
    np.testing.assert_allclose(S[mid, :2], e[:2], atol=1e-12)
    assert S[mid, 2] >= e[2] - 1e-9
    err = rel_err(S[mid, 3], fd(S[:, 2], 1), 0.01 * 10.0**3)
    note("switch-safe h⃛′ vs FD of ḧ′", err)
    assert err <= TOL, err


FAR = [c for c in F.CASES if "mesh" not in (c[0], c[2]) and "sphere" in (c[0], c[2])]


@pytest.mark.parametrize("case", FAR, ids=["-".join(c) for c in FAR])
def test_switch_safe_terms_are_exact_beyond_the_band(robot, traj, case):
    """More than the band away from every region boundary, switch-safe ḧ′, h⃛′ = exact ones."""
    body, obs = F.placed(robot, traj, case, "waypoints")
    obstacles = {"obs": obs}
    exact = invqp.DistanceConstraint([body], switch_safe=False)
    safe = invqp.DistanceConstraint([body], switch_safe=True, switch_band=1e-3)
    wide = invqp.DistanceConstraint([body], switch_safe=True, switch_band=1.0)
    for c in (exact, safe, wide):
        c.bind(robot, obstacles)
    e, s, w = (_terms(c, robot, traj, T0, obstacles) for c in (exact, safe, wide))
    np.testing.assert_allclose(s, e, rtol=1e-12, atol=1e-12)
    assert w[2] >= e[2] - 1e-12  # a band wider than the shape: curvature faded, ḧ′ ≥ ḧ
