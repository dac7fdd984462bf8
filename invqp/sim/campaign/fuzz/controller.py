"""A fuzz draw's nominal controller: a Cartesian or joint impedance with gains drawn as a
user might, then scaled into the sampled-data stability region of explicit Euler
(max|eig(M⁻¹D)| Δt ≤ 2 SAFETY, max|eig(M⁻¹K)| Δt² ≤ 4 SAFETY at M(q0)), and a step the
nominal takes at a plausible speed.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from invqp.sim.campaign.fuzz.world import (
    Array,
    World,
    random_direction,
    rounded,
    rounded_list,
    significant,
)

SAFETY = 0.3  # fraction of the explicit-Euler stability bounds the nominal may use
_PROJECTOR_DAMPING = 1e-3  # [m] as invqp.controllers.cartesian_impedance
JOINT_OMEGA = 30.0  # [rad/s] largest natural frequency of a joint impedance's joint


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


def draw_controller(
    rng: np.random.Generator, world: World, name: str, dt: float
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
        step = random_direction(rng) * max(size, 0.02 * scale)
        target = p0 + step
        target[2] = max(target[2], 0.1 * world.reach)
        table: dict[str, Any] = {
            "type": "cartesian_impedance",
            "frame": world.ee_frame,
            "stiffness": significant(KC[0]) if np.ptp(KC) == 0 else [significant(v) for v in KC],
            "damping": significant(DC[0]) if np.ptp(DC) == 0 else [significant(v) for v in DC],
            "target": rounded_list(target),
        }
        if Dq.any():
            table["joint_damping"] = [significant(v) for v in Dq]
        if dM:
            table["inertial_damping"] = significant(dM)
        table["nullspace_stiffness"] = [significant(v) for v in Kn]
        table["nullspace_damping"] = [significant(v) for v in Dn]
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
        feats.update(controller="cartesian_impedance", step_m=rounded(float(np.linalg.norm(step))))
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
        q_target = np.array(rounded_list(q_target))
        table = {
            "type": "joint_impedance",
            "stiffness": [significant(v) for v in Kj],
            "damping": [significant(v) for v in Dj],
            "target": q_target.tolist(),
        }
        K, D = np.diag(table["stiffness"]), np.diag(table["damping"])
        p_target = model.frame_placement(q_target, world.ee_frame)[0]
        feats.update(
            controller="joint_impedance", step_m=rounded(float(np.linalg.norm(p_target - p0)))
        )
    feats["eig_K_dt2"] = significant(_spectral(M, K) * dt**2, 3)
    feats["eig_D_dt"] = significant(_spectral(M, D) * dt, 3)
    return table, q_target, p_target, feats


__all__ = [
    "JOINT_OMEGA",
    "SAFETY",
    "draw_controller",
    "peak_speed",
]
