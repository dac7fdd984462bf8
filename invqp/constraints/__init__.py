"""Constraint kinds, one per module, behind the `Constraint` interface.

Every kind is named ``<Quantity>Constraint``. The names of release 0.x
(``CartesianSpeedLimit``, ``JointPositionLimits``, ``JointVelocityLimits``,
``SelfCollision``, ``TorqueLimits``, ``TorqueRateLimit``) still resolve, with a
DeprecationWarning, for one release (`RENAMED`).
"""

import warnings

from invqp.constraints.approach_speed import ApproachSpeedConstraint
from invqp.constraints.base import Constraint, ConstraintTerms, CycleContext
from invqp.constraints.cartesian_speed import CartesianSpeedConstraint
from invqp.constraints.distance import DistanceConstraint
from invqp.constraints.joint_position import JointPositionConstraint
from invqp.constraints.joint_velocity import JointVelocityConstraint
from invqp.constraints.self_collision import SelfCollisionConstraint
from invqp.constraints.torque import TorqueConstraint
from invqp.constraints.torque_rate import TorqueRateConstraint

__all__ = [
    "ApproachSpeedConstraint",
    "CartesianSpeedConstraint",
    "Constraint",
    "ConstraintTerms",
    "CycleContext",
    "DistanceConstraint",
    "JointPositionConstraint",
    "JointVelocityConstraint",
    "SelfCollisionConstraint",
    "TorqueConstraint",
    "TorqueRateConstraint",
]

RENAMED = {  # old name -> the name of the one scheme (aliases kept for one release)
    "CartesianSpeedLimit": "CartesianSpeedConstraint",
    "JointPositionLimits": "JointPositionConstraint",
    "JointVelocityLimits": "JointVelocityConstraint",
    "SelfCollision": "SelfCollisionConstraint",
    "TorqueLimits": "TorqueConstraint",
    "TorqueRateLimit": "TorqueRateConstraint",
}


def renamed(name: str, where: str) -> object:
    """The class an old constraint name stands for, with a DeprecationWarning; raises
    AttributeError (as a module attribute lookup must) for any other name."""
    if name not in RENAMED:
        raise AttributeError(f"module {where!r} has no attribute {name!r}")
    new = RENAMED[name]
    warnings.warn(
        f"{where}.{name} is renamed {where}.{new}; the old name goes in the next release",
        DeprecationWarning,
        stacklevel=3,
    )
    return globals()[new]


def __getattr__(name: str) -> object:
    return renamed(name, "invqp.constraints")
