"""A user-written constraint: keep the end effector above a height z_min.

h = z_min − p_z ≤ 0 has relative degree 2 w.r.t. τ_c; its rows and drifts come from the
frame jets the supervisor computes each cycle (ctx.frames). The nominal controller pulls
the flange 0.15 m down, the augmented supervisor stops it at z_min (Pinocchio-only plant).
"""

from collections.abc import Mapping
from pathlib import Path

import numpy as np

import invqp
from invqp.robot.kinematics import point_jets
from invqp.sim.plants.pinocchio import PinocchioPlant

URDF = Path(__file__).resolve().parents[1] / "robots/lwr4plus/lwr4plus.urdf"
Q0 = np.array([0.0, -0.5236, 0.0, 1.0472, 0.0, -1.5708, 0.0])


class MinHeight(invqp.Constraint):
    """p_z(frame) ≥ z_min, i.e. h = z_min − p_z ≤ 0 [m]."""

    base_degree = 2

    def __init__(self, frame: str, z_min: float, name: str = "min_height") -> None:
        super().__init__(name)
        self.frame, self.z_min = frame, float(z_min)

    def bind(self, robot: invqp.RobotModel, obstacles: Mapping[str, invqp.Obstacle]) -> None:
        self.frame_id = robot.frame_id(self.frame)
        self.frames = [self.frame_id]  # ask the supervisor for this frame's jets
        self.row_names = [f"{self.name}:{self.frame}"]

    def terms(self, ctx: invqp.CycleContext) -> invqp.ConstraintTerms:
        row = np.array([ctx.frame_rows[self.frame_id]])
        pj = point_jets(ctx.frames, row, np.zeros((1, 3)))  # p, ṗ, …, p⁽ʳ⁾ drift
        r = self.relative_degree(ctx.degree)
        derivs = -pj.derivs[:, :r, 2]
        derivs[:, 0] += self.z_min
        return invqp.ConstraintTerms(derivs, -pj.input_map[:, 2], -pj.derivs[:, r, 2])


def main() -> None:
    robot = invqp.RobotModel(URDF)
    target = robot.frame_placement(Q0, "lwr_link_7")[0] - [0.0, 0.0, 0.15]
    controller = invqp.CartesianImpedance(
        "lwr_link_7", 300.0, 100.0, target=target, inertial_damping=2.0,
        nullspace_stiffness=[50, 50, 50, 50, 50, 50, 1.0],
        nullspace_damping=[5, 5, 5, 5, 0.5, 0.5, 0.01],
    )  # fmt: skip
    z_min = 0.45
    sup = invqp.AugmentedInvarianceControl(
        robot, controller, [MinHeight("lwr_link_7", z_min)], gains=[1.0], dt=0.002,
        backend="analytic", weight="inverse_inertia",
    )  # fmt: skip
    plant = PinocchioPlant(invqp.RobotModel(URDF), Q0, 500.0, substeps=8)  # the ideal arm
    lowest, active = np.inf, 0
    for _ in range(1500):  # 3 s
        t, q, dq = plant.measure()
        tau, rep = sup.step(t, q, dq)
        active += rep.any_active
        plant.apply(tau, coefficients=rep.torque_coefficients)  # τ_c + s τ̇_c in the cycle
        _, q, _ = plant.true_state()
        lowest = min(lowest, robot.frame_placement(q, "lwr_link_7")[0][2])
    print(f"z_min: {z_min:.3f} m, target height: {target[2]:.3f} m")
    print(f"lowest height reached: {lowest:.4f} m ({active} active cycles)")


if __name__ == "__main__":
    main()
