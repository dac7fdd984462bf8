"""Time derivatives of joints, frames and body points up to the order the input enters.

With augmentation degree v (0 = plain invariance control) the input u enters the joint
motion at order v + 2: q⁽ᵛ⁺²⁾ = M⁻¹ u + (drift). Everything here returns the lower
derivatives exactly and the top one split into its drift (u = 0) and its input map, so that
a constraint's h⁽ʳ⁾ = aᵀu + b of (5) follows by the chain rule. Exact for v ∈ {0, 1}.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from invqp.exceptions import InvalidInput
from invqp.model import Dynamics, RobotModel

Array = NDArray[np.float64]

EXACT_DEGREE = 1  # augmentation degrees with exact (analytic) third-order terms
MAX_DEGREE = 3  # beyond EXACT_DEGREE: a flow stencil on the exact terms (supervisor.py)


class JointJet(NamedTuple):
    """Joint derivatives q⁽⁰⁾…q⁽ᵛ⁺¹⁾ and the top one q⁽ᵛ⁺²⁾ = input_map·u + top_drift.

    Attributes:
        lower: (v + 2, n) [rad/sᵏ].
        top_drift: (n,) [rad/s^(v+2)].
        input_map: (n, n), M⁻¹ [1/(kg m²)].
    """

    lower: Array
    top_drift: Array
    input_map: Array


class FrameJets(NamedTuple):
    """World-frame derivatives of F frames (origin o and angular velocity ω).

    Attributes:
        position: (F, 3) origins [m].
        rotation: (F, 3, 3) orientations.
        lin: (F, v + 2, 3) ȯ, ö, …, o⁽ᵛ⁺²⁾; the last one is its drift (u = 0) [m/sᵏ].
        ang: (F, v + 2, 3) ω, ω̇, …, ω⁽ᵛ⁺¹⁾; the last one is its drift [rad/sᵏ⁺¹].
        input_lin: (F, 3, n) ∂o⁽ᵛ⁺²⁾/∂u.
        input_ang: (F, 3, n) ∂ω⁽ᵛ⁺¹⁾/∂u.
    """

    position: Array
    rotation: Array
    lin: Array
    ang: Array
    input_lin: Array
    input_ang: Array


class PointJets(NamedTuple):
    """Derivatives of k body points: p⁽⁰⁾…p⁽ᵛ⁺²⁾ (last one: drift) and ∂p⁽ᵛ⁺²⁾/∂u.

    Attributes:
        derivs: (k, v + 3, 3) [m/sᵏ].
        input_map: (k, 3, n).
    """

    derivs: Array
    input_map: Array


def check_degree(degree: int, most: int = MAX_DEGREE) -> int:
    """The augmentation degree v as an int in 0..most, or InvalidInput."""
    if not isinstance(degree, int | np.integer) or not 0 <= degree <= most:
        raise InvalidInput("degree", degree, f"an integer augmentation degree in 0..{most}")
    return int(degree)


def joint_jet(q: Array, dq: Array, dyn: Dynamics, degree: int) -> JointJet:
    """Joint jet from dynamics computed at τ_c (degree 1 needs ABA derivatives).

    The drift is −M⁻¹ nle (degree 0) or the ABA-derivative jerk (degree 1): a disturbance
    estimate given to `RobotModel.dynamics` is in both."""
    if degree == 0:
        return JointJet(np.array((q, dq)), -dyn.Minv @ dyn.nle, dyn.Minv)
    assert dyn.ddq_dq is not None and dyn.ddq_dv is not None
    jerk_drift = dyn.ddq_dq @ dq + dyn.ddq_dv @ dyn.ddq
    if dyn.disturbance_rate is not None:  # q⃛ gains M⁻¹ dτ̂_d/dt
        jerk_drift = jerk_drift + dyn.Minv @ dyn.disturbance_rate
    return JointJet(np.array((q, dq, dyn.ddq)), jerk_drift, dyn.Minv)


_I1 = np.array([1, 2, 0])
_I2 = np.array([2, 0, 1])


def _cross(a: Array, b: Array) -> Array:
    """Cross product along the last axis of stacked (..., 3) arrays.

    Seven numpy operations whatever the stack size (np.cross costs ~40 µs on small
    arrays): stack independent products into one call."""
    return a.take(_I1, -1) * b.take(_I2, -1) - a.take(_I2, -1) * b.take(_I1, -1)


def frame_jets(
    robot: RobotModel, frame_ids: Sequence[int], jet: JointJet, degree: int
) -> FrameJets:
    """Frame jets for the given frames at the joint jet (one Pinocchio pass for all).

    degree 0: ö and ω̇ come from the classical acceleration at q̈ = q̈₀.
    degree 1: o⃛ and ω̈ from the frame acceleration derivatives (LOCAL frame):
    with body twist (ν, ω_l) and body acceleration (a_ν, a_ω) = d/dt(ν, ω_l),
    ȧ = ∂a/∂q q̇ + ∂a/∂q̇ q̈ + J q⃛, and
    o⃛ = R(ω_l×(a_ν + ω_l×ν) + ȧ_ν + a_ω×ν + ω_l×a_ν),  ω̈ = R(ω_l×a_ω + ȧ_ω).
    """
    m, d = robot.model, robot.data
    F, n = len(frame_ids), robot.n
    position = np.empty((F, 3))
    rotation = np.empty((F, 3, 3))
    lin = np.empty((F, degree + 2, 3))
    ang = np.empty((F, degree + 2, 3))
    jac = np.empty((F, 6, n))
    q, dq = jet.lower[0], jet.lower[1]
    if degree == 0:
        pin.forwardKinematics(m, d, q, dq, jet.top_drift)
        pin.computeJointJacobians(m, d)  # from the placements just computed
        pin.updateFramePlacements(m, d)
        lwa = pin.LOCAL_WORLD_ALIGNED
        for i, fid in enumerate(frame_ids):
            oMf = d.oMf[fid]
            position[i] = oMf.translation
            rotation[i] = oMf.rotation
            vel = pin.getFrameVelocity(m, d, fid, lwa)
            lin[i, 0] = vel.linear
            ang[i, 0] = vel.angular
            lin[i, 1] = pin.getFrameClassicalAcceleration(m, d, fid, lwa).linear
            ang[i, 1] = pin.getFrameAcceleration(m, d, fid, lwa).angular
            jac[i] = pin.getFrameJacobian(m, d, fid, lwa)
        return FrameJets(
            position, rotation, lin, ang, jac[:, :3] @ jet.input_map, jac[:, 3:] @ jet.input_map
        )
    ddq = jet.lower[2]
    pin.computeForwardKinematicsDerivatives(m, d, q, dq, ddq)
    pin.updateFramePlacements(m, d)
    local = pin.LOCAL
    body_vel = np.empty((F, 6))
    body_acc = np.empty((F, 6))
    partials = np.empty((F, 6, 3 * n))  # [∂a/∂q, ∂a/∂q̇, ∂a/∂q̈] side by side
    for i, fid in enumerate(frame_ids):
        oMf = d.oMf[fid]
        position[i] = oMf.translation
        rotation[i] = oMf.rotation
        body_vel[i] = pin.getFrameVelocity(m, d, fid, local).vector
        body_acc[i] = pin.getFrameAcceleration(m, d, fid, local).vector
        _, a_dq, a_dv, a_da = pin.getFrameAccelerationDerivatives(m, d, fid, local)
        partials[i, :, :n], partials[i, :, n : 2 * n], partials[i, :, 2 * n :] = a_dq, a_dv, a_da
    jac[:] = partials[:, :, 2 * n :]
    # ȧ = ∂a/∂q q̇ + ∂a/∂q̇ q̈ + J q⃛₀ for every frame in one product
    body_acc_rate = partials @ np.concatenate((dq, ddq, jet.top_drift))
    nu, om = body_vel[:, :3], body_vel[:, 3:]
    a_nu, a_om = body_acc[:, :3], body_acc[:, 3:]
    om_nu = _cross(om, nu)
    classical = a_nu + om_nu
    # one stacked call: ω×classical, a_ω×ν, ω×a_ν, ω×a_ω
    c = _cross(
        np.array((om, a_om, om, om)).transpose(1, 0, 2),
        np.array((classical, nu, a_nu, a_om)).transpose(1, 0, 2),
    )
    jerk_local = c[:, 0] + body_acc_rate[:, :3] + c[:, 1] + c[:, 2]
    ang_jerk_local = c[:, 3] + body_acc_rate[:, 3:]
    # rotate the six local vectors to the world in one product: R @ [ν, …] (F, 3, 6)
    body_vectors = np.array((nu, classical, jerk_local, om, a_om, ang_jerk_local))
    world = rotation @ body_vectors.transpose(1, 2, 0)
    lin[:] = world[:, :, :3].transpose(0, 2, 1)
    ang[:] = world[:, :, 3:].transpose(0, 2, 1)
    input_lin = rotation @ (jac[:, :3] @ jet.input_map)
    input_ang = rotation @ (jac[:, 3:] @ jet.input_map)
    return FrameJets(position, rotation, lin, ang, input_lin, input_ang)


def frame_points(frames: FrameJets, frame_index: NDArray[np.int_] | Array) -> PointJets:
    """Jets of the frame origins themselves (no offset: nothing to compute)."""
    degree = frames.lin.shape[1] - 2
    out = np.empty((len(frame_index), degree + 3, 3))
    out[:, 0] = frames.position[frame_index]
    out[:, 1:] = frames.lin[frame_index]
    return PointJets(out, frames.input_lin[frame_index])


def point_jets(frames: FrameJets, frame_index: Array, offsets_world: Array) -> PointJets:
    """Jets of k points rigidly attached to frames.

    Args:
        frames: jets of the frames.
        frame_index: (k,) row of each point's frame in `frames`.
        offsets_world: (k, 3) s = p − o, the point's offset from its frame origin,
            expressed in the world frame [m].

    With ṡ = ω×s: ṗ = ȯ + ω×s, p̈ = ö + ω̇×s + ω×(ω×s),
    p⃛ = o⃛ + ω̈×s + 2ω̇×(ω×s) + ω×(ω̇×s) + ω×(ω×(ω×s)).
    """
    s = offsets_world
    lin = frames.lin[frame_index]
    ang = frames.ang[frame_index]
    degree = lin.shape[1] - 2
    k = s.shape[0]
    out = np.empty((k, degree + 3, 3))
    out[:, 0] = frames.position[frame_index] + s
    w, dw = ang[:, 0], ang[:, 1]
    if degree == 0:
        w_s, dw_s = _cross(np.array((w, dw)), s[None])
        w_w_s = _cross(w, w_s)
    else:
        w_s, dw_s, ddw_s = _cross(np.array((w, dw, ang[:, 2])), s[None])
        w_w_s, dw_w_s, w_dw_s = _cross(np.array((w, dw, w)), np.array((w_s, w_s, dw_s)))
        out[:, 3] = lin[:, 2] + ddw_s + 2.0 * dw_w_s + w_dw_s + _cross(w, w_w_s)
    out[:, 1] = lin[:, 0] + w_s
    out[:, 2] = lin[:, 1] + dw_s + w_w_s
    # ω⁽ᵛ⁺¹⁾×s = −[s]× ω⁽ᵛ⁺¹⁾: the input map of the point is B_lin − [s]× B_ang
    b_lin = frames.input_lin[frame_index]
    b_ang = frames.input_ang[frame_index]
    input_map = b_lin.copy()
    input_map[:, 0] -= s[:, 1, None] * b_ang[:, 2] - s[:, 2, None] * b_ang[:, 1]
    input_map[:, 1] -= s[:, 2, None] * b_ang[:, 0] - s[:, 0, None] * b_ang[:, 2]
    input_map[:, 2] -= s[:, 0, None] * b_ang[:, 1] - s[:, 1, None] * b_ang[:, 0]
    return PointJets(out, input_map)
