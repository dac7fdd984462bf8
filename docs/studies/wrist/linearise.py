"""Discrete-time linearisation of the supervised closed loop (chain + arm + implicit step +
the active rows): the one-cycle map x_k → x_{k+1}, x = (q, q̇, τ_c), by central
differences of the real `Supervisor.step` and an ideal plant (the model itself,
semi-implicit Euler at the scene's physics substeps with the torque polynomial's substep
means, as the MuJoCo plant does).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pinocchio as pin

from invqp.supervisor.supervisor import Supervisor


def plant_step(
    robot: Any, q: np.ndarray, dq: np.ndarray, coeff: np.ndarray, dt: float, substeps: int = 4
) -> tuple[np.ndarray, np.ndarray]:
    """(q, q̇) one control cycle later under τ(s) = c₀ + s c₁ [Nm] (ideal plant)."""
    h = dt / substeps
    q, dq = q.copy(), dq.copy()
    for i in range(substeps):
        tau = coeff[0] + (coeff[1] * (i + 0.5) * h if len(coeff) > 1 else 0.0)
        ddq = pin.aba(robot.model, robot.data, q, dq, tau)
        dq = dq + h * ddq
        q = q + h * dq
    return q, dq


def cycle_map(
    sup: Supervisor, t: float, x: np.ndarray, substeps: int = 4, qp_off: bool = False
) -> np.ndarray:
    """x_{k+1} of the closed loop from x_k = (q, q̇, τ_c) at time t [s].

    qp_off: u = u_no (the augmented nominal loop, no row)."""
    n = sup.robot.n
    q, dq, tau = x[:n], x[n : 2 * n], x[2 * n :]
    sup._chain = tau[None].copy()
    _, rep = sup.step(t, q.copy(), dq.copy())
    u = rep.u_no if qp_off else rep.u
    coeff = np.array([tau, u])
    q1, dq1 = plant_step(sup.robot, q, dq, coeff, sup.dt, substeps)
    return np.concatenate([q1, dq1, tau + sup.dt * u])


def jacobian(
    sup: Supervisor, t: float, x: np.ndarray, qp_off: bool = False, substeps: int = 4
) -> np.ndarray:
    """∂x_{k+1}/∂x_k (3n, 3n) by central differences (steps 1e-7 rad, 1e-6 rad/s, 1e-6 Nm)."""
    n = sup.robot.n
    steps = np.concatenate([np.full(n, 1e-7), np.full(n, 1e-6), np.full(n, 1e-6)])
    J = np.empty((3 * n, 3 * n))
    for j in range(3 * n):
        e = np.zeros(3 * n)
        e[j] = steps[j]
        J[:, j] = (
            cycle_map(sup, t, x + e, substeps, qp_off) - cycle_map(sup, t, x - e, substeps, qp_off)
        ) / (2 * steps[j])
    return J


def spectral_radius(J: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """ρ(J), the eigenvalues and the eigenvector of the largest one."""
    w, V = np.linalg.eig(J)
    i = int(np.argmax(np.abs(w)))
    return float(abs(w[i])), w, V[:, i]
