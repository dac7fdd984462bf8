"""Finite-difference checks of every constraint's derivatives, of the frame jets and of
the ABA derivatives, along trajectories of the LWR4+ integrated with Pinocchio.

Method. The robot is integrated with `RobotModel.forward_dynamics` under a smooth known
torque τ(t) = g(q₀) + M(q₀)·A sin(Ωt + φ) (so τ̇(t) is analytic) by scipy's DOP853 with
rtol = atol = 1e-12 and dense output. At an instant t₀ the constraint is evaluated from a
hand-built CycleContext (as the supervisor builds it), giving h, …, h⁽ʳ⁻¹⁾ and
h⁽ʳ⁾ = a·u + b with u = τ(t₀) (v = 0) or u = τ̇(t₀) and τ_c = τ(t₀) (v = 1). The same
constraint's h is recorded on the grid t₀ + k·Δt, k = −4…4, Δt = 2 ms, and differentiated
with the 9-point central stencils (accuracy order 8 for orders 0–2, 6 for order 3).
With the motion's time scale ~0.1 s, truncation is ~(Δt/0.1 s)⁶ ≈ 1e-10 and the
integrator's ~1e-13 noise gives ≤ 1e-13/Δt³ ≈ 1e-5 unit/s³, both far below tolerance.

Error measure (every constraint row and derivative order k separately):
    |predicted − finite difference| / max(|finite difference|, S·10ᵏ)
with S the scale of h: 0.01 m (distance), 0.01 rad (joint position), 0.1 m/s (approach,
Cartesian speed), 0.1 rad/s (joint velocity), 1 Nm (torque): the derivatives of a 1 cm
(0.01 rad, 1 Nm) motion at 10 rad/s. The tolerance is 1e-4.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from pathlib import Path

import coal
import numpy as np
import pytest
from numpy.typing import NDArray
from scipy.integrate import solve_ivp

import invqp
from invqp.constraints.base import Constraint, ConstraintTerms, CycleContext
from invqp.geometry import rpy_matrix
from invqp.robot.kinematics import frame_jets, joint_jet, point_jets

Array = NDArray[np.float64]

URDF = Path(__file__).resolve().parents[1] / "robots" / "lwr4plus" / "lwr4plus.urdf"
Q0 = np.array([0.3, -0.5, 0.2, 1.0, 0.4, -1.2, 0.5])
DQ0 = np.array([0.4, -0.3, 0.5, 0.2, -0.6, 0.5, -0.4])
T_END = 0.2
T0 = 0.1  # instant of the checks [s]
HALF = 4  # stencil half width
DT = 2e-3  # stencil step [s]
TOL = 1e-4
OFFSETS = np.arange(-HALF, HALF + 1)

#: worst relative error seen per (kind, derivative order); printed with `pytest -s`
WORST: dict[str, float] = {}


def _weights(order: int) -> Array:
    """Central stencil weights of the `order`-th derivative on OFFSETS (unit step)."""
    V = np.vander(OFFSETS.astype(float), increasing=True).T  # V[j, i] = k_i^j
    rhs = np.zeros(len(OFFSETS))
    rhs[order] = math.factorial(order)
    return np.linalg.solve(V, rhs)


WEIGHTS = [_weights(k) for k in range(4)]


def fd(samples: Array, order: int) -> Array:
    """`order`-th time derivative at the centre of samples recorded on t₀ + OFFSETS·DT."""
    return np.tensordot(WEIGHTS[order], samples, axes=(0, 0)) / DT**order


def grid(t0: float = T0) -> Array:
    return t0 + OFFSETS * DT


def rel_err(pred: Array, ref: Array, scale: float) -> float:
    """max |pred − ref| / max(|ref|, scale)."""
    pred, ref = np.asarray(pred, float), np.asarray(ref, float)
    return float(np.max(np.abs(pred - ref) / np.maximum(np.abs(ref), scale), initial=0.0))


def note(key: str, err: float) -> None:
    WORST[key] = max(WORST.get(key, 0.0), err)
    print(f"WORST {key}: {WORST[key]:.2e}")


# --------------------------------------------------------------------------- trajectory


class Trajectory:
    """q(t), q̇(t) of the robot under the torque τ(t), from DOP853 dense output."""

    AMP = np.array([2.0, -1.5, 2.5, 1.0, -2.0, 1.5, 2.0])  # [rad/s²]
    OMEGA = np.array([3.0, 4.0, 5.0, 3.5, 6.0, 4.5, 5.5])  # [rad/s]
    PHASE = np.arange(7) * 0.7

    def __init__(self, robot: invqp.RobotModel) -> None:
        self.robot = robot
        self.g0 = robot.gravity(Q0)
        self.M0 = robot.dynamics(Q0, np.zeros(7)).M
        n = robot.n

        def rhs(t: float, x: Array) -> Array:
            return np.concatenate((x[n:], robot.forward_dynamics(x[:n], x[n:], self.tau(t))))

        self.sol = solve_ivp(
            rhs,
            (0.0, T_END),
            np.concatenate((Q0, DQ0)),
            method="DOP853",
            rtol=1e-12,
            atol=1e-12,
            dense_output=True,
        )
        assert self.sol.success

    def tau(self, t: float) -> Array:
        """τ(t) [Nm]."""
        return self.g0 + self.M0 @ (self.AMP * np.sin(self.OMEGA * t + self.PHASE))

    def dtau(self, t: float) -> Array:
        """τ̇(t) [Nm/s]."""
        return self.M0 @ (self.AMP * self.OMEGA * np.cos(self.OMEGA * t + self.PHASE))

    def state(self, t: float) -> tuple[Array, Array]:
        x = self.sol.sol(t)
        return x[:7].copy(), x[7:].copy()

    def input(self, t: float, v: int) -> Array:
        """u at t: τ(t) for v = 0, τ̇(t) for v = 1."""
        return self.tau(t) if v == 0 else self.dtau(t)


@pytest.fixture(scope="module")
def robot() -> invqp.RobotModel:
    return invqp.RobotModel(URDF)


@pytest.fixture(scope="module")
def traj(robot: invqp.RobotModel) -> Trajectory:
    return Trajectory(robot)


@pytest.fixture(scope="module")
def damped() -> tuple[invqp.RobotModel, Trajectory]:
    r = invqp.RobotModel(URDF, joint_damping=0.3)
    return r, Trajectory(r)


def context(
    robot: invqp.RobotModel,
    traj: Trajectory,
    t: float,
    v: int,
    frame_ids: list[int],
    obstacles: Mapping[str, invqp.Obstacle],
) -> CycleContext:
    """The CycleContext the supervisor would build at t with τ_c = τ(t)."""
    q, dq = traj.state(t)
    tau = traj.tau(t)
    dyn = robot.dynamics(q, dq, tau, derivatives=v == 1)
    jet = joint_jet(q, dq, dyn, v)
    frames = frame_jets(robot, frame_ids, jet, v)
    torque = tau[None] if v else np.zeros((0, robot.n))
    states = {nm: o.motion.state(t) for nm, o in obstacles.items()}
    rows = {f: i for i, f in enumerate(frame_ids)}
    return CycleContext(t, v, robot, jet, torque, states, frames, rows)


def evaluate(
    c: Constraint,
    robot: invqp.RobotModel,
    traj: Trajectory,
    t: float,
    v: int,
    obstacles: Mapping[str, invqp.Obstacle],
) -> ConstraintTerms:
    return c.terms(context(robot, traj, t, v, sorted(c.frames), obstacles))


def h_of(terms: ConstraintTerms, u: Array) -> Array:
    """h of every row (for r = 0 it is the top row aᵀu + b itself)."""
    if terms.derivatives.shape[1] == 0:
        return terms.rows @ u + terms.drifts
    return terms.derivatives[:, 0]


def predicted(terms: ConstraintTerms, u: Array) -> Array:
    """(k, r + 1): h, …, h⁽ʳ⁻¹⁾ and h⁽ʳ⁾ = aᵀu + b."""
    return np.column_stack((terms.derivatives, terms.rows @ u + terms.drifts))


def check_against_fd(
    c: Constraint,
    robot: invqp.RobotModel,
    traj: Trajectory,
    v: int,
    obstacles: Mapping[str, invqp.Obstacle],
    scale: float,
    key: str,
    orders: Callable[[int], list[int]] | None = None,
) -> tuple[Array, Array]:
    """Compare predicted derivatives at T0 with FD of the recorded h; returns (pred, H)."""
    terms = evaluate(c, robot, traj, T0, v, obstacles)
    pred = predicted(terms, traj.input(T0, v))
    H = np.array(
        [h_of(evaluate(c, robot, traj, t, v, obstacles), traj.input(t, v)) for t in grid()]
    )
    r = pred.shape[1] - 1
    assert r == c.relative_degree(v)
    assert np.all(np.isfinite(pred))
    for k in orders(r) if orders else range(r + 1):
        err = rel_err(pred[:, k], fd(H, k), scale * 10.0**k)
        note(f"{key} v={v} d{k}", err)
        assert err <= TOL, f"{key} v={v}: order {k} rel. error {err:.2e}"
    return pred, H


# --------------------------------------------------------------------------- geometry

BODIES = [
    invqp.RobotBody("b4", "lwr_link_4", invqp.Sphere(0.08), offset=np.array([0.0, 0.03, 0.1])),
    invqp.RobotBody("b7", "lwr_link_7", invqp.Sphere(0.06), offset=np.array([0.01, 0.02, 0.05])),
    invqp.RobotBody("bee", "lwr_ee", invqp.Sphere(0.05), offset=np.array([0.02, -0.01, 0.03])),
]
OBSTACLE_ROT = rpy_matrix((0.3, -0.2, 0.5))
HS_NORMAL = np.array([0.2, 0.3, 1.0])

#: (shape, local position Rᵀ(p − c) of the robot point in the obstacle frame [m])
SHAPE_CASES: dict[str, tuple[invqp.geometry.Shape, Array]] = {
    "sphere": (invqp.Sphere(0.15), np.array([0.2, 0.1, 0.25])),
    "capsule-interior": (invqp.Capsule(0.05, 0.4), np.array([0.15, 0.1, 0.05])),
    "capsule-beyond-end": (invqp.Capsule(0.05, 0.4), np.array([0.1, -0.05, 0.35])),
    "box-face": (invqp.Box((0.3, 0.2, 0.4)), np.array([0.02, 0.25, 0.05])),
    "box-edge": (invqp.Box((0.3, 0.2, 0.4)), np.array([0.3, 0.25, 0.0])),
    "box-vertex": (invqp.Box((0.3, 0.2, 0.4)), np.array([0.3, -0.25, 0.35])),
    "cylinder-side": (invqp.Cylinder(0.1, 0.3), np.array([0.2, 0.1, 0.05])),
    "cylinder-cap": (invqp.Cylinder(0.1, 0.3), np.array([0.03, -0.02, 0.3])),
    "halfspace": (
        invqp.HalfSpace(tuple(HS_NORMAL), 0.05),
        0.35 * HS_NORMAL / np.linalg.norm(HS_NORMAL) + np.array([0.1, 0.0, -0.02]),
    ),
}
MOTIONS = ["static", "linear", "circular", "waypoints"]


def motion_at(kind: str, position: Array, t0: float = T0) -> invqp.geometry.Motion:
    """A motion of the given kind whose position at t0 is `position` (mid-segment, jerk ≠ 0)."""
    position = np.asarray(position, float)
    if kind == "static":
        return invqp.Static(position)
    if kind == "linear":
        vel = np.array([0.3, -0.2, 0.1])
        return invqp.Linear(position - t0 * vel, vel)
    if kind == "circular":
        axis, phase = np.array([0.3, 0.2, 1.0]), 0.4
        base = invqp.Circular(np.zeros(3), 0.1, 3.0, axis=axis, phase=phase).state(t0).position
        return invqp.Circular(position - base, 0.1, 3.0, axis=axis, phase=phase)
    if kind == "waypoints":
        pts = np.array([[0.0, 0.0, 0.0], [0.1, -0.05, 0.08], [0.05, 0.05, 0.1]])
        times = np.array([t0 - 0.1, t0 + 0.25, t0 + 0.6])
        base = invqp.Waypoints(pts, times).state(t0)
        assert np.linalg.norm(base.jerk) > 1.0  # mid-segment: jerk non-zero
        return invqp.Waypoints(pts + (position - base.position), times)
    raise AssertionError(kind)


def body_point(robot: invqp.RobotModel, q: Array, body: invqp.RobotBody) -> Array:
    o, R = robot.frame_placement(q, body.frame)
    return o + R @ np.asarray(body.offset, float)


def obstacle_for(
    robot: invqp.RobotModel, traj: Trajectory, body: invqp.RobotBody, case: str, motion: str
) -> invqp.Obstacle:
    """An obstacle placed so that the body's point is in the case's region at T0."""
    shape, local = SHAPE_CASES[case]
    p = body_point(robot, traj.state(T0)[0], body)
    centre = p - OBSTACLE_ROT @ local
    return invqp.Obstacle(f"o_{body.name}", shape, motion_at(motion, centre), OBSTACLE_ROT)


def coal_distance(
    shape_a: invqp.geometry.Shape,
    R_a: Array,
    p_a: Array,
    shape_b: invqp.geometry.Shape,
    R_b: Array,
    p_b: Array,
) -> float:
    req, res = coal.DistanceRequest(), coal.DistanceResult()
    return float(
        coal.distance(
            shape_a.to_coal(),
            coal.Transform3s(R_a, p_a),
            shape_b.to_coal(),
            coal.Transform3s(R_b, p_b),
            req,
            res,
        )
    )


# --------------------------------------------------------------------------- distance, approach


@pytest.mark.parametrize("v", [0, 1])
@pytest.mark.parametrize("motion", MOTIONS)
@pytest.mark.parametrize("case", list(SHAPE_CASES))
def test_distance_derivatives_match_fd(robot, traj, case, motion, v):
    """DistanceConstraint h, …, h⁽ʳ⁻¹⁾ and aᵀu + b match FD of h(t) for this shape region."""
    margin = 0.02
    for body in BODIES:
        obs = obstacle_for(robot, traj, body, case, motion)
        obstacles = {obs.name: obs}
        c = invqp.DistanceConstraint([body], obstacles=[obs.name], margin=margin, switch_safe=False)
        c.bind(robot, obstacles)
        pred, _ = check_against_fd(c, robot, traj, v, obstacles, 0.01, f"distance/{case}")
        # h itself against Coal's distance between the full shapes
        q = traj.state(T0)[0]
        dist = coal_distance(
            body.shape,
            np.eye(3),
            body_point(robot, q, body),
            obs.shape,
            OBSTACLE_ROT,
            obs.motion.state(T0).position,
        )
        assert abs(pred[0, 0] - (margin - dist)) < 1e-6, (case, body.name)


@pytest.mark.parametrize("v", [0, 1])
@pytest.mark.parametrize("motion", MOTIONS)
@pytest.mark.parametrize("case", list(SHAPE_CASES))
def test_approach_speed_derivatives_match_fd(robot, traj, case, motion, v):
    """ApproachSpeedConstraint h = −ḋ − v_max and its derivatives match FD of h(t) and of d(t)."""
    vmax = 0.25
    for body in BODIES:
        obs = obstacle_for(robot, traj, body, case, motion)
        obstacles = {obs.name: obs}
        c = invqp.ApproachSpeedConstraint([body], vmax, obstacles=[obs.name], switch_safe=False)
        c.bind(robot, obstacles)
        pred, _ = check_against_fd(c, robot, traj, v, obstacles, 0.1, f"approach/{case}")
        # h = −ḋ − v_max against FD of the distance constraint's h = const − d
        dc = invqp.DistanceConstraint([body], obstacles=[obs.name])
        dc.bind(robot, obstacles)
        Hd = np.array(
            [evaluate(dc, robot, traj, t, 0, obstacles).derivatives[:, 0] for t in grid()]
        )
        err = rel_err(pred[:, 0], fd(Hd, 1) - vmax, 0.1)
        note(f"approach/{case} h-vs-dd", err)
        assert err <= TOL


@pytest.mark.parametrize("v", [0, 1])
@pytest.mark.parametrize("motion", ["static", "circular"])
def test_distance_multi_body_batch_matches_fd(robot, traj, motion, v):
    """One DistanceConstraint over spheres on three frames × two obstacles matches FD row-wise."""
    q = traj.state(T0)[0]
    centre = body_point(robot, q, BODIES[1]) + np.array([0.3, -0.1, 0.2])
    obstacles = {
        "ball": invqp.Obstacle("ball", invqp.Sphere(0.1), motion_at(motion, centre)),
        "floor": invqp.Obstacle(
            "floor", invqp.HalfSpace((0.0, 0.1, 1.0), -0.3), motion_at(motion, np.zeros(3))
        ),
    }
    c = invqp.DistanceConstraint(BODIES, margin=0.01)
    c.bind(robot, obstacles)
    assert c.size == 6
    check_against_fd(c, robot, traj, v, obstacles, 0.01, "distance/batch")


@pytest.mark.parametrize("v", [0, 1])
def test_distance_with_joint_damping_matches_fd(damped, v):
    """With joint damping D = 0.3 in the model the distance terms still match FD."""
    robot, traj = damped
    body = BODIES[1]
    obs = obstacle_for(robot, traj, body, "box-edge", "circular")
    obstacles = {obs.name: obs}
    c = invqp.DistanceConstraint([body], switch_safe=False)
    c.bind(robot, obstacles)
    check_against_fd(c, robot, traj, v, obstacles, 0.01, "distance/damped")


@pytest.mark.parametrize("v", [0, 1])
def test_cylinder_rim_first_derivative_matches_fd(robot, traj, v):
    """Cylinder rim (approximated by a fixed closest point): h and ḣ still match FD exactly."""
    body = BODIES[1]
    p = body_point(robot, traj.state(T0)[0], body)
    centre = p - OBSTACLE_ROT @ np.array([0.2, 0.1, 0.3])  # ρ > radius and z > half length
    obs = invqp.Obstacle("o", invqp.Cylinder(0.1, 0.3), motion_at("circular", centre), OBSTACLE_ROT)
    obstacles = {"o": obs}
    c = invqp.DistanceConstraint([body])
    c.bind(robot, obstacles)
    check_against_fd(c, robot, traj, v, obstacles, 0.01, "distance/cylinder-rim", lambda r: [0, 1])


# robot capsule bodies: exact derivatives on the core (sliding) and at the end cap

CAPSULE_BODY = invqp.RobotBody(
    "cap",
    "lwr_link_7",
    invqp.Capsule(0.04, 0.2),
    offset=np.array([0.0, 0.01, 0.05]),
    rotation=rpy_matrix((0.2, 0.1, 0.0)),
)


def _capsule_axis(robot: invqp.RobotModel, q: Array) -> tuple[Array, Array, Array]:
    """World centre, axis and a unit normal of the robot capsule's core segment."""
    o, R = robot.frame_placement(q, CAPSULE_BODY.frame)
    centre = o + R @ CAPSULE_BODY.offset
    Rb = R @ CAPSULE_BODY.rotation
    return centre, Rb[:, 2], Rb[:, 0]


@pytest.mark.parametrize("v", [0, 1])
@pytest.mark.parametrize("motion", ["static", "linear", "waypoints"])
@pytest.mark.parametrize("where", ["interior", "end-cap", "halfspace"])
def test_robot_capsule_distance_matches_fd(robot, traj, where, motion, v):
    """Robot capsule: every derivative exact where the closest point slides along the core
    (a rotating line) and at the end cap (exact curvature: switch_safe=False)."""
    centre, axis, perp = _capsule_axis(robot, traj.state(T0)[0])
    if where == "interior":
        obs_pos = centre + 0.03 * axis + 0.25 * perp
        shape: invqp.geometry.Shape = invqp.Sphere(0.1)
    elif where == "end-cap":
        obs_pos = centre + 0.3 * axis + 0.05 * perp
        shape = invqp.Sphere(0.1)
    else:  # a half-space facing the capsule's +z end: the closest point is that end
        normal = axis + 0.3 * perp
        normal /= np.linalg.norm(normal)
        obs_pos = centre + 0.1 * axis - 0.2 * normal
        shape = invqp.HalfSpace(tuple(-normal), 0.0)
    obs = invqp.Obstacle("o", shape, motion_at(motion, obs_pos))
    obstacles = {"o": obs}
    c = invqp.DistanceConstraint([CAPSULE_BODY], switch_safe=False)
    c.bind(robot, obstacles)
    pred, _ = check_against_fd(c, robot, traj, v, obstacles, 0.01, f"capsule-body/{where}")
    # h against Coal's capsule–obstacle distance
    q = traj.state(T0)[0]
    o, R = robot.frame_placement(q, CAPSULE_BODY.frame)
    dist = coal_distance(
        CAPSULE_BODY.shape,
        R @ CAPSULE_BODY.rotation,
        o + R @ CAPSULE_BODY.offset,
        shape,
        np.eye(3),
        obs.motion.state(T0).position,
    )
    assert abs(pred[0, 0] + dist) < 1e-6


# ------------------------------------------------------------------ joint, Cartesian, torque


@pytest.mark.parametrize("v", [0, 1])
def test_joint_position_limits_match_fd_and_state(robot, traj, v):
    """JointPositionConstraint: ±q − limit and its derivatives match q(t), q̇(t), q̈ and FD."""
    lower = -np.array([2.5, 2.0, 2.5, 2.0, 2.5, 2.0, 2.5])
    upper = np.array([2.6, 1.9, 2.4, 2.1, 2.3, 2.0, 2.2])
    c = invqp.JointPositionConstraint(lower=lower, upper=upper)
    c.bind(robot, {})
    pred, _ = check_against_fd(c, robot, traj, v, {}, 0.01, "joint_position")
    q, dq = traj.state(T0)
    ddq = robot.forward_dynamics(q, dq, traj.tau(T0))
    sign = np.concatenate((np.ones(7), -np.ones(7)))
    np.testing.assert_allclose(pred[:, 0], np.concatenate((q - upper, lower - q)), atol=1e-14)
    np.testing.assert_allclose(pred[:, 1], sign * np.tile(dq, 2), atol=1e-14)
    np.testing.assert_allclose(pred[:, 2], sign * np.tile(ddq, 2), rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("v", [0, 1])
def test_joint_velocity_limits_match_fd_and_state(robot, traj, v):
    """JointVelocityConstraint: ±q̇ − q̇_max and its derivatives match q̇(t), q̈ and FD."""
    vmax = np.array([1.0, 1.2, 1.4, 1.6, 1.8, 2.0, 2.2])
    c = invqp.JointVelocityConstraint(max_velocity=vmax)
    c.bind(robot, {})
    pred, _ = check_against_fd(c, robot, traj, v, {}, 0.1, "joint_velocity")
    q, dq = traj.state(T0)
    ddq = robot.forward_dynamics(q, dq, traj.tau(T0))
    sign = np.concatenate((np.ones(7), -np.ones(7)))
    np.testing.assert_allclose(pred[:, 0], sign * np.tile(dq, 2) - np.tile(vmax, 2), atol=1e-14)
    np.testing.assert_allclose(pred[:, 1], sign * np.tile(ddq, 2), rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("v", [0, 1])
@pytest.mark.parametrize("frame", ["lwr_link_4", "lwr_ee"])
def test_cartesian_speed_limit_matches_fd(robot, traj, frame, v):
    """CartesianSpeedConstraint: wᵀṗ − v_max matches FD of the point's placement and of h(t)."""
    offset = np.array([0.02, -0.03, 0.05])
    dirs = [[1, 0, 0], [0, -1, 0], [0, 0, 1], [1, 1, 1], [-0.3, 0.5, 0.2]]
    vmax = 0.4
    c = invqp.CartesianSpeedConstraint(frame, vmax, offset=offset, directions=dirs)
    c.bind(robot, {})
    pred, _ = check_against_fd(c, robot, traj, v, {}, 0.1, "cartesian_speed")
    P = np.array([body_point_of(robot, traj.state(t)[0], frame, offset) for t in grid()])
    w = np.asarray(dirs, float)
    w /= np.linalg.norm(w, axis=1)[:, None]
    err = rel_err(pred[:, 0], w @ fd(P, 1) - vmax, 0.1)
    note("cartesian_speed h-vs-dp", err)
    assert err <= TOL


def body_point_of(robot: invqp.RobotModel, q: Array, frame: str, offset: Array) -> Array:
    o, R = robot.frame_placement(q, frame)
    return o + R @ offset


@pytest.mark.parametrize("v", [0, 1])
def test_torque_limits_match_tau(robot, traj, v):
    """TorqueConstraint: ±τ_c − τ_max (v = 0: as aᵀu + b; v = 1: h and ḣ = ±τ̇) match τ(t) and FD."""
    tmax = np.array([150.0, 150.0, 80.0, 80.0, 60.0, 30.0, 30.0])
    c = invqp.TorqueConstraint(max_torque=tmax)
    c.bind(robot, {})
    pred, _ = check_against_fd(c, robot, traj, v, {}, 1.0, "torque")
    sign = np.concatenate((np.ones(7), -np.ones(7)))
    tau, dtau = traj.tau(T0), traj.dtau(T0)
    np.testing.assert_allclose(pred[:, 0], sign * np.tile(tau, 2) - np.tile(tmax, 2), atol=1e-12)
    if v == 1:
        np.testing.assert_allclose(pred[:, 1], sign * np.tile(dtau, 2), atol=1e-12)
    else:
        assert pred.shape == (14, 1)


# --------------------------------------------------------------------------- frame and point jets

JET_FRAMES = ["lwr_link_2", "lwr_link_4", "lwr_link_7", "lwr_ee"]


def _vee(S: Array) -> Array:
    """Axial vector of the skew part of S (…, 3, 3)."""
    A = 0.5 * (S - np.swapaxes(S, -1, -2))
    return np.stack((A[..., 2, 1], A[..., 0, 2], A[..., 1, 0]), axis=-1)


@pytest.mark.parametrize("t0", [0.05, 0.15])
@pytest.mark.parametrize("v", [0, 1])
def test_frame_jets_match_fd_of_placements(robot, traj, v, t0):
    """frame_jets ȯ, ö, (o⃛), ω, ω̇, (ω̈) match FD of Pinocchio placements; point_jets too."""
    fids = [robot.frame_id(f) for f in JET_FRAMES]
    q, dq = traj.state(t0)
    tau, u = traj.tau(t0), traj.input(t0, v)
    dyn = robot.dynamics(q, dq, tau, derivatives=v == 1)
    jet = joint_jet(q, dq, dyn, v)
    fj = frame_jets(robot, fids, jet, v)
    offsets_local = np.array([[0.02, 0.0, 0.1], [0.0, -0.05, 0.02], [0.1, 0.1, 0.0], [0, 0, 0.3]])
    pj = point_jets(fj, np.arange(len(fids)), np.einsum("fij,fj->fi", fj.rotation, offsets_local))

    # predicted full derivatives (top order: drift + input map · u)
    lin = fj.lin.copy()
    lin[:, -1] += fj.input_lin @ u
    ang = fj.ang.copy()
    ang[:, -1] += fj.input_ang @ u
    pts = pj.derivs.copy()
    pts[:, -1] += pj.input_map @ u

    O, R, P = [], [], []
    for t in grid(t0):
        qt = traj.state(t)[0]
        pos, rot = zip(*(robot.frame_placement(qt, f) for f in fids), strict=True)
        O.append(pos)
        R.append(rot)
        P.append(np.array(pos) + np.einsum("fij,fj->fi", np.array(rot), offsets_local))
    O, R, P = np.array(O), np.array(R), np.array(P)
    Rc = R[HALF]
    np.testing.assert_allclose(fj.position, O[HALF], atol=1e-14)
    np.testing.assert_allclose(fj.rotation, Rc, atol=1e-14)

    dR = [None] + [fd(R, k) for k in (1, 2, 3)]
    w = _vee(dR[1] @ np.swapaxes(Rc, 1, 2))
    dw = _vee(dR[2] @ np.swapaxes(Rc, 1, 2))
    # Ṙ = [ω]R  ⇒  skew(R⃛Rᵀ) = [ω̈] + ½[ω̇×ω] + [ω]³, [ω]³ = −|ω|²[ω]
    ddw = (
        _vee(dR[3] @ np.swapaxes(Rc, 1, 2))
        - 0.5 * np.cross(dw, w)
        + np.sum(w * w, axis=1)[:, None] * w
    )
    fd_ang = [w, dw, ddw]
    # scales: 1 cm / 0.01 rad at 10 rad/s
    for k in range(v + 2):
        e_lin = rel_err(lin[:, k], fd(O, k + 1), 0.01 * 10.0 ** (k + 1))
        e_ang = rel_err(ang[:, k], fd_ang[k], 0.01 * 10.0 ** (k + 1))
        note(f"frame_jets v={v} lin d{k + 1}", e_lin)
        note(f"frame_jets v={v} ang d{k + 1}", e_ang)
        assert e_lin <= TOL and e_ang <= TOL, (k, e_lin, e_ang)
    for k in range(v + 3):
        e_pt = rel_err(pts[:, k], fd(P, k), 0.01 * 10.0**k)
        note(f"point_jets v={v} d{k}", e_pt)
        assert e_pt <= TOL, (k, e_pt)


@pytest.mark.parametrize("v", [0, 1])
def test_point_jets_at_frame_origins_are_the_limit_of_offset_points(robot, traj, v):
    """point_jets of points at their frames' origins (the path without cross products) are
    the limit of the general path's as the offset goes to 0 (the gap shrinks with it), and
    the frames' own ȯ, ö, (o⃛) and input rows."""
    fids = [robot.frame_id(f) for f in JET_FRAMES]
    q, dq = traj.state(0.05)
    dyn = robot.dynamics(q, dq, traj.tau(0.05), derivatives=v == 1)
    fj = frame_jets(robot, fids, joint_jet(q, dq, dyn, v), v)
    idx = np.arange(len(fids))
    at_origin = point_jets(fj, idx, np.zeros((len(fids), 3)))

    def gap(eps: float) -> float:
        near = point_jets(fj, idx, np.full((len(fids), 3), eps))
        d = np.abs(near.derivs - at_origin.derivs).max()
        return float(max(d, np.abs(near.input_map - at_origin.input_map).max()))

    assert gap(1e-6) < 0.1  # the offset terms are linear in s near 0: the path's limit
    assert gap(1e-8) <= 0.02 * gap(1e-6) + 1e-12
    np.testing.assert_array_equal(at_origin.derivs[:, 0], fj.position)
    np.testing.assert_array_equal(at_origin.derivs[:, 1:], fj.lin)
    np.testing.assert_array_equal(at_origin.input_map, fj.input_lin)


# --------------------------------------------------------------------------- ABA derivatives


@pytest.mark.parametrize("damping", [0.0, 0.3])
def test_aba_derivatives_match_fd_of_forward_dynamics(damping):
    """dynamics(derivatives=True) ∂q̈/∂q, ∂q̈/∂q̇ (and q̈, M⁻¹) match FD of forward_dynamics."""
    robot = invqp.RobotModel(URDF, joint_damping=damping)
    rng = np.random.default_rng(3)
    eps = 1e-4
    w = _weights_eps()
    for _ in range(3):
        q = Q0 + rng.normal(scale=0.4, size=7)
        dq = rng.normal(scale=0.8, size=7)
        tau = robot.gravity(q) + rng.normal(scale=3.0, size=7)
        dyn = robot.dynamics(q, dq, tau, derivatives=True)
        plain = robot.dynamics(q, dq, tau)
        np.testing.assert_allclose(
            dyn.ddq, robot.forward_dynamics(q, dq, tau), rtol=1e-8, atol=1e-8
        )
        np.testing.assert_allclose(dyn.Minv, plain.Minv, rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(dyn.Minv @ dyn.M, np.eye(7), atol=1e-9)
        np.testing.assert_allclose(dyn.nle, plain.nle, atol=1e-10)
        fd_q = np.empty((7, 7))
        fd_v = np.empty((7, 7))
        for j in range(7):
            e = np.zeros(7)
            e[j] = eps
            fd_q[:, j] = (
                sum(c * robot.forward_dynamics(q + k * e, dq, tau) for k, c in w.items()) / eps
            )
            fd_v[:, j] = (
                sum(c * robot.forward_dynamics(q, dq + k * e, tau) for k, c in w.items()) / eps
            )
        # error relative to the matrix's largest entry
        e_q = float(np.abs(dyn.ddq_dq - fd_q).max() / np.abs(fd_q).max())
        e_v = float(np.abs(dyn.ddq_dv - fd_v).max() / np.abs(fd_v).max())
        note(f"aba D={damping} ddq_dq", e_q)
        note(f"aba D={damping} ddq_dv", e_v)
        assert e_q <= 1e-6 and e_v <= 1e-6, (e_q, e_v)
    if damping:  # the damping's own contribution −M⁻¹D is there
        undamped = invqp.RobotModel(URDF).dynamics(q, dq, tau - damping * dq, derivatives=True)
        np.testing.assert_allclose(
            dyn.ddq_dv, undamped.ddq_dv - damping * dyn.Minv, rtol=1e-9, atol=1e-9
        )


def _weights_eps() -> dict[int, float]:
    """4th-order central first-derivative weights {offset: weight} (unit step)."""
    return {-2: 1 / 12, -1: -2 / 3, 1: 2 / 3, 2: -1 / 12}


def test_fd_machinery_is_exact_on_polynomials():
    """The stencils differentiate a degree-6 polynomial exactly (sanity check of the FD)."""
    coeffs = np.array([0.3, -1.0, 2.0, 0.5, -0.7, 0.2, 0.1])
    poly = np.polynomial.Polynomial(coeffs)
    samples = poly(grid())
    for k in range(4):
        assert abs(fd(samples, k) - poly.deriv(k)(T0)) < 1e-6 * max(1.0, abs(poly.deriv(k)(T0)))
