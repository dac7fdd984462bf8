"""Draw one whole scene of `invqp fuzz` from (seed, index): robot, bodies, nominal, plant,
supervisor, obstacles and constraints, written as a scene file (docs/reliability.md).

Everything is drawn by ``numpy.random.default_rng(draw_seed(seed, index, attempt))`` in a
fixed order, so a sample depends on (seed, index, attempt) and the options (robots, plants,
duration) only; `scene_toml` writes the tables in a fixed layout with rounded numbers, so the
same draw gives the same file byte for byte. Attempt 0 uses the sweep's sample seed
(`invqp.sim.campaign.sweep.sample_seed`); a sample whose nominal controller diverged
alone is redrawn with attempt 1, 2, …

What a draw keeps feasible at the start (checked with Coal at q0, the arm at rest):

* every body ≥ its constraint's margin + 3 cm (scaled by the arm's size) from every obstacle
  over the first 0.5 s, and from every body it is paired with for self-collision;
* moving obstacles never pass closer to the first two joints than their size + 10 % of the
  reach (the arm cannot get out of the way there);
* torque limits ≥ 2.4 × the largest |g(q)| at q0 and at the joint target (+5 % of the
  effort; masses up to ×1.2), but never above the URDF's effort; joint-position limits
  ≥ 0.1 rad around q0; approach-speed limits above the obstacles' speed;
* the nominal's step at a plausible speed: a joint impedance's joints below JOINT_OMEGA and
  each joint's step response peaking below half its URDF velocity limit, a Cartesian step
  peaking below 0.2–1 m/s;
* the nominal gains inside the sampled-data stability region of explicit Euler, with a safety
  factor `SAFETY`: max|eig(M⁻¹D)| Δt ≤ 2 SAFETY and max|eig(M⁻¹K)| Δt² ≤ 4 SAFETY at M(q0)
  (D, K the nominal's joint-space damping and stiffness, Cartesian terms through the
  Jacobian, the null-space projector included).
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import coal
import numpy as np
from numpy.typing import NDArray

from invqp.geometry.shapes import (
    Box,
    Capsule,
    Circular,
    ConvexMesh,
    Cylinder,
    HalfSpace,
    Linear,
    Shape,
    Sphere,
    Waypoints,
    rpy_matrix,
)
from invqp.robot.model import RobotModel
from invqp.sim.campaign.fuzz_robots import ROBOTS, Segment, chain, joint_origins, load_robot
from invqp.sim.campaign.sweep import sample_seed

Array = NDArray[np.float64]

PLANTS = ("ideal", "realistic")
OBSTACLE_SHAPES = ("sphere", "box", "capsule", "cylinder", "halfspace", "mesh")
BODY_SHAPES = ("sphere", "capsule", "box")
MOTIONS = ("static", "linear", "circular", "waypoints")
KINDS = (
    "distance",
    "self_collision",
    "joint_position",
    "joint_velocity",
    "cartesian_speed",
    "approach_speed",
    "torque",
    "torque_rate",
)
CONTROL_RATE = 500.0  # [Hz]
PHYSICS_SUBSTEPS = 4
MAX_OBSTACLE_SPEED = 0.5  # [m/s]
SAFETY = 0.3  # fraction of the explicit-Euler stability bounds the nominal may use
START_CLEARANCE = 0.03  # [m] (× the arm's size) between bodies and obstacles at the start
CLEAR_TIME = 0.5  # [s] the start clearance holds this long for the arm at rest
REFERENCE_REACH = 1.2  # [m] sizes are drawn for an arm of this reach and scaled
_PROJECTOR_DAMPING = 1e-3  # [m] as invqp.controllers.cartesian_impedance
JOINT_OMEGA = 30.0  # [rad/s] largest natural frequency of a joint impedance's joint


# -- numbers as written -----------------------------------------------------------------


def _r(x: float, digits: int = 4) -> float:
    """x rounded to `digits` decimals (positions: 0.1 mm), never -0.0."""
    v = round(float(x), digits)
    return 0.0 if v == 0 else v


def _s(x: float, digits: int = 4) -> float:
    """x rounded to `digits` significant digits (gains, limits)."""
    v = float(f"{float(x):.{digits}g}")
    return 0.0 if v == 0 else v


def _vec(x: Sequence[float] | Array, digits: int = 4) -> list[float]:
    return [_r(v, digits) for v in np.asarray(x, float)]


def _unit(v: Array) -> Array:
    n = float(np.linalg.norm(v))
    return v / n if n > 1e-12 else np.array([0.0, 0.0, 1.0])


def _direction(rng: np.random.Generator) -> Array:
    return _unit(rng.normal(size=3))


def _rpy_of(R: Array) -> Array:
    """Roll-pitch-yaw [rad] of a rotation matrix (URDF convention, R = Rz Ry Rx)."""
    pitch = math.atan2(-R[2, 0], math.hypot(R[0, 0], R[1, 0]))
    if abs(math.cos(pitch)) < 1e-9:  # gimbal lock: put everything in yaw
        return np.array([0.0, pitch, math.atan2(-R[0, 1], R[1, 1])])
    return np.array([math.atan2(R[2, 1], R[2, 2]), pitch, math.atan2(R[1, 0], R[0, 0])])


def _z_along(u: Array) -> Array:
    """A rotation whose z axis is the unit vector u."""
    z = _unit(u)
    ref = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = _unit(np.cross(ref, z))
    return np.column_stack([x, np.cross(z, x), z])


# -- the draw --------------------------------------------------------------------------------


def draw_seed(seed: int, index: int, attempt: int = 0) -> int:
    """The seed of a draw: the sweep's sample seed for attempt 0, then one per redraw."""
    if attempt == 0:
        return sample_seed(seed, index)
    return int(np.random.SeedSequence(seed, spawn_key=(index, attempt)).generate_state(1)[0])


@dataclass
class Draft:
    """A drawn scene, before it is written.

    Attributes:
        tables: the scene file's TOML tables.
        meshes: mesh files to write next to the scene, file name → OBJ text.
        robot: the robot's short name.
        plant: "ideal" or "realistic".
        seed: the draw's seed (also [plant] seed).
        features: a summary of what was drawn (for the report).
    """

    tables: dict[str, Any]
    meshes: dict[str, str]
    robot: str
    plant: str
    seed: int
    features: dict[str, Any] = field(default_factory=dict)


@dataclass
class _Body:
    """A drawn robot body: its table and what the checks need."""

    table: dict[str, Any]
    joint: int
    shape: Shape
    offset: Array
    rotation: Array

    @property
    def name(self) -> str:
        return str(self.table["name"])


@dataclass
class _World:
    """The arm at q0 as the draw sees it."""

    model: RobotModel
    ee_frame: str
    q0: Array
    scale: float  # reach / REFERENCE_REACH
    reach: float  # [m]
    segments: list[Segment]
    bodies: list[_Body] = field(default_factory=list)

    def body_pose(self, body: _Body, q: Array | None = None) -> tuple[Array, Array]:
        """(R, p) of a body in the world at q (default q0)."""
        q = self.q0 if q is None else q
        frame = body.table["frame"]
        p, R = self.model.frame_placement(q, frame)
        return R @ body.rotation, p + R @ body.offset


def _shape_of(table: dict[str, Any], mesh_vertices: Array | None = None) -> Shape:
    kind = table["shape"]
    if kind == "sphere":
        return Sphere(table["radius"])
    if kind == "capsule":
        return Capsule(table["radius"], table["length"])
    if kind == "cylinder":
        return Cylinder(table["radius"], table["length"])
    if kind == "box":
        return Box(tuple(table["size"]))  # type: ignore[arg-type]
    if kind == "halfspace":
        return HalfSpace(tuple(table["normal"]), table.get("offset", 0.0))  # type: ignore[arg-type]
    assert mesh_vertices is not None
    return ConvexMesh(mesh_vertices)


def _distance(a: Shape, Ra: Array, pa: Array, b: Shape, Rb: Array, pb: Array) -> float:
    """Signed distance between two shapes' surfaces [m] (Coal)."""
    res = coal.DistanceResult()
    coal.distance(
        a.to_coal(),
        coal.Transform3s(Ra, pa),
        b.to_coal(),
        coal.Transform3s(Rb, pb),
        coal.DistanceRequest(),
        res,
    )
    return float(res.min_distance)


# -- robot, q0, bodies -------------------------------------------------------------------


def _draw_q0(rng: np.random.Generator, name: str, model: RobotModel) -> Array:
    """q0 near the robot's home: inside the limits by 0.2 rad, the controlled frame away
    from a singularity and above the base."""
    spec = ROBOTS[name]
    home = np.array(spec.home, float)
    lo, hi = model.lower + 0.2, model.upper - 0.2
    reach = sum(s.length for s in chain(model, home, spec.ee_frame))
    q = home
    for _ in range(100):
        q = home + rng.uniform(-spec.spread, spec.spread, model.n)
        q = np.where(hi > lo, np.clip(q, lo, hi), 0.5 * (model.lower + model.upper))
        q = np.array(_vec(q))
        J = model.frame_jacobian(q, spec.ee_frame)[:3]
        p = model.frame_placement(q, spec.ee_frame)[0]
        if np.linalg.svd(J, compute_uv=False)[-1] > 0.05 * reach and p[2] > 0.1 * reach:
            return q
    return np.array(_vec(np.clip(home, model.lower, model.upper)))


def _body_on(
    rng: np.random.Generator, name: str, seg: Segment, scale: float, shape: str
) -> tuple[dict[str, Any], Shape, Array, Array]:
    """A body on a link segment: (table, shape, offset, rotation in the link frame)."""
    a, b, L = seg.start, seg.end, seg.length
    if seg.length < 0.04 * scale:
        shape = "sphere"
    table: dict[str, Any] = {"name": name, "frame": seg.frame, "shape": shape}
    R = np.eye(3)
    if shape == "sphere":
        r = _r(np.clip(rng.uniform(0.25, 0.5) * L, 0.03 * scale, 0.12 * scale), 3)
        centre = a + rng.uniform(0.2, 1.0) * (b - a)
        table["radius"] = r
        shp: Shape = Sphere(r)
    else:
        length = rng.uniform(0.4, 0.9) * L
        r = float(np.clip(rng.uniform(0.15, 0.35) * L, 0.025 * scale, 0.1 * scale))
        centre = 0.5 * (a + b)
        rpy = _vec(_rpy_of(_z_along(b - a)))
        R = rpy_matrix(rpy)
        if shape == "capsule":
            table.update(radius=_r(r, 3), length=_r(length, 3))
            shp = Capsule(table["radius"], table["length"])
        else:
            size = [_r(2 * r * rng.uniform(0.8, 1.2), 3) for _ in range(2)]
            size.append(_r(length + 2 * r, 3))
            table["size"] = size
            shp = Box(tuple(size))  # type: ignore[arg-type]
        table["rpy"] = rpy
    table["offset"] = _vec(centre)
    return table, shp, np.array(table["offset"]), R


def _draw_bodies(rng: np.random.Generator, world: _World) -> None:
    """1–4 bodies: one on the controlled frame, the others on random links (not the first
    two joints' links, where nothing can get out of the way)."""
    n = world.model.n
    scale = world.scale
    # the end effector: at the controlled frame, along its z axis (the tool axis)
    shape = str(rng.choice(BODY_SHAPES, p=[0.5, 0.3, 0.2]))
    ee: dict[str, Any] = {"name": "ee", "frame": world.ee_frame, "shape": shape}
    R = np.eye(3)
    if shape == "sphere":
        ee["radius"] = _r(rng.uniform(0.04, 0.1) * scale, 3)
        ee["offset"] = [0.0, 0.0, _r(rng.uniform(0.0, 0.05) * scale)]
        shp: Shape = Sphere(ee["radius"])
    else:
        length, r = rng.uniform(0.05, 0.15) * scale, rng.uniform(0.02, 0.05) * scale
        ee["offset"] = [0.0, 0.0, _r(0.5 * length + r)]
        if shape == "capsule":
            ee.update(radius=_r(r, 3), length=_r(length, 3))
            shp = Capsule(ee["radius"], ee["length"])
        else:
            ee["size"] = [_r(2 * r, 3), _r(2 * r, 3), _r(length + 2 * r, 3)]
            shp = Box(tuple(ee["size"]))  # type: ignore[arg-type]
    world.bodies.append(_Body(ee, n - 1, shp, np.array(ee["offset"]), R))
    links = [s for s in world.segments if s.joint >= 2]
    for i in range(int(rng.integers(0, 4))):
        seg = links[int(rng.integers(len(links)))]
        shape = str(rng.choice(BODY_SHAPES, p=[0.4, 0.4, 0.2]))
        table, shp, offset, R = _body_on(rng, f"b{i + 1}_{seg.frame}", seg, scale, shape)
        world.bodies.append(_Body(table, seg.joint, shp, offset, R))


# -- nominal controller ------------------------------------------------------------------


def peak_speed(zeta: float) -> float:
    """Largest speed of the unit step response of x'' + 2ζx' + x = 1 (ω = 1) [1/s]: the
    step's peak speed is this × ω × the step."""
    z = max(float(zeta), 1e-3)
    if abs(z - 1.0) < 1e-6:
        return math.exp(-1.0)
    if z < 1.0:
        w = math.sqrt(1.0 - z * z)
        return math.exp(-z / w * math.atan2(w, z))
    a, b = z - math.sqrt(z * z - 1.0), z + math.sqrt(z * z - 1.0)  # poles −a, −b
    t = math.log(b / a) / (b - a)
    return (math.exp(-a * t) - math.exp(-b * t)) / (b - a)


def _spectral(M: Array, X: Array) -> float:
    """max |eig(M⁻¹X)|."""
    return float(np.abs(np.linalg.eigvals(np.linalg.solve(M, X))).max())


def _cartesian_terms(
    J: Array, KC: Array, DC: Array, Dq: Array, dM: float, Kn: Array, Dn: Array, M: Array
) -> tuple[Array, Array]:
    """Joint-space (K, D) of the Cartesian impedance at rest: JᵀK_CJ + N K_n and
    JᵀD_CJ + D_q + d_M M + N D_n, N the controller's null-space projector."""
    A = J @ J.T + _PROJECTOR_DAMPING**2 * np.eye(3)
    N = np.eye(J.shape[1]) - J.T @ np.linalg.solve(A, J)
    K = (J.T * KC) @ J + N * Kn
    D = (J.T * DC) @ J + np.diag(Dq) + dM * M + N * Dn
    return K, D


def _draw_controller(
    rng: np.random.Generator, world: _World, name: str, dt: float
) -> tuple[dict[str, Any], Array | None, Array, dict[str, Any]]:
    """The nominal: (table, joint target or None, controlled frame's target position,
    features). Gains drawn as a user might, then scaled into the stability region."""
    model, q0, scale = world.model, world.q0, world.scale
    M = model.inertia(q0)
    # a joint's inertia with the others free: 1 / (M⁻¹)_ii ≤ M_ii (what its own gains see)
    m_free = 1.0 / np.diag(np.linalg.inv(M))
    J = model.frame_jacobian(q0, world.ee_frame)[:3]
    p0 = model.frame_placement(q0, world.ee_frame)[0]
    n = model.n
    feats: dict[str, Any] = {}
    if rng.random() < 0.5:
        kC = float(np.exp(rng.uniform(np.log(100.0), np.log(800.0))))
        KC = np.full(3, kC) if rng.random() < 0.7 else kC * rng.uniform(0.5, 1.5, 3)
        Lam = np.linalg.inv(J @ np.linalg.solve(M, J.T) + 1e-6 * np.eye(3))
        mass = float(np.clip(np.exp(np.log(np.linalg.eigvalsh(Lam)).mean()), 0.05, 20.0))
        DC = 2.0 * rng.uniform(0.7, 2.0) * np.sqrt(KC * mass)
        dM = float(rng.uniform(0.5, 3.0)) if rng.random() < 0.6 else 0.0
        Dq = m_free * rng.uniform(0.0, 2.0) if rng.random() < 0.3 else np.zeros(n)
        wn = float(np.exp(rng.uniform(np.log(5.0), np.log(40.0))))
        Kn = m_free * wn**2
        Dn = 2.0 * rng.uniform(0.5, 1.5) * np.sqrt(Kn * m_free)
        z = np.zeros(n)
        # each term alone within its share of the bounds (Cartesian, joint, null space),
        # then the sum (for symmetric terms the largest eigenvalue is subadditive)
        parts = (
            (_cartesian_terms(J, KC, DC, z, 0.0, z, z, M), "cartesian"),
            (_cartesian_terms(J, 0 * KC, 0 * DC, Dq, dM, z, z, M), "joint"),
            (_cartesian_terms(J, 0 * KC, 0 * DC, z, 0.0, Kn, Dn, M), "nullspace"),
        )
        scaled = []
        for (K, D), part in parts:
            cK = min(1.0, 2 * SAFETY / max(_spectral(M, K) * dt**2, 1e-300))
            cD = min(1.0, (2 * SAFETY / 3) / max(_spectral(M, D) * dt * cK**0.5, 1e-300))
            if cK < 1.0 or cD < 1.0:
                scaled.append(part)
            c = cK**0.5 * cD  # the damping: with the stiffness (same ζ), then alone
            if part == "cartesian":
                KC, DC = KC * cK, DC * c
            elif part == "joint":
                Dq, dM = Dq * c, dM * c
            else:
                Kn, Dn = Kn * cK, Dn * c
        K, D = _cartesian_terms(J, KC, DC, Dq, dM, Kn, Dn, M)
        lamK, lamD = _spectral(M, K) * dt**2, _spectral(M, D) * dt
        if lamK > 4 * SAFETY:
            c = 4 * SAFETY / lamK
            KC, Kn = KC * c, Kn * c
            DC, Dn, Dq, dM = DC * c**0.5, Dn * c**0.5, Dq * c**0.5, dM * c**0.5
            scaled.append("all")
        lamD = _spectral(M, _cartesian_terms(J, KC, DC, Dq, dM, Kn, Dn, M)[1]) * dt
        if lamD > 2 * SAFETY:
            c = 2 * SAFETY / lamD
            DC, Dn, Dq, dM = DC * c, Dn * c, Dq * c, dM * c
            scaled.append("all")
        feats["scaled"] = sorted(set(scaled))
        # a step the nominal takes at a plausible speed (the peak of the step response
        # along the stiffest axis, the inertial damping counted in ζ)
        wC = float(np.sqrt(KC.max() / mass))
        zC = float(DC[int(KC.argmax())] / (2 * np.sqrt(KC.max() * mass)) + dM / (2 * wC))
        v_max = float(rng.uniform(0.2, 1.0)) * max(scale, 0.5)
        size = min(float(rng.uniform(0.03, 0.3)) * scale, v_max / (wC * peak_speed(zC)))
        step = _direction(rng) * max(size, 0.02 * scale)
        target = p0 + step
        target[2] = max(target[2], 0.1 * world.reach)
        table: dict[str, Any] = {
            "type": "cartesian_impedance",
            "frame": world.ee_frame,
            "stiffness": _s(KC[0]) if np.ptp(KC) == 0 else [_s(v) for v in KC],
            "damping": _s(DC[0]) if np.ptp(DC) == 0 else [_s(v) for v in DC],
            "target": _vec(target),
        }
        if Dq.any():
            table["joint_damping"] = [_s(v) for v in Dq]
        if dM:
            table["inertial_damping"] = _s(dM)
        table["nullspace_stiffness"] = [_s(v) for v in Kn]
        table["nullspace_damping"] = [_s(v) for v in Dn]
        # what was written is what is checked
        K, D = _cartesian_terms(
            J,
            np.broadcast_to(np.asarray(table["stiffness"], float), (3,)),
            np.broadcast_to(np.asarray(table["damping"], float), (3,)),
            np.asarray(table.get("joint_damping", np.zeros(n)), float),
            float(table.get("inertial_damping", 0.0)),
            np.asarray(table["nullspace_stiffness"], float),
            np.asarray(table["nullspace_damping"], float),
            M,
        )
        feats.update(controller="cartesian_impedance", step_m=_r(float(np.linalg.norm(step))))
        q_target = None
        p_target = np.array(table["target"])
    else:
        if rng.random() < 0.5:  # inertia-scaled gains
            w = float(np.exp(rng.uniform(np.log(3.0), np.log(20.0))))
            Kj = m_free * w**2
            Dj = 2.0 * rng.uniform(0.5, 1.5) * np.sqrt(Kj * m_free)
            feats["gains"] = "inertia_scaled"
        else:  # effort-scaled gains, as a user reading the data sheet might
            effort = np.where(model.effort_limit > 0, model.effort_limit, 1.0)
            Kj = rng.uniform(50.0, 400.0) * effort / effort.max()
            Dj = Kj * rng.uniform(0.05, 0.3)
            feats["gains"] = "effort_scaled"
        # per joint first (a diagonal bound, at most JOINT_OMEGA, ζ ≥ 0.5), then the matrix
        Kj = np.minimum(Kj, np.minimum(4 * SAFETY / dt**2, JOINT_OMEGA**2) * m_free)
        Dj = np.clip(Dj, np.sqrt(Kj * m_free), 2 * SAFETY * m_free / dt)
        lamK, lamD = _spectral(M, np.diag(Kj)) * dt**2, _spectral(M, np.diag(Dj)) * dt
        if lamK > 4 * SAFETY:
            Kj = Kj * 4 * SAFETY / lamK
        if lamD > 2 * SAFETY:
            Dj = Dj * 2 * SAFETY / lamD
        feats["scaled"] = (["stiffness"] if lamK > 4 * SAFETY else []) + (
            ["damping"] if lamD > 2 * SAFETY else []
        )
        lo, hi = model.lower + 0.15, model.upper - 0.15
        dq = rng.uniform(-0.4, 0.4, n)
        moved = float(np.linalg.norm(model.frame_placement(q0 + dq, world.ee_frame)[0] - p0))
        want = rng.uniform(0.03, 0.3) * scale
        dq = dq * min(want / max(moved, 1e-6), 1.5)
        # each joint's step response peaks below half its velocity limit
        w = np.sqrt(Kj / m_free)
        zeta = Dj / (2 * np.sqrt(Kj * m_free))
        peak = w * np.array([peak_speed(z) for z in zeta]) * np.abs(dq)
        limit = 0.5 * np.where(model.velocity_limit > 0, model.velocity_limit, 2.0)
        dq = dq * np.minimum(1.0, limit / np.maximum(peak, 1e-12))
        q_target = np.clip(q0 + dq, lo, hi)
        q_target = np.array(_vec(q_target))
        table = {
            "type": "joint_impedance",
            "stiffness": [_s(v) for v in Kj],
            "damping": [_s(v) for v in Dj],
            "target": q_target.tolist(),
        }
        K, D = np.diag(table["stiffness"]), np.diag(table["damping"])
        p_target = model.frame_placement(q_target, world.ee_frame)[0]
        feats.update(controller="joint_impedance", step_m=_r(float(np.linalg.norm(p_target - p0))))
    feats["eig_K_dt2"] = _s(_spectral(M, K) * dt**2, 3)
    feats["eig_D_dt"] = _s(_spectral(M, D) * dt, 3)
    return table, q_target, p_target, feats


# -- plant and estimation ----------------------------------------------------------------


def _draw_plant(
    rng: np.random.Generator, world: _World, realistic: bool, seed: int
) -> tuple[dict[str, Any], dict[str, Any]]:
    """([plant], [supervisor]): an ideal plant with default settings, or a realistic one
    with the estimation docs/estimation.md recommends for it."""
    if not realistic:
        return {"seed": seed}, {}
    model = world.model
    effort = np.where(model.effort_limit > 0, model.effort_limit, 1.0)
    friction = 0.005 * effort * rng.uniform(0.5, 2.0, model.n)
    from_positions = bool(rng.random() < 0.8)
    plant: dict[str, Any] = {
        "mass_scale": _r(rng.uniform(0.85, 1.2), 3),
        "joint_friction": [_s(v, 3) for v in friction],
        "delay_cycles": int(rng.integers(0, 3)),
        "position_noise": _s(rng.uniform(0.0, 5e-5), 2),
        "velocity_from_positions": from_positions,
        "velocity_filter": float(rng.choice([0.0, 0.005])) if from_positions else 0.0,
        "seed": seed,
    }
    m = np.diag(model.inertia(world.q0))
    heavy = m >= 0.1 * m.max()
    supervisor: dict[str, Any] = {
        # q̇ from encoder positions: the extended-state observer; q̇ measured: momentum
        "observer": "extended_state" if from_positions else "momentum",
        "observer_gain": 60.0 if from_positions else 100.0,
        "disturbance_rate": from_positions,
        "compensate_sensing": True,
        # the friction the estimate cannot follow, on the heavy joints only
        "disturbance_margin": [
            _s(0.3 * f, 3) if h else 0.0
            for f, h in zip(plant["joint_friction"], heavy, strict=True)
        ],
    }
    return plant, supervisor


# -- obstacles ---------------------------------------------------------------------------


def _icosahedron() -> tuple[Array, list[tuple[int, int, int]]]:
    t = (1.0 + 5**0.5) / 2
    v = np.array(
        [
            [-1, t, 0],
            [1, t, 0],
            [-1, -t, 0],
            [1, -t, 0],
            [0, -1, t],
            [0, 1, t],
            [0, -1, -t],
            [0, 1, -t],
            [t, 0, -1],
            [t, 0, 1],
            [-t, 0, -1],
            [-t, 0, 1],
        ],
        float,
    )
    faces = [
        (0, 11, 5),
        (0, 5, 1),
        (0, 1, 7),
        (0, 7, 10),
        (0, 10, 11),
        (1, 5, 9),
        (5, 11, 4),
        (11, 10, 2),
        (10, 7, 6),
        (7, 1, 8),
        (3, 9, 4),
        (3, 4, 2),
        (3, 2, 6),
        (3, 6, 8),
        (3, 8, 9),
        (4, 9, 5),
        (2, 4, 11),
        (6, 2, 10),
        (8, 6, 7),
        (9, 8, 1),
    ]
    return v / np.linalg.norm(v[0]), faces


def mesh_obj(vertices: Array, faces: Sequence[tuple[int, int, int]]) -> str:
    """A Wavefront OBJ of a triangle mesh (vertices [m], 1-based faces)."""
    lines = ["# convex mesh drawn by invqp fuzz"]
    lines += [f"v {x!r} {y!r} {z!r}" for x, y, z in (map(float, p) for p in vertices)]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in faces]
    return "\n".join(lines) + "\n"


@dataclass
class _Obstacle:
    table: dict[str, Any]
    shape: Shape
    rotation: Array
    bound: float  # radius of a ball around the frame origin holding the shape [m]
    speed: float  # largest speed of its motion [m/s]
    motion_kind: str
    aim: str
    mesh: str | None = None


def _obstacle_shape(
    rng: np.random.Generator, kind: str, scale: float
) -> tuple[dict[str, Any], Shape, float, Array | None]:
    """(shape keys, shape, bounding radius, mesh vertices or None)."""
    u = lambda a, b: _r(rng.uniform(a, b) * scale, 3)  # noqa: E731
    if kind == "sphere":
        r = u(0.05, 0.2)
        return {"shape": "sphere", "radius": r}, Sphere(r), r, None
    if kind == "box":
        sx, sy, sz = (u(0.05, 0.4) for _ in range(3))
        size = [sx, sy, sz]
        return {"shape": "box", "size": size}, Box((sx, sy, sz)), 0.5 * math.hypot(*size), None
    if kind == "capsule":
        r, length = u(0.03, 0.12), u(0.05, 0.4)
        return (
            {"shape": "capsule", "radius": r, "length": length},
            Capsule(r, length),
            r + length / 2,
            None,
        )
    if kind == "cylinder":
        r, length = u(0.03, 0.15), u(0.05, 0.4)
        bound = math.hypot(r, length / 2)
        return (
            {"shape": "cylinder", "radius": r, "length": length},
            Cylinder(r, length),
            bound,
            None,
        )
    ico, _ = _icosahedron()
    axes = np.array([u(0.05, 0.2) for _ in range(3)])
    verts = np.array([_vec(p * axes) for p in ico])
    bound = float(np.linalg.norm(verts, axis=1).max())
    return {"shape": "mesh", "file": "", "scale": 1.0}, ConvexMesh(verts), bound, verts


def _motion(
    rng: np.random.Generator, kind: str, P: Array, T: float, duration: float, scale: float
) -> tuple[dict[str, Any], float]:
    """A motion through P at time T [s]: (its table, its largest speed [m/s])."""
    v = float(rng.uniform(0.05, MAX_OBSTACLE_SPEED))
    if kind == "static":
        return {"type": "static", "position": _vec(P)}, 0.0
    if kind == "linear":
        d = _direction(rng)
        return {"type": "linear", "start": _vec(P - d * v * T), "velocity": _vec(d * v)}, v
    if kind == "circular":
        axis = _direction(rng)
        rho = float(rng.uniform(0.1, 0.35) * scale)
        w = v / rho * (1.0 if rng.random() < 0.5 else -1.0)
        ref = np.array([1.0, 0.0, 0.0]) if abs(axis[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        e1 = _unit(np.cross(axis, ref))
        e2 = np.cross(axis, e1)
        alpha = float(rng.uniform(-np.pi, np.pi))
        centre = P - rho * (np.cos(alpha) * e1 + np.sin(alpha) * e2)
        table = {
            "type": "circular",
            "center": _vec(centre),
            "radius": _r(rho),
            "angular_velocity": _r(w),
            "axis": _vec(axis),
            "phase": _r(math.remainder(alpha - w * T, 2 * math.pi)),
        }
        return table, abs(table["radius"] * table["angular_velocity"])  # type: ignore[operator]
    # waypoints: in from afar to P at T (quintic: peak speed 1.875 distance / time), a
    # pause, then out to another point
    d = _direction(rng)
    dist = float(rng.uniform(0.2, 0.6) * scale)
    t_in = 1.875 * dist / v
    if t_in > T:
        t_in, dist = T, v * T / 1.875
    hold = float(rng.uniform(0.2, 1.0))
    out = _direction(rng)
    times = [T - t_in, T, T + hold, T + hold + t_in]
    points = [P - d * dist, P, P, P + out * dist]
    if times[0] <= 0.0:
        times, points = times[1:], points[1:]
        times[0] = max(times[0], 1e-3)
    table = {
        "type": "waypoints",
        "points": [_vec(p) for p in points],
        "times": [_r(t, 3) for t in times],
    }
    pts, ts = np.asarray(table["points"]), np.asarray(table["times"])
    speed = float((1.875 * np.linalg.norm(np.diff(pts, axis=0), axis=1) / np.diff(ts)).max())
    return table, speed


def _position(motion: dict[str, Any], t: float) -> Array:
    """The obstacle frame's position at t [s] from its motion table."""
    if motion["type"] == "static":
        return np.array(motion["position"], float)
    if motion["type"] == "linear":
        return Linear(motion["start"], motion["velocity"]).state(t).position
    if motion["type"] == "circular":
        keys = ("center", "radius", "angular_velocity", "axis", "phase")
        return Circular(*(motion[k] for k in keys)).state(t).position
    return Waypoints(motion["points"], motion["times"]).state(t).position


def _clear(
    world: _World, ob: _Obstacle, margin: float, duration: float, base_points: Array
) -> bool:
    """Start clearance of every body over the first CLEAR_TIME s and the base clearance of
    the obstacle's path."""
    need = margin + START_CLEARANCE * world.scale
    motion: dict[str, Any] = ob.table["motion"]
    times = np.linspace(0.0, CLEAR_TIME, 6) if ob.speed > 0 else np.zeros(1)
    for t in times:
        pos = _position(motion, float(t))
        for body in world.bodies:
            R, p = world.body_pose(body)
            if _distance(body.shape, R, p, ob.shape, ob.rotation, pos) < need:
                return False
    if isinstance(ob.shape, HalfSpace) or ob.speed == 0.0:
        far = 0.0 if isinstance(ob.shape, HalfSpace) else ob.bound + 0.1 * world.reach
        if far:
            pos = np.array(motion["position"], float)
            if np.linalg.norm(base_points - pos, axis=1).min() < far:
                return False
        return True
    for t in np.linspace(0.0, duration, max(2, int(duration / 0.05) + 1)):
        pos = _position(motion, float(t))
        if np.linalg.norm(base_points - pos, axis=1).min() < ob.bound + 0.1 * world.reach:
            return False
    return True


def _draw_obstacles(
    rng: np.random.Generator,
    world: _World,
    aims: list[tuple[str, Array]],
    margin: float,
    duration: float,
    stem: str,
) -> list[_Obstacle]:
    """1–5 obstacles, the first aimed at a point the nominal reaches, the others aimed
    with probability 1/2; any that cannot start clear is drawn again, and again unaimed."""
    count = int(rng.integers(1, 6))
    base_points = joint_origins(world.model, world.q0)[:2]
    out: list[_Obstacle] = []
    halfspace_taken = False
    for j in range(count):
        aimed = j == 0 or rng.random() < 0.5
        choices = [s for s in OBSTACLE_SHAPES if not (s == "halfspace" and halfspace_taken)]
        kind = str(rng.choice(choices))
        name = f"o{j}_{kind}"
        for attempt in range(24):
            if attempt >= 12:
                aimed = False
            if aimed:
                label, P = aims[int(rng.integers(len(aims)))]
                T = float(
                    rng.uniform(0.5, 0.9) * duration
                    if label == "target"
                    else rng.uniform(0.3, 0.85) * duration
                )
                T = max(T, min(0.5, 0.9 * duration))
            else:
                label = "none"
                d = _direction(rng)
                d[2] = abs(d[2])
                P = d * rng.uniform(0.5, 1.1) * world.reach
                T = float(rng.uniform(0.0, duration))
            rotation = np.eye(3)
            if kind == "halfspace":
                ee = world.model.frame_placement(world.q0, world.ee_frame)[0]
                towards = _unit(ee - P) if np.linalg.norm(ee - P) > 1e-3 else _direction(rng)
                normal = _unit(towards + 0.5 * _direction(rng))
                if not aimed:  # a wall beyond the arm's start, facing it
                    P = ee - normal * rng.uniform(0.3, 0.8) * world.reach
                shape_keys: dict[str, Any] = {
                    "shape": "halfspace",
                    "normal": _vec(normal),
                    "offset": _r(rng.uniform(-0.05, 0.05) * world.scale),
                }
                shape: Shape = _shape_of(shape_keys)
                bound, verts, motion_kind = 0.0, None, "static"
                motion, speed = {"type": "static", "position": _vec(P)}, 0.0
            else:
                shape_keys, shape, bound, verts = _obstacle_shape(rng, kind, world.scale)
                if kind != "sphere":
                    rpy = _vec(rng.uniform(-np.pi, np.pi, 3))
                    shape_keys["rpy"] = rpy
                    rotation = rpy_matrix(rpy)
                motion_kind = str(rng.choice(MOTIONS))
                if motion_kind == "static" and aimed:  # touch the aim point, do not bury it
                    P = P + _direction(rng) * rng.uniform(0.0, 0.8) * bound
                motion, speed = _motion(rng, motion_kind, P, T, duration, world.scale)
            table = {"name": name, **shape_keys, "motion": motion}
            mesh = None
            if verts is not None:
                mesh = f"{stem}_{name}.obj"
                table["file"] = mesh
            ob = _Obstacle(table, shape, rotation, bound, speed, motion_kind, label, mesh)
            if _clear(world, ob, margin, duration, base_points):
                out.append(ob)
                halfspace_taken |= kind == "halfspace"
                break
    if not out:  # nothing started clear: a ball far from the arm
        r = 0.1 * world.scale
        P = np.array([0.0, 0.0, 1.0]) * (world.reach + 0.5) + np.array([world.reach, 0, 0])
        table = {
            "name": "o0_sphere",
            "shape": "sphere",
            "radius": _r(r, 3),
            "motion": {"type": "static", "position": _vec(P)},
        }
        out.append(_Obstacle(table, Sphere(table["radius"]), np.eye(3), r, 0.0, "static", "none"))
    return out


# -- constraints -------------------------------------------------------------------------


def _self_pairs(world: _World, margin: float) -> list[list[str]]:
    """Body pairs on links two or more joints apart, clear at q0."""
    pairs = []
    bodies = world.bodies
    for i, a in enumerate(bodies):
        for b in bodies[i + 1 :]:
            if abs(a.joint - b.joint) < 2:
                continue
            Ra, pa = world.body_pose(a)
            Rb, pb = world.body_pose(b)
            if _distance(a.shape, Ra, pa, b.shape, Rb, pb) > margin + 0.02 * world.scale:
                pairs.append([a.name, b.name])
    return pairs


def _draw_constraints(
    rng: np.random.Generator,
    world: _World,
    margin: float,
    q_target: Array | None,
    obstacle_speed: float,
) -> list[dict[str, Any]]:
    """distance always; each other kind with probability ~1/2, sized to a feasible start."""
    model, q0 = world.model, world.q0
    out: list[dict[str, Any]] = [{"type": "distance", "name": "distance", "margin": margin}]
    sc_margin = _r(rng.uniform(0.0, 0.01))
    pairs = _self_pairs(world, sc_margin)
    if pairs and rng.random() < 0.6:
        out.append(
            {
                "type": "self_collision",
                "name": "self_collision",
                "pairs": pairs,
                "margin": sc_margin,
            }
        )
    if rng.random() < 0.5:
        room_lo, room_hi = rng.uniform(0.3, 1.5, model.n), rng.uniform(0.3, 1.5, model.n)
        lower = np.maximum(model.lower, q0 - room_lo)
        upper = np.minimum(model.upper, q0 + room_hi)
        lower = np.minimum(lower, q0 - 0.1)
        upper = np.maximum(upper, q0 + 0.1)
        out.append(
            {
                "type": "joint_position",
                "name": "joint_position",
                "lower": _vec(np.floor(lower * 1e4) / 1e4),
                "upper": _vec(np.ceil(upper * 1e4) / 1e4),
            }
        )
    if rng.random() < 0.5:
        out.append(
            {
                "type": "joint_velocity",
                "name": "joint_velocity",
                "max_velocity": _r(rng.uniform(0.5, 1.5), 3),
            }
        )
    if rng.random() < 0.4:
        out.append(
            {
                "type": "cartesian_speed",
                "name": "cartesian_speed",
                "frame": world.ee_frame,
                "max_speed": _r(rng.uniform(0.25, 1.0), 3),
            }
        )
    if rng.random() < 0.4:
        out.append(
            {
                "type": "approach_speed",
                "name": "approach_speed",
                "max_speed": _r(obstacle_speed + rng.uniform(0.1, 0.5), 3),
            }
        )
    effort = np.where(model.effort_limit > 0, model.effort_limit, 1.0)
    gravity = np.abs(model.gravity(q0))
    if q_target is not None:
        gravity = np.maximum(gravity, np.abs(model.gravity(q_target)))
    floor = 2.0 * 1.2 * gravity + 0.05 * effort  # masses up to ×1.2 on a realistic plant
    # never above what the drive delivers (the URDF's effort)
    max_torque = np.minimum(np.maximum(effort * rng.uniform(0.4, 1.0, model.n), floor), effort)
    if rng.random() < 0.5:
        out.append(
            {"type": "torque", "name": "torque", "max_torque": [_s(v, 3) for v in max_torque]}
        )
    if rng.random() < 0.4:
        rate = effort * rng.uniform(10.0, 60.0)
        out.append(
            {"type": "torque_rate", "name": "torque_rate", "max_rate": [_s(v, 3) for v in rate]}
        )
    return out


# -- the scene ---------------------------------------------------------------------------


def draw_scene(
    seed: int,
    index: int,
    attempt: int = 0,
    robots: Sequence[str] = tuple(ROBOTS),
    plants: Sequence[str] = PLANTS,
    duration: float = 6.0,
) -> Draft:
    """Draw sample `index` of a fuzz campaign seeded with `seed` (see the module docstring).

    Args:
        seed: the campaign's seed S.
        index: the sample's index i.
        attempt: 0, then 1, 2, … for redraws of a sample whose nominal diverged.
        robots: short names to draw from (`invqp.sim.campaign.fuzz_robots.ROBOTS`).
        plants: "ideal" and/or "realistic".
        duration: simulated time [s].
    """
    s = draw_seed(seed, index, attempt)
    rng = np.random.default_rng(s)
    stem = f"{index:04d}"
    robot = str(robots[int(rng.integers(len(robots)))])
    plant_kind = str(plants[int(rng.integers(len(plants)))])
    spec = ROBOTS[robot]
    model = load_robot(robot)
    q0 = _draw_q0(rng, robot, model)
    segments = chain(model, q0, spec.ee_frame)
    reach = float(sum(sg.length for sg in segments))
    world = _World(model, spec.ee_frame, q0, reach / REFERENCE_REACH, reach, segments)
    _draw_bodies(rng, world)
    dt = 1.0 / CONTROL_RATE
    controller, q_target, p_target, feats = _draw_controller(rng, world, robot, dt)
    plant, supervisor = _draw_plant(rng, world, plant_kind == "realistic", s)
    # where the nominal goes: the target, points of its path, the bodies' places
    p0 = model.frame_placement(q0, spec.ee_frame)[0]
    aims: list[tuple[str, Array]] = [("target", p_target), ("target", p_target)]
    for u in rng.uniform(0.3, 0.9, 2):
        if q_target is None:
            aims.append(("path", p0 + u * (p_target - p0)))
        else:
            q = q0 + u * (q_target - q0)
            aims.append(("path", model.frame_placement(q, spec.ee_frame)[0]))
    for body in world.bodies[1:]:
        aims.append(("body", world.body_pose(body, q_target)[1]))
    margin = _r(rng.uniform(0.0, 0.02)) if rng.random() < 0.6 else 0.0
    obstacles = _draw_obstacles(rng, world, aims, margin, duration, stem)
    speed = max(o.speed for o in obstacles)
    constraints = _draw_constraints(rng, world, margin, q_target, speed)
    meshes = {}
    for o in obstacles:
        if o.mesh is not None:
            assert isinstance(o.shape, ConvexMesh)
            meshes[o.mesh] = mesh_obj(np.asarray(o.shape.vertices), _icosahedron()[1])
    robot_table: dict[str, Any] = {"urdf": spec.urdf, "q0": q0.tolist()}
    if spec.locked_joints:
        robot_table["locked_joints"] = dict(spec.locked_joints)
    robot_table["bodies"] = [b.table for b in world.bodies]
    kinds = [c["type"] for c in constraints]
    obstacle_text = ", ".join(
        f"{o.table['shape']}/{o.motion_kind}" + (f"→{o.aim}" if o.aim != "none" else "")
        for o in obstacles
    )
    description = (
        f"fuzz seed {seed} sample {index}: {robot}, {plant_kind} plant, "
        f"{feats['controller']}, obstacles {obstacle_text}; constraints {', '.join(kinds)}"
    )
    tables: dict[str, Any] = {
        "name": f"fuzz_{stem}",
        "description": description,
        "duration": float(duration),
        "control_rate": CONTROL_RATE,
        "physics_substeps": PHYSICS_SUBSTEPS,
        "robot": robot_table,
        "controller": controller,
        "supervisor": supervisor,
        "plant": plant,
        "obstacles": [o.table for o in obstacles],
        "constraints": constraints,
    }
    features = {
        "attempt": attempt,
        **feats,
        "bodies": [f"{b.table['shape']}@{b.table['frame']}" for b in world.bodies],
        "obstacles": [
            {
                "shape": o.table["shape"],
                "motion": o.motion_kind,
                "aim": o.aim,
                "speed": _r(o.speed, 3),
            }
            for o in obstacles
        ],
        "constraints": kinds,
    }
    if plant_kind == "realistic":
        features["plant"] = {
            k: plant[k] for k in ("mass_scale", "delay_cycles", "position_noise")
        } | {"velocity_from_positions": plant["velocity_from_positions"]}
    return Draft(tables, meshes, robot, plant_kind, s, features)


# -- writing -----------------------------------------------------------------------------


def _value(v: Any) -> str:
    """A TOML value."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int | np.integer):
        return str(int(v))
    if isinstance(v, float | np.floating):
        x = float(v)
        if not math.isfinite(x):
            raise ValueError(f"a non-finite number in a drawn scene: {x}")
        return repr(x)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(f"no TOML for {type(v).__name__}")


def _is_tables(v: Any) -> bool:
    return isinstance(v, list) and bool(v) and all(isinstance(x, dict) for x in v)


_INLINE = ("motion", "locked_joints")  # tables written inline


def _emit(lines: list[str], prefix: str, table: dict[str, Any]) -> None:
    """Keys of a table: values (and the inline tables) first, then sub-tables."""
    nested = {k for k, v in table.items() if (isinstance(v, dict) and k not in _INLINE)}
    nested |= {k for k, v in table.items() if _is_tables(v)}
    for k, v in table.items():
        if k not in nested:
            lines.append(f"{k} = {_value(v)}")
    for k in (k for k in table if k in nested):
        v = table[k]
        if isinstance(v, dict):
            lines += ["", f"[{prefix}{k}]"]
            _emit(lines, f"{prefix}{k}.", v)
        else:
            for item in v:
                lines += ["", f"[[{prefix}{k}]]"]
                _emit(lines, f"{prefix}{k}.", item)


def scene_toml(tables: dict[str, Any], header: str = "") -> str:
    """The scene file's text: a comment header, the top-level keys, then each table in
    order (motions and locked joints inline)."""
    lines = [f"# {line}" if line else "#" for line in header.splitlines()]
    _emit(lines, "", tables)
    return "\n".join(lines) + "\n"


def write_scene(draft: Draft, folder: str | Path, header: str = "") -> Path:
    """Write the draft as FOLDER/NNNN.toml (and its mesh files next to it); its path."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    for name, text in draft.meshes.items():
        (folder / name).write_text(text)
    path = folder / f"{draft.tables['name'].removeprefix('fuzz_')}.toml"
    path.write_text(scene_toml(draft.tables, header))
    return path


__all__ = [
    "KINDS",
    "MOTIONS",
    "OBSTACLE_SHAPES",
    "PLANTS",
    "SAFETY",
    "Draft",
    "draw_scene",
    "draw_seed",
    "mesh_obj",
    "scene_toml",
    "write_scene",
]
