"""Simulate a scene: the supervisor in closed loop with a plant, logged.

The plant is the scene's MuJoCo plant by default, or the Pinocchio plant, or any `Plant`
(`invqp.sim.plants.base`). The run's violations and warnings are `invqp.sim.findings`
(re-exported here), its figures `invqp.sim.metrics`. Its `Result` (`invqp.sim.result`) is
plotted by `invqp.sim.plots`, which the runner never imports.
"""

from __future__ import annotations

import math
import sys
import warnings
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from invqp.constraints import Constraint
from invqp.controllers import CartesianImpedance
from invqp.exceptions import InvalidInput, InvqpError
from invqp.robot.checks import SampledDataWarning, sampled_data_warnings
from invqp.robot.model import RobotModel
from invqp.scene.build import Scene
from invqp.sim.findings import (
    DIVERGED_SPEED,
    WARN_TOLERANCE,
    constraint_rows,
    constraint_violations,
    distance_columns,
    final_state,
    final_warnings,
    on_boundary,
    run_warnings,
)
from invqp.sim.metrics import STATUSES, STOP_STATUSES, compute_metrics, end_effector_forces
from invqp.sim.plants.base import Plant
from invqp.sim.plants.choice import PLANTS, build_plant
from invqp.sim.plants.mujoco import MujocoPlant, PlantOptions
from invqp.sim.plants.pinocchio import PinocchioPlant
from invqp.sim.result import LogDeflater, Result
from invqp.supervisor.supervisor import StepReport, Supervisor

SUPERVISORS = ("augmented", "plain", "none")

#: called once per control cycle k at time t [s], before the torque is applied: the plant
#: (a `MujocoPlant` unless `simulate` was given another) holds the state at t and `report`
#: is that cycle's supervisor report (for an unsupervised run, the report of the plain
#: monitor, whose correction is not applied)
OnCycle = Callable[[int, float, Any, StepReport], None]

_distance_columns = distance_columns  # the name invqp.drivers.franka_record imports
__all__ = [
    "DIVERGED_SPEED",
    "PLANTS",
    "SUPERVISORS",
    "WARN_TOLERANCE",
    "OnCycle",
    "constraint_violations",
    "final_state",
    "final_warnings",
    "on_boundary",
    "run_warnings",
    "simulate",
]


def _progress(total: int, label: str) -> Any:
    """A tqdm bar on a terminal, else a silent stand-in."""
    if sys.stderr.isatty():
        try:
            from tqdm import tqdm

            return tqdm(total=total, desc=label, unit="cycle", leave=False, mininterval=0.25)
        except ImportError:  # pragma: no cover - tqdm is a dependency of the sim extra
            pass

    class _Silent:
        def update(self, n: int) -> None:
            pass

        def close(self) -> None:
            pass

    return _Silent()


def simulate(
    scene: Scene,
    supervisor: str | None = None,
    backend: str | None = None,
    progress: bool = True,
    plant_overrides: dict[str, Any] | None = None,
    duration: float | None = None,
    on_cycle: OnCycle | None = None,
    constraints: Sequence[Constraint] = (),
    plant: str | Plant | None = None,
    deflate_log: bool = False,
) -> Result:
    """Run `scene` with the chosen supervisor ("augmented", "plain", "none").

    Args:
        scene: a loaded scene (`invqp.load_scene`).
        supervisor: overrides the scene's [supervisor].type.
        backend: overrides the scene's QP backend.
        progress: show a progress bar when stderr is a terminal.
        plant_overrides: plant switches replacing the scene's [plant] values.
        duration: simulated time [s] (> 0) replacing the scene's `duration`.
        on_cycle: called as on_cycle(k, t, plant, report) every control cycle, before the
            torque is applied (see `OnCycle`); e.g. `invqp.sim.render.VideoRecorder`.
        constraints: constraint objects (invqp.Constraint) enforced besides the scene's.
        plant: the simulated arm: None or "mujoco" (the scene's MuJoCo plant with its
            [plant] options), "pinocchio" (`PinocchioPlant` with the same masses, damping,
            friction and sensing; no armature), or a `Plant` instance, reset to the
            scene's q0 and used as it is.
        deflate_log: deflate the log's large columns for `Result.save` in a thread while
            the run goes on (`invqp.sim.result.LogDeflater`: the save then writes them
            without deflating them; the same files); for a run that will be saved.
    """
    kind = supervisor or scene.supervisor.type
    if kind not in SUPERVISORS:
        raise InvalidInput("supervisor", kind, f"one of {', '.join(SUPERVISORS)}")
    if duration is not None and not (math.isfinite(duration) and duration > 0):
        raise InvalidInput("duration", duration, "a simulated time > 0 [s]")
    run_time = scene.duration if duration is None else float(duration)
    robot = scene.build_robot()
    plant_opts = {**scene.plant, **(plant_overrides or {})}
    sup: Supervisor | None = scene.build_supervisor(kind, backend, plant_opts, constraints)
    # the unsupervised run is still monitored: same constraints, plain, torque discarded
    # (its state estimate, observer and prediction, is what the nominal controller runs on)
    monitor = (
        sup
        if sup is not None
        else scene.build_supervisor("plain", backend, plant_opts, constraints)
    )
    assert monitor is not None
    controller = monitor.controller
    options = PlantOptions(physics_substeps=scene.physics_substeps, **plant_opts)
    plant = build_plant(plant, scene, robot, monitor, options)
    dt = 1.0 / scene.control_rate
    # gains the cycle cannot hold, at q0 with the plant's inertia (armature included)
    gain_warnings = sampled_data_warnings(
        controller, scene.q0, dt, inertia=plant.mass_matrix(scene.q0)
    )
    for line in gain_warnings:
        warnings.warn(f"{scene.name}: {line}", SampledDataWarning, stacklevel=2)
    N = max(1, int(round(run_time * scene.control_rate)))
    n, K = robot.n, monitor.rows
    frame = controller.frame if isinstance(controller, CartesianImpedance) else None
    frame = frame or robot.frame_names[-1]
    fid = robot.frame_id(frame)
    log: dict[str, NDArray[Any]] = {
        "t": np.empty(N),
        "q": np.empty((N, n)),
        "dq": np.empty((N, n)),
        "tau_c": np.empty((N, n)),
        "tau_no": np.empty((N, n)),
        "h": np.empty((N, K)),
        "h_true": np.empty((N, K)),
        "phi": np.empty((N, K)),
        "active": np.zeros((N, K), bool),
        "F": np.empty((N, 3)),
        "p": np.empty((N, 3)),
        "target": np.empty((N, 3)),
        "cycle_time_s": np.empty(N),
        "fallback": np.zeros(N, bool),
        "relaxed": np.zeros(N, bool),
        "disturbance": np.empty((N, n)),
        "disturbance_rate": np.empty((N, n)),
        "slack": np.zeros((N, K)),
        "recovering": np.zeros((N, K), bool),
        "status": np.zeros(N, np.int8),  # codes of invqp.sim.metrics.STATUSES
    }
    obstacle_names = list(monitor.obstacles)
    plants_obstacles = list(plant.obstacle_states) == obstacle_names  # else a plant's own
    log["obstacles"] = np.empty((N, len(obstacle_names), 3))
    # the supervisor sees measurements; the metrics judge the true state
    noisy = bool(options.position_noise or options.velocity_from_positions or options.delay_cycles)
    if not isinstance(plant, MujocoPlant | PinocchioPlant):  # its sensing is its own
        noisy = noisy or not getattr(getattr(plant, "sensor", None), "exact", False)
    # rows on the torque itself (plain: r = 0) are judged at the torque applied
    true_values = noisy or (monitor.degree == 0 and monitor.has_input_rows)
    start_phi: NDArray[np.float64] | None = None
    # a plant of its own may have another gravity than the model's
    mismatched_gravity = options.mass_scale != 1.0 or not isinstance(plant, MujocoPlant)
    bar = _progress(N, f"{scene.name} [{kind}]")
    jac, effort = np.empty((N, 3, n)), np.empty((N, n))  # F from J and τ − g, at the end
    diverged_at: float | None = None
    stopped_at: float | None = None  # the first cycle of a fail-safe stop
    stop_reason: str | None = None
    # the log's columns as locals (one row of each written per cycle, no dict look-up)
    log_t, log_q, log_dq, log_p = log["t"], log["q"], log["dq"], log["p"]
    log_tau_c, log_tau_no, log_h, log_phi = log["tau_c"], log["tau_no"], log["h"], log["phi"]
    log_h_true, log_active, log_status = log["h_true"], log["active"], log["status"]
    log_slack, log_recovering, log_target = log["slack"], log["recovering"], log["target"]
    log_cycle, log_fallback, log_relaxed = log["cycle_time_s"], log["fallback"], log["relaxed"]
    log_dist, log_dist_rate, log_obstacles = (
        log["disturbance"],
        log["disturbance_rate"],
        log["obstacles"],
    )
    # the end effector's Jacobian and position, and g(q) when the plant's is the model's
    kinematics = _EndEffector(robot, fid, model_gravity=not mismatched_gravity)
    # the obstacles of the next PLAN_CYCLES cycles (and the end of the last) in one batch,
    # for the plant and the supervisor, which share the table (the same bits as one by one)
    table = monitor.table.obstacle_table
    # the large columns deflated for log.npz by a thread while the run fills them
    # (not F: its rows are computed after the loop)
    deflater = LogDeflater({c: a for c, a in log.items() if c != "F"}) if deflate_log else None
    try:
        for k in range(N):
            t = k * dt
            if k % PLAN_CYCLES == 0 and table.obstacles:
                table.plan(np.arange(k, min(k + PLAN_CYCLES, N) + 1) * dt)
            if deflater is not None and k % DEFLATE_CYCLES == 0:
                deflater.rows(k)  # the rows of the cycles before k are final
            _, q_meas, dq_meas = plant.measure()
            _, q, dq = plant.true_state()
            if not _sane(q, dq):
                diverged_at = t
                break
            tau, rep = monitor.step(t, q_meas, dq_meas)
            if sup is None:
                tau = rep.tau_no
                coefficients = tau[None]
                monitor.record_applied(coefficients)
                log_active[k] = False
            else:
                coefficients = rep.torque_coefficients
                log_active[k] = rep.active
            # the plain monitor of an unsupervised run applies nothing: its status is no stop
            status = "ok" if sup is None else getattr(rep, "status", "ok")
            code = _STATUS_CODES.get(status)
            if code is None:
                raise InvqpError(f"StepReport.status {status!r} is none of {', '.join(STATUSES)}")
            log_status[k] = code
            if stopped_at is None and status in STOP_STATUSES:
                stopped_at, stop_reason = t, getattr(rep, "stop_reason", None)
            if on_cycle is not None:
                on_cycle(k, t, plant, rep)
            # the obstacles at t: evaluated once, by the plant, for the log and the true values
            obstacles = plant.obstacle_states if plants_obstacles else monitor.obstacle_states(t)
            plant.apply(tau, coefficients=coefficients)
            # "forces without gravity": the plant's own gravity (the model's may be wrong)
            g = kinematics.at(q, jac[k], log_p[k])
            np.subtract(tau, plant.gravity(q) if g is None else g, out=effort[k])
            target = getattr(controller, "target", None)
            log_target[k] = target if target is not None and np.shape(target) == (3,) else np.nan
            log_t[k], log_q[k], log_dq[k] = t, q, dq
            log_tau_c[k], log_tau_no[k] = tau, rep.tau_no
            log_h[k], log_phi[k] = rep.h, rep.phi
            if true_values:  # rows on the torque at the torque applied (rates: since the last)
                previous = log_tau_c[k - 1] if k else None
                log_h_true[k] = monitor.values(
                    t, q, dq, obstacles=obstacles, tau=tau, previous_tau=previous
                )
            else:
                log_h_true[k] = rep.h
            log_slack[k] = rep.slack
            log_recovering[k] = rep.recovering
            if k == 0:
                start_phi = rep.phi.copy()
            log_cycle[k] = rep.cycle_time_s
            log_fallback[k], log_relaxed[k] = rep.fell_back, rep.relaxed
            log_dist[k], log_dist_rate[k] = rep.disturbance, rep.disturbance_rate
            log_obstacles[k] = obstacles.jets[:, 0]
            if k % 50 == 0:
                bar.update(min(50, N - k))
    except BaseException:
        if deflater is not None:
            deflater.cancel()
        raise
    bar.close()
    ran = N if diverged_at is None else int(round(diverged_at / dt))
    deflated = deflater.finish(ran) if deflater is not None else {}
    # end-effector force of every cycle by damped least squares, in one batch
    log["F"][:ran] = end_effector_forces(jac[:ran], effort[:ran])
    if diverged_at is not None:  # keep what ran; the metrics say the run diverged
        log = {key: value[:ran] for key, value in log.items()}
    distance_cols = distance_columns(monitor)
    err = np.linalg.norm(log["p"] - log["target"], axis=1)
    final = final_state(robot, controller, fid, log, jac[ran - 1] if ran else None)
    metrics = compute_metrics(
        log["t"],
        log["tau_c"],
        log["F"],
        log["h_true"][:, distance_cols],
        np.asarray(log["active"].any(axis=1), dtype=bool),
        np.where(np.isfinite(err), err, np.inf),
        log["cycle_time_s"],
        log["fallback"],
        log["relaxed"],
        on_boundary(log["phi"], log["h"], log["active"]),
    )
    violations = constraint_violations(monitor, log["h_true"])
    codes = np.bincount(log["status"].astype(int), minlength=len(STATUSES))
    stop = (stopped_at, stop_reason, int(codes[STATUSES.index("stopping")]))
    lines = [*gain_warnings, *run_warnings(monitor, log, start_phi, diverged_at, kind, stop)]
    if diverged_at is None:
        lines += final_warnings(final, frame)
    metrics = {
        "scene": scene.name,
        "supervisor": kind,
        **metrics,
        "diverged_at_s": diverged_at,
        "status_cycles": {name: int(c) for name, c in zip(STATUSES, codes, strict=True)},
        "stopped_at_s": stopped_at,
        "stop_reason": stop_reason,
        **final,
        "violations": violations,
        "warnings": lines,
    }
    rows = constraint_rows(monitor)
    return Result(
        scene.name,
        kind,
        metrics,
        log,
        list(monitor.row_names),
        distance_cols.tolist(),
        rows,
        deflated,
    )


_STATUS_CODES = {name: i for i, name in enumerate(STATUSES)}
#: the cycles whose obstacle states `simulate` has the table evaluate at once
#: (`ObstacleTable.plan`)
PLAN_CYCLES = 1000
#: with `deflate_log`, the rows of every DEFLATE_CYCLES cycles are handed to the
#: `LogDeflater` (what is left for the end: the last DEFLATE_CYCLES rows)
DEFLATE_CYCLES = 250


class _EndEffector:
    """The logged frame's kinematics at q, in two Pinocchio passes on the robot's data:
    the world-aligned Jacobian (its forward pass places the joints), the frame's position
    from those joint placements, and g(q); each bit for bit as `RobotModel.frame_jacobian`,
    `frame_placement` and `gravity` give it (one forward kinematics pass fewer).

    Args:
        robot: the supervisor's model; fid: the frame's id; model_gravity: also g(q).
    """

    def __init__(self, robot: RobotModel, fid: int, model_gravity: bool) -> None:
        self.model, self.data, self.fid = robot.model, robot.data, int(fid)
        self.model_gravity = model_gravity

    def at(
        self, q: NDArray[np.float64], jac: NDArray[np.float64], p: NDArray[np.float64]
    ) -> NDArray[np.float64] | None:
        """Write the linear Jacobian (3, n) into `jac` and the position (3,) [m] into `p`;
        return g(q) (n,) [Nm] (None unless `model_gravity`)."""
        m, d = self.model, self.data
        jac[:] = pin.computeFrameJacobian(m, d, q, self.fid, pin.LOCAL_WORLD_ALIGNED)[:3]
        p[:] = pin.updateFramePlacement(m, d, self.fid).translation
        return np.array(pin.computeGeneralizedGravity(m, d, q)) if self.model_gravity else None


def _sane(q: NDArray[np.float64], dq: NDArray[np.float64]) -> bool:
    """Finite state and joint speeds below DIVERGED_SPEED (|q̇|² below its square says so
    at once: no joint is faster than the norm)."""
    speed2 = dq.dot(dq)
    if not math.isfinite(q.dot(q) + speed2):
        return False
    return speed2 < _DIVERGED_SPEED2 or float(np.abs(dq).max()) < DIVERGED_SPEED


_DIVERGED_SPEED2 = DIVERGED_SPEED * DIVERGED_SPEED
