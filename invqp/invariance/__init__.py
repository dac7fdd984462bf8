"""invqp/invariance: the invariance functions Φ (23)-(25, `functions`) and the switching
policy (26) with lookahead (`policy`), with margin and recovery over all rows
(`cycle_policy`)."""

from invqp.invariance.cycle_policy import InvariancePolicy, PolicyRows, RowBlock
from invqp.invariance.functions import (
    invariance_function,
    invariance_functions,
    invariance_functions_general,
    phi_rows,
    validate_gamma,
)
from invqp.invariance.policy import (
    PolicyResult,
    invariance_rows_reference,
    lookahead_policy,
    policy,
    policy_rows,
    shift_rows,
)

__all__ = [
    "InvariancePolicy",
    "PolicyResult",
    "PolicyRows",
    "RowBlock",
    "invariance_function",
    "invariance_functions",
    "invariance_functions_general",
    "invariance_rows_reference",
    "lookahead_policy",
    "phi_rows",
    "policy",
    "policy_rows",
    "shift_rows",
    "validate_gamma",
]
