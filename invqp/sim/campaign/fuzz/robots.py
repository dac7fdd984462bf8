"""The robots of `invqp fuzz`: the arms of `invqp.robot.catalog` (`ROBOTS`, `UNSUPPORTED`),
chosen by ``--robots``, loaded once per process. `chain` gives the link segments (from one
joint origin to the next, the last to the controlled frame) that size the safety bodies.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from invqp.exceptions import InvalidInput
from invqp.robot.catalog import ROBOTS, UNSUPPORTED, RobotSpec
from invqp.robot.model import RobotModel

Array = NDArray[np.float64]

FuzzRobot = RobotSpec  # the fuzzer's name of a catalog entry


def robot_names() -> list[str]:
    """The valid ``--robots`` names."""
    return list(ROBOTS)


def parse_robots(text: str | None) -> tuple[str, ...]:
    """``--robots a,b`` as names (all when None); InvalidInput listing the valid names."""
    if text is None:
        return tuple(ROBOTS)
    names = [s.strip() for s in text.split(",") if s.strip()]
    bad = [s for s in names if s not in ROBOTS]
    if not names or bad:
        why = "; ".join(f"{k}: {v}" for k, v in UNSUPPORTED.items() if k in bad)
        raise InvalidInput(
            "--robots",
            text,
            f"comma-separated names among {', '.join(ROBOTS)}" + (f" ({why})" if why else ""),
        )
    return tuple(dict.fromkeys(names))


@cache
def load_robot(name: str) -> RobotModel:
    """The RobotModel of a fuzz robot (loaded once per process; read it, do not modify)."""
    spec = ROBOTS[name]
    return RobotModel(spec.urdf_path(), locked_joints=spec.locked_joints)


@dataclass(frozen=True)
class Segment:
    """A link as the fuzzer sizes it: from its joint's origin to the next joint's origin.

    Attributes:
        joint: index of the joint that moves the link.
        frame: the link's frame (bodies are attached there).
        start, end: the segment's ends in the link frame [m].
        length: ‖end − start‖ [m].
    """

    joint: int
    frame: str
    start: Array
    end: Array
    length: float


def link_frames(model: RobotModel) -> list[str]:
    """The frame of the link each joint moves (the first BODY frame on the joint)."""
    m = model.model
    out = []
    for j in range(1, m.njoints):
        names = [f.name for f in m.frames if f.parentJoint == j and f.type == pin.FrameType.BODY]
        if not names:
            raise InvalidInput("urdf", model.urdf_path, f"a link frame on joint {m.names[j]}")
        out.append(names[0])
    return out


def chain(model: RobotModel, q: Array, ee_frame: str) -> list[Segment]:
    """The link segments at configuration q: joint i's origin to joint i+1's (the last joint:
    to `ee_frame`), in the link frame of joint i."""
    m, d = model.model, model.data
    pin.forwardKinematics(m, d, q)
    pin.updateFramePlacements(m, d)
    origins = [np.array(d.oMi[j].translation) for j in range(1, m.njoints)]
    origins.append(np.array(d.oMf[model.frame_id(ee_frame)].translation))
    out = []
    for i, frame in enumerate(link_frames(model)):
        placement = d.oMf[model.frame_id(frame)]
        R, p = np.array(placement.rotation), np.array(placement.translation)
        a, b = R.T @ (origins[i] - p), R.T @ (origins[i + 1] - p)
        out.append(Segment(i, frame, a, b, float(np.linalg.norm(b - a))))
    return out


def joint_origins(model: RobotModel, q: Array) -> Array:
    """World positions (n, 3) of the joint origins at q [m]."""
    m, d = model.model, model.data
    pin.forwardKinematics(m, d, q)
    return np.array([d.oMi[j].translation for j in range(1, m.njoints)])


__all__ = [
    "ROBOTS",
    "UNSUPPORTED",
    "FuzzRobot",
    "Segment",
    "chain",
    "joint_origins",
    "link_frames",
    "load_robot",
    "parse_robots",
    "robot_names",
]
