"""The simulated plant: a torque-controlled arm in MuJoCo, with moving obstacles.

The plant is the "real robot" the supervisor acts on. Its MJCF model is built by
`invqp.sim.plants.mjcf` (the URDF's arm with one unclamped torque motor per joint, no
contacts, no joint limits, obstacles as mocap bodies); this module compiles it, checks its
kinematics against the supervisor's `RobotModel`, and steps it. Link masses and inertias
are optionally scaled by ``mass_scale`` (a model mismatch). The timestep is
1 / (control_rate · physics_substeps).

Torque inside a control cycle: MuJoCo holds ``ctrl`` constant over each physics step. For
the augmented supervisor the commanded torque is a ramp τ(t) = τ_c + (t − t_k) τ̇_c; the
plant sets ``ctrl`` of each substep to the ramp's value at the substep *midpoint*, which is
the exact mean of the ramp over that substep (the impulse delivered is exact; the residual
error is second order in the substep). With τ̇_c = 0 (or None) the torque is held.

Headless rendering: if neither ``MUJOCO_GL`` nor ``DISPLAY`` is set when this module is
imported first (before anything else imports mujoco), ``MUJOCO_GL=egl`` is chosen
(`invqp.sim.plants.headless`), because MuJoCo reads that variable once, at import.
`MujocoPlant.render` returns None with a logged reason (never raises) when no GL context
can be made (`invqp.sim.plants.camera`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np
from numpy.typing import NDArray

from invqp.sim.plants import headless  # noqa: F401  (first: MUJOCO_GL before mujoco loads)

# isort: split
import mujoco

from invqp.estimation.sensing import _substep_weights as substep_weights
from invqp.estimation.sensing import substep_torques
from invqp.exceptions import InvalidInput, UnknownName
from invqp.geometry import Obstacle
from invqp.geometry.obstacle_table import ObstacleStates, ObstacleTable
from invqp.robot.model import RobotModel
from invqp.sim.plants.base import obstacle_table_for
from invqp.sim.plants.camera import OffscreenCamera, aim_camera
from invqp.sim.plants.mjcf import CAMERA, build_spec, resolve_mesh_file
from invqp.sim.plants.options import PlantOptions, check_options
from invqp.sim.plants.sensors import JointSensor

Array = NDArray[np.float64]

_KINEMATICS_TOL = 1e-8  # [m] plant vs model body positions at build time

__all__ = ["MujocoPlant", "PlantOptions", "resolve_mesh_file"]


class MujocoPlant:
    """The arm of `robot` simulated in MuJoCo, driven by joint torques each control cycle.

    Args:
        robot: the supervisor's model; its URDF, package dirs and joints define the plant.
        obstacles: obstacles shown as contact-free mocap bodies following their motion.
        control_rate: control (supervisor) rate [Hz].
        q0: initial joint positions (n,) [rad], in ``robot.joint_names`` order.
        options: physics and sensing options (default `PlantOptions()`).
        dq0: initial joint velocities (n,) [rad/s] (default zero).
        locked_joints: values [rad or m] of the URDF joints that are not in
            ``robot.joint_names``; default: ``robot.locked_joints`` if the model has that
            attribute, else 0. The plant's kinematics are checked against the model's at
            build time, so a wrong value is an error, not a silent mismatch.
        obstacle_table: the table that evaluates the obstacles' motions, over the same
            obstacles in the same order: e.g. the supervisor's
            (``Supervisor.table.obstacle_table``), which then finds the states of each
            cycle already evaluated (`invqp.sim.plants.base.obstacle_table_for`); default:
            a table of the plant's own.

    All arrays in and out are in ``robot.joint_names`` order.
    """

    def __init__(
        self,
        robot: RobotModel,
        obstacles: Sequence[Obstacle],
        control_rate: float,
        q0: NDArray,
        options: PlantOptions | None = None,
        dq0: NDArray | None = None,
        locked_joints: Mapping[str, float] | None = None,
        obstacle_table: ObstacleTable | None = None,
    ) -> None:
        self.robot = robot
        self.options = opts = options if options is not None else PlantOptions()
        check_options(opts)
        rate = float(control_rate)
        if not np.isfinite(rate) or rate <= 0:
            raise InvalidInput("control_rate", control_rate, "a finite rate > 0 [Hz]")
        self.control_rate = rate
        self.control_period = 1.0 / rate
        self.substeps = int(opts.physics_substeps)
        self.timestep = 1.0 / (rate * self.substeps)
        self.obstacles = list(obstacles)
        names = [o.name for o in self.obstacles]
        if len(set(names)) != len(names):
            raise InvalidInput("obstacles", names, "unique obstacle names")
        self._obstacle_table = obstacle_table_for(self.obstacles, obstacle_table)
        n = robot.n
        self.n = n
        locked = dict(getattr(robot, "locked_joints", None) or {})
        locked.update(locked_joints or {})

        spec = build_spec(robot, self.obstacles, opts, self.timestep, locked)
        self.spec = spec
        try:
            model = spec.compile()
        except Exception as exc:  # mujoco.FatalError / ValueError with MuJoCo's message
            raise InvalidInput(
                "urdf", str(robot.urdf_path), f"a model MuJoCo compiles ({exc})"
            ) from exc
        self._model = model
        self._data = mujoco.MjData(model)
        self._stale = False  # True: the data's derived quantities lag its state (`data`)
        self._scratch = mujoco.MjData(model)
        mobj = mujoco.mjtObj
        jids = [mujoco.mj_name2id(model, mobj.mjOBJ_JOINT, j) for j in robot.joint_names]
        self._qidx = np.array([model.jnt_qposadr[j] for j in jids], dtype=int)
        self._didx = np.array([model.jnt_dofadr[j] for j in jids], dtype=int)
        self._mocap = np.array(
            [
                model.body_mocapid[mujoco.mj_name2id(model, mobj.mjOBJ_BODY, f"obstacle:{nm}")]
                for nm in names
            ],
            dtype=int,
        )
        # views of the data's buffers (MuJoCo keeps them for the data's life) and the
        # mocap rows as a slice where they are contiguous: written every cycle
        self._ctrl, self._mocap_pos = self._data.ctrl, self._data.mocap_pos
        contiguous = len(self._mocap) and np.array_equal(
            self._mocap, np.arange(self._mocap[0], self._mocap[0] + len(self._mocap))
        )
        self._mocap_rows: slice | NDArray = (
            slice(int(self._mocap[0]), int(self._mocap[0]) + len(self._mocap))
            if contiguous
            else self._mocap
        )
        if opts.mass_scale != 1.0:
            model.body_mass[:] *= opts.mass_scale
            model.body_inertia[:] *= opts.mass_scale
            mujoco.mj_setConst(model, self._data)
        q_init = robot.check_configuration(q0, "q0")
        self._check_kinematics(q_init, locked)
        aim_camera(model, self._scratch, self._qidx, q_init)
        self._camera = OffscreenCamera(model)
        #: every obstacle's state at `time` (positions, velocities, ... from the motions)
        self.obstacle_states: ObstacleStates = self._obstacle_table.at(0.0)
        self.applied_ctrl = np.zeros((self.substeps, n))
        self._weights: dict[int, Array] = {}  # number of coefficients → substep weights
        self._ones = np.ones(self.substeps * n)
        self.reset(q_init, dq0)

    def _check_kinematics(self, q: Array, locked: Mapping[str, float]) -> None:
        """Every plant body that is a model frame sits where the model puts it, at q."""
        m, d = self._model, self._scratch
        d.qpos[self._qidx] = q
        mujoco.mj_kinematics(m, d)
        worst, where = 0.0, ""
        for b in range(1, m.nbody):
            name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b)
            if not name or m.body_mocapid[b] >= 0 or not self.robot.model.existFrame(name):
                continue
            pos, rot = self.robot.frame_placement(q, name)
            err = max(
                float(np.abs(pos - d.xpos[b]).max()),
                float(np.abs(rot - d.xmat[b].reshape(3, 3)).max()),
            )
            if err > worst:
                worst, where = err, name
        if worst > _KINEMATICS_TOL:
            raise InvalidInput(
                "locked_joints",
                dict(locked),
                f"the values the RobotModel was built with: plant and model disagree on the "
                f"pose of {where} by {worst:.3g} (pass MujocoPlant(locked_joints=...))",
            )

    # -- state -----------------------------------------------------------------------------
    @property
    def model(self) -> mujoco.MjModel:
        """The compiled MuJoCo model."""
        return self._model

    @property
    def data(self) -> mujoco.MjData:
        """The MuJoCo data of the simulation (consistent with the current state: made so by
        mj_forward on the first read after a cycle, as the runner itself reads only q, q̇)."""
        if self._stale:
            mujoco.mj_forward(self._model, self._data)
            self._stale = False
        return self._data

    @property
    def time(self) -> float:
        """Current simulated time [s] (a whole number of control cycles)."""
        return self._cycle * self.control_period

    def reset(self, q0: NDArray, dq0: NDArray | None = None) -> None:
        """Back to t = 0 at (q0, q̇0) [rad, rad/s]; measurement noise re-seeded."""
        q = self.robot.check_configuration(q0, "q0")
        dq = np.zeros(self.n) if dq0 is None else self.robot.check_configuration(dq0, "dq0")
        m, d = self._model, self._data
        mujoco.mj_resetData(m, d)
        d.qpos[self._qidx] = q
        d.qvel[self._didx] = dq
        self._cycle = 0
        d.time = 0.0
        self._move_obstacles()
        mujoco.mj_forward(m, d)
        self._stale = False  # the derived quantities (positions, ...) are the state's
        o = self.options
        self.sensor = JointSensor(
            self.n,
            self.control_period,
            o.position_noise,
            o.velocity_from_positions,
            o.velocity_filter,
            o.delay_cycles,
            o.seed,
        )
        self._sample()
        self.applied_ctrl[:] = 0.0

    def true_state(self) -> tuple[float, Array, Array]:
        """(t [s], q [rad], q̇ [rad/s]) of the plant, exact and current (copies)."""
        d = self._data
        return self.time, d.qpos[self._qidx].copy(), d.qvel[self._didx].copy()

    def measure(self) -> tuple[float, Array, Array]:
        """(t, q, q̇) as the controller sees them at the current time t [s].

        q carries Gaussian noise, q̇ is the true one or the finite difference of the measured
        q, optionally low-pass filtered, and both are those sampled ``delay_cycles`` cycles
        before t (t itself is the controller's clock, not delayed). Before ``delay_cycles``
        cycles have run, the first sample is repeated.
        """
        q, dq = self.sensor.read()
        return self.time, q, dq

    def _sample(self) -> None:
        d = self._data
        self.sensor.sample(d.qpos[self._qidx], d.qvel[self._didx])

    def _move_obstacles(self) -> None:
        """The obstacles at the current time: `obstacle_states` and the mocap bodies."""
        self.obstacle_states = self._obstacle_table.at(self.time)
        if len(self._mocap):
            self._mocap_pos[self._mocap_rows] = self.obstacle_states.jets[:, 0]

    # -- stepping --------------------------------------------------------------------------
    def apply(
        self,
        tau_c: NDArray,
        tau_rate: NDArray | None = None,
        coefficients: NDArray | None = None,
    ) -> None:
        """Run one control cycle from t_k to t_k + 1/control_rate under torque τ_c [Nm].

        With `tau_rate` τ̇_c [Nm/s] the torque is the ramp τ_c + (t − t_k) τ̇_c; with
        `coefficients` c (m, n) [Nm/sʲ] (`StepReport.torque_coefficients`, whose first row is
        τ_c) it is the polynomial Σ_j c_j (t − t_k)ʲ/j! and `tau_rate` is ignored. Each of the
        ``physics_substeps`` MuJoCo steps holds the torque's exact mean over the substep (for
        a ramp, its midpoint value; recorded in `applied_ctrl`). A held torque is one
        ``mj_step(nstep=physics_substeps)`` call, a varying one a ctrl write and an mj_step
        per substep from the precomputed (substeps, n) array (`mujoco.rollout` gives the
        same states bit for bit but costs more per cycle here: its state copies outweigh
        the three Python iterations it saves; MuJoCo's actuator history with a delay could
        feed the substeps to one mj_step(nstep) too, but the public `model` would then
        read ctrl late for anyone stepping it, for ~5 µs of a cycle's 25 µs of stepping).
        The obstacles move to motion.state(t) at the cycle's end (`obstacle_states`, the
        mocap bodies), not inside it: they touch nothing (no contacts), so where they are
        inside the cycle changes no state of the arm. A new measurement is then sampled;
        the data is made consistent (mj_forward) when it is next read (`data`,
        `frame_position`, `render`): it changes no state.
        """
        torques, held = self._substep_torques(tau_c, tau_rate, coefficients)
        m, d = self._model, self._data
        self.applied_ctrl[:] = torques
        ctrl = self._ctrl
        if held:  # held: MuJoCo's own loop
            ctrl[:] = torques[0]
            mujoco.mj_step(m, d, self.substeps)
        else:
            for row in torques:
                ctrl[:] = row
                mujoco.mj_step(m, d)
        self._cycle += 1
        d.time = self.time
        self._move_obstacles()
        self._stale = True
        self._sample()

    def _substep_torques(
        self, tau_c: NDArray, tau_rate: NDArray | None, coefficients: NDArray | None
    ) -> tuple[Array, bool]:
        """(substeps, n) torques of `apply` [Nm] and whether they are one torque held.

        `substep_torques` (the same weights, the same product) with its checks folded into
        one: float (m, n) coefficients whose torques and τ_c are finite are taken as they
        are; anything else goes through `substep_torques`, which refuses it. Held: no
        coefficient beyond the first (the rows are then τ_c itself, 1.0 · τ_c)."""
        c = coefficients
        if (
            tau_rate is None
            and isinstance(c, np.ndarray)
            and c.dtype == np.float64
            and c.ndim == 2
            and c.shape[1] == self.n
            and isinstance(tau_c, np.ndarray)
            and tau_c.shape == (self.n,)
        ):
            weights = self._weights.get(c.shape[0])
            if weights is None:
                weights = self._weights[c.shape[0]] = substep_weights(
                    c.shape[0], self.control_period, self.substeps
                )
            torques: Array = weights @ c
            # their sum is finite when every one is (a sum beyond 1e308: the full check)
            ones = self._ones
            if math.isfinite(
                torques.reshape(-1).dot(ones[: torques.size]) + tau_c.dot(ones[: self.n])
            ):
                return torques, not np.count_nonzero(c[1:])
        torques = substep_torques(
            tau_c, tau_rate, coefficients, self.n, self.control_period, self.substeps
        )
        return torques, bool((torques == torques[0]).all())

    # -- queries ---------------------------------------------------------------------------
    def _at(self, q: NDArray) -> mujoco.MjData:
        d = self._scratch
        d.qpos[self._qidx] = self.robot.check_configuration(q)
        d.qvel[:] = 0.0
        d.ctrl[:] = 0.0
        mujoco.mj_forward(self._model, d)
        return d

    def mass_matrix(self, q: NDArray) -> Array:
        """The plant's M(q) (n, n) [kg m²], armature included (does not touch the simulation)."""
        d = self._at(q)
        M = np.zeros((self._model.nv, self._model.nv))
        mujoco.mj_fullM(self._model, d, M)
        return M[np.ix_(self._didx, self._didx)]

    def gravity(self, q: NDArray) -> Array:
        """The plant's g(q) (n,) [Nm]: MuJoCo's qfrc_bias at zero velocity."""
        return self._at(q).qfrc_bias[self._didx].copy()

    def frame_position(self, body_name: str) -> Array:
        """World position (3,) [m] of a MuJoCo body (e.g. "lwr_link_7") at the current state."""
        bid = mujoco.mj_name2id(self._model, mujoco.mjtObj.mjOBJ_BODY, body_name)
        if bid < 0:
            names = [
                mujoco.mj_id2name(self._model, mujoco.mjtObj.mjOBJ_BODY, b) or ""
                for b in range(self._model.nbody)
            ]
            raise UnknownName("body", body_name, names)
        return self.data.xpos[bid].copy()

    def render(
        self, width: int = 640, height: int = 480, camera: str = CAMERA
    ) -> NDArray[np.uint8] | None:
        """An RGB image (height, width, 3) uint8 of the current state, or None.

        None (with the reason logged once and kept in `render_error`) when no OpenGL context
        can be created — run with MUJOCO_GL=egl or MUJOCO_GL=osmesa and the matching system
        library — or when the size [px] exceeds the reserved offscreen buffer. Never raises.
        """
        return self._camera.render(self.data, width, height, camera)

    @property
    def render_error(self) -> str:
        """Why the last `render` returned None ("" after a successful render)."""
        return self._camera.render_error

    def close(self) -> None:
        """Free the renderer's GL context (if any)."""
        self._camera.close()
