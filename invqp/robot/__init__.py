"""invqp/robot."""
