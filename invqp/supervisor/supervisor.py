"""Plain and augmented invariance control on one mechanism.

Every cycle: constraints linearised at relative degree r + v, invariance functions Φ
(23)-(25), policy (26), corrective QP (7)/(8), solved for the input u. With v = 0 (plain,
Fig. 1) u = τ_c. With v ≥ 1 (augmented, Fig. 2) τ_c is the state of an integrator chain
(Assumption 3) and u = τ_c⁽ᵛ⁾, whose nominal value is (12) — for v = 1, (27):
τ_ano = τ̇_no − k₀(τ_c − τ_no).
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import ModuleType
from typing import NamedTuple

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray
from scipy.linalg.lapack import dgesv, dpotrf, dpotrs

from invqp import kernels
from invqp.constraints.constraint import Constraint, ConstraintTerms, CycleContext
from invqp.constraints.torque import TorqueConstraint
from invqp.constraints.torque_rate import TorqueRateConstraint
from invqp.controllers.controller import NominalController
from invqp.estimation.observers import DisturbanceEstimate, DisturbanceEstimator
from invqp.estimation.sensing import Sensing, SensingCompensator, ramp_mean
from invqp.exceptions import InvalidInput, NumericalFailure
from invqp.geometry.obstacle_table import ObstacleStates, ObstacleTable
from invqp.geometry import Obstacle, ObstacleState
from invqp.invariance.functions import (
    PolicyResult,
    lookahead_policy,
    phi_rows,
    policy_rows,
    validate_gamma,
)
from invqp.qp import CorrectiveQP
from invqp.robot.checks import gains as check_gains
from invqp.robot.kinematics import check_degree, frame_jets, joint_jet
from invqp.robot.model import Dynamics, RobotModel
from invqp.supervisor.fail_safe import DEFAULT_STOP_TORQUE_RATE, FailSafeStop

Array = NDArray[np.float64]

WEIGHTS = ("inverse_inertia", "euclidean", None)  # norms of the corrective QP (7)
FLOW_STEP = 1e-4  # [s] half-width of the flow stencil of degrees v ≥ 2
RECOVERY_DEPTH = 1e-3  # [unit of h] the recovery law aims this far back inside the set
STALE_DECAY = 20.0  # [1/s] default k_s of `stale_decay` (docs/reliability.md)
DRIVE_SPEED_STEP = 0.5  # of a joint's velocity limit: the most one cycle's ramp may add
STALE_REFRESH = 10  # cycles between two computations of the stale_decay projector
PUSHED_ROUNDS = 3  # QP solves after the first one for rows the correction pushes across


def _stencil(order: int, step: float) -> tuple[list[float], Array]:
    """Central finite-difference points and weights for derivatives 0 … order.

    Returns the points s_i [s] and W (order + 1, points) with dᵐf/dsᵐ(0) ≈ Σ_i W_mi f(s_i)."""
    half = max(1, (order + 1) // 2)
    pts = np.arange(-half, half + 1) * step
    V = np.vander(pts, increasing=True).T  # V[j, i] = s_iʲ
    W = np.empty((order + 1, len(pts)))
    for m in range(order + 1):
        rhs = np.zeros(len(pts))
        rhs[m] = math.factorial(m)
        W[m] = np.linalg.solve(V, rhs)
    return [float(p) for p in pts], W


def _shifted_states(states: Mapping[str, ObstacleState], s: float) -> dict[str, ObstacleState]:
    """Obstacle states s [s] later by their Taylor series (jerk held)."""
    out = {}
    for name, st in states.items():
        p, v, a, j = st
        out[name] = ObstacleState(
            p + s * v + s**2 / 2 * a + s**3 / 6 * j, v + s * a + s**2 / 2 * j, a + s * j, j
        )
    return out


@dataclass
class StepReport:
    """What one supervisor cycle did.

    Attributes:
        t: time of the cycle [s].
        tau_c: torque applied at the start of the cycle [Nm].
        tau_rate: τ̇_c over the cycle [Nm/s] (augmented; zeros for plain).
        torque_coefficients: (v + 1, n) c_j of the torque over the cycle,
            τ(t + s) = Σ_j c_j s^j / j! for 0 ≤ s ≤ Δt [Nm/sʲ]: (τ_c) plain, (τ_c, τ̇_c)
            for v = 1, the exact Taylor polynomial of the integrator chain for v ≥ 2.
        tau_no: nominal torque [Nm].
        disturbance, disturbance_rate: τ̂_d [Nm] and dτ̂_d/dt [Nm/s] the prediction used
            (zeros without an estimator).
        q, dq: the state the cycle was computed at [rad, rad/s]: the measurement, or its
            prediction to the current time (`Sensing`).
        u, u_no: corrected and nominal input (τ_c for plain, τ_c⁽ᵛ⁾ augmented).
        h: (K,) constraint values [unit] (input rows, r = 0: their value aᵀu + b at the
            input applied);
            phi: (K,) invariance functions Φ(t).
        active: (K,) rows with Φ(t) ≥ 0 or, with lookahead, Φ(t + Δt) ≥ 0;
            corrected: active rows whose bound the nominal input broke.
        backend: who solved: "nominal", "fast_path" or a QP backend name.
        fell_back: the fast path was rejected and a QP solved.
        relaxed, relaxation: the active set was infeasible; largest slack used.
        recovering: (K,) rows inside (h > 0) driven back out by the recovery law.
        slack: (K,) each row's slack in the relaxed problem [unit of h⁽ʳ⁾] (zeros when
            nothing was relaxed).
        cycle_time_s, qp_time_s: wall-clock time of the cycle and of the QP [s].
        estimation_time_s: of which the disturbance estimate and the state prediction [s].
        status: "ok"; "relaxed" (the active set was infeasible and lower priorities gave
            way); "recovering" (rows inside the set are driven out); "failed" (this cycle
            the supervisor could not find a safe torque — the QP failed, the hard rows
            contradict each other, a numerical failure, or a state beyond recovery — and
            started its fail-safe stop); "stopping" (the stop goes on: braking, then
            holding). Never is the nominal torque passed through in place of a failure.
        stop_reason: why the fail-safe stop started (None while not stopping).
    """

    t: float
    tau_c: Array
    tau_rate: Array
    torque_coefficients: Array
    tau_no: Array
    disturbance: Array
    disturbance_rate: Array
    q: Array
    dq: Array
    u: Array
    u_no: Array
    h: Array
    phi: Array
    active: NDArray[np.bool_]
    corrected: NDArray[np.bool_]
    backend: str
    fell_back: bool
    relaxed: bool
    relaxation: float
    slack: Array
    recovering: NDArray[np.bool_]
    cycle_time_s: float
    qp_time_s: float
    estimation_time_s: float = 0.0
    row_names: list[str] = field(repr=False, default_factory=list)
    status: str = "ok"
    stop_reason: str | None = None

    @property
    def any_active(self) -> bool:
        """At least one constraint is active (Φ ≥ 0)."""
        return bool(self.active.any())


class Supervisor:
    """Invariance control of augmentation degree v (0 = plain) around a nominal controller.

    Args:
        robot: the robot model (Pinocchio).
        controller: nominal controller (τ_no and derivatives).
        constraints: constraint groups.
        obstacles: obstacles the constraints refer to (their motion models give their
            state when `step` is not told it).
        degree: augmentation degree v; 0 is the non-augmented supervisor.
        gains: k₀ … k_{v−1} of (12) [1/s]; default all 1.
        dt: control period [s] (integrates the augmentation chain).
        gamma: γ < 0 of every constraint that sets none.
        backend: QP backend name (see `invqp.available_backends()`).
        weight: "inverse_inertia" (the default, as in scene files: ‖·‖ of (7) weighted by
            M⁻¹, the correction is a Cartesian force along the contact normal) or
            "euclidean" (the paper's norm; None is the same). On arms with a light last
            link and no rotor inertia (the LWR4+ model) the Euclidean correction spins that
            link and the paper scene diverges at 500 Hz.
        implicit_nominal: discretise the augmented nominal input implicitly (see below).
        nominal_rate: where τ̇_no in (27) comes from (v = 1): "model" (analytic, along the
            motion the model predicts from τ_c) or "measured" (backward difference of τ_no
            over the last cycle: robust to a model the plant does not follow).
        lookahead: also activate a constraint whose Φ would reach 0 by the end of the cycle
            if the nominal input were applied over it (see below); False is the paper's
            policy (26) evaluated at the sampling instants only.
        observer: a disturbance estimator (`invqp.MomentumObserver`, `invqp.ExternalEstimate`)
            or None. Its τ̂_d enters every prediction of q̈ = M⁻¹(τ_c + τ̂_d − n) — row drifts,
            Φ, τ̇_no, the v ≥ 2 stencil, the delay prediction — for plain and augmented.
        disturbance_rate: also feed dτ̂_d/dt forward into the joint jerk (augmented).
        disturbance_margin: bound on the estimate's error |τ_d − τ̂_d| per joint [Nm]
            (scalar or n; None/0: none), e.g. the Coulomb friction the observer cannot
            follow through a stick-slip or a reversal. A row's h⁽ᵇ⁾ (b = r − v, where the
            torque enters) is then off by at most ε_i = |a_i|ᵀ margin: the plain supervisor
            asks h⁽ʳ⁾ ≤ γ − ε_i where (26) asks γ, the augmented one computes Φ with the
            worst case h⁽ᵇ⁾ + ε_i (activation; the bounds of (26) are unchanged).
        stale_decay: k_s [1/s] (augmented, v = 1; None: off, the paper's (27)): the part of
            e = τ_c − τ_no that neither a state row nor the nominal's task can use decays at
            k_s instead of k₀. With P the M⁻¹-orthogonal projector onto span{M a_i} of
            every row on the state (relative degree r > v: not torque or torque-rate rows)
            and the controller's `task_directions` (Jᵀ of a Cartesian impedance's frame),
            (27) becomes u_no = τ̇_no − k₀ P e − k_s (I − P) e. The correction (7) is a
            Cartesian force along the contact normal at the configuration it was made; e
            integrates it over past Jacobians, and what is left outside P is a joint torque
            no row watches and the nominal does not hold (a stretched Cartesian spring near
            the stretched elbow has negative stiffness along the self-motion: the wrist
            runaways of docs/reliability.md). a_iᵀ(I − P) = 0: no state row's h⁽ʳ⁾ moves by
            the faster decay. The implicit step uses the same split.
        recovery_rate: λ [1/s] of the return from inside (h > 0), beyond (26) which only
            stops h from growing: such a row also gets h⁽ʳ⁾ ≤ −Σ_k C(r,k) λ^(r−k) h̃⁽ᵏ⁾,
            the critically damped return (s + λ)^r h̃ = 0 of h̃ = h + RECOVERY_DEPTH, so h
            crosses back below 0 (from 5 cm inside, within 2 s at λ = 3 1/s). 0: off.
        sensing: how (q, q̇) are measured (`invqp.Sensing`); default: the true current state.
        compensate_sensing: pair the observer with torques of the measurements' age and
            filtering, and predict the state to the current time (see `invqp.estimation.sensing`).
            False: use the measurement as if it were the current state.
        stop_speed: a joint faster than this multiple of its URDF velocity limit means the
            state is beyond recovery and starts the fail-safe stop (None: never; joints
            without a limit are not watched).
        braking_rate: λ [1/s] of the fail-safe stop's deceleration (`invqp.supervisor.fail_safe`).
        drive_limits: what a drive delivers bounds every correction: without a TorqueConstraint
            constraint, the URDF's efforts are added as one ("drive_torque", on the joints
            with an effort > 0); augmented, without a TorqueRateConstraint, a torque rate of
            DEFAULT_STOP_TORQUE_RATE ("drive_torque_rate"). A set of rows that only an
            impossible torque meets (two nearly opposed rows, a squeeze) is then relaxed by
            priority, and reported, instead of solved by kilonewton-metres.

    Fail-safe stop: when the corrective QP fails, the hard rows contradict each other, a
    computation of the cycle fails numerically, or a joint exceeds `stop_speed`, the
    supervisor does not pass the nominal torque through: it brakes the arm by inertia-scaled
    damping with gravity held, then holds it (stop category 2,
    `invqp.supervisor.fail_safe`), within the torque limits of its TorqueConstraint rows (else
    the URDF's efforts) and the rate of its
    TorqueRateConstraint rows (else DEFAULT_STOP_TORQUE_RATE, 1e4 Nm/s). The report's status is
    "failed" on the cycle it starts and "stopping" after; `stopped`, `stop_reason`,
    `stopped_at` say so, and `reset()` ends the stop.

    Sampled data: (26) switches when Φ ≥ 0 at a sample, but between samples the nominal
    input acts for a whole cycle: at the boundary an impedance spring can build up ḣ for
    2 ms and the recovery at γ then overshoots. With lookahead the derivatives are shifted
    one period ahead, h⁽ʲ⁾(t + Δt) = Σ_{i≥j} h⁽ⁱ⁾Δtⁱ⁻ʲ/(i−j)! with h⁽ʳ⁾ = z_no, and the
    policy (26) is evaluated with Φ_s = max(Φ(t), Φ(t + Δt)) in place of Φ(t) and the
    derivatives at t: a row is active when Φ_s ≥ 0, its bound is min(z_no, γ) while a lower
    derivative at t points outward (set IV), else min(z_no, 0). Rows of degree 1 (speeds
    plain, torques augmented) get ḣ ≤ −h/Δt instead where h < 0, max((26), −h/Δt) where
    h ≥ 0, not pinned at z_no (`invariance.lookahead_policy`); one that the correction
    itself pushes across joins the QP (`_pushed_rows`). `StepReport.phi` is Φ(t).

    Discrete time (augmented): with damping in the nominal controller, τ̇_no depends on q̈
    and so on τ_c: u_no = c − S τ_c with S = k₀I − (∂τ̇_no/∂q̈) M⁻¹, a fast stable pole
    (D_C/Λ ≈ 10³ 1/s for the LWR4+ wrist) that explicit integration at 500 Hz makes
    unstable. With implicit_nominal, u_no ← (I + Δt S)⁻¹ u_no: the implicit-Euler step of
    (27), which tends to (27) as Δt → 0 (v = 1; for v > 1 the last gain is used). With
    nominal_rate = "measured" τ̇_no does not depend on τ_c through the model: S = k I.

    The chain (22) advances by its exact Taylor step under a constant u over the cycle, and
    `StepReport.torque_coefficients` is the same polynomial: a plant that applies it (the
    MuJoCo plant does, exactly on average over each substep) follows the chain.
    """

    def __init__(
        self,
        robot: RobotModel,
        controller: NominalController,
        constraints: Sequence[Constraint],
        obstacles: Sequence[Obstacle] = (),
        degree: int = 0,
        gains: Sequence[float] | None = None,
        dt: float = 0.002,
        gamma: float = -1.0,
        backend: str = "daqp",
        weight: str | None = "inverse_inertia",
        implicit_nominal: bool = True,
        lookahead: bool = True,
        nominal_rate: str = "model",
        observer: DisturbanceEstimator | None = None,
        disturbance_rate: bool = True,
        disturbance_margin: float | Sequence[float] | None = None,
        recovery_rate: float = 3.0,
        stale_decay: float | None = STALE_DECAY,
        sensing: Sensing | None = None,
        compensate_sensing: bool = True,
        stop_speed: float | None = 1.5,
        braking_rate: float = 10.0,
        drive_limits: bool = True,
    ) -> None:
        self.robot = robot
        self.degree = check_degree(degree)
        v = self.degree
        k = np.ones(v) if gains is None else np.asarray(gains, dtype=float)
        if k.shape != (v,) or not np.isfinite(k).all() or np.any(k <= 0):
            raise InvalidInput("gains", gains, f"{v} augmentation gains k_j > 0 [1/s]")
        self.gains = k
        if not (np.isfinite(dt) and dt > 0):
            raise InvalidInput("dt", dt, "a control period > 0 [s]")
        self.dt = float(dt)
        self.gamma = validate_gamma(gamma)
        if weight not in WEIGHTS:
            raise InvalidInput("weight", weight, "'inverse_inertia', 'euclidean' or None")
        self.weight = "euclidean" if weight is None else weight
        self.implicit_nominal = bool(implicit_nominal)
        self.lookahead = bool(lookahead)
        if nominal_rate not in ("model", "measured") or (
            nominal_rate == "measured" and self.degree != 1
        ):
            raise InvalidInput(
                "nominal_rate", nominal_rate, "'model', or 'measured' with augmentation degree 1"
            )
        self.nominal_rate = nominal_rate
        if observer is not None and not isinstance(observer, DisturbanceEstimator):
            raise InvalidInput(
                "observer", type(observer).__name__, "None or an invqp DisturbanceEstimator"
            )
        self.observer = observer
        self.disturbance_rate = bool(disturbance_rate)
        self.disturbance_margin = (
            None
            if disturbance_margin is None
            else check_gains(disturbance_margin, robot.n, "disturbance_margin", allow_zero=True)
        )
        if self.disturbance_margin is not None and not self.disturbance_margin.any():
            self.disturbance_margin = None
        sensing = Sensing() if sensing is None else sensing
        if not isinstance(sensing, Sensing):
            raise InvalidInput("sensing", type(sensing).__name__, "None or an invqp.Sensing")
        self.sensing = sensing
        self.compensate_sensing = bool(compensate_sensing)
        self._compensator = SensingCompensator(
            robot, sensing if self.compensate_sensing else Sensing(), self.dt
        )
        if not (np.isfinite(recovery_rate) and recovery_rate >= 0):
            raise InvalidInput("recovery_rate", recovery_rate, "a rate >= 0 [1/s] (0: off)")
        self.recovery_rate = float(recovery_rate)
        if stale_decay is not None and not (math.isfinite(stale_decay) and stale_decay > 0):
            raise InvalidInput("stale_decay", stale_decay, "None or a rate > 0 [1/s]")
        # v ≥ 2 and a measured τ̇_no keep the paper's decay of (12)
        self.stale_decay = (
            None
            if stale_decay is None or self.degree != 1 or nominal_rate != "model"
            else float(stale_decay)
        )
        lam = self.recovery_rate
        # (s + λ)^r = Σ_k C(r, k) λ^(r−k) s^k: coefficients of h, …, h^(r−1) per degree r
        self._recovery = {
            r: np.array([math.comb(r, j) * lam ** (r - j) for j in range(r)]) for r in range(1, 8)
        }
        self._last_dyn: Dynamics | None = None
        self._tau_d: Array | None = None  # this cycle's τ̂_d and dτ̂_d/dt (None: none)
        self._tau_d_rate: Array | None = None
        self._prev_nominal: tuple[float, Array] | None = None
        self._stale_cache: tuple[int, Array, Array] | None = None  # (rows, P, P M)
        self._stale_cycle = 0
        self._states_from_models = True
        self._eye = np.eye(robot.n)
        if self.degree >= 2:
            points, weights = _stencil(self.degree - 1, FLOW_STEP)
            # the centre last: the controller's cached terms are then those of (q, q̇)
            order = sorted(range(len(points)), key=lambda i: points[i] == 0.0)
            self._stencil_points = [points[i] for i in order]
            self._stencil_weights = weights[:, order]
        self._taylor = np.array([self.dt**i / math.factorial(i) for i in range(8)])
        self.controller = controller
        controller.bind(robot)
        if controller.max_order < min(v, 1):
            raise InvalidInput("controller", type(controller).__name__, "a first derivative")
        names = [o.name for o in obstacles]
        if len(set(names)) != len(names):
            raise InvalidInput("obstacles", names, "unique obstacle names")
        self.obstacles = {o.name: o for o in obstacles}
        self._obstacle_table = ObstacleTable(list(self.obstacles.values()))
        self.constraints = list(constraints) + (
            self._drive_limits(robot, constraints, self.degree) if drive_limits else []
        )
        for c in self.constraints:
            c.bind(robot, self.obstacles)
        self.frame_ids = sorted({f for c in self.constraints for f in c.frames})
        self.frame_rows = {f: i for i, f in enumerate(self.frame_ids)}
        self._frame_table = robot.frame_table(self.frame_ids)
        self.row_names = [nm for c in self.constraints for nm in c.row_names]
        sizes = [c.size for c in self.constraints]
        self.rows = len(self.row_names)
        self._slices = np.cumsum([0, *sizes])
        self._gamma_rows = np.concatenate(
            [np.full(c.size, self.gamma if c.gamma is None else c.gamma) for c in self.constraints]
            or [np.zeros(0)]
        )
        self._priority_rows = np.concatenate(
            [np.full(c.size, c.priority, dtype=int) for c in self.constraints] or [np.zeros(0, int)]
        )
        # (constraint, relative degree seen by u, its rows)
        self._rows_of = [
            (i, c.relative_degree(v), slice(int(self._slices[i]), int(self._slices[i + 1])))
            for i, c in enumerate(self.constraints)
        ]
        self._input_rows = any(r == 0 for _, r, _ in self._rows_of)
        # plain: the torque itself jumps, so a relaxation must not buy slack with torque
        self.qp = CorrectiveQP(robot.n, backend=backend, soften_conflicts=self.degree == 0)
        self.backend = backend  # the QP backend's name
        self._chain: Array | None = None  # τ_c, …, τ_c⁽ᵛ⁻¹⁾ (augmented)
        self._previous_torque: Array | None = None  # plain: the last cycle's torque
        #: why the last (re)start of the chain could not be made safe (empty: it was)
        self.start_warnings: list[str] = []
        self._stop = self._build_stop(stop_speed, braking_rate)
        self.drive_limits = bool(drive_limits)
        self._step = self._drive_rates(robot) * self.dt  # plain: the relaxed torque step [Nm]

    def _drive_limits(
        self, robot: RobotModel, constraints: Sequence[Constraint], degree: int
    ) -> list[Constraint]:
        """The drive's limits the constraints do not already state (see `drive_limits`)."""
        out: list[Constraint] = []
        effort = robot.effort_limit
        joints = [j for j, e in zip(robot.joint_names, effort, strict=True) if 0 < e < np.inf]
        if joints and not any(isinstance(c, TorqueConstraint) for c in constraints):
            out.append(TorqueConstraint(joints, name="drive_torque"))
        if degree and not any(isinstance(c, TorqueRateConstraint) for c in constraints):
            out.append(
                TorqueRateConstraint(self._drive_rates(robot).tolist(), name="drive_torque_rate")
            )
        return out

    def _drive_rates(self, robot: RobotModel) -> Array:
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
        ramp = 2.0 if self.degree else 1.0
        by_inertia = ramp * DRIVE_SPEED_STEP * speed / (minv_diag * self.dt**2)
        return np.minimum(DEFAULT_STOP_TORQUE_RATE, by_inertia)

    def _build_stop(self, stop_speed: float | None, braking_rate: float) -> FailSafeStop:
        """The fail-safe stop within the torque and torque-rate limits of the constraints
        (the tightest per joint), else the URDF's efforts and DEFAULT_STOP_TORQUE_RATE."""
        robot = self.robot
        if stop_speed is not None and not (math.isfinite(stop_speed) and stop_speed > 0):
            raise InvalidInput(
                "stop_speed", stop_speed, "a factor > 0 of the velocity limits, or None"
            )
        limit = robot.velocity_limit
        watched = np.isfinite(limit) & (limit > 0)
        self.stop_speed = None if stop_speed is None else float(stop_speed)
        self._stop_speed = (
            None
            if stop_speed is None or not watched.any()
            else np.where(watched, stop_speed * np.where(watched, limit, 1.0), np.inf)
        )
        effort = robot.effort_limit
        max_torque = np.where(np.isfinite(effort) & (effort > 0), effort, np.inf)
        max_rate = np.full(robot.n, DEFAULT_STOP_TORQUE_RATE)
        for c in self.constraints:
            if isinstance(c, TorqueConstraint | TorqueRateConstraint):
                bound = np.abs(c.offset)  # h = ±x + offset: |offset| is the limit
                target = max_torque if isinstance(c, TorqueConstraint) else max_rate
                np.minimum.at(target, c.rows_index, bound)
        return FailSafeStop(robot, self.dt, braking_rate, max_torque=max_torque, max_rate=max_rate)

    @property
    def stopped(self) -> bool:
        """The fail-safe stop is under way (until `reset()`)."""
        return self._stop.active

    @property
    def stop_reason(self) -> str | None:
        """Why the fail-safe stop started (None: no stop)."""
        return self._stop.reason

    @property
    def stopped_at(self) -> float | None:
        """Time the fail-safe stop started [s] (None: no stop)."""
        return self._stop.started_at

    # ------------------------------------------------------------------------------------
    def departures(self) -> list[str]:
        """Which of this supervisor's settings depart from the paper's method (one line each;
        empty: the paper's (7), (23)-(26), (27) as printed, with the corrected set (II))."""
        out = []
        if self.lookahead:
            out.append("lookahead: a row is also activated when Φ(t + Δt) ≥ 0 (sampled data)")
        if self.augmented and self.implicit_nominal:
            out.append("implicit_nominal: implicit-Euler step of (27) (stiff damping terms)")
        if self.augmented and self.nominal_rate == "measured":
            out.append("nominal_rate = measured: τ̇_no as a backward difference")
        if self.weight == "inverse_inertia":
            out.append("weight = inverse_inertia: the QP norm of (7) is weighted by M⁻¹")
        if self.observer is not None:
            out.append(f"observer: {type(self.observer).__name__} (τ̂_d in every q̈ prediction)")
        if self.compensate_sensing and not self.sensing.ideal:
            out.append(f"sensing compensated: {self.sensing}")
        if self.recovery_rate:
            out.append(f"recovery_rate = {self.recovery_rate} 1/s: rows inside are driven out")
        if self.augmented and self.stale_decay is not None:
            out.append(
                f"stale_decay = {self.stale_decay} 1/s: τ_c − τ_no outside the rows and the "
                "nominal's task returns to τ_no faster than k₀"
            )
        if self.disturbance_margin is not None:
            out.append(f"disturbance_margin [Nm]: {self.disturbance_margin.tolist()}")
        return out

    @property
    def has_input_rows(self) -> bool:
        """Some rows bound the torque itself (relative degree 0 for the plain supervisor)."""
        return any(c.relative_degree(0) == 0 for c in self.constraints)

    @property
    def augmented(self) -> bool:
        return self.degree > 0

    def reset(self, tau_c: Array | None = None) -> None:
        """Forget the augmentation state; the next step starts the chain inside the
        augmented safe set (τ_c nearest τ_no with Φ(0) ≤ 0 for every row where a torque
        can do it, see `start_warnings`), or from `tau_c` [Nm] as given."""
        self._chain = None
        self._prev_nominal = None
        self._stale_cache = None
        self._stop.reset()
        self._compensator.reset()
        self._last_dyn = None
        self._previous_torque = None
        if self.observer is not None:
            self.observer.reset()
        if tau_c is not None:
            tau = self.robot.check_configuration(tau_c, "tau_c")
            self._chain = np.zeros((self.degree, self.robot.n))
            if self.degree:
                self._chain[0] = tau

    def values(
        self,
        t: float,
        q: Array,
        dq: Array,
        obstacles: Mapping[str, ObstacleState] | None = None,
        tau: Array | None = None,
        previous_tau: Array | None = None,
    ) -> Array:
        """h of every row at (t, q, q̇) without supervising, in each row's unit: e.g. the
        true constraint values of a simulation whose supervisor sees noisy data. Rows on
        the torque itself (torque limits) need the applied torque `tau` [Nm] (else NaN);
        torque-rate rows also the torque applied one cycle before, `previous_tau` [Nm]
        (else they bound nothing)."""
        q = self.robot.check_configuration(q, "q")
        dq = self.robot.check_configuration(dq, "dq")
        states = self.obstacle_states(t) if obstacles is None else self._check_states(obstacles)
        dyn = self.robot.dynamics(q, dq)
        terms = self._terms(t, q, dq, dyn, np.zeros((0, self.robot.n)), states, 0, previous_tau)
        if tau is not None:
            tau = self.robot.check_configuration(tau, "tau")
        out = []
        for tm in terms:
            if tm.derivatives.shape[1]:
                out.append(tm.derivatives[:, 0])
            elif tau is not None:
                out.append(tm.rows @ tau + tm.drifts)
            else:
                out.append(np.full(len(tm.drifts), np.nan))
        return np.concatenate(out) if out else np.zeros(0)

    def _measured_rate(self, t: float, tau_no: Array, model_rate: Array) -> Array:
        """τ̇_no as the backward difference of the nominal torque of the measured states
        (the model's rate on the first cycle and after a gap in time)."""
        prev = self._prev_nominal
        self._prev_nominal = (t, tau_no.copy())
        if prev is None or not 0.0 < t - prev[0] <= 1.5 * self.dt:
            return model_rate
        return (tau_no - prev[1]) / (t - prev[0])

    def obstacle_states(self, t: float) -> ObstacleStates:
        """Every obstacle's state at t from its motion model (batched by motion type)."""
        return self._obstacle_table.at(t)

    def record_applied(self, coefficients: Array) -> None:
        """The plant received another torque over the last cycle than the one `step`
        returned (a monitoring run that applies τ_no, a drive that clipped): τ(s) =
        Σ c_j s^j/j! [Nm/sʲ], (m, n). Keeps the observer and the delay prediction right."""
        c = np.atleast_2d(np.asarray(coefficients, dtype=float))
        if c.ndim != 2 or c.shape[1] != self.robot.n or not np.isfinite(c).all():
            raise InvalidInput("coefficients", c.shape, f"finite (m, {self.robot.n}) torques")
        if self._last_dyn is None:
            raise InvalidInput("record_applied", None, "a call after step()")
        if self._keeps_history:
            mean = ramp_mean(c, self.dt)
            self._compensator.replace_last(c, self._acceleration(self._last_dyn, mean))
        if self.degree == 0:
            self._previous_torque = c[0].copy()

    def _safe_start(
        self,
        t: float,
        q: Array,
        dq: Array,
        states: Mapping[str, ObstacleState],
        tau_d: Array | None,
    ) -> Array:
        """τ_c(0) for a new chain: the torque nearest τ_no (in the QP's norm) with every
        row's Φ(0) ≤ 0 where a torque can achieve it.

        At degree 0 each row's h⁽ᵇ⁾ (b = r − v, where the torque enters) is affine in τ_c,
        h⁽ᵇ⁾ = aᵀτ_c + c, and Φ of the augmented row, with h⁽ᵇ⁾ as its last derivative, is
        non-decreasing in it: bisection gives the largest admissible h⁽ᵇ⁾, and one QP on τ_c
        meets all rows. Rows that no h⁽ᵇ⁾ can bring to Φ ≤ 0 (a start inside the set) are
        left out and named in `start_warnings`."""
        tau_no = self.controller.torques(t, q, dq, None, 0)[0]
        self.start_warnings = []
        if not self.rows:
            return tau_no
        dyn = self.robot.dynamics(q, dq, disturbance=tau_d)
        terms = self._terms(t, q, dq, dyn, np.zeros((0, self.robot.n)), states, 0)
        rows, bounds, prio, bad = [], [], [], []
        for i, (tm, c) in enumerate(zip(terms, self.constraints, strict=True)):
            d, g = tm.derivatives, self._gamma_rows[self._slices[i] : self._slices[i + 1]]
            if not math.isfinite(d.sum() + tm.rows.sum() + tm.drifts.sum()):
                raise NumericalFailure(c.name, tm, "finite terms")
            x = tm.rows @ tau_no + tm.drifts
            top = _largest_admissible(d, x, g)
            ok = np.isfinite(top)
            for j in np.nonzero(~ok)[0]:
                bad.append(c.row_names[j])
            rows.append(tm.rows[ok])
            bounds.append(top[ok] - tm.drifts[ok])
            prio.append(np.full(int(ok.sum()), c.priority, dtype=int))
        G = np.vstack(rows)
        if self.weight == "inverse_inertia":
            self.qp.set_inertia_weight(dyn.Minv, dyn.M)
        sol = self.qp.solve(tau_no, G, np.concatenate(bounds), np.concatenate(prio))
        if bad:
            self.start_warnings.append(
                f"start outside the augmented safe set: no torque gives Φ(0) ≤ 0 for "
                f"{', '.join(bad)}"
            )
        if sol.relaxed:
            self.start_warnings.append(
                f"safe start relaxed (largest slack {sol.relaxation:.3g}): Φ(0) > 0 remains"
            )
        return np.asarray(sol.u, dtype=float)

    @staticmethod
    def _acceleration(dyn: Dynamics, mean_torque: Array) -> Array:
        """Mean joint acceleration [rad/s²] the model predicts under a torque polynomial of
        mean `mean_torque` [Nm] over the cycle (q̈ is affine in τ)."""
        return dyn.Minv @ (mean_torque - dyn.nle)

    @property
    def _keeps_history(self) -> bool:
        """The torque history is read by an observer or a non-ideal sensing compensation."""
        return self.observer is not None or not self._compensator.sensing.ideal

    def _push_applied(self, dyn: Dynamics, coefficients: Array) -> None:
        """Record the torque polynomial of this cycle for the observer and the sensing
        compensation; the mean torque is computed once, the acceleration only if read."""
        comp = self._compensator
        mean = ramp_mean(coefficients, self.dt)
        accel = self._acceleration(dyn, mean) if comp.needs_acceleration else None
        comp.push(coefficients, accel, mean)

    def _disturbance(
        self, t: float, q: Array, dq: Array, given: Array | DisturbanceEstimate | None
    ) -> DisturbanceEstimate | None:
        """τ̂_d from the caller (this cycle), else from the observer, else None."""
        n = self.robot.n
        if given is not None:
            if isinstance(given, DisturbanceEstimate):
                tau_d, rate = given
            else:
                tau_d, rate = given, np.zeros(n)
            tau_d = self.robot.check_configuration(tau_d, "disturbance")
            rate = self.robot.check_configuration(rate, "disturbance rate")
            return DisturbanceEstimate(tau_d, rate)
        if self.observer is None:
            return None
        comp = self._compensator
        tau = comp.applied_torque() if self.observer.estimates_state else comp.observer_torque()
        est = self.observer.update(t, q, dq, tau)
        if not math.isfinite(est.torque.dot(est.torque) + est.rate.dot(est.rate)):
            raise NumericalFailure("observer", est, "a finite disturbance estimate")
        return est

    def step(
        self,
        t: float,
        q: Array,
        dq: Array,
        obstacles: Mapping[str, ObstacleState] | None = None,
        disturbance: Array | DisturbanceEstimate | None = None,
    ) -> tuple[Array, StepReport]:
        """One control cycle: the torque to apply [Nm] and what the supervisor did.

        Args:
            t: time [s].
            q, dq: measured joint positions [rad] and velocities [rad/s].
            obstacles: obstacle states (name → ObstacleState); None → motion models.
            disturbance: τ̂_d [Nm] (or a DisturbanceEstimate with its rate) for this cycle,
                e.g. the arm's own external-torque estimate; it replaces the observer's.

        For the augmented supervisor the returned τ_c is the value at the start of the
        cycle; inside the cycle the plant should apply the polynomial
        report.torque_coefficients (for v = 1: τ_c + (t' − t) · report.tau_rate).
        """
        start = time.perf_counter()
        q, dq = self.robot.check_state(q, dq)
        self._states_from_models = obstacles is None
        states = self.obstacle_states(t) if obstacles is None else self._check_states(obstacles)
        reason = None if self._stop.active else self._beyond_recovery(dq)
        estimate: _Estimate | None = None
        try:
            estimate = self._estimate(t, q, dq, disturbance)
            if reason is None and not self._stop.active:
                return self._supervise(start, t, states, estimate)
        except _StopRequest as request:
            reason = request.reason
        except NumericalFailure as exc:
            reason = f"numerical failure: {exc}"
        status = "stopping"
        if not self._stop.active:
            assert reason is not None
            self._stop.trigger(t, reason)
            status = "failed"
        if estimate is None:  # the estimation itself failed: the measurement as it is
            estimate = _Estimate(q, dq, None, 0.0)
        return self._stopping(start, t, estimate, status)

    def _estimate(
        self, t: float, q: Array, dq: Array, disturbance: Array | DisturbanceEstimate | None
    ) -> _Estimate:
        """τ̂_d and the state the cycle is computed at (observer state, sensing prediction)."""
        t_est = time.perf_counter()
        est = self._disturbance(t, q, dq, disturbance)
        tau_d = None if est is None else est.torque
        self._tau_d = tau_d
        self._tau_d_rate = None if est is None or not self.disturbance_rate else est.rate
        observed = self.observer is not None and self.observer.estimates_state
        if observed:
            q, dq = self.observer.state  # type: ignore[union-attr]
        q, dq = self._compensator.predict(q, dq, tau_d, velocity_lag=not observed)
        return _Estimate(q, dq, est, time.perf_counter() - t_est)

    def _beyond_recovery(self, dq: Array) -> str | None:
        """Why the measured state is beyond recovery (a joint faster than stop_speed × its
        velocity limit), or None."""
        limit = self._stop_speed
        if limit is None:
            return None
        over = np.abs(dq) > limit
        if not over.any():
            return None
        j = int(np.argmax(np.abs(dq) / limit))
        return (
            f"state beyond recovery: joint {self.robot.joint_names[j]} at {dq[j]:.3g} rad/s, "
            f"beyond {self.stop_speed:g} × its velocity limit ({limit[j]:.3g} rad/s)"
        )

    def _supervise(
        self, start: float, t: float, states: Mapping[str, ObstacleState], estimate: _Estimate
    ) -> tuple[Array, StepReport]:
        """The invariance-control cycle at the estimated state (raises _StopRequest when no
        safe torque is found, before anything of the cycle is committed)."""
        robot, v = self.robot, self.degree
        q, dq, est, estimation_time = estimate
        tau_d = None if est is None else est.torque
        if v == 0:
            dyn = robot.dynamics(q, dq, disturbance=tau_d)
            nominal = self.controller.torques(t, q, dq, None, 0)
            chain = np.zeros((0, robot.n))
            all_terms = self._terms(t, q, dq, dyn, chain, states, 0, self._previous_torque)
        else:
            if self._chain is None:
                self._chain = np.zeros((v, robot.n))
                self._chain[0] = self._safe_start(t, q, dq, states, tau_d)
            chain = self._chain
            dyn = robot.dynamics(
                q, dq, chain[0], True, disturbance=tau_d, disturbance_rate=self._tau_d_rate
            )
            if v == 1:
                nominal = self.controller.torques(t, q, dq, dyn.ddq, 1)
                if self.nominal_rate == "measured":
                    nominal[1] = self._measured_rate(t, nominal[0], nominal[1])
                all_terms = self._terms(t, q, dq, dyn, chain, states, 1)
            else:
                nominal, all_terms = self._higher_degree(t, q, dq, dyn, chain, states)
        u_no = nominal[v] if v else nominal[0]
        split = (
            self._split_nominal(q, dq, dyn, chain[0] - nominal[0], u_no, all_terms)
            if v and self.stale_decay is not None
            else None
        )
        if split is not None:
            u_no = split
        elif v:
            u_no = u_no - self.gains @ (chain - nominal[:v])  # (12)
            if self.implicit_nominal and self.nominal_rate == "measured":
                u_no = u_no / (1.0 + self.dt * self.gains[-1])  # S = k I
            elif self.implicit_nominal:
                gain = self.controller.acceleration_gain(q, dq)
                # I + Δt S = (1 + Δt k) I − Δt (∂τ̇_no/∂q̈) M⁻¹
                u_no = self._implicit_step(gain, dyn.Minv, u_no)

        K, n = self.rows, robot.n
        A = np.empty((K, n))
        z_nom = np.empty(K)
        h = np.empty(K)
        phi = np.empty(K)
        active = np.empty(K, bool)
        z_c = np.empty(K)
        z_pol = np.empty(K)  # z_c of (26)
        recovering = np.zeros(K, bool)
        # bounds on u itself (r = 0): always in the QP, hard, never relaxed
        input_rows = np.zeros(K, bool) if self._input_rows else _NO_ROWS
        margin = self.disturbance_margin
        kernel = kernels.fast()
        pushable = []  # rows of degree 1 a correction may push across (see _pushed_rows)
        for i, r, sl in self._rows_of:
            tm = all_terms[i]
            A[sl] = tm.rows
            z_no = z_nom[sl] = tm.rows @ u_no + tm.drifts
            g = self._gamma_rows[sl]
            d = tm.derivatives
            # worst effect of a τ_d error within ±margin on h^(b), b = r − v (b = 0: torque
            # rows, which no disturbance reaches); the torque enters h^(b) through a_i
            eps = np.abs(tm.rows) @ margin if margin is not None and r > v else None
            if r == 0:
                h[sl] = phi[sl] = z_no
            else:
                if kernel is None and not math.isfinite(d.sum() + z_no.sum()):  # else: kernel
                    raise NumericalFailure(f"{self.constraints[i].name}", d, "finite terms")
                h[sl] = d[:, 0]
                if eps is not None and v:
                    d = d.copy()
                    d[:, r - v] += eps  # augmented: Φ of the worst case of h^(b)
            plain_margin = eps is not None and not v
            n_inside = None  # rows with h > 0, when the kernel counted them
            if r == 0:
                res = policy_rows(d, phi[sl], z_no, g)
            elif kernel is not None and r <= 3 and not plain_margin:
                res, n_inside = self._invariance_kernel(
                    kernel, d, tm.derivatives, z_no, g, phi[sl], active[sl], z_pol[sl]
                )
                if n_inside < 0:
                    raise NumericalFailure(f"{self.constraints[i].name}", d, "finite terms")
            else:
                if kernel is not None and r > 0 and not math.isfinite(d.sum() + z_no.sum()):
                    raise NumericalFailure(f"{self.constraints[i].name}", d, "finite terms")
                taylor = self._taylor[: r + 1] if self.lookahead else None
                # plain: the deceleration γ and the lookahead bound are asked with margin
                margin_r = eps if plain_margin else None
                phi[sl], res = lookahead_policy(d, tm.derivatives, z_no, g, taylor, margin_r)
            if self.recovery_rate and r > 0 and n_inside != 0:
                inside = tm.derivatives[:, 0] > 0.0
                if inside.any():  # (s + λ)^r h̃ = 0 with h̃ = h + RECOVERY_DEPTH
                    shifted = tm.derivatives.copy()
                    shifted[:, 0] += RECOVERY_DEPTH
                    ret = -(shifted @ self._recovery[r])
                    res = res._replace(z_c=np.where(inside, np.minimum(res.z_c, ret), res.z_c))
                    recovering[sl] = inside
            if r == 1 and self.lookahead:  # h of Φ (with the margins), plain margin, terms
                pushable.append((sl, d[:, 0], eps if plain_margin else None, tm))
            active[sl] = res.active
            z_pol[sl] = res.z_c
            z_c[sl] = res.z_c - tm.drifts  # the bound on a_iᵀu
            if r == 0:  # a bound on the input itself holds whatever the other rows do
                z_c[sl] = -tm.drifts  # h = aᵀu + b ≤ 0
                input_rows[sl] = True
        in_qp = active | input_rows if self._input_rows else active  # the rows given to the QP
        if self.weight == "inverse_inertia":
            self.qp.set_inertia_weight(dyn.Minv, dyn.M)
        if v == 0 and self.drive_limits:  # a relaxation steps no light joint past its speed
            prev = self._previous_torque
            self.qp.relaxed_box = None if prev is None else (prev - self._step, prev + self._step)
        for round_ in range(PUSHED_ROUNDS + 1):
            G = A[in_qp]
            bound = z_c[in_qp]
            hard = input_rows[in_qp] if self._input_rows else None
            sol = self.qp.solve(u_no, G, bound, self._priority_rows[in_qp], hard=hard)
            if round_ == PUSHED_ROUNDS or sol.backend == "nominal" or sol.relaxed:
                break
            pushed = self._pushed_rows(pushable, sol.u, active, z_pol, z_c)
            if pushed is None:
                break
            in_qp = in_qp | pushed
        if sol.status == "failed":
            raise _StopRequest(self._failure_reason(u_no, G, bound, hard, np.nonzero(in_qp)[0]))
        u = sol.u
        # rows on the input itself: report their value at the input applied
        if self._input_rows:
            h[input_rows] = z_nom[input_rows] + A[input_rows] @ (u - u_no)
        slack = np.zeros(K)
        if sol.relaxed and sol.slack is not None:
            slack[in_qp] = sol.slack
        corrected = active & (z_nom > z_pol + 1e-12)
        if v == 0:
            tau_c, tau_rate = u, np.zeros(n)
            coefficients = u[None].copy()
        else:
            tau_c = chain[0].copy()
            tau_rate = chain[1] if v > 1 else u
            # integrator chain (22) under u held over the cycle, exactly:
            # τ_c⁽ʲ⁾ ← Σ_i τ_c⁽ʲ⁺ⁱ⁾ Δtⁱ/i!, with τ_c⁽ᵛ⁾ = u
            coefficients = np.empty((v + 1, n))
            coefficients[:v] = chain
            coefficients[v] = u
            if v == 1:
                self._chain = (chain[0] + self.dt * u)[None]
            else:
                self._chain = np.array(
                    [self._taylor[: v + 1 - j] @ coefficients[j:] for j in range(v)]
                )
        if self._keeps_history:
            self._push_applied(dyn, coefficients)
        self._previous_torque = coefficients[0] if v == 0 else None
        self._last_dyn = dyn
        zeros = np.zeros(n)
        report = StepReport(
            t=t,
            tau_c=tau_c,
            tau_rate=np.array(tau_rate),
            torque_coefficients=coefficients,
            tau_no=nominal[0],
            disturbance=zeros if tau_d is None else tau_d,
            disturbance_rate=zeros if est is None else est.rate,
            q=q,
            dq=dq,
            u=u,
            u_no=u_no,
            h=h,
            phi=phi,
            active=active,
            corrected=corrected,
            backend=sol.backend,
            fell_back=sol.fell_back,
            relaxed=sol.relaxed,
            relaxation=sol.relaxation,
            slack=slack,
            recovering=recovering,
            cycle_time_s=time.perf_counter() - start,
            estimation_time_s=estimation_time,
            qp_time_s=sol.solve_time_s,
            row_names=self.row_names,
            status="relaxed" if sol.relaxed else "recovering" if recovering.any() else "ok",
        )
        return tau_c, report

    def _failure_reason(
        self,
        u_no: Array,
        G: Array,
        bound: Array,
        hard: NDArray[np.bool_] | None,
        rows_in_qp: NDArray[np.intp],
    ) -> str:
        """Why the QP failed: the hard rows alone admit no input, or the solvers failed
        (`rows_in_qp`: the supervisor's row of each QP row)."""
        if hard is not None and hard.any():
            alone = self.qp.solve(u_no, G[hard], bound[hard])
            if alone.status == "failed" or alone.relaxed:
                rows = [self.row_names[rows_in_qp[i]] for i in np.nonzero(hard)[0][:4]]
                return (
                    "the hard rows (bounds on the input itself) contradict each other: "
                    f"{', '.join(rows)}{' …' if hard.sum() > 4 else ''}"
                )
        return "the corrective QP failed, also relaxed (every backend and weighting)"

    def _stopping(
        self, start: float, t: float, estimate: _Estimate, status: str
    ) -> tuple[Array, StepReport]:
        """A cycle of the fail-safe stop: the torque moves, rate-limited, towards the braking
        (then holding) torque; augmented, as a ramp over the cycle, so it stays continuous.
        The rows' values are still computed for monitoring where they can be (NaN else)."""
        robot, v, n = self.robot, self.degree, self.robot.n
        q, dq, est, estimation_time = estimate
        M, g = robot.inertia(q), robot.gravity(q)
        if v and self._chain is not None:
            tau_now = self._chain[0].copy()
        elif self._previous_torque is not None:
            tau_now = self._previous_torque.copy()
        else:
            tau_now = g.copy()
        stop = self._stop
        tau_next = stop.next_torque(tau_now, stop.target(q, dq, M, g))
        coefficients = np.zeros((v + 1, n))
        if v == 0:
            tau_c, tau_rate = tau_next, np.zeros(n)
            coefficients[0] = tau_next
        else:
            tau_c, tau_rate = tau_now, (tau_next - tau_now) / self.dt
            coefficients[0], coefficients[1] = tau_now, tau_rate
            self._chain = np.zeros((v, n))
            self._chain[0] = tau_next
        try:
            tau_no = self.controller.torques(t, q, dq, None, 0)[0]
            h = self.values(t, q, dq, tau=tau_c, previous_tau=self._previous_torque)
        except (InvalidInput, FloatingPointError, np.linalg.LinAlgError):
            tau_no, h = np.full(n, np.nan), np.full(self.rows, np.nan)
        if self._keeps_history:
            self._push_applied(robot.dynamics(q, dq), coefficients)
        self._previous_torque = coefficients[0].copy() if v == 0 else None
        zeros, K = np.zeros(n), self.rows
        u = tau_c if v == 0 else tau_rate
        tau_d = zeros if est is None else est.torque
        report = StepReport(
            t=t,
            tau_c=tau_c,
            tau_rate=tau_rate,
            torque_coefficients=coefficients,
            tau_no=tau_no,
            disturbance=tau_d,
            disturbance_rate=zeros if est is None else est.rate,
            q=q,
            dq=dq,
            u=u,
            u_no=u.copy(),
            h=h,
            phi=np.full(K, np.nan),
            active=np.zeros(K, bool),
            corrected=np.zeros(K, bool),
            backend="fail_safe_stop",
            fell_back=False,
            relaxed=False,
            relaxation=0.0,
            slack=np.zeros(K),
            recovering=np.zeros(K, bool),
            cycle_time_s=time.perf_counter() - start,
            estimation_time_s=estimation_time,
            qp_time_s=0.0,
            row_names=self.row_names,
            status=status,
            stop_reason=stop.reason,
        )
        return tau_c, report

    def _terms(
        self,
        t: float,
        q: Array,
        dq: Array,
        dyn: Dynamics,
        chain: Array,
        states: Mapping[str, ObstacleState],
        degree: int,
        previous_torque: Array | None = None,
    ) -> list[ConstraintTerms]:
        """Every constraint's terms at augmentation degree 0 or 1 (exact); `previous_torque`:
        the torque applied over the last cycle (plain torque-rate rows)."""
        jet = joint_jet(q, dq, dyn, degree)
        frames = frame_jets(self.robot, self._frame_table, jet, degree)
        table = self._obstacle_table.of(states)
        ctx = CycleContext(
            t,
            degree,
            self.robot,
            jet,
            chain[:degree],
            table,
            frames,
            self.frame_rows,
            self.dt,
            previous_torque,
            table.jets,
            self._obstacle_table.rows,
        )
        return [c.terms(ctx) for c in self.constraints]

    def _higher_degree(
        self,
        t: float,
        q: Array,
        dq: Array,
        dyn: Dynamics,
        chain: Array,
        states: Mapping[str, ObstacleState],
    ) -> tuple[Array, list[ConstraintTerms]]:
        """Nominal derivatives and constraint terms for v ≥ 2 from the exact degree-1 terms.

        With H = h⁽ʳ⁰⁺¹⁾ = aᵀτ̇_c + b₁ exact at any state (degree 1), h⁽ʳ⁰⁺¹⁺ᵐ⁾ = dᵐH/dsᵐ
        along the drift flow (u = τ_c⁽ᵛ⁾ = 0), whose top derivative m = v − 1 is b_i, the
        row staying a_i. The derivatives along the flow come from a central stencil of
        half-width ε = FLOW_STEP over states shifted by their Taylor series (q to q⃛, the
        chain exactly); τ_no⁽¹⁺ᵐ⁾ likewise from τ̇_no. Exact to O(ε²) (≈1e-6 relative).
        """
        v, n = self.degree, self.robot.n
        jet = joint_jet(q, dq, dyn, 1)
        jerk = dyn.Minv @ chain[1] + jet.top_drift
        H: list[list[Array]] = []
        rates: list[Array] = []
        base_terms: list[ConstraintTerms] = []
        base_nominal = np.zeros((2, n))
        for s in self._stencil_points:
            if s == 0.0:
                qs, dqs, chs, dyn_s, st = q, dq, chain, dyn, states
            else:
                qs = q + s * dq + s**2 / 2 * dyn.ddq + s**3 / 6 * jerk
                dqs = dq + s * dyn.ddq + s**2 / 2 * jerk
                chs = np.array(
                    [
                        sum(chain[j + i] * s**i / math.factorial(i) for i in range(v - j))
                        for j in range(v)
                    ]
                )
                tau_d = None if self._tau_d is None else self._tau_d + s * self._rate_or_zero()
                dyn_s = self.robot.dynamics(
                    qs, dqs, chs[0], True, disturbance=tau_d, disturbance_rate=self._tau_d_rate
                )
                st = self._states_at(t, s, states)
            terms = self._terms(t + s, qs, dqs, dyn_s, chs, st, 1)
            nom = self.controller.torques(t + s, qs, dqs, dyn_s.ddq, 1)
            H.append([tm.rows @ chs[1] + tm.drifts for tm in terms])
            rates.append(nom[1])
            if s == 0.0:
                base_terms, base_nominal = terms, nom
        W = self._stencil_weights  # (v, points): d⁰ … d^(v−1)/dsᵐ
        nominal = np.empty((v + 1, n))
        nominal[:2] = base_nominal
        rate_derivs = W @ np.array(rates)
        nominal[2:] = rate_derivs[1:v]
        out = []
        for i, tm in enumerate(base_terms):
            Hi = np.array([H[p][i] for p in range(len(self._stencil_points))])  # (points, k)
            dH = W @ Hi  # (v, k)
            derivs = np.column_stack((tm.derivatives, dH[: v - 1].T))
            out.append(ConstraintTerms(derivs, tm.rows, dH[v - 1]))
        return nominal, out

    def _rate_or_zero(self) -> Array:
        return np.zeros(self.robot.n) if self._tau_d_rate is None else self._tau_d_rate

    def _states_at(
        self, t: float, s: float, states: Mapping[str, ObstacleState]
    ) -> Mapping[str, ObstacleState]:
        """Obstacle states s [s] later: from the motion models when they gave `states`
        (every derivative exact), else by the states' Taylor series with the jerk held."""
        if self._states_from_models:
            return self.obstacle_states(t + s)
        return _shifted_states(states, s)

    def _split_nominal(
        self,
        q: Array,
        dq: Array,
        dyn: Dynamics,
        e: Array,
        rate: Array,
        terms: Sequence[ConstraintTerms],
    ) -> Array | None:
        """(27) with the decay of e = τ_c − τ_no [Nm] split (see `stale_decay`), or None
        when the controller has no task directions (nothing is stale):
        u_no = τ̇_no − K_e e, K_e = k₀ P + k_s (I − P) [1/s], and with implicit_nominal its
        implicit-Euler step (I + Δt K_e − Δt (∂τ̇_no/∂q̈) M⁻¹) x = u_no [Nm/s]."""
        k0 = float(self.gains[-1])
        assert self.stale_decay is not None
        task = self.controller.task_directions(q)
        if task is None:  # the nominal holds every joint itself: nothing is stale
            return None
        P, PM = self._stale_projector(task, dyn, terms)
        ks = self.stale_decay
        u_no = rate - ks * e + (ks - k0) * (P @ e)
        if not self.implicit_nominal:
            return u_no
        # I + Δt K_e − Δt G M⁻¹ = (1 + Δt k_s) I − Δt (G + (k_s − k₀) P M) M⁻¹: the compiled
        # implicit step with the gain G + (k_s − k₀) P M
        gain = self.controller.acceleration_gain(q, dq) + (ks - k0) * PM
        return self._implicit_step(gain, dyn.Minv, u_no, 1.0 + self.dt * ks)

    def _stale_projector(
        self, task: Array, dyn: Dynamics, terms: Sequence[ConstraintTerms]
    ) -> tuple[Array, Array]:
        """P and P M of `stale_decay`, refreshed every STALE_REFRESH cycles (and after a
        reset). Any P keeps the rows safe (the QP enforces them whatever u_no is): P
        only shapes the nominal input, so one a few cycles old does no harm."""
        cache = self._stale_cache
        self._stale_cycle += 1
        if cache is not None and self._stale_cycle < STALE_REFRESH:  # the rows are fixed
            return cache[1], cache[2]
        self._stale_cycle = 0
        cols = [tm.rows for (_, r, _), tm in zip(self._rows_of, terms, strict=True) if r > 1]
        key = sum(len(c) for c in cols)
        # span{M a_i} of the state rows and the task's directions; P = B (Bᵀ M⁻¹ B)⁻¹ Bᵀ M⁻¹,
        # the Gram matrix regularised by 1e-10 of its trace: rows inside the task's span
        # (an end-effector's distance rows) make it singular, and add nothing to P
        B = np.hstack([task, *(dyn.M @ c.T for c in cols)]) if cols else task
        MB = dyn.Minv @ B
        gram = B.T @ MB
        gram[np.diag_indices_from(gram)] += 1e-10 * float(np.trace(gram)) + 1e-300
        chol, info = dpotrf(gram, lower=1)
        if info != 0:
            raise NumericalFailure("stale_decay projector", info, "a positive Gram matrix")
        coeff, _ = dpotrs(chol, MB.T, lower=1)  # (m, n): (Bᵀ M⁻¹ B)⁻¹ Bᵀ M⁻¹
        P = B @ coeff
        PM = P @ dyn.M
        self._stale_cache = (key, P, PM)
        return P, PM

    def _implicit_step(
        self, gain: Array, Minv: Array, u_no: Array, c: float | None = None
    ) -> Array:
        """Solve (c I − Δt gain M⁻¹) x = u_no, c = 1 + Δt k by default: compiled, or
        LAPACK's dgesv."""
        c = 1.0 + self.dt * self.gains[-1] if c is None else c
        kernel = kernels.fast()
        n = len(u_no)
        if kernel is None or n > 64:
            _, _, x, info = dgesv(c * self._eye - self.dt * (gain @ Minv), u_no)
            if info != 0 or not math.isfinite(float(x.dot(x))):
                raise NumericalFailure("implicit nominal step", info, _SINGULAR_STEP)
            return np.asarray(x)
        x = np.empty(n)
        try:  # the kernel raises ZeroDivisionError on a singular or non-finite result
            kernel.implicit_nominal(
                n, c, self.dt, _as_doubles(gain), _as_doubles(Minv), _as_doubles(u_no), x
            )
        except ZeroDivisionError as exc:
            raise NumericalFailure("implicit nominal step", str(exc), _SINGULAR_STEP) from exc
        return x

    def _invariance_kernel(
        self,
        kernel: ModuleType,
        d: Array,
        d_policy: Array,
        z_no: Array,
        g: Array,
        phi: Array,
        active: NDArray[np.bool_],
        z_c: Array,
    ) -> tuple[PolicyResult, int]:
        """Φ, the lookahead and the policy (26) of rows of degree r ≤ 3 in one compiled
        call, written into `phi`, `active` and `z_c` (contiguous (k,) arrays), and the
        number of rows with h > 0 (−1 when a derivative or z_no is not finite: nothing is
        written then); the NumPy reference is `invariance.lookahead_policy`."""
        k, r = d.shape
        inside: int = kernel.invariance_rows(
            k,
            r,
            self.lookahead,
            _as_doubles(d),
            _as_doubles(d_policy),
            _as_doubles(z_no),
            g,
            self._taylor[: r + 1],
            phi,
            active,
            z_c,
        )
        return PolicyResult(active, z_c), inside

    def _pushed_rows(
        self,
        groups: list[tuple[slice, Array, Array | None, ConstraintTerms]],
        u: Array,
        active: NDArray[np.bool_],
        z_pol: Array,
        z_c: Array,
    ) -> NDArray[np.bool_] | None:
        """Rows of degree 1 the correction itself pushes across: inactive under the nominal
        input, but the lookahead activates them under the corrected u (h + Δt ḣ ≥ 0 with
        ḣ = aᵀu + b). A correction for one row (a collision) can drive another (a light
        joint's speed) beyond its bound within the cycle; these rows are marked active,
        given the lookahead's bound ḣ ≤ −h/Δt (in z_pol and z_c), and returned for the
        QP to be solved again with them (None: no such row). Not for degree ≥ 2, whose
        lookahead bound (26) is stricter than one cycle needs: adding them made the
        augmented multi-obstacle scene infeasible (378 relaxed cycles, 1.9 mm)."""
        pushed = None
        dt = self.dt
        for sl, h, margin, tm in groups:
            z_u = tm.rows @ u
            z_u += tm.drifts
            new = h + dt * z_u >= 0.0  # Φ(t + Δt) ≥ 0 (r = 1: Φ = h)
            new &= ~active[sl]
            if new.any():
                pushed = np.zeros(len(active), bool) if pushed is None else pushed
                rows = np.arange(sl.start, sl.stop)[new]
                pushed[rows] = True
                bound = -h[new] / dt - (0.0 if margin is None else margin[new])
                z_pol[rows] = bound
                z_c[rows] = bound - tm.drifts[new]
        if pushed is not None:
            active |= pushed
        return pushed

    def _shift(self, d: Array, z_no: Array) -> Array:
        """Derivatives one period ahead under the nominal input (Taylor, exact for a
        constant h⁽ʳ⁾ = z_no)."""
        r = d.shape[1]
        full = np.column_stack((d, z_no))
        out = np.empty_like(d)
        for j in range(r):
            coeff = self._taylor[: r + 1 - j]
            out[:, j] = full[:, j:] @ coeff
        return out

    def _check_states(self, states: Mapping[str, ObstacleState]) -> Mapping[str, ObstacleState]:
        missing = [nm for nm in self.obstacles if nm not in states]
        if missing:
            raise InvalidInput("obstacles", sorted(states), f"a state for each of {missing}")
        for nm in self.obstacles:
            s = states[nm]
            if not all(np.isfinite(np.asarray(x)).all() for x in s):
                raise InvalidInput(f"obstacles.{nm}", s, "finite position and derivatives")
        return states


class _Estimate(NamedTuple):
    """The state a cycle is computed at [rad, rad/s], τ̂_d, and the time it took [s]."""

    q: Array
    dq: Array
    est: DisturbanceEstimate | None
    time_s: float


class _StopRequest(Exception):
    """Inside a cycle: no safe torque; the fail-safe stop takes over (reason: why)."""

    def __init__(self, reason: str) -> None:
        self.reason = reason
        super().__init__(reason)


_NO_ROWS = np.zeros(0, bool)  # the input-row mask of a supervisor without input rows
_NO_ROWS.setflags(write=False)

_SINGULAR_STEP = "a non-singular ((1 + Δt k) I − Δt ∂τ̇_no/∂q̈ M⁻¹): finite M⁻¹ and controller gain"


def _as_doubles(x: Array) -> Array:
    """x itself when it is a C-contiguous float64 array (the kernels' input), else a copy
    that is (a user's constraint may return float32 or integer terms)."""
    if x.dtype == np.float64 and x.flags.c_contiguous:
        return x
    return np.ascontiguousarray(x, dtype=np.float64)


def _largest_admissible(d: Array, x: Array, g: Array) -> Array:
    """Per row, the largest value X of the derivative appended to d with Φ([d, X]) ≤ 0,
    found by bisection (Φ is non-decreasing in its last derivative); +inf when any X is,
    NaN when none is (Φ > 0 however negative X)."""
    k = len(x)
    if d.shape[1] == 0:  # the row is the torque itself: Φ = X
        return np.zeros(k)
    scale = 1.0 + np.abs(x)
    lo, hi = x - 1e6 * scale, x + 1e6 * scale

    def phi(value: Array) -> Array:
        return phi_rows(np.column_stack((d, value)), g)

    out = np.full(k, np.nan)
    feasible = phi(lo) <= 0.0
    always = phi(hi) <= 0.0
    out[always] = np.inf
    todo = feasible & ~always
    a, b = lo.copy(), hi.copy()
    for _ in range(80):
        mid = 0.5 * (a + b)
        good = phi(mid) <= 0.0
        a = np.where(good, mid, a)
        b = np.where(good, b, mid)
    out[todo] = a[todo]
    return out


class PlainInvarianceControl(Supervisor):
    """The non-augmented supervisor (Fig. 1): u = τ_c, degree v = 0.

    The arguments are those of `Supervisor` (robot, controller, constraints, obstacles and
    the keywords), without `degree`: a plain supervisor has none (InvalidInput if given;
    use `AugmentedInvarianceControl` for v ≥ 1).
    """

    def __init__(
        self,
        robot: RobotModel,
        controller: NominalController,
        constraints: Sequence[Constraint],
        obstacles: Sequence[Obstacle] = (),
        **kwargs: object,
    ) -> None:
        if "degree" in kwargs:
            raise InvalidInput(
                "degree",
                kwargs["degree"],
                "no degree: PlainInvarianceControl is degree 0 (AugmentedInvarianceControl "
                "takes degree ≥ 1)",
            )
        super().__init__(robot, controller, constraints, obstacles, degree=0, **kwargs)  # type: ignore[arg-type]


class AugmentedInvarianceControl(Supervisor):
    """The augmented supervisor (Fig. 2) of degree v ≥ 1 (default 1): u = τ_c⁽ᵛ⁾, nominal
    input (12), augmentation gains k_j > 0 [1/s] (None: all 1). Other arguments:
    `Supervisor`'s. Degree 0 is refused (InvalidInput): that is `PlainInvarianceControl`."""

    def __init__(
        self,
        robot: RobotModel,
        controller: NominalController,
        constraints: Sequence[Constraint],
        obstacles: Sequence[Obstacle] = (),
        degree: int = 1,
        gains: Sequence[float] | None = None,
        **kwargs: object,
    ) -> None:
        if isinstance(degree, int | np.integer) and degree == 0:
            raise InvalidInput(
                "degree", degree, "an augmentation degree ≥ 1 (degree 0: PlainInvarianceControl)"
            )
        super().__init__(
            robot,
            controller,
            constraints,
            obstacles,
            degree=degree,
            gains=gains,
            **kwargs,  # type: ignore[arg-type]
        )
