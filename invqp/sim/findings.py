"""What a finished run says: its constraint violations, its warnings and where it ended.

Computed from the log of `invqp.sim.runner.simulate` (and of a real drive,
`invqp.drivers.franka_record`); the figures themselves are `invqp.sim.metrics`.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from invqp.constraints import (
    ApproachSpeedConstraint,
    CartesianSpeedConstraint,
    Constraint,
    DistanceConstraint,
    JointPositionConstraint,
    JointVelocityConstraint,
    SelfCollisionConstraint,
    TorqueConstraint,
    TorqueRateConstraint,
)
from invqp.controllers import CartesianImpedance, JointImpedance
from invqp.sim.metrics import (
    PHI_TOLERANCE,
    SINGULAR_SIGMA_M,
    TARGET_RADIUS_M,
    smallest_singular_value,
)
from invqp.sim.result import UNKNOWN_UNIT, ConstraintRows
from invqp.supervisor.supervisor import Supervisor

DIVERGED_SPEED = 50.0  # [rad/s] a joint this fast means the simulation has diverged
WARN_TOLERANCE = 1e-6  # [unit of h] violations and recoveries below this are not warned of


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


def distance_columns(sup: Supervisor) -> NDArray[np.int_]:
    """Columns of the distance-constraint rows."""
    cols: list[int] = []
    start = 0
    for c in sup.constraints:
        if isinstance(c, DistanceConstraint | SelfCollisionConstraint):
            cols.extend(range(start, start + c.size))
        start += c.size
    return np.array(cols, dtype=int)


#: the unit of h of each constraint kind (a constraint of another kind may say its own in a
#: string attribute `unit`)
UNITS: tuple[tuple[type[Constraint], str], ...] = (
    (DistanceConstraint, "m"),
    (SelfCollisionConstraint, "m"),
    (JointPositionConstraint, "rad"),
    (JointVelocityConstraint, "rad/s"),
    (TorqueConstraint, "Nm"),
    (TorqueRateConstraint, "Nm/s"),
    (CartesianSpeedConstraint, "m/s"),
    (ApproachSpeedConstraint, "m/s"),
)


def unit_of(constraint: Constraint) -> str:
    """The unit of the constraint's h: its `unit` attribute, else that of its kind."""
    own = getattr(constraint, "unit", None)
    if isinstance(own, str) and own:
        return own
    return next((unit for kind, unit in UNITS if isinstance(constraint, kind)), UNKNOWN_UNIT)


def constraint_rows(sup: Supervisor) -> list[ConstraintRows]:
    """Each constraint of `sup`: its name, the unit of its h and its columns in h."""
    out, start = [], 0
    for c in sup.constraints:
        out.append(ConstraintRows(c.name, unit_of(c), start, start + c.size))
        start += c.size
    return out
