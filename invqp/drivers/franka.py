"""Drive a Franka (FR3, Panda) through franky/libfranka at 1 kHz with a scene's supervisor.

Every robot cycle (1 ms of the robot's own clock) the driver reads q and q̇ from the robot
state, steps the supervisor, removes gravity from the torque (the robot compensates it
itself: τ_J_d excludes g) and hands it to franky's `SimpleTorqueMotion`, whose control loop
sends it in its next cycle. The supervisor is told the pipeline it really has
(`FrankaPipeline`, measured on franky-sim, docs/franka.md):

* the delay: the torque computed from the state of robot time k acts over [k + 1, k + 2] ms,
  so the state is `delay_cycles` = 1 cycle old when its torque starts (`invqp.Sensing`);
* franky's torque shaping: each cycle the robot applies y ← y + a·clip(x − y, ±Δ) to the
  command x, with y the torque applied last cycle, Δ = `max_delta_tau` (franky's rate limit)
  and a the gain of libfranka's first-order low-pass at `cutoff_frequency`. The driver
  inverts the low-pass (`compensate_lowpass`), so that the applied torque is the desired
  one whenever it changes by at most a·Δ per cycle, and adds that bound as a
  `TorqueRateConstraint` row (with a margin): the augmented supervisor's torque is then never
  clipped, the plain one's jumps are (`rate_row=False` leaves the row out, the paper's plain
  supervisor);
* the torque held over each cycle: `record_applied` with the torque the shaping gives
  (gravity added back), for the observer and the delay prediction.

The arm is stopped safely when the loop cannot keep up (more than `max_missed_cycles`
robot cycles without a new command, or the watchdog `signal_timeout` half gone), when the
robot reports an error, or when the supervisor's fail-safe stop starts
(`StepReport.status` "failed"/"stopping"): the driver then keeps sending the supervisor's
braking torque until the arm holds still, and ends the motion with franky's
`TorqueStopMotion`. A stop the driver's own loop causes is handed straight to
`TorqueStopMotion`, which runs in the robot's real-time loop. Every stop says why
(`DriveResult.stop_reason`).

franky is imported when a driver runs, not when invqp is imported; without it the error
names the extra that installs it.
"""

from __future__ import annotations

import contextlib
import gc
import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from types import ModuleType
from typing import Any

import numpy as np
from numpy.typing import NDArray

from invqp.drivers.franka_pipeline import DT, FrankaPipeline
from invqp.estimation.sensing import ramp_mean
from invqp.exceptions import InvalidInput
from invqp.geometry import ObstacleState
from invqp.scene.build import Scene
from invqp.supervisor.supervisor import Supervisor

Array = NDArray[np.float64]
__all__ = ["DT", "DriveLog", "FrankaDriver", "FrankaPipeline", "FrankyMissing", "RobotUnavailable"]

EXTRA = "franka"  # the optional dependency group holding franky-control and franky-sim
SUPERVISORS = ("augmented", "plain", "none")
STOP_STATUSES = ("failed", "stopping")
#: (robot time t [s]) → {obstacle name: ObstacleState} or None (the scene's motion models)
Tracker = Callable[[float], Mapping[str, ObstacleState] | None]


class FrankyMissing(ImportError):
    """franky (franky-control) is not installed."""


class RobotUnavailable(ConnectionError):
    """No Franka (or franky-sim) answers at the address."""


def import_franky() -> ModuleType:
    """The franky module, or FrankyMissing naming the extra that installs it."""
    try:
        import franky
    except ImportError as exc:
        raise FrankyMissing(
            f"the Franka driver needs franky (PyPI franky-control): pip install "
            f"'invqp[{EXTRA}]' (also installs franky-sim, the simulator the tests use) ({exc})"
        ) from exc
    return franky


@dataclass
class DriveLog:
    """The per-cycle record the driver keeps in its loop (lists, turned into arrays by
    `invqp.drivers.franka_record`)."""

    k: list[int]
    q: list[Array]
    dq: list[Array]
    echo: list[Array]  # τ_J_d of the state: the torque without g applied last cycle
    reports: list[Any]
    desired: list[Array]  # without gravity [Nm]
    command: list[Array]
    applied: list[Array]  # predicted, without gravity
    gravity: list[Array]
    overhead_s: list[float]
    obstacles: list[Mapping[str, ObstacleState] | None]


class FrankaDriver:
    """A scene's controller and supervisor on a Franka, through franky.

    Args:
        scene: a loaded scene (`invqp.load_scene`) for this arm (scenes/franka_ball.toml).
        host: the robot's FCI address (franky-sim: the loopback address it serves).
        supervisor: "augmented", "plain" or "none" (default: the scene's).
        duration: robot time to run [s] (default: the scene's).
        tracker: obstacle states from a tracker, called with the robot time [s] every
            cycle (`Tracker`); None: the scene's motion models.
        pipeline: the torque pipeline (`FrankaPipeline`).
        backend: QP backend overriding the scene's.
        rate_row: give the supervisor franky's torque-rate limit as a row (default True).
        max_missed_cycles: more robot cycles than this without a new command stop the arm
            (100: 0.1 s of one held torque; stalls of the loaded test machine reach 25).
        start_tolerance: the robot must start within this of the scene's q0 [rad].
        hold_speed, hold_time: after a supervisor stop the arm holds once every joint is
            slower than hold_speed [rad/s] for hold_time [s] (then the motion ends).
        max_stop_time: a supervisor stop that has not held after this [s] is ended anyway.
    """

    def __init__(
        self,
        scene: Scene,
        host: str,
        supervisor: str | None = None,
        duration: float | None = None,
        tracker: Tracker | None = None,
        pipeline: FrankaPipeline | None = None,
        backend: str | None = None,
        rate_row: bool = True,
        max_missed_cycles: int = 100,
        start_tolerance: float = 0.05,
        hold_speed: float = 0.02,
        hold_time: float = 0.1,
        max_stop_time: float = 3.0,
    ) -> None:
        kind = supervisor or scene.supervisor.type
        if kind not in SUPERVISORS:
            raise InvalidInput("supervisor", kind, f"one of {', '.join(SUPERVISORS)}")
        if abs(scene.control_rate - 1.0 / DT) > 1e-9:
            raise InvalidInput(
                "control_rate", scene.control_rate, "1000 Hz (the Franka's control rate)"
            )
        run_time = scene.duration if duration is None else duration
        if not (isinstance(run_time, int | float) and math.isfinite(run_time) and run_time > 0):
            raise InvalidInput("duration", run_time, "a robot time > 0 [s]")
        if tracker is not None and not callable(tracker):
            raise InvalidInput("tracker", type(tracker).__name__, "None or a callable of t [s]")
        if not (isinstance(max_missed_cycles, int) and max_missed_cycles >= 1):
            raise InvalidInput("max_missed_cycles", max_missed_cycles, "an integer >= 1")
        for name, value in (
            ("start_tolerance", start_tolerance),
            ("hold_speed", hold_speed),
            ("hold_time", hold_time),
            ("max_stop_time", max_stop_time),
        ):
            if not (math.isfinite(value) and value > 0):
                raise InvalidInput(name, value, "a value > 0")
        self.scene = scene
        self.host = str(host)
        self.kind = kind
        self.duration = float(run_time)
        self.tracker = tracker
        self.pipeline = FrankaPipeline() if pipeline is None else pipeline
        self.rate_row = bool(rate_row)
        self.max_missed_cycles = max_missed_cycles
        self.start_tolerance = float(start_tolerance)
        self.hold_speed = float(hold_speed)
        self.hold_time = float(hold_time)
        self.max_stop_time = float(max_stop_time)
        self.robot_model = scene.build_robot()
        if self.robot_model.n != 7:
            raise InvalidInput("robot", self.robot_model.n, "a 7-joint Franka model")
        # the sensing the supervisor is told: franky's measured q̇, `delay_cycles` old
        sensing = {
            "delay_cycles": self.pipeline.delay_cycles,
            "velocity_filter": 0.0,
            "velocity_from_positions": False,
        }
        extra = [self.pipeline.rate_limit()] if self.rate_row else []
        sup = scene.build_supervisor(kind, backend, sensing, extra)
        # an unsupervised drive is still monitored (plain, its torque not applied)
        self.supervised = sup is not None
        monitor = sup or scene.build_supervisor("plain", backend, sensing, extra)
        assert monitor is not None
        self.supervisor: Supervisor = monitor
        effort = self.robot_model.effort_limit
        self._effort = np.where(np.isfinite(effort) & (effort > 0), effort, np.inf)

    # ------------------------------------------------------------------------------------
    def _connect(self, franky: ModuleType) -> Any:
        """franky.Robot at self.host, or RobotUnavailable saying nothing answers."""
        config = franky.RealtimeConfig.Enforce if self.pipeline.realtime else None
        config = config or franky.RealtimeConfig.Ignore
        try:
            return franky.Robot(self.host, realtime_config=config)
        except Exception as exc:  # franky.NetworkException, RealtimeException, ...
            raise RobotUnavailable(
                f"no Franka answers at {self.host} ({type(exc).__name__}: {exc}); start "
                f"franky-sim there (franky-sim -s mujoco --hostname {self.host}) or check "
                f"the robot's network and FCI mode (docs/franka.md)"
            ) from exc

    def _check_start(self, q: Array) -> None:
        q0 = self.scene.q0
        off = float(np.abs(q - q0).max())
        if off > self.start_tolerance:
            raise InvalidInput(
                "robot start",
                np.round(q, 3).tolist(),
                f"the scene's q0 {np.round(q0, 3).tolist()} within {self.start_tolerance} rad "
                f"(it is {off:.3f} rad off): move the arm there first",
            )

    def run(self) -> Any:
        """Drive the robot for `duration` of its time; the run as a `DriveResult`
        (`invqp.drivers.franka_record`).

        Raises:
            FrankyMissing: franky is not installed. RobotUnavailable: no robot answers.
            InvalidInput: the robot is not at the scene's q0.
        """
        from invqp.drivers.franka_record import DriveResult

        franky = import_franky()
        robot = self._connect(franky)
        if robot.has_errors:
            robot.recover_from_errors()
        state = robot.state
        self._check_start(np.asarray(state.q, dtype=float))
        sup = self.supervisor
        sup.reset()
        pipe = self.pipeline
        motion = franky.SimpleTorqueMotion(
            signal_timeout=pipe.signal_timeout, max_delta_tau=pipe.max_delta_tau
        )
        robot.move(motion, asynchronous=True, cutoff_frequency=pipe.cutoff_frequency)
        log = DriveLog([], [], [], [], [], [], [], [], [], [], [])
        wall_start = time.perf_counter()
        gc_was_on = gc.isenabled()
        gc.disable()  # a collection of the growing log can stall the loop for milliseconds
        try:
            reason = self._loop(robot, motion, log)
        except BaseException:
            self._end(franky, robot)
            raise
        finally:
            if gc_was_on:
                gc.enable()
        finished_error = self._end(franky, robot)
        if finished_error and reason is None:
            reason = f"robot: {finished_error}"
        return DriveResult.build(self, log, reason, time.perf_counter() - wall_start)

    def _loop(self, robot: Any, motion: Any, log: DriveLog) -> str | None:
        """The 1 kHz loop; why it stopped early ("driver: …", "robot: …", "supervisor: …"),
        None when it ran its duration."""
        sup, pipe, model = self.supervisor, self.pipeline, self.robot_model
        delay = pipe.delay_cycles * DT
        k0: int | None = None
        last_k = -1
        command = np.zeros(7)  # the last command set (what franky holds)
        wall_last = time.perf_counter()
        stop_since: float | None = None
        still_since: float | None = None
        watchdog = math.inf if pipe.signal_timeout is None else 0.5 * pipe.signal_timeout
        polls = 0
        half_dt = 0.5 * DT
        low, high = -self._effort, self._effort
        while True:
            start = time.perf_counter()  # the driver's time of a cycle starts at its read
            state = robot.state
            k = int(state.time.to_msec())
            if k == last_k:
                if start - wall_last > 2.0:  # no new robot state for 2 s of wall time
                    return "robot: no new robot state for 2 s"
                polls += 1
                if polls % 200 == 0 and not robot.is_in_control:
                    return self._motion_error(robot) or "robot: the motion ended"
                time.sleep(5e-5)
                continue
            if k0 is None:
                k0 = k
            elif k - last_k - 1 > self.max_missed_cycles:
                return (
                    f"driver: overrun, {k - last_k - 1} robot cycles without a new command "
                    f"(at most {self.max_missed_cycles})"
                )
            elif (k - last_k) * DT >= watchdog:
                return f"driver: watchdog near ({(k - last_k) * DT:.3f} s without a command)"
            last_k, wall_last = k, start
            t_meas = (k - k0) * DT
            q, dq, echo = state.q, state.dq, state.tau_J_d  # fresh float64 arrays
            states = self.tracker(t_meas + delay) if self.tracker is not None else None
            before_step = time.perf_counter()
            _, rep = sup.step(t_meas + delay, q, dq, states)
            step_s = time.perf_counter() - before_step
            c = rep.torque_coefficients
            if not self.supervised:
                want = rep.tau_no
            elif len(c) == 1:
                want = c[0]
            elif len(c) == 2:
                want = c[0] + half_dt * c[1]  # the mean of the ramp over the cycle
            else:
                want = ramp_mean(c, DT)
            g = model.gravity(rep.q)  # at the predicted state, when the torque acts
            _, command, applied = pipe.step(command, echo, want - g)
            np.minimum(np.maximum(command, low, out=command), high, out=command)
            motion.set_torque(command)
            sup.record_applied((applied + g)[None])
            log.k.append(k)
            log.q.append(q)
            log.dq.append(dq)
            log.echo.append(echo)
            log.reports.append(rep)
            log.desired.append(want - g)
            log.command.append(command)
            log.applied.append(applied)
            log.gravity.append(g)
            log.obstacles.append(states)
            log.overhead_s.append(time.perf_counter() - start - step_s)
            status = getattr(rep, "status", "ok")
            if status in STOP_STATUSES and self.supervised:
                stop_since = t_meas if stop_since is None else stop_since
                slow = float(np.abs(dq).max()) < self.hold_speed
                still_since = (t_meas if still_since is None else still_since) if slow else None
                if still_since is not None and t_meas - still_since >= self.hold_time:
                    reason = getattr(sup, "stop_reason", None) or "fail-safe stop"
                    return f"supervisor: {reason} (the arm holds)"
                if t_meas - stop_since >= self.max_stop_time:
                    reason = getattr(sup, "stop_reason", None) or "fail-safe stop"
                    return f"supervisor: {reason} (not held after {self.max_stop_time} s)"
            elif t_meas >= self.duration:
                return None

    @staticmethod
    def _motion_error(robot: Any) -> str | None:
        """The exception the robot's control loop ended with, as 'robot: ...' (None: none)."""
        try:
            robot.join_motion(0.0)
        except Exception as exc:
            return f"robot: {type(exc).__name__}: {exc}"
        return None

    def _end(self, franky: ModuleType, robot: Any) -> str | None:
        """End the torque motion with franky's TorqueStopMotion (queued: it takes over in
        the robot's loop, ramps into joint damping and finishes at rest); the robot's error
        if the motion had already failed, after which the robot is stopped outright (None:
        ended cleanly)."""
        error = None
        try:
            if robot.is_in_control:
                robot.move(franky.TorqueStopMotion(), asynchronous=True)
            if not robot.join_motion(5.0):
                raise TimeoutError("TorqueStopMotion did not end the motion within 5 s")
        except Exception as exc:
            error = f"{type(exc).__name__}: {exc}"
            with contextlib.suppress(Exception):  # the connection itself may be gone
                robot.stop()
        return error
