"""The same supervisor step solved by every QP backend available here.

Two static balls touch the end-effector sphere while the impedance pulls the flange into
them: both distance rows are active and the nominal torque breaks them. The analytic fast
path is switched off (supervisor.qp.fast_path = False) so that each backend really solves
the QP; every corrected torque should match the analytic solver's.
"""

from pathlib import Path

import numpy as np

import invqp

URDF = Path(__file__).resolve().parents[1] / "robots/lwr4plus/lwr4plus.urdf"
Q0 = np.array([0.0, -0.5236, 0.0, 1.0472, 0.0, -1.5708, 0.0])


def corrected_torque(robot: invqp.RobotModel, backend: str) -> tuple[np.ndarray, np.ndarray, str]:
    """τ_c, τ_no and the solver of one plain supervisor step at q0 (arm at rest)."""
    p = robot.frame_placement(Q0, "lwr_link_7")[0]
    balls = [  # surfaces 1 mm inside the r = 0.1 m end-effector sphere, below and in front
        invqp.Obstacle("below", invqp.Sphere(0.2), invqp.Static(p - [0.0, 0.0, 0.299])),
        invqp.Obstacle("front", invqp.Sphere(0.1), invqp.Static(p + [0.199, 0.0, 0.0])),
    ]
    ee = invqp.RobotBody("ee", "lwr_link_7", invqp.Sphere(0.1))
    controller = invqp.CartesianImpedance("lwr_link_7", 300.0, 100.0, target=p + [0.1, 0, -0.1])
    sup = invqp.PlainInvarianceControl(
        robot, controller, [invqp.DistanceConstraint([ee])], balls,
        dt=0.002, backend=backend, weight="inverse_inertia",
    )  # fmt: skip
    sup.qp.fast_path = False
    tau, report = sup.step(0.0, Q0, np.zeros(robot.n))
    distance = [i for i, name in enumerate(report.row_names) if name.startswith("distance")]
    assert len(distance) == 2, "one distance row per ball"
    assert report.active[distance].all() and report.corrected[distance].all(), (
        "both distance rows should need a correction"
    )
    return tau, report.tau_no, report.backend


def main() -> None:
    robot = invqp.RobotModel(URDF)
    reference, tau_no, _ = corrected_torque(robot, "analytic")
    print(f"backends: {', '.join(invqp.available_backends())}")
    print(f"correction max|tau_analytic - tau_no| = {np.abs(reference - tau_no).max():.3f} Nm")
    for name in invqp.available_backends():
        tau, _, solver = corrected_torque(robot, name)
        diff = np.abs(tau - reference).max()
        print(f"{name:<16} solved by {solver:<16} max|tau - tau_analytic| = {diff:.2e} Nm")


if __name__ == "__main__":
    main()
