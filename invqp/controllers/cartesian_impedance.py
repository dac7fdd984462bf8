"""Cartesian impedance control (28): τ_no = Jᵀ(−K_C(p − p_d) − D_C ṗ) + g(q) − D_q q̇."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pinocchio as pin

from invqp.controllers.controller import Array, NominalController, gains
from invqp.exceptions import InvalidInput
from invqp.model import RobotModel


class CartesianImpedance(NominalController):
    """Position impedance of one frame with gravity compensation (the paper's (28)).

    (28) controls the position only; the remaining degrees of freedom of a redundant arm
    are undamped. `joint_damping` D_q adds −D_q q̇ (0 gives exactly (28)); DESIGN §7.

    Args:
        frame: controlled Pinocchio frame.
        stiffness: K_C [N/m], scalar or one per world axis.
        damping: D_C [Ns/m], scalar or one per world axis.
        target: p_d [m] in the world; None → the frame's position at the first call.
        joint_damping: D_q [Nms/rad] ≥ 0, scalar or one per joint.
        inertial_damping: d_M [1/s] ≥ 0: adds −d_M M(q) q̇, a damping that slows every
            joint at the same rate whatever its inertia (stable at 500 Hz even for the
            light wrist joints, where −D_q q̇ is limited to D_q < 2 I_j / Δt).

    With f = −K_C(p − p_d) − D_C ṗ, ḟ = −K_C ṗ − D_C p̈ and p̈ = J q̈ + J̇ q̇:
    τ̇_no = J̇ᵀf + Jᵀḟ + (∂g/∂q) q̇ − D_q q̈.
    """

    def __init__(
        self,
        frame: str,
        stiffness: float | Sequence[float],
        damping: float | Sequence[float],
        target: Sequence[float] | None = None,
        joint_damping: float | Sequence[float] = 0.0,
        inertial_damping: float = 0.0,
    ) -> None:
        self.frame = frame
        self._stiffness = stiffness
        self._damping = damping
        self.target = None if target is None else np.asarray(target, dtype=float)
        self._joint_damping = joint_damping
        if not (np.isfinite(inertial_damping) and inertial_damping >= 0):
            raise InvalidInput("inertial_damping", inertial_damping, "a rate >= 0 [1/s]")
        self.inertial_damping = float(inertial_damping)

    def bind(self, robot: RobotModel) -> None:
        super().bind(robot)
        self.frame_id = robot.frame_id(self.frame)
        self.K = gains(np.asarray(self._stiffness), 3, "stiffness")
        self.D = gains(np.asarray(self._damping), 3, "damping")
        self.Dq = gains(np.asarray(self._joint_damping), robot.n, "joint_damping", True)
        if self.target is not None and self.target.shape != (3,):
            raise InvalidInput("target", self.target, "a 3-D position [m]")

    def frame_state(self, q: Array, dq: Array) -> tuple[Array, Array, Array, Array]:
        """p [m], ṗ [m/s], J (3, n) and J̇ (3, n) of the controlled frame (world-aligned)."""
        m, d, fid = self.robot.model, self.data, self.frame_id
        pin.computeJointJacobiansTimeVariation(m, d, q, dq)
        pin.updateFramePlacements(m, d)
        lwa = pin.LOCAL_WORLD_ALIGNED
        J = pin.getFrameJacobian(m, d, fid, lwa)[:3]
        dJ = pin.getFrameJacobianTimeVariation(m, d, fid, lwa)[:3]
        p = np.array(d.oMf[fid].translation)
        return p, J @ dq, J, dJ

    def acceleration_gain(self, q: Array, dq: Array) -> Array:
        """∂τ̇_no/∂q̈ = −Jᵀ D_C J − D_q."""
        _, _, J, _ = self.frame_state(q, dq)
        gain = -(J.T * self.D) @ J - np.diag(self.Dq)
        if self.inertial_damping:
            M = pin.crba(self.robot.model, self.data, q)
            gain -= self.inertial_damping * (np.triu(M) + np.triu(M, 1).T)
        return gain

    def torques(self, t: float, q: Array, dq: Array, ddq: Array | None, order: int) -> Array:
        self._check_order(order, ddq)
        p, dp, J, dJ = self.frame_state(q, dq)
        if self.target is None:
            self.target = p.copy()
        g, dg = self._gravity(q, dq, order)
        f = -self.K * (p - self.target) - self.D * dp
        out = np.empty((order + 1, len(q)))
        out[0] = J.T @ f + g - self.Dq * dq
        dm = self.inertial_damping
        if dm:
            m, d = self.robot.model, self.data
            M = pin.crba(m, d, q)
            M = np.triu(M) + np.triu(M, 1).T
            out[0] -= dm * (M @ dq)
        if order >= 1:
            assert ddq is not None and dg is not None
            ddp = J @ ddq + dJ @ dq
            df = -self.K * dp - self.D * ddp
            out[1] = dJ.T @ f + J.T @ df + dg - self.Dq * ddq
            if dm:
                # d/dt(M q̇) = Ṁ q̇ + M q̈ with Ṁ = C + Cᵀ
                C = pin.computeCoriolisMatrix(m, d, q, dq)
                out[1] -= dm * ((C + C.T) @ dq + M @ ddq)
        return out
