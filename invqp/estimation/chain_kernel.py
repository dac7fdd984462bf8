"""The model as the estimation's compiled kernels read it (`ChainKernel`): the chain and
inertia tables of the robot, its gravity, the entry point asked once per kernel selection
and the joint damping converted once per value."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from invqp import kernels
from invqp.robot.frames import chain_table, inertia_table, kernel_damping
from invqp.robot.model import RobotModel

Array = NDArray[np.float64]


class ChainKernel:
    """One compiled estimation step (`extended_state_step`, `momentum_step`,
    `sensing_predict`) of a robot, built at bind time as the frame tables.

    Args:
        robot: the model the step integrates.
        name: the entry point in `invqp.kernels.KERNELS` (it applies when the robot has a
            chain table).
    """

    def __init__(self, robot: RobotModel, name: str) -> None:
        self.robot, self.name = robot, name
        self.chain = chain_table(robot.model)
        self.bodies = inertia_table(robot.model)
        self.gravity = np.array(robot.model.gravity.linear, dtype=float)  # [m/s²]
        self._entry: tuple[str, kernels.EntryPoint | None] = ("", None)
        # RobotModel.joint_damping and its float64 (n,) form for the kernel [Nms/rad]
        self._damping: tuple[Array | None, Array] = (None, np.zeros(robot.n))

    def entry(self) -> kernels.EntryPoint | None:
        """The compiled entry point under the current selection, or None (then the caller
        runs its reference): asked once per selection, not every cycle."""
        selection = kernels.current()
        if self._entry[0] != selection:
            self._entry = (selection, kernels.compiled_for(self.name, chain=self.chain))
        return self._entry[1] if self.chain is not None else None

    def model_arguments(self) -> tuple[object, ...]:
        """The chain table, the inertia table, gravity and the joint damping, as the
        kernels take them after n (a new damping given to the robot is converted once)."""
        assert self.chain is not None
        damping = self.robot.joint_damping
        if damping is not self._damping[0]:
            self._damping = (damping, kernel_damping(damping, self.robot.n))
        return (*self.chain, self.bodies, self.gravity, self._damping[1])
