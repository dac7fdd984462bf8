"""Disturbance estimation: the joint torque the model lacks, fed into every q̈ prediction."""

from invqp.observers.estimator import DisturbanceEstimate, DisturbanceEstimator
from invqp.observers.extended_state import ExtendedStateObserver
from invqp.observers.external import ExternalEstimate
from invqp.observers.momentum import MomentumObserver

__all__ = [
    "DisturbanceEstimate",
    "DisturbanceEstimator",
    "ExtendedStateObserver",
    "ExternalEstimate",
    "MomentumObserver",
]
