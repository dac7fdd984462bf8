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

from invqp import kernels
from invqp.exceptions import InvalidInput
from invqp.robot.dynamics import Dynamics
from invqp.robot.frames import FrameTable
from invqp.robot.model import RobotModel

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
        return JointJet(np.array((q, dq)), np.dot(-dyn.Minv, dyn.nle), dyn.Minv)
    assert dyn.ddq_dq is not None and dyn.ddq_dv is not None
    jerk_drift = np.dot(dyn.ddq_dq, dq) + np.dot(dyn.ddq_dv, dyn.ddq)
    if dyn.disturbance_rate is not None:  # q⃛ gains M⁻¹ dτ̂_d/dt
        jerk_drift = jerk_drift + np.dot(dyn.Minv, dyn.disturbance_rate)
    return JointJet(np.array((q, dq, dyn.ddq)), jerk_drift, dyn.Minv)


_I1 = np.array([1, 2, 0])
_I2 = np.array([2, 0, 1])


def _cross(a: Array, b: Array) -> Array:
    """Cross product along the last axis of stacked (..., 3) arrays.

    Seven numpy operations whatever the stack size (np.cross costs ~40 µs on small
    arrays): stack independent products into one call."""
    return a.take(_I1, -1) * b.take(_I2, -1) - a.take(_I2, -1) * b.take(_I1, -1)


def _table(robot: RobotModel, frame_ids: Sequence[int] | FrameTable) -> FrameTable:
    """The compiled table of the frames (given as one, or as frame indices)."""
    return frame_ids if isinstance(frame_ids, FrameTable) else robot.frame_table(frame_ids)


def _motion_cross(x: Array, y: Array) -> Array:
    """Spatial motion cross product x ×ₘ y of stacked (..., 6) twists (linear; angular):
    (v, ω) ×ₘ (v′, ω′) = (ω × v′ + v × ω′, ω × ω′), three 3-D products in one call."""
    c = _cross(
        np.stack((x[..., 3:], x[..., :3], x[..., 3:])),
        np.stack((y[..., :3], y[..., 3:], y[..., 3:])),
    )
    return np.concatenate((c[0] + c[1], c[2]), axis=-1)


def frame_jets(
    robot: RobotModel, frame_ids: Sequence[int] | FrameTable, jet: JointJet, degree: int
) -> FrameJets:
    """Frame jets for the given frames at the joint jet, in one compiled kernel (forward
    kinematics from q, then batched over joints and frames; `invqp.kernels`). Its NumPy
    reference `frame_jets_reference` reads Pinocchio's world Jacobian and placements.

    World (spatial) twists at the world origin, Pinocchio's convention: joint column
    S_k = J[:, k]; link velocity V = Σ_supp S_k q̇_k; Ṡ_k = V_k ×ₘ S_k (V_k: the velocity of
    joint k's link); S̈_k = A_k ×ₘ S_k + V_k ×ₘ Ṡ_k, with the link acceleration
    A = Σ_supp (S_k q̈_k + Ṡ_k q̇_k) and its rate Ȧ = Σ_supp (S_k q⃛_k + 2Ṡ_k q̈_k + S̈_k q̇_k).
    A frame origin o on a link (spatial twist (v, ω), its rates (a, α), (ȧ, α̇)):
    ȯ = v + ω×o, ö = a + α×o + ω×ȯ, o⃛ = ȧ + α̇×o + 2α×ȯ + ω×ö. The top derivative is taken
    at the drift (q̈₀ for degree 0, q⃛₀ for degree 1); its input map is J_o M⁻¹, with the
    frame's point Jacobian J_o = J_lin + J_ang × o on the link's support.
    """
    table = _table(robot, frame_ids)
    kernel = kernels.compiled_for("frame_jets", chain=table.chain is not None)
    if kernel is None:
        return frame_jets_reference(robot, frame_ids, jet, degree)
    assert table.chain is not None  # (it applies)
    q, dq = jet.lower[0], jet.lower[1]
    F, n = len(table.frame_ids), robot.n
    out = FrameJets(
        np.empty((F, 3)),
        np.empty((F, 3, 3)),
        np.empty((F, degree + 2, 3)),
        np.empty((F, degree + 2, 3)),
        np.empty((F, 3, n)),
        np.empty((F, 3, n)),
    )
    ddq = jet.top_drift if degree == 0 else jet.lower[2]
    kernel(
        n,
        F,
        degree,
        q,
        dq,
        ddq,
        jet.top_drift,
        *table.chain,
        table.joint_support,
        table.joint_rows,
        table.placement_rotation,
        table.placement_translation,
        table.support,
        np.ascontiguousarray(jet.input_map),
        *out,
    )
    return out


def frame_jets_reference(
    robot: RobotModel, frame_ids: Sequence[int] | FrameTable, jet: JointJet, degree: int
) -> FrameJets:
    """NumPy reference of `frame_jets` (the same equations, batched over frames)."""
    table = _table(robot, frame_ids)
    m, d = robot.model, robot.data
    q, dq = jet.lower[0], jet.lower[1]
    pin.computeJointJacobians(m, d, q)
    S = d.J.T  # (n, 6) joint columns
    W = table.joint_support
    dq_supp = W * dq
    V = dq_supp @ S
    dS = _motion_cross(V, S)
    ddq = jet.top_drift if degree == 0 else jet.lower[2]
    ddq_supp = W * ddq
    A = ddq_supp @ S + dq_supp @ dS
    n = robot.n
    twists = np.zeros((degree + 2, n + 1, 6))  # V, A(, Ȧ) per joint link, row 0 the universe
    twists[0, 1:] = V
    twists[1, 1:] = A
    if degree >= 1:
        ddS = _motion_cross(np.stack((A, V)), np.stack((S, dS)))
        twists[2, 1:] = (
            (W * jet.top_drift) @ S + 2.0 * (ddq_supp @ dS) + dq_supp @ (ddS[0] + ddS[1])
        )
    rows = table.joint_rows
    placements = [d.oMi[j] for j in table.joints]
    R_joint = np.array([pl.rotation for pl in placements]).reshape(-1, 3, 3)[table.joint_slot]
    t_joint = np.array([pl.translation for pl in placements]).reshape(-1, 3)[table.joint_slot]
    rotation = R_joint @ table.placement_rotation
    position = t_joint + (R_joint @ table.placement_translation[:, :, None])[:, :, 0]
    tw = twists[:, rows]  # (v + 2, F, 6)
    lin_s, ang = tw[:, :, :3], tw[:, :, 3:]
    F = len(rows)
    lin = np.empty((degree + 2, F, 3))
    # ω×o, α×o (, α̇×o) in one call, then the chain of rates
    w_o = _cross(ang, position[None])
    lin[0] = lin_s[0] + w_o[0]
    w_1, a_1 = _cross(np.stack((ang[0], ang[1])), lin[0][None])
    lin[1] = lin_s[1] + w_o[1] + w_1
    if degree >= 1:
        lin[2] = lin_s[2] + w_o[2] + 2.0 * a_1 + _cross(ang[0], lin[1])
    Jl, Ja = d.J[:3].T, d.J[3:].T  # (n, 3)
    support = table.support[:, :, None]
    point_cols = (Jl[None] + _cross(Ja[None], position[:, None])) * support  # (F, n, 3)
    ang_cols = Ja[None] * support
    Minv = jet.input_map
    input_lin = point_cols.transpose(0, 2, 1) @ Minv
    input_ang = ang_cols.transpose(0, 2, 1) @ Minv
    # C-contiguous like the compiled kernel's (the sphere kernel reads them as buffers)
    return FrameJets(
        np.ascontiguousarray(position),
        np.ascontiguousarray(rotation),
        np.ascontiguousarray(lin.transpose(1, 0, 2)),
        np.ascontiguousarray(ang.transpose(1, 0, 2)),
        np.ascontiguousarray(input_lin),
        np.ascontiguousarray(input_ang),
    )


class FrameMotion(NamedTuple):
    """Origins of F frames with their position Jacobians and the Jacobians' rates.

    Attributes:
        position: (F, 3) [m].
        jacobian: (F, 3, n) ∂ȯ/∂q̇ (world-aligned) [m/rad].
        jacobian_rate: (F, 3, n) dJ/dt [m/(rad s)].
    """

    position: Array
    jacobian: Array
    jacobian_rate: Array


def frame_motion(
    robot: RobotModel,
    frame_ids: Sequence[int] | FrameTable,
    q: Array,
    dq: Array,
    data: pin.Data | None = None,
) -> FrameMotion:
    """Frame origins, their Jacobians J_o and rates J̇_o at (q, q̇), compiled (forward
    kinematics from q; `invqp.kernels`); the reference, `frame_motion_reference`, reads
    Pinocchio (on `data`, default the robot's)."""
    table = _table(robot, frame_ids)
    kernel = kernels.compiled_for("frame_motion", chain=table.chain is not None)
    if kernel is None:
        return frame_motion_reference(robot, frame_ids, q, dq, data)
    assert table.chain is not None  # (it applies)
    F, n = len(table.frame_ids), robot.n
    out = FrameMotion(np.empty((F, 3)), np.empty((F, 3, n)), np.empty((F, 3, n)))
    kernel(
        n,
        F,
        q,
        dq,
        *table.chain,
        table.joint_rows,
        table.placement_rotation,
        table.placement_translation,
        table.support,
        *out,
    )
    return out


def frame_motion_reference(
    robot: RobotModel,
    frame_ids: Sequence[int] | FrameTable,
    q: Array,
    dq: Array,
    data: pin.Data | None = None,
) -> FrameMotion:
    """`frame_motion` from Pinocchio's frame Jacobians and their time variation."""
    m = robot.model
    d = robot.data if data is None else data
    pin.computeJointJacobiansTimeVariation(m, d, q, dq)
    pin.updateFramePlacements(m, d)
    lwa = pin.LOCAL_WORLD_ALIGNED
    ids = list(_table(robot, frame_ids).frame_ids)
    n = robot.n
    return FrameMotion(
        np.array([d.oMf[f].translation for f in ids]).reshape(-1, 3),
        np.array([pin.getFrameJacobian(m, d, f, lwa)[:3] for f in ids]).reshape(-1, 3, n),
        np.array([pin.getFrameJacobianTimeVariation(m, d, f, lwa)[:3] for f in ids]).reshape(
            -1, 3, n
        ),
    )


def frame_points(frames: FrameJets, frame_index: NDArray[np.int_] | Array) -> PointJets:
    """Jets of the frame origins themselves (no offset: nothing to compute)."""
    degree = frames.lin.shape[1] - 2
    out = np.empty((len(frame_index), degree + 3, 3))
    out[:, 0] = frames.position[frame_index]
    out[:, 1:] = frames.lin[frame_index]
    return PointJets(out, frames.input_lin[frame_index])


def point_jets(
    frames: FrameJets, frame_index: NDArray[np.int_] | Array, offsets_world: Array
) -> PointJets:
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
    degree = lin.shape[1] - 2
    k = s.shape[0]
    out = np.empty((k, degree + 3, 3))
    if not np.count_nonzero(s):  # points at their frames' origins: every ω × s term is 0
        out[:, 0] = frames.position[frame_index]
        out[:, 1:] = lin
        return PointJets(out, frames.input_lin[frame_index])  # (fancy indexing: a copy)
    ang = frames.ang[frame_index]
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
