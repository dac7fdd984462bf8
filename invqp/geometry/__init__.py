"""invqp/geometry."""
