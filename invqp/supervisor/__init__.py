"""invqp/supervisor: the `Supervisor` (plain and augmented invariance control) and its
parts: the integrator chain (`augmentation`), the safe start, the corrective QP rounds
(`correction`), the fail-safe stop, the state estimate, the rows and the report."""

from invqp.supervisor.fail_safe import DEFAULT_STOP_TORQUE_RATE, FailSafeStop
from invqp.supervisor.report import STATUSES, StepReport
from invqp.supervisor.supervisor import Supervisor
from invqp.supervisor.variants import AugmentedInvarianceControl, PlainInvarianceControl

__all__ = [
    "DEFAULT_STOP_TORQUE_RATE",
    "STATUSES",
    "AugmentedInvarianceControl",
    "FailSafeStop",
    "PlainInvarianceControl",
    "StepReport",
    "Supervisor",
]
