"""Simulation of the supervised arm: the MuJoCo plant (the only place MuJoCo is imported),
the Pinocchio plant, and the record of a run (`Result`; importing this package imports
neither MuJoCo nor the plots)."""

from invqp.sim.result import Result

__all__ = ["Result"]
