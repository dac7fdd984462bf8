"""Disturbance estimation: the joint torque the model lacks, fed into every q̈ prediction."""

from invqp.estimation.observers.estimator import DisturbanceEstimate, DisturbanceEstimator
from invqp.estimation.observers.extended_state import ExtendedStateObserver
from invqp.estimation.observers.external import ExternalEstimate
from invqp.estimation.observers.momentum import MomentumObserver

__all__ = [
    "DisturbanceEstimate",
    "DisturbanceEstimator",
    "ExtendedStateObserver",
    "ExternalEstimate",
    "MomentumObserver",
]
