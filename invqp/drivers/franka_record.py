"""The record of a Franka drive: the log of `invqp run` from the robot's measured state, and
the driver's own figures (cycles served, clipping, measured delay, overhead, stop reason).

The metrics are those of a simulated run (`invqp.sim.metrics.compute_metrics`, the violations
and warnings of `invqp.sim.runner`), judged at the measured state: a robot has no other.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from invqp.controllers import CartesianImpedance
from invqp.sim.metrics import STATUSES, STOP_STATUSES, compute_metrics
from invqp.sim.result import Result

if TYPE_CHECKING:
    from invqp.drivers.franka import DriveLog, FrankaDriver

Array = NDArray[np.float64]

SERVED_TARGET = 0.95  # fraction of the robot's 1 kHz cycles that should get a new command
CLIP_TOLERANCE = 1e-9  # [Nm] applied − desired beyond this: the shaping clipped the torque
ECHO_TOLERANCE = 1e-6  # [Nm] an echoed τ_J_d this close to the prediction was in time
MAX_PROBED_DELAY = 4  # [cycles] delays tried when measuring it from the echo


@dataclass
class DriveResult:
    """One drive: `result` (an `invqp.sim.Result`: metrics.json, log.npz and the plots of
    `invqp run`) and why it stopped early (None: it ran its duration)."""

    result: Result
    stop_reason: str | None

    @property
    def metrics(self) -> dict[str, Any]:
        return self.result.metrics

    @classmethod
    def build(
        cls, driver: FrankaDriver, log: DriveLog, stop_reason: str | None, wall_s: float
    ) -> DriveResult:
        """The metrics and the log of `invqp run` from the driver's per-cycle record."""
        from invqp.sim.runner import (
            _distance_columns,
            constraint_violations,
            on_boundary,
            run_warnings,
        )

        sup, model = driver.supervisor, driver.robot_model
        N = len(log.k)
        if N == 0:
            raise RuntimeError(f"the drive ended before its first cycle: {stop_reason}")
        k = np.array(log.k)
        t = (k - k[0]) * 1e-3
        reps = log.reports
        stack = np.array
        q, dq = stack(log.q), stack(log.dq)
        desired, applied = stack(log.desired), stack(log.applied)
        gravity = stack(log.gravity)
        tau_c = stack([r.tau_c if driver.supervised else r.tau_no for r in reps])
        controller = sup.controller
        frame = controller.frame if isinstance(controller, CartesianImpedance) else None
        fid = model.frame_id(frame or model.frame_names[-1])
        out: dict[str, Any] = {
            "t": t,
            "robot_time_ms": k,
            "q": q,
            "dq": dq,
            "tau_c": tau_c,
            "tau_no": stack([r.tau_no for r in reps]),
            "h": stack([r.h for r in reps]),
            "phi": stack([r.phi for r in reps]),
            "active": stack([r.active if driver.supervised else 0 * r.active for r in reps]),
            "cycle_time_s": stack([r.cycle_time_s for r in reps]),
            "fallback": stack([r.fell_back for r in reps]),
            "relaxed": stack([r.relaxed for r in reps]),
            "disturbance": stack([r.disturbance for r in reps]),
            "disturbance_rate": stack([r.disturbance_rate for r in reps]),
            "slack": stack([r.slack for r in reps]),
            "recovering": stack([r.recovering for r in reps]),
            "tau_J_d": stack(log.echo),
            "desired": desired,
            "command": stack(log.command),
            "applied": applied,
            "gravity": gravity,
            "driver_overhead_s": stack(log.overhead_s),
        }
        # an unsupervised drive applies nothing of its monitor: its status is no stop
        statuses = [getattr(r, "status", "ok") if driver.supervised else "ok" for r in reps]
        codes = {name: i for i, name in enumerate(STATUSES)}
        out["status"] = np.array([codes.get(s, 0) for s in statuses], dtype=np.int8)
        stops = [i for i, s in enumerate(statuses) if s in STOP_STATUSES]
        stopped_at = float(t[stops[0]]) if stops else None
        sup_reason = getattr(reps[stops[0]], "stop_reason", None) if stops else None
        # the constraints at the measured state (the obstacles at the measurement's time);
        # rows on the torque at the torque applied, rates since the cycle before
        h_true = np.empty((N, sup.rows))
        obstacles = np.empty((N, len(sup.obstacles), 3))
        effort, jac_t, p, target = np.empty((N, 7)), np.empty((N, 7, 3)), np.empty((N, 3)), []
        for i in range(N):
            states = log.obstacles[i]
            states = sup.obstacle_states(t[i]) if states is None else states
            torque = applied[i] + gravity[i]
            before = applied[i - 1] + gravity[i - 1] if i else None
            h_true[i] = sup.values(t[i], q[i], dq[i], states, tau=torque, previous_tau=before)
            obstacles[i] = [np.asarray(states[name][0]) for name in sup.obstacles]
            jac_t[i] = model.frame_jacobian(q[i], fid)[:3].T
            effort[i] = torque - model.gravity(q[i])
            p[i] = model.frame_placement(q[i], fid)[0]
            goal = getattr(controller, "target", None)
            target.append(goal if goal is not None and np.shape(goal) == (3,) else [np.nan] * 3)
        pinv = np.linalg.pinv(jac_t, rtol=np.finfo(float).eps * 7)
        out["F"] = (pinv @ effort[:, :, None])[:, :, 0]
        out["h_true"], out["obstacles"] = h_true, obstacles
        out["p"], out["target"] = p, np.array(target, dtype=float)
        columns = _distance_columns(sup)
        err = np.linalg.norm(out["p"] - out["target"], axis=1)
        metrics = compute_metrics(
            t,
            tau_c,
            out["F"],
            h_true[:, columns],
            np.asarray(out["active"].any(axis=1), dtype=bool),
            np.where(np.isfinite(err), err, np.inf),
            out["cycle_time_s"],
            out["fallback"],
            out["relaxed"],
            on_boundary(out["phi"], out["h"], out["active"]),
        )
        kind = driver.kind
        start_phi = out["phi"][0].copy()
        counts = np.bincount(out["status"].astype(int), minlength=len(STATUSES))
        stop = (stopped_at, sup_reason, int(counts[STATUSES.index("stopping")]))
        warnings = run_warnings(sup, out, start_phi, None, kind, stop)
        drive = _drive_metrics(driver, out, k, stop_reason, wall_s)
        warnings += drive.pop("warnings")
        metrics = {
            "scene": driver.scene.name,
            "supervisor": kind,
            **metrics,
            "diverged_at_s": None,
            "status_cycles": {name: int(c) for name, c in zip(STATUSES, counts, strict=True)},
            # the supervisor's stop started at its first stopping cycle, the driver's at the end
            "stopped_at_s": stopped_at if stopped_at is not None or not stop_reason else t[-1],
            "stop_reason": stop_reason,
            "violations": constraint_violations(sup, h_true),
            "warnings": warnings,
            "drive": drive,
        }
        names = list(sup.row_names)
        result = Result(driver.scene.name, kind, metrics, out, names, columns.tolist())
        return cls(result, stop_reason)


def _drive_metrics(
    driver: FrankaDriver,
    log: dict[str, Any],
    k: NDArray[np.int_],
    stop_reason: str | None,
    wall_s: float,
) -> dict[str, Any]:
    """The driver's figures: cycles served, clipping by the shaping, the delay measured from
    the echoed τ_J_d, the driver's overhead per cycle, the stop; and their warnings."""
    pipe = driver.pipeline
    cycles = int(k[-1] - k[0] + 1)
    served = len(k)
    gaps = np.diff(k) - 1
    clip = np.abs(log["applied"] - log["desired"]).max(axis=1)
    clipped = clip > CLIP_TOLERANCE
    delay, in_time = _measured_delay(k, log["applied"], log["tau_J_d"], pipe.delay_cycles)
    overhead = np.asarray(log["driver_overhead_s"]) * 1e6
    robot_time = float(k[-1] - k[0]) * 1e-3
    out: dict[str, Any] = {
        "robot": driver.host,
        "robot_time_s": robot_time,
        "wall_time_s": wall_s,
        "real_time_factor": robot_time / wall_s if wall_s > 0 else None,
        "cycles": cycles,
        "cycles_served": served,
        "served_fraction": served / cycles,
        "largest_gap_cycles": int(gaps.max()) if gaps.size else 0,
        "commands_in_time_fraction": in_time,
        "state_delay_cycles": delay,
        "rate_clipped_cycles": int(clipped.sum()),
        "largest_clip_Nm": float(clip.max()),
        "driver_overhead_us": {
            "median": float(np.median(overhead)),
            "p99": float(np.percentile(overhead, 99)),
            "max": float(overhead.max()),
        },
        "supervisor_cycle_us_median": float(np.median(log["cycle_time_s"]) * 1e6),
        "stop_reason": stop_reason,
        "pipeline": {
            "delay_cycles": pipe.delay_cycles,
            "cutoff_frequency_hz": pipe.cutoff_frequency,
            "max_delta_tau_nm": pipe.max_delta_tau,
            "compensate_lowpass": pipe.compensate_lowpass,
            "max_step_nm": pipe.max_step,
            "rate_row": driver.rate_row,
            "signal_timeout_s": pipe.signal_timeout,
        },
    }
    warnings = []
    if stop_reason is not None:
        warnings.append(f"stopped at robot time {robot_time:.3f} s: {stop_reason}")
    if served / cycles < SERVED_TARGET:
        warnings.append(
            f"only {served / cycles:.1%} of the robot's {cycles} cycles got a new command "
            f"(largest gap {out['largest_gap_cycles']} cycles)"
        )
    if clipped.any() and driver.supervised:
        warnings.append(
            f"franky's torque shaping clipped the torque in {int(clipped.sum())} cycle(s) "
            f"(largest {clip.max():.3g} Nm)"
        )
    if delay is not None and delay != pipe.delay_cycles:
        warnings.append(
            f"measured state delay {delay} cycle(s), the supervisor was told {pipe.delay_cycles}"
        )
    out["warnings"] = warnings
    return out


def _measured_delay(
    k: NDArray[np.int_], applied: Array, echo: Array, told: int
) -> tuple[int | None, float | None]:
    """(the delay D [cycles] for which the robot's echoed τ_J_d matches the applied torque
    the driver predicted best, the fraction of cycles whose echo matched it at the `told`
    delay): the torque set from the state of robot time j is echoed in the state of time
    j + D + 1. (None, None) when the log is too short."""
    index = {int(kk): i for i, kk in enumerate(k)}
    best, best_err = None, np.inf
    matches: dict[int, float] = {}
    for d in range(MAX_PROBED_DELAY + 1):
        pairs = [(index[j], i) for i, kk in enumerate(k) if (j := int(kk) - d - 1) in index]
        if len(pairs) < 10:
            continue
        src, dst = np.array(pairs).T
        err = np.abs(applied[src] - echo[dst]).max(axis=1)
        matches[d] = float((err < ECHO_TOLERANCE).mean())
        if float(np.median(err)) < best_err:
            best, best_err = d, float(np.median(err))
    return best, matches.get(told)
