"""invqp/supervisor."""
