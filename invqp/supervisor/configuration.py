"""The supervisor's configuration: its options checked, the drive's limits it adds, the
limits of its fail-safe stop, and the texts of where its settings depart from the paper."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from invqp.constraints.base import Constraint
from invqp.constraints.joint_bounds import JointBounds
from invqp.constraints.torque import TorqueConstraint
from invqp.constraints.torque_rate import TorqueRateConstraint
from invqp.exceptions import InvalidInput
from invqp.robot.checks import gains as check_gains
from invqp.robot.model import RobotModel
from invqp.supervisor.fail_safe import DEFAULT_STOP_TORQUE_RATE

if TYPE_CHECKING:  # for annotations only (the supervisor imports this module)
    from invqp.supervisor.supervisor import Supervisor

Array = NDArray[np.float64]

WEIGHTS = ("inverse_inertia", "euclidean", None)  # norms of the corrective QP (7)
NOMINAL_RATES = ("model", "measured")
DRIVE_SPEED_STEP = 0.5  # of a joint's velocity limit: the most one cycle's ramp may add


def augmentation_gains(gains: Sequence[float] | None, degree: int) -> Array:
    """k₀ … k_{v−1} of (12) [1/s] (None: all 1), each finite and > 0."""
    k = np.ones(degree) if gains is None else np.asarray(gains, dtype=float)
    if k.shape != (degree,) or not np.isfinite(k).all() or np.any(k <= 0):
        raise InvalidInput("gains", gains, f"{degree} augmentation gains k_j > 0 [1/s]")
    return k


def control_period(dt: float) -> float:
    """Δt > 0 [s]."""
    if not (np.isfinite(dt) and dt > 0):
        raise InvalidInput("dt", dt, "a control period > 0 [s]")
    return float(dt)


def qp_weight(weight: str | None) -> str:
    """The norm of (7): "inverse_inertia" or "euclidean" (None: euclidean)."""
    if weight not in WEIGHTS:
        raise InvalidInput("weight", weight, "'inverse_inertia', 'euclidean' or None")
    return "euclidean" if weight is None else weight


def nominal_rate_source(nominal_rate: str, degree: int) -> str:
    """Where τ̇_no comes from: "model", or "measured" (augmentation degree 1 only)."""
    if nominal_rate not in NOMINAL_RATES or (nominal_rate == "measured" and degree != 1):
        raise InvalidInput(
            "nominal_rate", nominal_rate, "'model', or 'measured' with augmentation degree 1"
        )
    return nominal_rate


def disturbance_margin(margin: float | Sequence[float] | None, n: int) -> Array | None:
    """The bound on |τ_d − τ̂_d| per joint [Nm], or None when there is none (or all 0)."""
    out = None if margin is None else check_gains(margin, n, "disturbance_margin", allow_zero=True)
    return None if out is None or not out.any() else out


def recovery_rate(rate: float) -> float:
    """λ ≥ 0 [1/s] of the recovery law (0: off)."""
    if not (np.isfinite(rate) and rate >= 0):
        raise InvalidInput("recovery_rate", rate, "a rate >= 0 [1/s] (0: off)")
    return float(rate)


def stale_decay_rate(stale_decay: float | None, degree: int, nominal_rate: str) -> float | None:
    """k_s [1/s] of the split decay, or None: off, and for v ≥ 2 and a measured τ̇_no,
    which keep the paper's decay of (12)."""
    if stale_decay is not None and not (math.isfinite(stale_decay) and stale_decay > 0):
        raise InvalidInput("stale_decay", stale_decay, "None or a rate > 0 [1/s]")
    if stale_decay is None or degree != 1 or nominal_rate != "model":
        return None
    return float(stale_decay)


def drive_rates(robot: RobotModel, degree: int, dt: float) -> Array:
    """Per joint, the torque rate [Nm/s] a ramp may take: at most DEFAULT_STOP_TORQUE_RATE,
    and at most the one whose ramp over a cycle changes the joint's speed by
    DRIVE_SPEED_STEP × its velocity limit, v/2 = ½ (M⁻¹)_jj τ̇ Δt² (at the neutral
    configuration): a light wrist is not spun past its speed limit between two samples,
    before the next cycle can see it."""
    q = pin.neutral(robot.model)
    minv_diag = np.diag(robot.dynamics(q, np.zeros(robot.n)).Minv)
    limit = robot.velocity_limit
    speed = np.where(np.isfinite(limit) & (limit > 0), limit, np.inf)
    # a ramp (augmented) adds ½ (M⁻¹)_jj τ̇ Δt² over a cycle, a held step (plain) twice that
    ramp = 2.0 if degree else 1.0
    by_inertia = ramp * DRIVE_SPEED_STEP * speed / (minv_diag * dt**2)
    return np.minimum(DEFAULT_STOP_TORQUE_RATE, by_inertia)


def drive_limits(
    robot: RobotModel, constraints: Sequence[Constraint], degree: int, dt: float
) -> list[Constraint]:
    """The drive's limits the constraints do not already state (the supervisor's
    `drive_limits`): the URDF's efforts ("drive_torque"), augmented the torque rates of
    `drive_rates` ("drive_torque_rate")."""
    out: list[Constraint] = []
    effort = robot.effort_limit
    joints = [j for j, e in zip(robot.joint_names, effort, strict=True) if 0 < e < np.inf]
    if joints and not any(isinstance(c, TorqueConstraint) for c in constraints):
        out.append(TorqueConstraint(joints, name="drive_torque"))
    if degree and not any(isinstance(c, TorqueRateConstraint) for c in constraints):
        out.append(
            TorqueRateConstraint(drive_rates(robot, degree, dt).tolist(), name="drive_torque_rate")
        )
    return out


def stop_speeds(robot: RobotModel, stop_speed: float | None) -> Array | None:
    """Per joint, the speed [rad/s] beyond which the state is beyond recovery: stop_speed ×
    its velocity limit (inf without one; None: nothing watched)."""
    if stop_speed is not None and not (math.isfinite(stop_speed) and stop_speed > 0):
        raise InvalidInput("stop_speed", stop_speed, "a factor > 0 of the velocity limits, or None")
    limit = robot.velocity_limit
    watched = np.isfinite(limit) & (limit > 0)
    if stop_speed is None or not watched.any():
        return None
    return np.where(watched, stop_speed * np.where(watched, limit, 1.0), np.inf)


def stop_limits(robot: RobotModel, constraints: Sequence[Constraint]) -> tuple[Array, Array]:
    """The fail-safe stop's torque [Nm] and torque-rate [Nm/s] limits: the tightest of the
    constraints' per joint, else the URDF's efforts and DEFAULT_STOP_TORQUE_RATE."""
    effort = robot.effort_limit
    max_torque = np.where(np.isfinite(effort) & (effort > 0), effort, np.inf)
    max_rate = np.full(robot.n, DEFAULT_STOP_TORQUE_RATE)
    for c in constraints:
        if isinstance(c, TorqueConstraint | TorqueRateConstraint):
            bound = np.abs(c.offset)  # h = ±x + offset: |offset| is the limit
            target = max_torque if isinstance(c, TorqueConstraint) else max_rate
            np.minimum.at(target, c.rows_index, bound)
    return max_torque, max_rate


def joint_rows_span(robot: RobotModel, constraints: Sequence[Constraint]) -> bool:
    """Whether the state rows (relative degree r > 1) of joint bounds cover every joint: then
    span{M a_i} of the stale decay's projector is the whole joint space (a joint bound's row
    is a_i = ±M⁻¹e_j, so M a_i = ±e_j whatever the configuration) and its projector is I."""
    covered: set[int] = set()
    for c in constraints:
        if isinstance(c, JointBounds) and c.relative_degree(0) > 1:
            covered.update(int(j) for j in c.rows_index)
    return len(covered) == robot.n


def departures(sup: Supervisor) -> list[str]:
    """Which of the supervisor's settings depart from the paper's method (one line each;
    empty: the paper's (7), (23)-(26), (27) as printed, with the corrected set (II))."""
    out = []
    if sup.lookahead:
        out.append(
            "lookahead: a row is also activated when Φ(t + Δt) ≥ 0, and one found outside "
            "(Φ > 0 ≥ h) brakes beyond γ in proportion to Φ, up to 2γ (sampled data)"
        )
    if sup.augmented and sup.implicit_nominal:
        out.append("implicit_nominal: implicit-Euler step of (27) (stiff damping terms)")
    if sup.augmented and sup.nominal_rate == "measured":
        out.append("nominal_rate = measured: τ̇_no as a backward difference")
    if sup.weight == "inverse_inertia":
        out.append("weight = inverse_inertia: the QP norm of (7) is weighted by M⁻¹")
    if sup.observer is not None:
        out.append(f"observer: {type(sup.observer).__name__} (τ̂_d in every q̈ prediction)")
    if sup.compensate_sensing and not sup.sensing.ideal:
        out.append(f"sensing compensated: {sup.sensing}")
    if sup.recovery_rate:
        out.append(f"recovery_rate = {sup.recovery_rate} 1/s: rows inside are driven out")
    if sup.augmented and sup.stale_decay is not None:
        out.append(
            f"stale_decay = {sup.stale_decay} 1/s: τ_c − τ_no outside the rows and the "
            "nominal's task returns to τ_no faster than k₀"
        )
    if sup.disturbance_margin is not None:
        out.append(f"disturbance_margin [Nm]: {sup.disturbance_margin.tolist()}")
    return out


class Setting:
    """A supervisor option that one of its parts holds (``part.name``): reading it on the
    supervisor reads the part's, so the two cannot disagree. Options the parts derive
    other values from at construction are read-only (setting one raises AttributeError
    naming it); `settable` ones are set on the part."""

    def __init__(
        self, part: str, name: str | None = None, settable: bool = False, doc: str = ""
    ) -> None:
        self.part, self.name, self.settable = part, name, settable
        self.__doc__ = doc or f"The option `{name}` of the supervisor's `{part}`."

    def __set_name__(self, owner: type, attribute: str) -> None:
        self.attribute = attribute
        self.name = self.name or attribute

    def __get__(self, obj: object, objtype: type | None = None) -> Any:
        if obj is None:
            return self
        return getattr(getattr(obj, self.part), str(self.name))

    def __set__(self, obj: object, value: Any) -> None:
        if not self.settable:
            raise AttributeError(
                f"Supervisor.{self.attribute} is fixed at construction (its parts derive "
                "their state from it): build a new Supervisor with the other value"
            )
        setattr(getattr(obj, self.part), str(self.name), value)
