"""Simulate a scene: the supervisor in closed loop with the MuJoCo plant, logged.

Its `Result` (`invqp.sim.result`, re-exported here) is plotted by `invqp.sim.plots`, which
the runner never imports.
"""

from __future__ import annotations

import math
import sys
import warnings
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from invqp.constraints import Constraint, DistanceConstraint, SelfCollisionConstraint
from invqp.controllers import CartesianImpedance, JointImpedance
from invqp.exceptions import InvalidInput, InvqpError
from invqp.robot.checks import SampledDataWarning, sampled_data_warnings
from invqp.scene.build import Scene
from invqp.sim.metrics import (
    PHI_TOLERANCE,
    SINGULAR_SIGMA_M,
    STATUSES,
    STOP_STATUSES,
    TARGET_RADIUS_M,
    compute_metrics,
    end_effector_forces,
    smallest_singular_value,
)
from invqp.sim.plants.mujoco import MujocoPlant, PlantOptions
from invqp.sim.result import Result
from invqp.supervisor.supervisor import StepReport, Supervisor

SUPERVISORS = ("augmented", "plain", "none")

#: called once per control cycle k at time t [s], before the torque is applied: the plant
#: holds the state at t and `report` is that cycle's supervisor report (for an unsupervised
#: run, the report of the plain monitor, whose correction is not applied)
OnCycle = Callable[[int, float, MujocoPlant, StepReport], None]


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
    plant = MujocoPlant(
        robot, list(monitor.obstacles.values()), scene.control_rate, scene.q0, options
    )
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
    log["obstacles"] = np.empty((N, len(obstacle_names), 3))
    # the supervisor sees measurements; the metrics judge the true state
    noisy = bool(options.position_noise or options.velocity_from_positions or options.delay_cycles)
    # rows on the torque itself (plain: r = 0) are judged at the torque applied
    true_values = noisy or (monitor.degree == 0 and monitor.has_input_rows)
    start_phi: NDArray[np.float64] | None = None
    mismatched_gravity = options.mass_scale != 1.0
    bar = _progress(N, f"{scene.name} [{kind}]")
    jac, effort = np.empty((N, 3, n)), np.empty((N, n))  # F from J and τ − g, at the end
    diverged_at: float | None = None
    stopped_at: float | None = None  # the first cycle of a fail-safe stop
    stop_reason: str | None = None
    for k in range(N):
        t = k * dt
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
            log["active"][k] = False
        else:
            coefficients = rep.torque_coefficients
            log["active"][k] = rep.active
        # the plain monitor of an unsupervised run applies nothing: its status is no stop
        status = "ok" if sup is None else getattr(rep, "status", "ok")
        code = _STATUS_CODES.get(status)
        if code is None:
            raise InvqpError(f"StepReport.status {status!r} is none of {', '.join(STATUSES)}")
        log["status"][k] = code
        if stopped_at is None and status in STOP_STATUSES:
            stopped_at, stop_reason = t, getattr(rep, "stop_reason", None)
        if on_cycle is not None:
            on_cycle(k, t, plant, rep)
        plant.apply(tau, coefficients=coefficients)
        # "forces without gravity": the plant's own gravity (the model's may be wrong)
        g = plant.gravity(q) if mismatched_gravity else robot.gravity(q)
        jac[k] = robot.frame_jacobian(q, fid)[:3]
        effort[k] = tau - g
        log["p"][k] = robot.frame_placement(q, fid)[0]
        target = getattr(controller, "target", None)
        log["target"][k] = target if target is not None and np.shape(target) == (3,) else np.nan
        log["t"][k], log["q"][k], log["dq"][k] = t, q, dq
        log["tau_c"][k], log["tau_no"][k] = tau, rep.tau_no
        log["h"][k], log["phi"][k] = rep.h, rep.phi
        if true_values:  # rows on the torque at the torque applied (rates: since the last)
            previous = log["tau_c"][k - 1] if k else None
            log["h_true"][k] = monitor.values(t, q, dq, tau=tau, previous_tau=previous)
        else:
            log["h_true"][k] = rep.h
        log["slack"][k] = rep.slack
        log["recovering"][k] = rep.recovering
        if k == 0:
            start_phi = rep.phi.copy()
        log["cycle_time_s"][k] = rep.cycle_time_s
        log["fallback"][k], log["relaxed"][k] = rep.fell_back, rep.relaxed
        log["disturbance"][k], log["disturbance_rate"][k] = rep.disturbance, rep.disturbance_rate
        log["obstacles"][k] = monitor.obstacle_states(t).jets[:, 0]
        if k % 50 == 0:
            bar.update(min(50, N - k))
    bar.close()
    ran = N if diverged_at is None else int(round(diverged_at / dt))
    # end-effector force of every cycle by damped least squares, in one batch
    log["F"][:ran] = end_effector_forces(jac[:ran], effort[:ran])
    if diverged_at is not None:  # keep what ran; the metrics say the run diverged
        log = {key: value[:ran] for key, value in log.items()}
    distance_cols = _distance_columns(monitor)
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
    return Result(scene.name, kind, metrics, log, list(monitor.row_names), distance_cols.tolist())


DIVERGED_SPEED = 50.0  # [rad/s] a joint this fast means the simulation has diverged
WARN_TOLERANCE = 1e-6  # [unit of h] violations and recoveries below this are not warned of
_STATUS_CODES = {name: i for i, name in enumerate(STATUSES)}


def on_boundary(
    phi: NDArray[np.float64], h: NDArray[np.float64], active: NDArray[np.bool_]
) -> NDArray[np.bool_]:
    """(N,) cycles with an active row, every active row with |Φ| ≤ PHI_TOLERANCE (1 + |h|)."""
    with np.errstate(invalid="ignore"):
        near = np.abs(phi) <= PHI_TOLERANCE * (1.0 + np.abs(h))
    active = np.asarray(active, bool)
    return np.asarray(active.any(axis=1) & ~(active & ~near).any(axis=1), dtype=bool)


def final_state(
    robot: Any,
    controller: Any,
    fid: int,
    log: dict[str, NDArray[Any]],
    jacobian: NDArray[np.float64] | None,
) -> dict[str, float | None]:
    """Where the run ended: final_target_error_m (the controlled frame's distance to its
    target [m]; for a joint impedance, to where the target configuration puts the frame),
    final_joint_error_rad (joint impedance: ‖q − q_d‖ [rad]) and final_min_singular_value
    (of the frame's 3 × n translational Jacobian [m/rad]); None where unknown."""
    out: dict[str, float | None] = {
        "final_target_error_m": None,
        "final_joint_error_rad": None,
        "final_min_singular_value": None,
    }
    if not len(log["t"]) or jacobian is None:
        return out
    out["final_min_singular_value"] = smallest_singular_value(jacobian)
    p_end = log["p"][-1]
    if isinstance(controller, CartesianImpedance) and controller.target is not None:
        out["final_target_error_m"] = float(np.linalg.norm(p_end - controller.target))
    elif isinstance(controller, JointImpedance) and controller.target is not None:
        goal = robot.frame_placement(controller.target, fid)[0]
        out["final_target_error_m"] = float(np.linalg.norm(p_end - goal))
        out["final_joint_error_rad"] = float(np.linalg.norm(log["q"][-1] - controller.target))
    return out


def final_warnings(final: dict[str, float | None], frame: str) -> list[str]:
    """A run that ended more than TARGET_RADIUS_M from its target, or at a singular pose
    (smallest singular value below SINGULAR_SIGMA_M), one line each."""
    out = []
    err = final["final_target_error_m"]
    if err is not None and err > TARGET_RADIUS_M:
        joint = final["final_joint_error_rad"]
        where = (
            f"{err:.3g} m from where the target configuration puts it (joint error {joint:.3g} rad)"
            if joint is not None
            else f"{err:.3g} m from its target"
        )
        out.append(f"stuck: the run ended with {frame} {where}, more than {TARGET_RADIUS_M:g} m")
    sigma = final["final_min_singular_value"]
    if sigma is not None and sigma < SINGULAR_SIGMA_M:
        out.append(
            f"the run ended at a singular pose: smallest singular value of the {frame} "
            f"translational Jacobian {sigma:.3g} m < {SINGULAR_SIGMA_M:g} m"
        )
    return out


def _sane(q: NDArray[np.float64], dq: NDArray[np.float64]) -> bool:
    """Finite state and joint speeds below DIVERGED_SPEED."""
    return math.isfinite(q.dot(q) + dq.dot(dq)) and float(np.abs(dq).max()) < DIVERGED_SPEED


def constraint_violations(sup: Supervisor, h: NDArray[np.float64]) -> dict[str, float]:
    """{constraint name: its largest violation over the run, in its unit (0.0 if kept)},
    from h (N, K) at the true state."""
    out: dict[str, float] = {}
    start = 0
    for c in sup.constraints:
        block = h[:, start : start + c.size]
        start += c.size
        worst = float(np.nanmax(block)) if block.size and np.isfinite(block).any() else 0.0
        out[c.name] = max(0.0, worst)
    return out


def run_warnings(
    sup: Supervisor,
    log: dict[str, NDArray[Any]],
    start_phi: NDArray[np.float64] | None,
    diverged_at: float | None,
    kind: str,
    stop: tuple[float | None, str | None, int] = (None, None, 0),
) -> list[str]:
    """One line each: a start outside the safe set, relaxed cycles, the first fail-safe
    stop (`stop`: its time [s], its reason and the number of "stopping" cycles),
    divergence, and every constraint broken at the true state.

    A start is outside only where Φ(0) > PHI_TOLERANCE (1 + |h(0)|): a start on the
    boundary, Φ(0) = 1e-14, is not warned of."""
    out = []
    names = sup.row_names
    if kind != "none" and start_phi is not None and len(log["h"]):
        outside = start_phi > PHI_TOLERANCE * (1.0 + np.abs(log["h"][0]))
        rows = np.nonzero(outside)[0]
        if rows.size:
            worst = int(rows[np.argmax(start_phi[rows])])
            out.append(
                f"start outside the safe set: {len(rows)} row(s) with Φ(0) > "
                f"{PHI_TOLERANCE:g} (1 + |h(0)|), worst {names[worst]} Φ(0) = "
                f"{start_phi[worst]:.3g}"
            )
    if kind == "augmented":
        out += sup.start_warnings
    # recovery worth a warning: deeper than WARN_TOLERANCE inside
    recovering = np.asarray(log["recovering"], bool) & (log["h_true"] > WARN_TOLERANCE)
    if kind != "none" and recovering.any():
        inside = [names[i] for i in np.nonzero(recovering.any(axis=0))[0]]
        out.append(
            f"recovering from inside the set for {int(recovering.any(axis=1).sum())} cycle(s): "
            f"{', '.join(inside)}"
        )
    relaxed = np.asarray(log["relaxed"], bool)
    if relaxed.any():
        slack = log["slack"]
        k, j = np.unravel_index(int(np.argmax(slack)), slack.shape)
        relaxed_rows = sorted({names[i] for i in np.nonzero(slack.max(axis=0) > 1e-9)[0]})
        out.append(
            f"relaxed {int(relaxed.sum())} cycle(s): largest slack {slack[k, j]:.3g} on "
            f"{names[j]} at t = {log['t'][k]:.3f} s; relaxed rows: {', '.join(relaxed_rows)}"
        )
    stopped_at, reason, stopping = stop
    if stopped_at is not None:
        out.append(
            f"fail-safe stop at t = {stopped_at:.3f} s: {reason or 'no reason given'}; the "
            f"arm was braked then held for the {stopping} later cycle(s)"
        )
    if diverged_at is not None:
        out.append(
            f"diverged at t = {diverged_at:.3f} s (a non-finite state or a joint faster than "
            f"{DIVERGED_SPEED:g} rad/s): the results cover the run until then"
        )
    for name, value in constraint_violations(sup, log["h_true"]).items():
        if value > WARN_TOLERANCE and kind != "none":
            out.append(f"constraint {name} broken by {value:.3g} (its unit) at the true state")
    return out


def _distance_columns(sup: Supervisor) -> NDArray[np.int_]:
    """Columns of the distance-constraint rows."""
    cols: list[int] = []
    start = 0
    for c in sup.constraints:
        if isinstance(c, DistanceConstraint | SelfCollisionConstraint):
            cols.extend(range(start, start + c.size))
        start += c.size
    return np.array(cols, dtype=int)
