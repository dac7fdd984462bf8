"""invqp/sim/campaign."""
