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
    ) -> None:
        self.frame = frame
        self._stiffness = stiffness
        self._damping = damping
        self.target = None if target is None else np.asarray(target, dtype=float)
        self._joint_damping = joint_damping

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

    def torques(self, t: float, q: Array, dq: Array, ddq: Array | None, order: int) -> Array:
        self._check_order(order, ddq)
        p, dp, J, dJ = self.frame_state(q, dq)
        if self.target is None:
            self.target = p.copy()
        g, dg = self._gravity(q, dq, order)
        f = -self.K * (p - self.target) - self.D * dp
        out = np.empty((order + 1, len(q)))
        out[0] = J.T @ f + g - self.Dq * dq
        if order >= 1:
            assert ddq is not None and dg is not None
            ddp = J @ ddq + dJ @ dq
            df = -self.K * dp - self.D * ddp
            out[1] = dJ.T @ f + J.T @ df + dg - self.Dq * ddq
        return out
