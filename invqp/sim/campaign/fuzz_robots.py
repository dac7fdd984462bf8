"""The robots of `invqp fuzz`: the bundled LWR4+ and the arms of example-robot-data that load.

Each `FuzzRobot` names a URDF as a scene file writes it (``package://`` for example-robot-data,
the absolute path of the bundled LWR4+), the joints it locks, the controlled frame, a start
posture and how far the fuzzer may draw q0 from it. `chain` gives the link segments (from one
joint origin to the next, the last to the controlled frame) that size the safety bodies.

Arms of example-robot-data that do not load here, and why (`UNSUPPORTED`):

* ``kinova`` (Jaco 2, j2s6s200): continuous joints (nq ≠ nv), which `RobotModel` refuses;
* ``z1`` and ``so100``: a joint and a link share a name ("gripperStator", "gripper"), and
  `RobotModel.frame_id` cannot tell the two frames apart (the plant's kinematics check and,
  for so100, Pinocchio's reduced model raise "Several frames match the filter").
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cache
from pathlib import Path

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from invqp.exceptions import InvalidInput
from invqp.robot.model import RobotModel, resolve_package_uri

Array = NDArray[np.float64]

_BUNDLED = Path(__file__).resolve().parents[3] / "robots"


@dataclass(frozen=True)
class FuzzRobot:
    """One arm the fuzzer can draw.

    Attributes:
        name: short name (``--robots``).
        urdf: the URDF as written into a scene (``package://…`` or an absolute path).
        ee_frame: the controlled frame (Cartesian impedance, the end-effector body).
        home: start posture the draws spread around (n,) [rad].
        spread: largest deviation of q0 from `home` per joint [rad].
        locked_joints: joints frozen out of the model, name → value [rad or m].
        description: what the arm is.
    """

    name: str
    urdf: str
    ee_frame: str
    home: tuple[float, ...]
    spread: float = 0.3
    locked_joints: dict[str, float] = field(default_factory=dict)
    description: str = ""

    def urdf_path(self) -> Path:
        """The URDF file on this machine (InvalidInput when it is not installed)."""
        if self.urdf.startswith("package://"):
            path = resolve_package_uri(self.urdf)
            if path is None:
                raise InvalidInput(
                    "--robots", self.name, f"an installed robot description ({self.urdf})"
                )
            return path
        return Path(self.urdf)


_UR_HOME = (0.0, -1.57, 1.57, -1.57, -1.57, 0.0)

ROBOTS: dict[str, FuzzRobot] = {
    r.name: r
    for r in (
        FuzzRobot(
            "lwr4",
            str(_BUNDLED / "lwr4plus" / "lwr4plus.urdf"),
            "lwr_link_7",
            (0.0, -0.5236, 0.0, 1.0472, 0.0, -1.5708, 0.0),
            description="KUKA LWR4+ (bundled)",
        ),
        FuzzRobot(
            "panda",
            "package://panda_description/urdf/panda.urdf",
            "panda_hand",
            (0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785),
            locked_joints={"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0},
            description="Franka Emika Panda, fingers locked",
        ),
        FuzzRobot(
            "ur3",
            "package://ur_description/urdf/ur3_robot.urdf",
            "tool0",
            _UR_HOME,
            description="Universal Robots UR3",
        ),
        FuzzRobot(
            "ur5",
            "package://ur_description/urdf/ur5_robot.urdf",
            "tool0",
            _UR_HOME,
            description="Universal Robots UR5",
        ),
        FuzzRobot(
            "ur10",
            "package://ur_description/urdf/ur10_robot.urdf",
            "tool0",
            _UR_HOME,
            description="Universal Robots UR10",
        ),
        FuzzRobot(
            "xarm7",
            "package://xarm_description/urdf/xarm7.urdf",
            "link_eef",
            (0.0, 0.0, 0.0, 0.8, 0.0, 0.8, 0.0),
            description="UFactory xArm 7",
        ),
        FuzzRobot(
            "so101",
            "package://so_arm_description/urdf/so101.urdf",
            "gripper_frame_link",
            (0.0, 0.0, 0.0, 0.0, 0.0),
            locked_joints={"gripper": 0.0},
            description="SO-101 (a 5-DoF hobby arm, 10 Nm drives), gripper locked",
        ),
    )
}

#: arms of example-robot-data left out, with the reason
UNSUPPORTED: dict[str, str] = {
    "kinova": "continuous joints (nq != nv): RobotModel refuses them",
    "z1": 'joint and link both named "gripperStator": RobotModel.frame_id is ambiguous',
    "so100": 'joint and link both named "gripper": RobotModel.frame_id is ambiguous',
}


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
