"""Augmented supervision of an arm that is heavier than its model, with an observer.

The plant (Pinocchio, no MuJoCo needed) has every link mass 10 % above the supervisor's
model and viscous joint friction the model lacks; a ball passes under the end effector.
Without disturbance estimation the augmented supervisor holds the torque the *model* needs
and the arm sags away from its set point (the nominal task is lost); with
`invqp.MomentumObserver` the estimate τ̂_d enters every q̈ prediction: the flange stays at
its set point and the ball is kept out (h ≤ 0). On a real arm whose q̇ is a difference of
encoder positions, use `invqp.ExtendedStateObserver` and tell the supervisor its sensing
with `invqp.Sensing`.
"""

from pathlib import Path

import numpy as np

import invqp
from invqp.sim.plants.pinocchio import PinocchioPlant, scaled_masses

URDF = Path(__file__).resolve().parents[1] / "robots/lwr4plus/lwr4plus.urdf"
Q0 = np.array([0.0, -0.5236, 0.0, 1.0472, 0.0, -1.5708, 0.0])
DT = 0.002


def run(observer: bool, duration: float = 6.0) -> tuple[float, float, bool]:
    """Largest h [m] and flange sag [m] at the true state; whether the run stayed sane."""
    model = invqp.RobotModel(URDF)
    plant = PinocchioPlant(scaled_masses(model, 1.1, joint_damping=0.3), Q0, 1 / DT)
    p0, _ = model.frame_placement(Q0, "lwr_link_7")
    ball = invqp.Obstacle(
        "ball", invqp.Sphere(0.2), invqp.Linear(p0 + [0, -0.45, -0.156], [0, 0.1, 0])
    )
    ee = invqp.RobotBody("ee", "lwr_link_7", invqp.Sphere(0.1))
    controller = invqp.CartesianImpedance(
        "lwr_link_7", 300.0, 100.0, inertial_damping=2.0,
        nullspace_stiffness=[50.0] * 6 + [1.0], nullspace_damping=[5.0] * 4 + [0.5, 0.5, 0.01],
    )  # fmt: skip
    sup = invqp.AugmentedInvarianceControl(
        model, controller, [invqp.DistanceConstraint([ee])], [ball], dt=DT,
        weight="inverse_inertia",
        observer=invqp.MomentumObserver(model, gain=100.0) if observer else None,
    )  # fmt: skip
    worst, sag = -np.inf, 0.0
    for _ in range(int(duration / DT)):
        t, q, dq = plant.measure()  # what the arm's sensors give
        tau, report = sup.step(t, q, dq)
        plant.apply(tau, coefficients=report.torque_coefficients)  # τ_c + s τ̇_c in the cycle
        _, q_true, dq_true = plant.true_state()
        if not np.isfinite(dq_true).all() or np.abs(dq_true).max() > 50.0:
            return worst, sag, False
        worst = max(worst, float(sup.values(t, q_true, dq_true)[0]))
        p = model.frame_placement(q_true, "lwr_link_7")[0]
        sag = max(sag, float(p0[2] - p[2]))
    return worst, sag, True


def main() -> None:
    for observer in (False, True):
        worst, sag, ok = run(observer)
        state = "stable" if ok else "DIVERGED"
        print(
            f"observer={observer!s:5}: max h = {1e3 * worst:8.3f} mm, "
            f"flange sag {1e3 * sag:6.1f} mm, {state}"
        )


if __name__ == "__main__":
    main()
