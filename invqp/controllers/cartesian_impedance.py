"""Cartesian impedance control (28): τ_no = Jᵀ(−K_C(p − p_d) − D_C ṗ) + g(q), plus optional
damping and a null-space posture impedance for redundant arms."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from invqp import kernels
from invqp.controllers.controller import Array, NominalController
from invqp.exceptions import InvalidInput
from invqp.robot.checks import finite, gains
from invqp.robot.kinematics import frame_motion
from invqp.robot.model import RobotModel

PROJECTOR_DAMPING = 1e-3  # [m] damping λ of the null-space projector's inverse


class CartesianImpedance(NominalController):
    """Position impedance of one frame with gravity compensation (the paper's (28)).

    (28) controls the position only: the other degrees of freedom of a redundant arm are
    left free, and on the real arm joint friction holds them (docs/reproduction.md). Three optional
    terms (all 0 by default, giving exactly (28)) hold them in simulation:

    * joint damping −D_q q̇;
    * inertial damping −d_M M(q) q̇: slows every joint at the rate d_M whatever its
      inertia (at 500 Hz a plain −D_q q̇ must stay below 2 I_j/Δt on light wrist joints);
    * null-space posture impedance N(−K_n(q − q_n) − D_n q̇), N = I − JᵀA⁻¹J with
      A = JJᵀ + λ²I (λ = 1 mm, damped so that it stays finite at singularities): a spring
      to the posture q_n in the joint motions that leave the frame's position alone (the
      elbow's self-motion of a 7-DoF arm).

    Args:
        frame: controlled Pinocchio frame.
        stiffness: K_C [N/m], scalar or one per world axis.
        damping: D_C [Ns/m], scalar or one per world axis.
        target: p_d [m] in the world; None → the frame's position at the first call.
        joint_damping: D_q [Nms/rad] ≥ 0, scalar or one per joint.
        inertial_damping: d_M [1/s] ≥ 0.
        nullspace_stiffness: K_n [Nm/rad] ≥ 0, scalar or one per joint.
        nullspace_damping: D_n [Nms/rad] ≥ 0, scalar or one per joint.
        posture: q_n [rad]; None → the configuration of the first call.

    Time derivative, with f = −K_C(p − p_d) − D_C ṗ, ḟ = −K_C ṗ − D_C p̈, p̈ = J q̈ + J̇ q̇,
    w = −K_n(q − q_n) − D_n q̇, ẇ = −K_n q̇ − D_n q̈, Ṁ = C + Cᵀ, A = JJᵀ + λ²I:
    τ̇_no = J̇ᵀf + Jᵀḟ + (∂g/∂q) q̇ − D_q q̈ − d_M(Ṁ q̇ + M q̈) + Ṅ w + N ẇ,
    Ṅ = −(J̇ᵀA⁻¹J + JᵀA⁻¹J̇ − JᵀA⁻¹ȦA⁻¹J), Ȧ = J̇Jᵀ + JJ̇ᵀ.
    """

    def __init__(
        self,
        frame: str,
        stiffness: float | Sequence[float],
        damping: float | Sequence[float],
        target: ArrayLike | None = None,
        joint_damping: float | Sequence[float] = 0.0,
        inertial_damping: float = 0.0,
        nullspace_stiffness: float | Sequence[float] = 0.0,
        nullspace_damping: float | Sequence[float] = 0.0,
        posture: ArrayLike | None = None,
    ) -> None:
        self.frame = frame
        who = "CartesianImpedance."
        self._stiffness = finite(stiffness, who + "stiffness", "K_C [N/m]")
        self._damping = finite(damping, who + "damping", "D_C [Ns/m]")
        self.target = target
        self._joint_damping = finite(joint_damping, who + "joint_damping", "D_q [Nms/rad]")
        rate = finite(inertial_damping, who + "inertial_damping", "a rate >= 0 [1/s]")
        if rate.ndim != 0 or rate < 0:
            raise InvalidInput(who + "inertial_damping", inertial_damping, "a rate >= 0 [1/s]")
        self.inertial_damping = float(rate)
        self._ns_stiffness = finite(
            nullspace_stiffness, who + "nullspace_stiffness", "K_n [Nm/rad]"
        )
        self._ns_damping = finite(nullspace_damping, who + "nullspace_damping", "D_n [Nms/rad]")
        self.posture = posture
        # (q, J, M, N) of the last `torques` call, for `acceleration_gain`
        self._last: tuple[Array, Array, Array | None, Array | None] | None = None
        self._last_gain: Array | None = None

    @property
    def target(self) -> Array | None:
        """p_d [m] (None until the first call when not given); a NaN or an infinity is
        refused with InvalidInput."""
        return self._target

    @target.setter
    def target(self, value: ArrayLike | None) -> None:
        self._target = (
            None if value is None else finite(value, "CartesianImpedance.target", "p_d [m]")
        )

    @property
    def posture(self) -> Array | None:
        """q_n [rad] (None until the first call when not given); NaN and inf refused."""
        return self._posture

    @posture.setter
    def posture(self, value: ArrayLike | None) -> None:
        self._posture = (
            None if value is None else finite(value, "CartesianImpedance.posture", "q_n [rad]")
        )

    def bind(self, robot: RobotModel) -> None:
        super().bind(robot)
        n = robot.n
        who = "CartesianImpedance."
        self.frame_id = robot.frame_id(self.frame)
        self._frames = robot.frame_table((self.frame_id,))
        self.K = gains(self._stiffness, 3, who + "stiffness")
        self.D = gains(self._damping, 3, who + "damping")
        self.Dq = gains(self._joint_damping, n, who + "joint_damping", True)
        self.Kn = gains(self._ns_stiffness, n, who + "nullspace_stiffness", True)
        self.Dn = gains(self._ns_damping, n, who + "nullspace_damping", True)
        self.nullspace = bool(self.Kn.any() or self.Dn.any())
        self._zeros = np.zeros((n, n))
        if self.target is not None and self.target.shape != (3,):
            raise InvalidInput(who + "target", self.target, "a 3-D position [m]")
        if self.posture is not None and self.posture.shape != (n,):
            raise InvalidInput(who + "posture", self.posture, f"{n} joint values [rad]")

    def joint_space_gains(self, q: Array) -> tuple[Array, Array]:
        """(Jᵀ K_C J + N K_n, Jᵀ D_C J + D_q + d_M M + N D_n) at q, J the frame's
        world-aligned translational Jacobian and N the null-space projector."""
        J = self.frame_state(q, np.zeros_like(q))[2]
        stiffness = (J.T * self.K) @ J
        damping = (J.T * self.D) @ J + np.diag(self.Dq)
        if self.inertial_damping:
            damping = damping + self.inertial_damping * self.robot.inertia(q, self.data)
        if self.nullspace:
            N = self._projector(J)[0]
            stiffness = stiffness + N * self.Kn
            damping = damping + N * self.Dn
        return stiffness, damping

    def frame_state(self, q: Array, dq: Array) -> tuple[Array, Array, Array, Array]:
        """p [m], ṗ [m/s], J (3, n) and J̇ (3, n) of the controlled frame (world-aligned)."""
        motion = frame_motion(self.robot, self._frames, q, dq, self.data)
        J = motion.jacobian[0]
        return motion.position[0], J @ dq, J, motion.jacobian_rate[0]

    @staticmethod
    def _projector(J: Array) -> tuple[Array, Array]:
        """N = I − JᵀA⁻¹J and A⁻¹ with A = JJᵀ + λ²I (λ = PROJECTOR_DAMPING: finite at a
        kinematic singularity; N and Ṅ below are exact for this A). 3 × 3 inverse by
        cofactors: numpy's inv costs ~10 µs of overhead on a 3 × 3."""
        A = J @ J.T + PROJECTOR_DAMPING**2 * np.eye(3)
        (a, b, c), (_, e, f), (_, _, i) = A.tolist()
        co = (e * i - f * f, c * f - b * i, b * f - c * e, a * i - c * c, b * c - a * f)
        det = a * co[0] + b * co[1] + c * co[2]
        A_inv = (
            np.array([[co[0], co[1], co[2]], [co[1], co[3], co[4]], [co[2], co[4], a * e - b * b]])
            / det
        )
        N: Array = np.eye(J.shape[1]) - J.T @ A_inv @ J
        return N, A_inv

    def task_directions(self, q: Array) -> Array:
        """(n, 3): the columns of J_pᵀ of the controlled frame at q (the law acts on its
        position through them) [m]."""
        last = self._last
        if last is not None and last[0] is q:  # the Jacobian of this cycle's torques
            return last[1][:3].T
        return self.robot.frame_jacobian(q, self.frame_id)[:3].T

    def acceleration_gain(self, q: Array, dq: Array) -> Array:
        """∂τ̇_no/∂q̈ = −Jᵀ D_C J − D_q − d_M M − N D_n (reuses the last `torques` call's
        terms when q is the same array)."""
        if self._last is None or self._last[0] is not q:
            self.torques(0.0, q, dq, None, 0)
        assert self._last is not None
        if self._last_gain is not None:  # the compiled kernel's, of the same call
            return self._last_gain
        _, J, M, N = self._last
        gain = -(J.T * self.D) @ J - np.diag(self.Dq)
        if M is not None:
            gain -= self.inertial_damping * M
        if N is not None:
            gain -= N * self.Dn
        return gain

    def torques(self, t: float, q: Array, dq: Array, ddq: Array | None, order: int) -> Array:
        self._check_order(order, ddq)
        if self.target is None or self.posture is None:
            p = self.frame_state(q, dq)[0]
            self.target = p.copy() if self.target is None else self.target
            self.posture = q.copy() if self.posture is None else self.posture
        g, dg = self._gravity(q, dq, order)
        kernel = kernels.compiled_for("impedance_at", chain=self._frames.chain is not None)
        if kernel is not None:
            return self._torques_kernel(kernel, q, dq, ddq, order, g, dg)
        p, dp, J, dJ = self.frame_state(q, dq)
        return self._torques_reference(q, dq, ddq, order, p, dp, J, dJ, g, dg)

    def _torques_kernel(
        self,
        kernel: kernels.EntryPoint,
        q: Array,
        dq: Array,
        ddq: Array | None,
        order: int,
        g: Array,
        dg: Array | None,
    ) -> Array:
        """(28) and its rate, with the frame's kinematics, in one compiled call
        (`_kernel.c`, `impedance_at`)."""
        m, d, n = self.robot.model, self.data, len(q)
        table = self._frames
        assert table.chain is not None
        dm = self.inertial_damping
        M = C = self._zeros
        if dm:
            M = self.robot.inertia(q, d)
            if order >= 1:
                C = np.ascontiguousarray(pin.computeCoriolisMatrix(m, d, q, dq))
        out = np.empty((order + 1, n))
        N = np.empty((n, n))
        gain = np.empty((n, n))
        assert self.target is not None and self.posture is not None
        target = np.ascontiguousarray(self.target, dtype=np.float64)
        posture = np.ascontiguousarray(self.posture, dtype=np.float64)
        if target.shape != (3,):
            raise InvalidInput("target", self.target, "a 3-D position [m]")
        if posture.shape != (n,):
            raise InvalidInput("posture", self.posture, f"{n} joint values [rad]")
        motion = np.empty(6 * n + 3)  # o, J_o, J̇_o
        kernel(
            n,
            order,
            self.nullspace,
            dm,
            q,
            dq,
            dq if ddq is None else ddq,
            *table.chain,
            int(table.joint_rows[0]),
            table.placement_translation[0],
            table.support[0],
            target,
            g,
            g if dg is None else dg,
            M,
            C,
            posture,
            self.K,
            self.D,
            self.Dq,
            self.Kn,
            self.Dn,
            out,
            N,
            gain,
            motion,
        )
        J = motion[3 : 3 + 3 * n].reshape(3, n)
        self._last = (q, J, M if dm else None, N if self.nullspace else None)
        self._last_gain = gain
        return out

    def _torques_reference(
        self,
        q: Array,
        dq: Array,
        ddq: Array | None,
        order: int,
        p: Array,
        dp: Array,
        J: Array,
        dJ: Array,
        g: Array,
        dg: Array | None,
    ) -> Array:
        """NumPy reference of (28) and its rate (the compiled kernel's)."""
        m, d = self.robot.model, self.data
        assert self.target is not None and self.posture is not None
        f = -self.K * (p - self.target) - self.D * dp
        out = np.empty((order + 1, len(q)))
        out[0] = J.T @ f + g - self.Dq * dq
        dm = self.inertial_damping
        M = N = None
        if dm:
            M = self.robot.inertia(q, d)
            out[0] -= dm * (M @ dq)
        if self.nullspace:
            N, A_inv = self._projector(J)
            w = -self.Kn * (q - self.posture) - self.Dn * dq
            out[0] += N @ w
        self._last = (q, J, M, N)
        self._last_gain = None
        if order >= 1:
            assert ddq is not None and dg is not None
            ddp = J @ ddq + dJ @ dq
            df = -self.K * dp - self.D * ddp
            out[1] = dJ.T @ f + J.T @ df + dg - self.Dq * ddq
            if M is not None:
                C = pin.computeCoriolisMatrix(m, d, q, dq)
                out[1] -= dm * ((C + C.T) @ dq + M @ ddq)
            if N is not None:
                dA = dJ @ J.T + J @ dJ.T
                JtA = J.T @ A_inv
                dN = -(dJ.T @ A_inv @ J + JtA @ dJ - JtA @ dA @ JtA.T)
                dw = -self.Kn * dq - self.Dn * ddq
                out[1] += dN @ w + N @ dw
        return out
