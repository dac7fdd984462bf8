"""Plain and augmented invariance control on one mechanism: the `Supervisor`.

Every cycle (`Supervisor.step`): the state estimate (`estimate`), the constraints
linearised at relative degree r + v (`rows`), the nominal input — for v ≥ 1 that of the
integrator chain (12)/(27) (`augmentation`) —, the invariance functions Φ (23)-(25) and
the policy (26) over every row (`invqp.invariance.cycle_policy`), the corrective QP (7)/(8)
(`correction`), the chain's step, and the report (`report`). With v = 0 (plain, Fig. 1)
u = τ_c; with v ≥ 1 (augmented, Fig. 2) τ_c is the state of the chain (Assumption 3) and
u = τ_c⁽ᵛ⁾. When no safe torque is found the fail-safe stop takes over (`fail_safe`).
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence

import numpy as np
from numpy.typing import NDArray

from invqp.constraints.base import Constraint, ConstraintTerms
from invqp.controllers.controller import NominalController
from invqp.estimation.observers import DisturbanceEstimate, DisturbanceEstimator
from invqp.estimation.sensing import Sensing
from invqp.exceptions import InvalidInput, NumericalFailure
from invqp.geometry import Obstacle, ObstacleState
from invqp.geometry.obstacle_table import ObstacleStates
from invqp.invariance.cycle_policy import InvariancePolicy, PolicyRows
from invqp.invariance.functions import validate_gamma
from invqp.qp import CorrectiveQP
from invqp.qp.solution import QPSolution
from invqp.robot.dynamics import Dynamics
from invqp.robot.kinematics import check_degree
from invqp.robot.model import RobotModel
from invqp.supervisor import configuration as config
from invqp.supervisor.augmentation import STALE_DECAY, IntegratorChain
from invqp.supervisor.correction import correct
from invqp.supervisor.estimate import CycleEstimator, Estimate
from invqp.supervisor.fail_safe import FailSafeStop, StopRequest
from invqp.supervisor.report import StepReport, supervised_report
from invqp.supervisor.rows import ConstraintRows
from invqp.supervisor.safe_start import safe_start
from invqp.supervisor.stopping import beyond_recovery, spun_by_correction, stopping_cycle

Array = NDArray[np.float64]
States = Mapping[str, ObstacleState]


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
            "euclidean" (the paper's norm; None is the same), which spins the light last
            link of the LWR4+ model: the paper scene diverges at 500 Hz.
        implicit_nominal: the implicit-Euler step of (27) (`invqp.supervisor.augmentation`).
        nominal_rate: where τ̇_no in (27) comes from (v = 1): "model" (analytic, along the
            motion the model predicts from τ_c) or "measured" (backward difference of τ_no
            over the last cycle: robust to a model the plant does not follow).
        lookahead: also activate a row whose Φ would reach 0 by the end of the cycle under
            the nominal input (`invqp.invariance.policy`), and bring a row found outside
            (Φ > 0 ≥ h) back by braking beyond γ in proportion to Φ, up to 2γ
            (`invqp.invariance.cycle_policy.restore_rows`); False: (26) at the samples only.
        observer: a disturbance estimator (`invqp.MomentumObserver`, `invqp.ExternalEstimate`)
            or None. Its τ̂_d enters every prediction of q̈ = M⁻¹(τ_c + τ̂_d − n) — row drifts,
            Φ, τ̇_no, the v ≥ 2 stencil, the delay prediction — for plain and augmented.
        disturbance_rate: also feed dτ̂_d/dt forward into the joint jerk (augmented).
        disturbance_margin: bound on the estimate's error |τ_d − τ̂_d| per joint [Nm]
            (scalar or n; None/0: none), e.g. the Coulomb friction the observer cannot
            follow through a stick-slip; each row's worst case enters (26)
            (`invqp.invariance.cycle_policy`).
        stale_decay: k_s [1/s] (augmented, v = 1; None: off, the paper's (27)): the part of
            e = τ_c − τ_no that neither a state row nor the nominal's task can use decays at
            k_s instead of k₀ (`invqp.supervisor.augmentation.StaleDecay`).
        recovery_rate: λ [1/s] of the return from inside (h > 0), beyond (26) which only
            stops h from growing (from 5 cm inside, within 2 s at λ = 3 1/s). 0: off.
        sensing: how (q, q̇) are measured (`invqp.Sensing`); default: the true current state.
        compensate_sensing: pair the observer with torques of the measurements' age and
            filtering, and predict the state to the current time (`invqp.estimation.sensing`).
            False: use the measurement as if it were the current state.
        stop_speed: a joint faster than this multiple of its URDF velocity limit (or a
            correction making it so by the next sample) starts the fail-safe stop
            (None: never; joints without a limit are not watched).
        braking_rate: λ [1/s] of the fail-safe stop's deceleration (`invqp.supervisor.fail_safe`).
        drive_limits: what a drive delivers bounds every correction: the URDF's efforts and,
            augmented, a torque rate, where no constraint states them
            (`invqp.supervisor.configuration.drive_limits`); a set of rows that only an
            impossible torque meets is then relaxed by priority, and reported.

    Fail-safe stop: when the QP fails, the hard rows contradict each other, a computation
    fails numerically, or a joint exceeds `stop_speed`, the nominal torque is never passed
    through: the arm is braked, then held, within its torque and torque-rate limits
    (`invqp.supervisor.stopping`, `fail_safe`); the status is "failed", then "stopping";
    `reset()` ends the stop. The chain, the implicit step and the split decay:
    `invqp.supervisor.augmentation` (a plant that applies `StepReport.torque_coefficients`
    follows the chain); the safe start: `invqp.supervisor.safe_start`.
    """

    # options held by the parts that use them (read-only where they derive state from them)
    lookahead = config.Setting("policy", settable=True)
    disturbance_margin = config.Setting("policy", "margin")
    recovery_rate = config.Setting("policy")
    gains = config.Setting("chain")
    implicit_nominal = config.Setting("chain")
    nominal_rate = config.Setting("chain")
    stale_decay = config.Setting("chain")
    disturbance_rate = config.Setting("estimator")
    compensate_sensing = config.Setting("estimator")
    # the fail-safe stop (until reset()): under way, why, since when [s] (None: no stop)
    stopped = config.Setting("_stop", "active", doc="The fail-safe stop is under way.")
    stop_reason = config.Setting("_stop", "reason", doc="Why the stop started, or None.")
    stopped_at = config.Setting("_stop", "started_at", doc="When it started [s], or None.")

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
        self.degree = v = check_degree(degree)
        self.dt = config.control_period(dt)
        self.gamma = validate_gamma(gamma)
        self.weight = config.qp_weight(weight)
        self.estimator = CycleEstimator(
            robot, self.dt, observer, disturbance_rate, sensing, compensate_sensing
        )
        self.observer, self.sensing = observer, self.estimator.sensing
        self.chain = IntegratorChain(
            v, config.augmentation_gains(gains, v), self.dt, bool(implicit_nominal),
            config.nominal_rate_source(nominal_rate, v),
            config.stale_decay_rate(stale_decay, v, nominal_rate),
        )  # fmt: skip
        self.controller = controller
        controller.bind(robot)
        if controller.max_order < min(v, 1):
            raise InvalidInput("controller", type(controller).__name__, "a first derivative")
        extra = config.drive_limits(robot, constraints, v, self.dt) if drive_limits else []
        self.table = ConstraintRows(robot, self.dt, [*constraints, *extra], obstacles, v, gamma)
        self.obstacles, self.constraints = self.table.obstacles, self.table.constraints
        self.frame_ids, self.frame_rows = self.table.frame_ids, self.table.frame_rows
        self.row_names, self.rows = self.table.row_names, len(self.table)
        if self.chain.stale is not None:
            self.chain.stale.full_span = config.joint_rows_span(robot, self.constraints)
        self.policy = InvariancePolicy(
            self.table.blocks, self.table.gamma, v, self.dt, bool(lookahead),
            config.disturbance_margin(disturbance_margin, robot.n),
            config.recovery_rate(recovery_rate),
        )  # fmt: skip
        # plain: the torque itself jumps, so a relaxation must not buy slack with torque
        self.qp = CorrectiveQP(robot.n, backend=backend, soften_conflicts=v == 0)
        self.backend = backend  # the QP backend's name
        self._last_dyn: Dynamics | None = None
        self._previous_torque: Array | None = None  # plain: the last cycle's torque
        self._states_from_models = True
        #: why the last (re)start of the chain could not be made safe (empty: it was)
        self.start_warnings: list[str] = []
        self.stop_speed = None if stop_speed is None else float(stop_speed)
        self._stop_speed = config.stop_speeds(robot, stop_speed)
        max_torque, max_rate = config.stop_limits(robot, self.constraints)
        self._stop = FailSafeStop(
            robot, self.dt, braking_rate, max_torque=max_torque, max_rate=max_rate
        )
        self.drive_limits = bool(drive_limits)
        self._step = config.drive_rates(robot, v, self.dt) * self.dt  # plain: relaxed step [Nm]

    def departures(self) -> list[str]:
        """Which of this supervisor's settings depart from the paper's method (one line each;
        empty: the paper's (7), (23)-(26), (27) as printed, with the corrected set (II))."""
        return config.departures(self)

    @property
    def has_input_rows(self) -> bool:
        """Some rows bound the torque itself (relative degree 0 for the plain supervisor)."""
        return any(c.relative_degree(0) == 0 for c in self.constraints)

    @property
    def augmented(self) -> bool:
        """The degree v is ≥ 1: τ_c is the state of an integrator chain."""
        return self.degree > 0

    def reset(self, tau_c: Array | None = None) -> None:
        """Forget the augmentation state; the next step starts the chain inside the
        augmented safe set (τ_c nearest τ_no with Φ(0) ≤ 0 for every row where a torque
        can do it, see `start_warnings`), or from `tau_c` [Nm] as given."""
        tau = None if tau_c is None else self.robot.check_configuration(tau_c, "tau_c")
        self.chain.reset(tau)
        self._stop.reset()
        self.estimator.reset()
        self._last_dyn = None
        self._previous_torque = None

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
        states = (
            self.obstacle_states(t) if obstacles is None else self.table.check_states(obstacles)
        )
        if tau is not None:
            tau = self.robot.check_configuration(tau, "tau")
        return self.table.values(t, q, dq, states, tau, previous_tau)

    def obstacle_states(self, t: float) -> ObstacleStates:
        """Every obstacle's state at t from its motion model (batched by motion type)."""
        return self.table.obstacle_states(t)

    def record_applied(self, coefficients: Array) -> None:
        """The plant received another torque over the last cycle than the one `step`
        returned (a monitoring run that applies τ_no, a drive that clipped): τ(s) =
        Σ c_j s^j/j! [Nm/sʲ], (m, n). Keeps the observer and the delay prediction right."""
        c = np.atleast_2d(np.asarray(coefficients, dtype=float))
        if c.ndim != 2 or c.shape[1] != self.robot.n or not np.isfinite(c).all():
            raise InvalidInput("coefficients", c.shape, f"finite (m, {self.robot.n}) torques")
        if self._last_dyn is None:
            raise InvalidInput("record_applied", None, "a call after step()")
        if self.estimator.keeps_history:
            self.estimator.replace_applied(self._last_dyn, c)
        if self.degree == 0:
            self._previous_torque = c[0].copy()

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
        states = (
            self.obstacle_states(t) if obstacles is None else self.table.check_states(obstacles)
        )
        reason = None if self._stop.active else beyond_recovery(self, dq)
        estimate: Estimate | None = None
        try:
            estimate = self.estimator.estimate(t, q, dq, disturbance)
            if reason is None and not self._stop.active:
                # nothing of the cycle is committed before the QP has found a safe input
                dyn, nominal, terms = self._linearise(t, estimate, states)
                u_no = self._nominal_input(estimate, dyn, nominal, terms)
                rows = self.policy.evaluate(terms, u_no)
                sol, in_qp = self._correct(dyn, u_no, rows, estimate.dq)
                coefficients = self._advance(dyn, sol.u)
                return self._report(
                    start, t, estimate, nominal, u_no, rows, sol, in_qp, coefficients
                )
        except StopRequest as request:
            reason = request.reason
        except (NumericalFailure, np.linalg.LinAlgError) as exc:  # e.g. a backend's KKT
            reason = f"numerical failure: {exc}"
        status = "stopping"
        if not self._stop.active:
            assert reason is not None
            self._stop.trigger(t, reason)
            status = "failed"
        if estimate is None:  # the estimation itself failed: the measurement as it is
            estimate = Estimate(q, dq, None, 0.0)
        return stopping_cycle(self, start, t, estimate, status)

    def _linearise(
        self, t: float, estimate: Estimate, states: Mapping[str, ObstacleState]
    ) -> tuple[Dynamics, Array, list[ConstraintTerms]]:
        """The dynamics, τ_no … τ_no⁽ᵛ⁾ and every constraint's terms at relative degree
        r + v at the estimated state (a new chain starts safe, `safe_start`)."""
        robot, v, (q, dq, est, _) = self.robot, self.degree, estimate
        tau_d = None if est is None else est.torque
        if v == 0:
            dyn = robot.dynamics(q, dq, disturbance=tau_d)
            nominal = self.controller.torques(t, q, dq, None, 0)
            chain = np.zeros((0, robot.n))
            return (
                dyn,
                nominal,
                self.table.terms(t, q, dq, dyn, chain, states, 0, self._previous_torque),
            )
        if self.chain.values is None:
            tau_c, self.start_warnings = safe_start(
                self.table, self.controller, self.qp, self.weight == "inverse_inertia",
                t, q, dq, states, tau_d,
            )  # fmt: skip
            self.chain.values = np.zeros((v, robot.n))
            self.chain.values[0] = tau_c
        chain = self.chain.values
        dyn = self.estimator.dynamics_at(0.0, q, dq, chain[0])
        if v > 1:
            return dyn, *self.chain.flow_terms(
                t, q, dq, dyn, self.table.terms, self.controller.torques,
                self.estimator.dynamics_at,
                lambda s: self.table.states_later(t, s, states, self._states_from_models),
            )  # fmt: skip
        nominal = self.controller.torques(t, q, dq, dyn.ddq, 1)
        if self.chain.nominal_rate == "measured":
            nominal[1] = self.chain.measured_rate(t, nominal[0], nominal[1])
        return dyn, nominal, self.table.terms(t, q, dq, dyn, chain, states, 1)

    def _nominal_input(
        self, estimate: Estimate, dyn: Dynamics, nominal: Array, terms: list[ConstraintTerms]
    ) -> Array:
        """u_no: τ_no (plain), else the chain's nominal input (12)/(27)."""
        if self.degree == 0:
            return nominal[0]
        return self.chain.nominal_input(
            self.controller, estimate.q, estimate.dq, dyn, nominal, terms, self.table.degrees
        )

    def _correct(
        self, dyn: Dynamics, u_no: Array, rows: PolicyRows, dq: Array
    ) -> tuple[QPSolution, NDArray[np.bool_]]:
        """The corrective QP in the supervisor's norm (`correction.correct`); a correction
        that would put a joint beyond recovery by the next sample stops."""
        if self.weight == "inverse_inertia":
            self.qp.set_inertia_weight(dyn.Minv, dyn.M)
        if self.degree == 0 and self.drive_limits:  # no relaxed step beyond a joint's speed
            prev = self._previous_torque
            self.qp.relaxed_box = None if prev is None else (prev - self._step, prev + self._step)
        sol, in_qp = correct(self.qp, u_no, rows, self.table.priority, self.row_names, self.dt)
        # (u = u_no when nothing was corrected: no faster than the nominal, nothing to check)
        if sol.backend != "nominal" and (spun := spun_by_correction(self, dyn, dq, sol.u, u_no)):
            raise StopRequest(spun)  # a torque step or ramp no row bounds
        return sol, in_qp

    def _advance(self, dyn: Dynamics, u: Array) -> Array:
        """Commit the cycle: the chain's step and the torque history; returns the torque
        polynomial (v + 1, n) of the cycle."""
        coefficients = u[None].copy() if self.degree == 0 else self.chain.advance(u)
        if self.estimator.keeps_history:
            self.estimator.push_applied(dyn, coefficients)
        self._previous_torque = coefficients[0] if self.degree == 0 else None
        self._last_dyn = dyn
        return coefficients

    def _report(
        self, start: float, t: float, estimate: Estimate, nominal: Array, u_no: Array,
        rows: PolicyRows, sol: QPSolution, in_qp: NDArray[np.bool_], coefficients: Array,
    ) -> tuple[Array, StepReport]:  # fmt: skip
        """The torque τ_c [Nm] and the StepReport of a supervised cycle."""
        report = supervised_report(
            t, estimate, coefficients, nominal, u_no, rows, sol, in_qp, self.row_names
        )
        report.cycle_time_s = time.perf_counter() - start  # the report's making included
        return report.tau_c, report
