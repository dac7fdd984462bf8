"""Joint impedance control (3): τ_no = −K(q − q_d) − D q̇ + g(q)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

from invqp.controllers.controller import Array, NominalController
from invqp.exceptions import InvalidInput
from invqp.robot.checks import finite, gains
from invqp.robot.model import RobotModel


class JointImpedance(NominalController):
    """Joint-space spring-damper around q_d with gravity compensation.

    Args:
        stiffness: K [Nm/rad], scalar or one per joint.
        damping: D [Nms/rad], scalar or one per joint.
        target: q_d [rad]; None → the configuration of the first call.

    τ̇_no = −K q̇ − D q̈ + (∂g/∂q) q̇.
    """

    def __init__(
        self,
        stiffness: float | Sequence[float],
        damping: float | Sequence[float],
        target: ArrayLike | None = None,
    ) -> None:
        self._stiffness = finite(stiffness, "JointImpedance.stiffness", "K [Nm/rad]")
        self._damping = finite(damping, "JointImpedance.damping", "D [Nms/rad]")
        self.target = target

    @property
    def target(self) -> Array | None:
        """q_d [rad] (None until the first call when not given); a NaN or an infinity is
        refused with InvalidInput."""
        return self._target

    @target.setter
    def target(self, value: ArrayLike | None) -> None:
        self._target = (
            None if value is None else finite(value, "JointImpedance.target", "q_d [rad]")
        )

    def bind(self, robot: RobotModel) -> None:
        super().bind(robot)
        n = robot.n
        self.K = gains(self._stiffness, n, "JointImpedance.stiffness")
        self.D = gains(self._damping, n, "JointImpedance.damping")
        if self.target is not None and self.target.shape != (n,):
            raise InvalidInput("JointImpedance.target", self.target, f"{n} joint values [rad]")

    def joint_space_gains(self, q: Array) -> tuple[Array, Array]:
        """(diag K, diag D)."""
        return np.diag(self.K), np.diag(self.D)

    def acceleration_gain(self, q: Array, dq: Array) -> Array:
        """∂τ̇_no/∂q̈ = −D."""
        return -np.diag(self.D)

    def torques(self, t: float, q: Array, dq: Array, ddq: Array | None, order: int) -> Array:
        self._check_order(order, ddq)
        if self.target is None:
            self.target = q.copy()
        g, dg = self._gravity(q, dq, order)
        out = np.empty((order + 1, len(q)))
        out[0] = -self.K * (q - self.target) - self.D * dq + g
        if order >= 1:
            assert ddq is not None and dg is not None
            out[1] = -self.K * dq - self.D * ddq + dg
        return out
