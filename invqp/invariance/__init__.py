"""invqp/invariance."""
