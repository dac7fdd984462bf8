"""Constraint kinds, one per module, behind the `Constraint` interface."""

from invqp.constraints.approach_speed import ApproachSpeedConstraint
from invqp.constraints.cartesian_speed import CartesianSpeedLimit
from invqp.constraints.constraint import Constraint, ConstraintTerms, CycleContext
from invqp.constraints.distance import DistanceConstraint
from invqp.constraints.joint_position import JointPositionLimits
from invqp.constraints.joint_velocity import JointVelocityLimits
from invqp.constraints.self_collision import SelfCollision
from invqp.constraints.torque import TorqueLimits
from invqp.constraints.torque_rate import TorqueRateLimit

__all__ = [
    "ApproachSpeedConstraint",
    "CartesianSpeedLimit",
    "Constraint",
    "ConstraintTerms",
    "CycleContext",
    "DistanceConstraint",
    "JointPositionLimits",
    "JointVelocityLimits",
    "SelfCollision",
    "TorqueLimits",
    "TorqueRateLimit",
]
