"""Three moving obstacles (sphere, capsule, box) against two robot bodies, plain vs augmented.

A ball from the side, a bar coming down and a box from the front against the end effector
and the forearm: 6 distance rows in one QP. Both supervisors keep max h below 1 mm; the
augmented one's torque steps are far smaller. The robot bodies are spheres (exact
derivatives; a robot capsule's are approximate where its closest point slides, see
invqp/constraints/pairs.py). Pinocchio-only plant, controller of scenes/paper_lwr4.toml.
"""

from pathlib import Path

import numpy as np

import invqp
from invqp.sim.plants.pinocchio import PinocchioPlant

URDF = Path(__file__).resolve().parents[1] / "robots/lwr4plus/lwr4plus.urdf"
Q0 = np.array([0.0, -0.5236, 0.0, 1.0472, 0.0, -1.5708, 0.0])
BAR = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])  # capsule axis along y


def run(robot: invqp.RobotModel, degree: int, seconds: float = 3.5) -> tuple[float, float]:
    """(max h [m], largest ‖Δτ_c‖∞ [Nm]) of a closed-loop run with augmentation degree v."""
    L = invqp.Linear  # start [m], velocity [m/s]
    obstacles = [
        invqp.Obstacle("ball", invqp.Sphere(0.1), L([0.59, -0.45, 0.5], [0, 0.1, 0])),
        invqp.Obstacle("bar", invqp.Capsule(0.05, 0.4), L([0.4, 0, 0.98], [0, 0, -0.1]), BAR),
        invqp.Obstacle("box", invqp.Box((0.2, 0.2, 0.2)), L([0.95, 0, 0.6], [-0.1, 0, 0])),
    ]
    bodies = [
        invqp.RobotBody("ee", "lwr_link_7", invqp.Sphere(0.1)),
        invqp.RobotBody("forearm", "lwr_link_5", invqp.Sphere(0.08)),
    ]
    controller = invqp.CartesianImpedance(
        "lwr_link_7", 300.0, 100.0, inertial_damping=2.0,
        nullspace_stiffness=[50, 50, 50, 50, 50, 50, 1.0],
        nullspace_damping=[5, 5, 5, 5, 0.5, 0.5, 0.01],
    )  # fmt: skip
    sup = invqp.Supervisor(
        robot, controller, [invqp.DistanceConstraint(bodies)], obstacles, degree=degree,
        dt=0.002, backend="daqp", weight="inverse_inertia",
    )  # fmt: skip
    dt = 0.002
    plant = PinocchioPlant(invqp.RobotModel(URDF), Q0, 1.0 / dt, substeps=8)  # the ideal arm
    max_h, max_step, prev = -np.inf, 0.0, None
    for _ in range(int(seconds / dt)):
        t, q, dq = plant.measure()
        tau, rep = sup.step(t, q, dq)
        max_h = max(max_h, rep.h.max())
        if prev is not None:
            max_step = max(max_step, np.abs(tau - prev).max())
        prev = tau
        plant.apply(tau, coefficients=rep.torque_coefficients)  # τ_c (+ s τ̇_c augmented)
    return max_h, max_step


def main() -> None:
    robot = invqp.RobotModel(URDF)
    for name, degree in (("plain", 0), ("augmented", 1)):
        max_h, max_step = run(robot, degree)
        print(f"{name:<9}  max h = {1e3 * max_h:+.3f} mm  largest torque step = {max_step:.3f} Nm")


if __name__ == "__main__":
    main()
