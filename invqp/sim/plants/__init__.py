"""invqp/sim/plants."""
