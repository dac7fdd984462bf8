"""The plant `invqp.simulate` runs: the scene's MuJoCo plant, the Pinocchio plant with the
same masses and sensing, or a `Plant` given as it is (reset to the scene's q0).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from invqp.exceptions import InvalidInput
from invqp.robot.model import RobotModel
from invqp.sim.plants.base import Plant
from invqp.sim.plants.mujoco import MujocoPlant, PlantOptions
from invqp.sim.plants.pinocchio import PinocchioPlant, scaled_masses

if TYPE_CHECKING:
    from invqp.scene.build import Scene
    from invqp.supervisor.supervisor import Supervisor

#: the plants `simulate(plant=...)` builds from the scene by name
PLANTS = ("mujoco", "pinocchio")

__all__ = ["PLANTS", "build_plant"]


def build_plant(
    plant: str | Plant | None,
    scene: Scene,
    robot: RobotModel,
    monitor: Supervisor,
    options: PlantOptions,
) -> Plant:
    """The plant `simulate` runs: built from the scene by name, or the one given, reset."""
    obstacles = list(monitor.obstacles.values())
    # the supervisor's table: its evaluation of each cycle serves the plant (and the log)
    table = monitor.table.obstacle_table
    if plant is None or plant == "mujoco":
        return MujocoPlant(
            robot, obstacles, scene.control_rate, scene.q0, options, obstacle_table=table
        )
    if plant == "pinocchio":
        if np.any(np.asarray(options.armature, dtype=float) != 0.0):
            raise InvalidInput("plant.armature", options.armature, "0 for the Pinocchio plant")
        gravity = np.asarray(options.gravity, dtype=float)
        if not np.array_equal(gravity, np.asarray(robot.model.gravity.linear)):
            raise InvalidInput(
                "plant.gravity", options.gravity, "the model's gravity for the Pinocchio plant"
            )
        truth = scaled_masses(robot, options.mass_scale, options.joint_damping)
        return PinocchioPlant(
            truth,
            scene.q0,
            scene.control_rate,
            substeps=options.physics_substeps,
            friction=options.joint_friction,
            position_noise=options.position_noise,
            velocity_from_positions=options.velocity_from_positions,
            velocity_filter=options.velocity_filter,
            delay_cycles=options.delay_cycles,
            seed=options.seed,
            obstacles=obstacles,
            obstacle_table=table,
        )
    if isinstance(plant, str) or not isinstance(plant, Plant):
        raise InvalidInput("plant", plant, f"one of {', '.join(PLANTS)} or a Plant instance")
    plant.reset(scene.q0)
    return plant
