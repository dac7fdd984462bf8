"""Simulated plants: the `Plant` Protocol the runner drives, and its two implementations.

* `invqp.sim.plants.mujoco.MujocoPlant`: MuJoCo (its MJCF built by `invqp.sim.plants.mjcf`,
  its options `invqp.sim.plants.options.PlantOptions`, its image by
  `invqp.sim.plants.camera`);
* `invqp.sim.plants.pinocchio.PinocchioPlant`: Pinocchio alone (no MuJoCo needed);
* `invqp.sim.plants.sensors.JointSensor`: the measurement pipeline both share;
* `invqp.sim.plants.choice.build_plant`: the plant `invqp.simulate` runs, by name or given.

Importing this package imports neither MuJoCo nor Pinocchio's plant.
"""

from invqp.sim.plants.base import Plant

__all__ = ["Plant"]
