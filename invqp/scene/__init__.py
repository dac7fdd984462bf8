"""invqp/scene."""
