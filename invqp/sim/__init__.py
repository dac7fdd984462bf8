"""Simulation of the supervised arm: the MuJoCo plant (the only place MuJoCo is imported)."""
