"""The arms invqp knows by name: the bundled LWR4+ and the arms of example-robot-data that
load (`RobotModel.from_example_robot_data`, `invqp fuzz --robots`).

Each `RobotSpec` names a URDF as a scene file writes it (``package://`` for
example-robot-data, the absolute path of the bundled LWR4+), the joints it locks, the
controlled frame, a start posture and how far the fuzzer may draw q0 from it.

Arms of example-robot-data that do not load here, and why (`UNSUPPORTED`):

* ``kinova`` (Jaco 2, j2s6s200): continuous joints (nq ≠ nv), which `RobotModel` refuses;
* ``z1`` and ``so100``: a joint and a link share a name ("gripperStator", "gripper"), and
  `RobotModel.frame_id` cannot tell the two frames apart (the plant's kinematics check and,
  for so100, Pinocchio's reduced model raise "Several frames match the filter").
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from invqp.exceptions import InvalidInput
from invqp.robot.packages import resolve_package_uri

_BUNDLED = Path(__file__).resolve().parents[2] / "robots"


@dataclass(frozen=True)
class RobotSpec:
    """One arm known by name.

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

ROBOTS: dict[str, RobotSpec] = {
    r.name: r
    for r in (
        RobotSpec(
            "lwr4",
            str(_BUNDLED / "lwr4plus" / "lwr4plus.urdf"),
            "lwr_link_7",
            (0.0, -0.5236, 0.0, 1.0472, 0.0, -1.5708, 0.0),
            description="KUKA LWR4+ (bundled)",
        ),
        RobotSpec(
            "panda",
            "package://panda_description/urdf/panda.urdf",
            "panda_hand",
            (0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785),
            locked_joints={"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0},
            description="Franka Emika Panda, fingers locked",
        ),
        RobotSpec(
            "ur3",
            "package://ur_description/urdf/ur3_robot.urdf",
            "tool0",
            _UR_HOME,
            description="Universal Robots UR3",
        ),
        RobotSpec(
            "ur5",
            "package://ur_description/urdf/ur5_robot.urdf",
            "tool0",
            _UR_HOME,
            description="Universal Robots UR5",
        ),
        RobotSpec(
            "ur10",
            "package://ur_description/urdf/ur10_robot.urdf",
            "tool0",
            _UR_HOME,
            description="Universal Robots UR10",
        ),
        RobotSpec(
            "xarm7",
            "package://xarm_description/urdf/xarm7.urdf",
            "link_eef",
            (0.0, 0.0, 0.0, 0.8, 0.0, 0.8, 0.0),
            description="UFactory xArm 7",
        ),
        RobotSpec(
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
