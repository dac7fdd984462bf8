"""invqp/estimation."""
