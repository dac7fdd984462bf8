"""Nominal controllers with analytic time derivatives."""

from invqp.controllers.cartesian_impedance import CartesianImpedance
from invqp.controllers.controller import NominalController
from invqp.controllers.joint_impedance import JointImpedance

__all__ = ["CartesianImpedance", "JointImpedance", "NominalController"]
