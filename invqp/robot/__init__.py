"""The robot: its model and dynamics (`model.py`, `dynamics.py`), its frames compiled for
the kernels (`frames.py`) and the derivatives of joints, frames and points
(`kinematics.py`)."""

from invqp.robot.dynamics import Dynamics
from invqp.robot.model import RobotModel

__all__ = ["Dynamics", "RobotModel"]
