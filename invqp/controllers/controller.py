"""The nominal-controller interface: τ_no and its time derivatives.

The augmented supervisor of degree v needs τ_no, τ̇_no, …, τ_no⁽ᵛ⁾ (Assumption 2), so a
controller returns its torque together with its analytic time derivatives along the robot's
motion (q, q̇, q̈). A user brings another controller by subclassing `NominalController`.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from invqp.exceptions import InvalidInput
from invqp.robot.model import RobotModel

Array = NDArray[np.float64]


class NominalController(ABC):
    """A nominal control law τ_no(t, q, q̇) with derivatives up to `max_order`."""

    max_order: int = 1

    def bind(self, robot: RobotModel) -> None:
        """Attach to a robot. Its Pinocchio data is shared with the supervisor's passes (one
        Data per robot): it is scratch space, every pass recomputes what it then reads."""
        self.robot = robot
        self.data = robot.data

    @abstractmethod
    def torques(self, t: float, q: Array, dq: Array, ddq: Array | None, order: int) -> Array:
        """(order + 1, n): τ_no, τ̇_no, … [Nm/sᵏ] at time t [s].

        Args:
            q, dq: joint positions [rad] and velocities [rad/s].
            ddq: joint accelerations [rad/s²] (needed for order ≥ 1, else None).
            order: highest derivative asked for (≤ max_order).
        """

    def acceleration_gain(self, q: Array, dq: Array) -> Array:
        """∂τ̇_no/∂q̈ (n, n) [Nm s]: how the torque rate depends on the joint acceleration.

        Damping terms make τ̇_no depend on q̈ (−D q̈), hence on τ_c itself; the augmented
        supervisor treats that stiff part implicitly. Default: zeros (no such term)."""
        return np.zeros((len(q), len(q)))

    def task_directions(self, q: Array) -> Array | None:
        """(n, m) joint torques through which the law acts on its task at q (a Cartesian
        impedance: the columns of Jᵀ of its frame), or None: the law holds every joint
        itself (a joint impedance). The augmented supervisor's `stale_decay` returns the part
        of τ_c − τ_no outside these directions (and outside the rows') to τ_no faster:
        there the nominal itself may not resist it."""
        return None

    def joint_space_gains(self, q: Array) -> tuple[Array, Array] | None:
        """(K_q, D_q), each (n, n): the joint-space stiffness [Nm/rad] and damping [Nms/rad]
        of the law at q, linearised at rest (gravity compensation and the derivatives of the
        Jacobians left out), for the sampled-data check `invqp.robot.checks.sampled_data_warnings`.
        Default: None (unknown, not checked)."""
        return None

    def _check_order(self, order: int, ddq: Array | None) -> None:
        if not 0 <= order <= self.max_order:
            raise InvalidInput("order", order, f"a derivative order in 0..{self.max_order}")
        if order >= 1 and ddq is None:
            raise InvalidInput("ddq", None, "joint accelerations for τ̇_no")

    def _gravity(self, q: Array, dq: Array, order: int) -> tuple[Array, Array | None]:
        """g(q) [Nm] and ġ = (∂g/∂q) q̇ [Nm/s] (None for order 0)."""
        m, d = self.robot.model, self.data
        g = pin.computeGeneralizedGravity(m, d, q)  # returned by value: a fresh array
        if order == 0:
            return g, None
        dg = pin.computeGeneralizedGravityDerivatives(m, d, q)
        return g, dg.dot(dq)  # (ndarray.dot: the same gemv as @, without its overhead)
