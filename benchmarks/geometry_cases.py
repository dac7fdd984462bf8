"""Closed-loop geometry cases of issue 10 (ideal plant: `PinocchioPlant` of the model, 500 Hz).

* forearm_slide: a ball (r = 0.1 m) moving at 0.4 m/s along the LWR4+ forearm capsule
  (r = 0.07 m on lwr_link_5, elbow to wrist), 2 cm inside the safe distance of the held
  pose: the closest point slides along the capsule's core.
* box_corner_edge: the end-effector sphere (r = 0.1 m on lwr_link_7) and a 0.2 m box moving
  at 0.2 m/s along y past it, 3 cm inside: the nearest feature goes corner → edge → corner.

For each case and supervisor (plain, augmented): the largest violation max(h) [m] (h is
the exact surface distance deficit), the largest jump of Φ between cycles, and the largest
torque step [Nm], printed as JSON by `python benchmarks/geometry_cases.py` (`--exact`
turns the switch-safe second derivative off, where the installed invqp has it).
"""

from __future__ import annotations

import inspect
import json
import sys
from pathlib import Path

import numpy as np

import invqp
from invqp.sim.plants.pinocchio import PinocchioPlant

URDF = Path(__file__).resolve().parents[1] / "robots" / "lwr4plus" / "lwr4plus.urdf"
Q0 = np.array([0.0, -0.5236, 0.0, 1.0472, 0.0, -1.5708, 0.0])
DT = 0.002
SUBSTEPS = 8
HOLD = {
    "inertial_damping": 2.0,
    "nullspace_stiffness": [50.0] * 6 + [1.0],
    "nullspace_damping": [5.0] * 4 + [0.5, 0.5, 0.01],
}


#: box cases: name → (speed [m/s], inset [m] of the sphere centre beyond two faces)
BOX_VARIANTS = {
    "box_corner_edge": (0.2, 0.05),
    "box_corner_edge_fast": (0.5, 0.05),
    "box_corner_edge_fast_deep": (0.5, 0.02),
}


def case(name: str) -> tuple[invqp.RobotBody, invqp.Obstacle, float]:
    """Robot body, obstacle and duration [s] of a case."""
    if name == "forearm_slide":
        body = invqp.RobotBody(
            "forearm", "lwr_link_5", invqp.Capsule(0.07, 0.39), offset=np.array([0, 0, -0.005])
        )
        start = np.array([-0.3, 0.15, 0.657])  # the core runs along x at y = 0, z = 0.657
        ball = invqp.Obstacle("ball", invqp.Sphere(0.1), invqp.Linear(start, [0.4, 0.0, 0.0]))
        return body, ball, 3.5
    if name.startswith("box_corner_edge"):
        body = invqp.RobotBody("ee", "lwr_link_7", invqp.Sphere(0.1))
        speed, inset = BOX_VARIANTS[name]
        # the sphere centre (0.59, 0, 0.579) sits `inset` beyond the box's +x and +z faces
        start = np.array([0.49 - inset, -0.6, 0.479 - inset])
        box = invqp.Obstacle(
            "box", invqp.Box((0.2, 0.2, 0.2)), invqp.Linear(start, [0.0, speed, 0.0])
        )
        return body, box, 1.2 / speed
    raise ValueError(name)


def run(name: str, degree: int, exact: bool) -> dict[str, float]:
    body, obstacle, duration = case(name)
    robot = invqp.RobotModel(URDF)
    kwargs = {}
    if "switch_safe" in inspect.signature(invqp.DistanceConstraint).parameters:
        kwargs["switch_safe"] = not exact
    sup = invqp.Supervisor(
        robot,
        invqp.CartesianImpedance("lwr_link_7", 300.0, 100.0, **HOLD),  # type: ignore[arg-type]
        [invqp.DistanceConstraint([body], **kwargs)],
        [obstacle],
        degree=degree,
        dt=DT,
        backend="daqp",
        weight="inverse_inertia",
    )
    plant = PinocchioPlant(invqp.RobotModel(URDF), Q0, 1.0 / DT, substeps=SUBSTEPS)
    worst, phi_jump, tau_step = -np.inf, 0.0, 0.0
    prev_phi, prev_tau = None, None
    for k in range(int(duration / DT)):
        t, q, dq = plant.measure()
        tau, rep = sup.step(t, q, dq)
        worst = max(worst, float(rep.h[0]))
        if prev_phi is not None:
            phi_jump = max(phi_jump, abs(float(rep.phi[0]) - prev_phi))
            tau_step = max(tau_step, float(np.abs(tau - prev_tau).max()))
        prev_phi, prev_tau = float(rep.phi[0]), tau.copy()
        plant.apply(tau, coefficients=rep.torque_coefficients)
        _, q, dq = plant.true_state()
        if not np.all(np.isfinite(q)) or np.abs(dq).max() > 50.0:
            return {"violation_m": float("nan"), "diverged_at_s": k * DT}
    return {
        "violation_m": max(worst, 0.0),
        "max_phi_jump": phi_jump,
        "max_torque_step_nm": tau_step,
    }


def main() -> None:
    exact = "--exact" in sys.argv
    names = [a for a in sys.argv[1:] if not a.startswith("--")] or [
        "forearm_slide",
        *BOX_VARIANTS,
    ]
    out = {
        name: {sup: run(name, deg, exact) for sup, deg in (("plain", 0), ("augmented", 1))}
        for name in names
    }
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
