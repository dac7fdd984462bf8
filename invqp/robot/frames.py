"""The frames of a robot compiled once for the batched frame kernels (bind time).

`FrameTable` is what `invqp.robot.kinematics.frame_jets` and `frame_motion` read each cycle:
the parent joint of every frame, the frame placements in their joint frames and the
support of each link; `chain_table` is the joint chain the compiled forward kinematics
walks. Both depend on the Pinocchio model only, so `RobotModel` caches them
(`RobotModel.frame_table`) without importing the kinematics.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from invqp.kernels import MAX_JOINTS as MAX_COMPILED_JOINTS  # the kernels' work arrays

Array = NDArray[np.float64]


class FrameTable:
    """Frames compiled once for the batched kernel of `frame_jets` (bind time).

    Attributes:
        joint_rows: (F,) row of each frame's parent joint in the per-joint arrays (0: the
            universe, a zero row; joint with velocity index k: row k + 1).
        joints: the distinct parent joints whose placements are read each cycle.
        placement_rotation: (F, 3, 3) frame orientation in its joint frame.
        placement_translation: (F, 3) frame origin in its joint frame [m].
        support: (F, n) 1 where a joint moves the frame's link.
        joint_support: (n, n) the same for each joint's own link.
    """

    def __init__(self, model: pin.Model, frame_ids: Sequence[int]) -> None:
        m, n = model, model.nv
        self.frame_ids = tuple(int(f) for f in frame_ids)
        column = {j: int(m.joints[j].idx_v) for j in range(1, m.njoints)}
        self.joint_support = np.zeros((n, n))
        for j, k in column.items():
            for anc in m.supports[j]:
                if anc > 0:
                    self.joint_support[k, column[anc]] = 1.0
        parents = [int(m.frames[f].parentJoint) for f in self.frame_ids]
        self.joint_rows = np.array([0 if j == 0 else column[j] + 1 for j in parents], dtype=int)
        self.joints = sorted(set(parents))
        self.joint_slot = np.array([self.joints.index(j) for j in parents], dtype=int)
        placements = [m.frames[f].placement for f in self.frame_ids]
        self.placement_rotation = np.array([pl.rotation for pl in placements]).reshape(-1, 3, 3)
        self.placement_translation = np.array([pl.translation for pl in placements]).reshape(-1, 3)
        padded = np.vstack((np.zeros((1, n)), self.joint_support))
        self.support = padded[self.joint_rows]
        self.chain = chain_table(model)


def chain_table(model: pin.Model) -> tuple[Array, ...] | None:
    """The joints as the compiled forward kinematics reads them, in velocity-index order:
    parent column (−1: the universe), kind (0 revolute, 1 prismatic), joint placement
    (rotation, translation [m]) in the parent frame, unit axis in the joint frame. None when
    a joint is of another type, out of parent-first order, or there are more than
    MAX_COMPILED_JOINTS: then the NumPy reference runs.
    """
    m = model
    if m.nv > MAX_COMPILED_JOINTS:
        return None
    axes = {"X": (1.0, 0.0, 0.0), "Y": (0.0, 1.0, 0.0), "Z": (0.0, 0.0, 1.0)}
    order = sorted(range(1, m.njoints), key=lambda j: m.joints[j].idx_v)
    column = {j: i for i, j in enumerate(order)}
    parent, kind, rot, trans, axis = [], [], [], [], []
    for j in order:
        joint = m.joints[j]
        name = joint.shortname().removeprefix("JointModel")
        if name in ("RX", "RY", "RZ", "PX", "PY", "PZ"):
            a = np.array(axes[name[1]])
        elif name in ("RevoluteUnaligned", "PrismaticUnaligned"):
            a = np.asarray(joint.extract().axis, dtype=float)
        else:
            return None
        up = int(m.parents[j])
        if up and column[up] >= column[j]:
            return None
        parent.append(column[up] if up else -1)
        kind.append(0 if name.startswith("R") else 1)
        rot.append(m.jointPlacements[j].rotation)
        trans.append(m.jointPlacements[j].translation)
        axis.append(a / np.linalg.norm(a))
    return (
        np.array(parent, dtype=np.int64),
        np.array(kind, dtype=np.int64),
        np.ascontiguousarray(rot, dtype=float),
        np.ascontiguousarray(trans, dtype=float),
        np.ascontiguousarray(axis, dtype=float),
    )


def inertia_table(model: pin.Model) -> Array | None:
    """The bodies of the chain of `chain_table` as the compiled dynamics (ABA, CRBA) read
    them: (n, 14), per joint in velocity-index order, the mass [kg], the centre of mass (3)
    [m] in the joint frame, the rotational inertia about it (3 × 3, row-major) [kg m²] and
    the joint's armature [kg m²]. None where `chain_table` is None."""
    if chain_table(model) is None:
        return None
    order = sorted(range(1, model.njoints), key=lambda j: model.joints[j].idx_v)
    armature = np.asarray(model.armature, dtype=float)
    rows = []
    for j in order:
        body = model.inertias[j]
        rows.append(
            [
                float(body.mass),
                *np.asarray(body.lever, dtype=float),
                *np.asarray(body.inertia, dtype=float).ravel(),
                float(armature[model.joints[j].idx_v]),
            ]
        )
    return np.ascontiguousarray(rows, dtype=float)


def kernel_damping(damping: Array, n: int) -> Array:
    """The joint damping D [Nms/rad] (`RobotModel.joint_damping`, a scalar or (n,)) as the
    compiled dynamics read it: a contiguous float64 (n,) vector."""
    if damping.shape == (n,) and damping.dtype == np.float64 and damping.flags.c_contiguous:
        return damping
    if np.shape(damping) != (n,):
        return np.full(n, float(damping))
    return np.ascontiguousarray(damping, dtype=np.float64)
