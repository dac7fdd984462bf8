"""Simulate a scene: the supervisor in closed loop with the MuJoCo plant, logged.

Its `Result` (`invqp.sim.result`, re-exported here) is plotted by `invqp.plots`, which
the runner never imports.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from invqp.constraints import Constraint, DistanceConstraint, SelfCollision
from invqp.controllers import CartesianImpedance
from invqp.exceptions import InvalidInput
from invqp.metrics import compute_metrics
from invqp.scene import Scene
from invqp.sim.plant import MujocoPlant, PlantOptions
from invqp.sim.result import Result
from invqp.supervisor import StepReport, Supervisor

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
    jac_t, effort = np.empty((N, n, 3)), np.empty((N, n))  # F = (Jᵀ)⁺ (τ − g), at the end
    diverged_at: float | None = None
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
        if on_cycle is not None:
            on_cycle(k, t, plant, rep)
        plant.apply(tau, coefficients=coefficients)
        # "forces without gravity": the plant's own gravity (the model's may be wrong)
        g = plant.gravity(q) if mismatched_gravity else robot.gravity(q)
        jac_t[k] = robot.frame_jacobian(q, fid)[:3].T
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
    # least-squares end-effector force of every cycle in one batched pseudo-inverse (the
    # cutoff of lstsq's rcond=None)
    pinv = np.linalg.pinv(jac_t[:ran], rtol=np.finfo(float).eps * max(n, 3))
    log["F"][:ran] = (pinv @ effort[:ran, :, None])[:, :, 0]
    if diverged_at is not None:  # keep what ran; the metrics say the run diverged
        log = {key: value[:ran] for key, value in log.items()}
    distance_cols = _distance_columns(monitor)
    err = np.linalg.norm(log["p"] - log["target"], axis=1)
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
    )
    violations = constraint_violations(monitor, log["h_true"])
    warnings = run_warnings(monitor, log, start_phi, diverged_at, kind)
    metrics = {
        "scene": scene.name,
        "supervisor": kind,
        **metrics,
        "diverged_at_s": diverged_at,
        "violations": violations,
        "warnings": warnings,
    }
    return Result(scene.name, kind, metrics, log, list(monitor.row_names), distance_cols.tolist())


DIVERGED_SPEED = 50.0  # [rad/s] a joint this fast means the simulation has diverged
WARN_TOLERANCE = 1e-6  # [unit of h] violations and recoveries below this are not warned of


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
) -> list[str]:
    """One line each: a start outside the safe set, relaxed cycles, divergence, and every
    constraint broken at the true state."""
    out = []
    names = sup.row_names
    if kind != "none" and start_phi is not None and (start_phi > 0).any():
        rows = np.nonzero(start_phi > 0)[0]
        worst = int(rows[np.argmax(start_phi[rows])])
        out.append(
            f"start outside the safe set: {len(rows)} row(s) with Φ(0) > 0, worst "
            f"{names[worst]} Φ(0) = {start_phi[worst]:.3g}"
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
        if isinstance(c, DistanceConstraint | SelfCollision):
            cols.extend(range(start, start + c.size))
        start += c.size
    return np.array(cols, dtype=int)
