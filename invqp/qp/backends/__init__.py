"""QP backends: one module per solver family (see invqp.qp.registry for the names)."""
