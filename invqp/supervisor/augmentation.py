"""The integrator chain of the augmented supervisor (Assumption 3, Fig. 2).

With augmentation degree v ≥ 1 the torque τ_c is the state of an integrator chain
τ_c, τ̇_c, …, τ_c⁽ᵛ⁻¹⁾ whose input is u = τ_c⁽ᵛ⁾, and the nominal input is (12), for v = 1
(27): u_no = τ̇_no − k₀(τ_c − τ_no). This module holds:

* the chain's exact Taylor step under u held over a cycle (22), which is also the torque
  polynomial `StepReport.torque_coefficients` the plant applies (`IntegratorChain.advance`);
* the flow stencil of degrees v ≥ 2: the derivatives beyond the exact degree-1 terms by
  central differences along the drift flow (`flow_stencil`, `IntegratorChain.flow_terms`);
* the implicit nominal step: with damping in the nominal controller τ̇_no depends on q̈ and
  so on τ_c, u_no = c − S τ_c with S = k₀I − (∂τ̇_no/∂q̈) M⁻¹, a fast stable pole
  (D_C/Λ ≈ 10³ 1/s for the LWR4+ wrist) that explicit integration at 500 Hz makes unstable.
  With implicit_nominal, u_no ← (I + Δt S)⁻¹ u_no, the implicit-Euler step of (27), which
  tends to (27) as Δt → 0 (for v > 1 the last gain is used; with a measured τ̇_no, S = k I).
  `implicit_nominal_step` runs the compiled kernel or `implicit_nominal_reference`;
* the split decay of `stale_decay` and its projector (`StaleDecay`).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Mapping, Sequence

import numpy as np
from numpy.typing import NDArray
from scipy.linalg.blas import dtrmm, dtrsm
from scipy.linalg.lapack import dgeqrf, dgesdd, dgesv, dpotrf, dpotrs

from invqp import kernels
from invqp.constraints.base import ConstraintTerms
from invqp.controllers.controller import NominalController
from invqp.exceptions import NumericalFailure
from invqp.geometry import ObstacleState
from invqp.robot.dynamics import Dynamics
from invqp.robot.kinematics import joint_jet

Array = NDArray[np.float64]

FLOW_STEP = 1e-4  # [s] half-width of the flow stencil of degrees v ≥ 2
STALE_DECAY = 20.0  # [1/s] default k_s of `stale_decay` (docs/reliability.md)
STALE_REFRESH = 10  # cycles between two computations of the stale_decay projector

_SINGULAR_STEP = "a non-singular ((1 + Δt k) I − Δt ∂τ̇_no/∂q̈ M⁻¹): finite M⁻¹ and controller gain"


def flow_stencil(order: int, step: float) -> tuple[list[float], Array]:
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


def implicit_nominal_reference(
    n: int, c: float, dt: float, gain: Array, Minv: Array, u: Array, x: Array
) -> None:
    """The NumPy reference of the compiled ``implicit_nominal`` (same arguments): x (n,)
    solving (c I − Δt gain M⁻¹) x = u [Nm/s] by LAPACK's dgesv, gain and M⁻¹ (n, n).

    Raises:
        ZeroDivisionError: the matrix is singular or the solution not finite (as the kernel).
    """
    _, _, sol, info = dgesv(c * np.eye(n) - dt * (gain @ Minv), u)
    if info != 0 or not math.isfinite(float(sol.dot(sol))):
        raise ZeroDivisionError(f"implicit_nominal: singular step matrix (dgesv info {info})")
    x[:] = sol


def implicit_nominal_step(gain: Array, Minv: Array, u_no: Array, c: float, dt: float) -> Array:
    """Solve (c I − Δt gain M⁻¹) x = u_no [Nm/s]: compiled where it applies
    (`invqp.kernels.KERNELS`), else the reference.

    Raises:
        NumericalFailure: the step matrix is singular or the solution not finite.
    """
    n = len(u_no)
    solve = kernels.compiled_for("implicit_nominal", n=n) or implicit_nominal_reference
    x = np.empty(n)
    try:
        solve(n, c, dt, _as_doubles(gain), _as_doubles(Minv), _as_doubles(u_no), x)
    except ZeroDivisionError as exc:
        raise NumericalFailure("implicit nominal step", str(exc), _SINGULAR_STEP) from exc
    return x


@functools.lru_cache(maxsize=8)
def _upper(n: int) -> Array:
    """(n, n) ones on and above the diagonal, zeros below (read-only, cached)."""
    mask = np.triu(np.ones((n, n)))
    mask.setflags(write=False)
    return mask


def _projector(B: Array, M: Array, Minv: Array) -> Array:
    """P = B (Bᵀ M⁻¹ B + δ I)⁻¹ Bᵀ M⁻¹, the M⁻¹-orthogonal projector onto span B (n, m),
    its Gram matrix regularised by δ = 1e-10 of its trace. With more columns than joints
    (m > n: many rows) the same P is formed in n dimensions: with M = L Lᵀ and
    C = L⁻¹ B = U S Vᵀ (thin SVD, through the QR of Cᵀ), P = L U S² (S² + δ)⁻¹ Uᵀ L⁻¹ —
    equal in exact arithmetic, an (m, n) QR instead of an (m, m) Cholesky."""
    n, m = B.shape
    if m > n:
        # the triangular solves by BLAS's trsm: LAPACK's trtrs (scipy's solve_triangular,
        # the same answers bit for bit) runs in OpenBLAS threads and stalls for
        # milliseconds when the other cores are busy (p99 8 ms under load; trsm 8 µs)
        # LAPACK directly, not numpy.linalg's wrappers: half the time (62 → 33 µs at m = 43);
        # geqrf, gesdd and trmm give numpy's answers bit for bit, potrf differs from
        # numpy's cholesky in the last bit for a few matrices (12 of 300: numpy bundles
        # its own OpenBLAS), which moves the torques by rounding only
        L, info = dpotrf(M, lower=1)
        if info != 0:
            raise NumericalFailure("stale_decay projector", info, "a positive mass matrix")
        C = dtrsm(1.0, L, B, lower=1)
        qr, _, _, info = dgeqrf(C.T)  # Cᵀ = Q R: C = Rᵀ Qᵀ, its left vectors are R's right
        _, s, Vt, info = dgesdd(qr[:n] * _upper(n))
        if info != 0:
            raise NumericalFailure("stale_decay projector", info, "a converged SVD")
        s2 = s * s
        U = Vt.T * (s2 / (s2 + 1e-10 * float(s2.sum()) + 1e-300))
        return np.asarray(dtrmm(1.0, L, dtrsm(1.0, L, (U @ Vt).T, lower=1, trans_a=1).T, lower=1))
    MB = Minv @ B
    gram = B.T @ MB
    diagonal = gram.reshape(-1)[:: m + 1]  # a view (gram is C-contiguous, a fresh product)
    diagonal += 1e-10 * float(diagonal.sum()) + 1e-300  # (np.trace's sum, without its wrapper)
    chol, info = dpotrf(gram, lower=1)
    if info != 0:
        raise NumericalFailure("stale_decay projector", info, "a positive Gram matrix")
    coeff, _ = dpotrs(chol, MB.T, lower=1)  # (m, n): (Bᵀ M⁻¹ B)⁻¹ Bᵀ M⁻¹
    return np.asarray(B @ coeff)


class StaleDecay:
    """(27) with the decay of e = τ_c − τ_no [Nm] split (the supervisor's `stale_decay`):
    u_no = τ̇_no − K_e e, K_e = k₀ P + k_s (I − P) [1/s], P the M⁻¹-orthogonal projector onto
    span{M a_i} of the state rows (r > 1) and the controller's task directions; with
    `implicit` its implicit-Euler step (I + Δt K_e − Δt (∂τ̇_no/∂q̈) M⁻¹) x = u_no [Nm/s]."""

    def __init__(self, k0: float, ks: float, dt: float, implicit: bool) -> None:
        self.k0, self.ks, self.dt, self.implicit = k0, ks, dt, implicit
        self._cache: tuple[Array, Array] | None = None  # (P, P M)
        self._scaled_PM = np.zeros(0)
        self._cycle = 0
        #: the state rows span the joint space (joint bounds on every joint): P = I, no
        #: factorisation (the regularised one is within ~1e-6 of I there)
        self.full_span = False

    def reset(self) -> None:
        """Forget the projector (it is computed again on the next cycle)."""
        self._cache = None

    def nominal(
        self,
        controller: NominalController,
        q: Array,
        dq: Array,
        dyn: Dynamics,
        e: Array,
        rate: Array,
        terms: Sequence[ConstraintTerms],
        degrees: Sequence[int],
    ) -> Array | None:
        """u_no [Nm/s], or None when the controller has no task directions (nothing is
        stale); `degrees`: each constraint's relative degree r."""
        k0, ks = self.k0, self.ks
        task = controller.task_directions(q)
        if task is None:  # the nominal holds every joint itself: nothing is stale
            return None
        P, _ = self.projector(task, dyn, terms, degrees)
        u_no = rate - ks * e + (ks - k0) * (P @ e)
        if not self.implicit:
            return u_no
        # I + Δt K_e − Δt G M⁻¹ = (1 + Δt k_s) I − Δt (G + (k_s − k₀) P M) M⁻¹: the compiled
        # implicit step with the gain G + (k_s − k₀) P M
        gain = controller.acceleration_gain(q, dq) + self._scaled_PM  # of the same P
        return implicit_nominal_step(gain, dyn.Minv, u_no, 1.0 + self.dt * ks, self.dt)

    def projector(
        self, task: Array, dyn: Dynamics, terms: Sequence[ConstraintTerms], degrees: Sequence[int]
    ) -> tuple[Array, Array]:
        """P and P M, refreshed every STALE_REFRESH cycles (and after a reset). Any P keeps
        the rows safe (the QP enforces them whatever u_no is): P only shapes the nominal
        input, so one a few cycles old does no harm."""
        cache = self._cache
        self._cycle += 1
        if cache is not None and self._cycle < STALE_REFRESH:  # the rows are fixed
            return cache
        self._cycle = 0
        if self.full_span:  # P M = M exactly (each entry 1·m plus zeros)
            P = np.eye(len(dyn.M))
        else:
            cols = [tm.rows for r, tm in zip(degrees, terms, strict=True) if r > 1]
            # span{M a_i} of the state rows and the task's directions; P = B (Bᵀ M⁻¹ B)⁻¹
            # Bᵀ M⁻¹, the Gram matrix regularised by 1e-10 of its trace: rows inside the
            # task's span (an end-effector's distance rows) make it singular, add nothing
            B = np.concatenate([task, *(dyn.M @ c.T for c in cols)], axis=1) if cols else task
            P = _projector(B, dyn.M, dyn.Minv)
        PM = P @ dyn.M
        self._cache = (P, PM)
        self._scaled_PM = (self.ks - self.k0) * PM  # (k_s − k₀) P M of `nominal`, once
        return P, PM


TermsAt = Callable[[float, Array, Array, Dynamics, Array, Mapping[str, ObstacleState], int], list]
"""(t, q, q̇, dynamics, chain, obstacle states, degree) → every constraint's terms."""


class IntegratorChain:
    """τ_c, …, τ_c⁽ᵛ⁻¹⁾ of degree v ≥ 1, its nominal input (12)/(27) and its exact step.

    Args:
        degree: v ≥ 1; gains: k₀ … k_{v−1} of (12) [1/s]; dt: control period [s].
        implicit_nominal, nominal_rate, stale_decay: the supervisor's options of the same
            names (stale_decay: k_s [1/s] or None; only for v = 1 with the model's rate).
    """

    def __init__(
        self,
        degree: int,
        gains: Array,
        dt: float,
        implicit_nominal: bool,
        nominal_rate: str,
        stale_decay: float | None,
    ) -> None:
        self.degree, self.gains, self.dt = degree, gains, dt
        self.implicit_nominal, self.nominal_rate = implicit_nominal, nominal_rate
        self.stale_decay = stale_decay  # k_s [1/s] or None
        k0 = float(gains[-1]) if degree else 0.0
        self.stale = (
            None if stale_decay is None else StaleDecay(k0, stale_decay, dt, implicit_nominal)
        )
        self.taylor = np.array([dt**i / math.factorial(i) for i in range(8)])  # Δtⁱ/i!
        #: τ_c, …, τ_c⁽ᵛ⁻¹⁾ (v, n) [Nm/sʲ], None until the (safe) start
        self.values: Array | None = None
        self._prev_nominal: tuple[float, Array] | None = None
        if degree >= 2:
            points, weights = flow_stencil(degree - 1, FLOW_STEP)
            # the centre last: the controller's cached terms are then those of (q, q̇)
            order = sorted(range(len(points)), key=lambda i: points[i] == 0.0)
            self.stencil_points = [points[i] for i in order]
            self.stencil_weights = weights[:, order]

    def reset(self, tau_c: Array | None = None) -> None:
        """Forget the chain, the last nominal torque and the stale projector; with `tau_c`
        [Nm] the chain starts from that torque (its derivatives zero)."""
        self.values = None
        self._prev_nominal = None
        if self.stale is not None:
            self.stale.reset()
        if tau_c is not None:
            self.values = np.zeros((self.degree, len(tau_c)))
            if self.degree:
                self.values[0] = tau_c

    def measured_rate(self, t: float, tau_no: Array, model_rate: Array) -> Array:
        """τ̇_no as the backward difference of the nominal torque of the measured states
        (the model's rate on the first cycle and after a gap in time)."""
        prev = self._prev_nominal
        self._prev_nominal = (t, tau_no.copy())
        if prev is None or not 0.0 < t - prev[0] <= 1.5 * self.dt:
            return model_rate
        return (tau_no - prev[1]) / (t - prev[0])

    def nominal_input(
        self,
        controller: NominalController,
        q: Array,
        dq: Array,
        dyn: Dynamics,
        nominal: Array,
        terms: Sequence[ConstraintTerms],
        degrees: Sequence[int],
    ) -> Array:
        """u_no = τ_c⁽ᵛ⁾ of (12) [Nm/sᵛ] from τ_no … τ_no⁽ᵛ⁾ (`nominal`, (v + 1, n)): with the
        split decay (`StaleDecay`), else (12) and, with implicit_nominal, its implicit step."""
        v, chain = self.degree, self.values
        assert chain is not None
        u_no = nominal[v]
        if self.stale is not None:
            split = self.stale.nominal(
                controller, q, dq, dyn, chain[0] - nominal[0], u_no, terms, degrees
            )
            if split is not None:
                return split
        u_no = u_no - self.gains @ (chain - nominal[:v])  # (12)
        if self.implicit_nominal and self.nominal_rate == "measured":
            return u_no / (1.0 + self.dt * self.gains[-1])  # S = k I
        if self.implicit_nominal:
            gain = controller.acceleration_gain(q, dq)
            # I + Δt S = (1 + Δt k) I − Δt (∂τ̇_no/∂q̈) M⁻¹
            return implicit_nominal_step(
                gain, dyn.Minv, u_no, 1.0 + self.dt * self.gains[-1], self.dt
            )
        return u_no

    def advance(self, u: Array) -> Array:
        """Step the chain (22) under u = τ_c⁽ᵛ⁾ held over the cycle, exactly:
        τ_c⁽ʲ⁾ ← Σ_i τ_c⁽ʲ⁺ⁱ⁾ Δtⁱ/i!; returns the cycle's torque polynomial (v + 1, n), the
        chain's values at its start and u."""
        v, chain = self.degree, self.values
        assert chain is not None
        coefficients = np.empty((v + 1, len(u)))
        coefficients[:v] = chain
        coefficients[v] = u
        if v == 1:
            self.values = (chain[0] + self.dt * u)[None]
        else:
            self.values = np.array([self.taylor[: v + 1 - j] @ coefficients[j:] for j in range(v)])
        return coefficients

    def flow_terms(
        self,
        t: float,
        q: Array,
        dq: Array,
        dyn: Dynamics,
        terms_at: TermsAt,
        nominal_at: Callable[[float, Array, Array, Array | None, int], Array],
        dynamics_at: Callable[[float, Array, Array, Array], Dynamics],
        states_at: Callable[[float], Mapping[str, ObstacleState]],
    ) -> tuple[Array, list[ConstraintTerms]]:
        """Nominal derivatives and constraint terms for v ≥ 2 from the exact degree-1 terms.

        With H = h⁽ʳ⁰⁺¹⁾ = aᵀτ̇_c + b₁ exact at any state (degree 1), h⁽ʳ⁰⁺¹⁺ᵐ⁾ = dᵐH/dsᵐ
        along the drift flow (u = τ_c⁽ᵛ⁾ = 0), whose top derivative m = v − 1 is b_i, the
        row staying a_i. The derivatives along the flow come from a central stencil of
        half-width ε = FLOW_STEP over states shifted by their Taylor series (q to q⃛, the
        chain exactly); τ_no⁽¹⁺ᵐ⁾ likewise from τ̇_no. Exact to O(ε²) (≈1e-6 relative).
        `terms_at(…, 1)`: the exact degree-1 terms; `nominal_at(t, q, q̇, q̈, 1)`: τ_no and
        τ̇_no; `dynamics_at(s, q, q̇, τ_c)`, `states_at(s)`: the dynamics and the obstacles
        s [s] later.
        """
        v, n, chain = self.degree, len(q), self.values
        assert chain is not None
        jet = joint_jet(q, dq, dyn, 1)
        jerk = dyn.Minv @ chain[1] + jet.top_drift
        H: list[list[Array]] = []
        rates: list[Array] = []
        base_terms: list[ConstraintTerms] = []
        base_nominal = np.zeros((2, n))
        for s in self.stencil_points:
            if s == 0.0:
                qs, dqs, chs, dyn_s = q, dq, chain, dyn
            else:
                qs = q + s * dq + s**2 / 2 * dyn.ddq + s**3 / 6 * jerk
                dqs = dq + s * dyn.ddq + s**2 / 2 * jerk
                chs = np.array(
                    [
                        sum(chain[j + i] * s**i / math.factorial(i) for i in range(v - j))
                        for j in range(v)
                    ]
                )
                dyn_s = dynamics_at(s, qs, dqs, chs[0])
            terms = terms_at(t + s, qs, dqs, dyn_s, chs, states_at(s), 1)
            nom = nominal_at(t + s, qs, dqs, dyn_s.ddq, 1)
            H.append([tm.rows @ chs[1] + tm.drifts for tm in terms])
            rates.append(nom[1])
            if s == 0.0:
                base_terms, base_nominal = terms, nom
        W = self.stencil_weights  # (v, points): d⁰ … d^(v−1)/dsᵐ
        nominal = np.empty((v + 1, n))
        nominal[:2] = base_nominal
        rate_derivs = W @ np.array(rates)
        nominal[2:] = rate_derivs[1:v]
        out = []
        for i, tm in enumerate(base_terms):
            Hi = np.array([H[p][i] for p in range(len(self.stencil_points))])  # (points, k)
            dH = W @ Hi  # (v, k)
            derivs = np.column_stack((tm.derivatives, dH[: v - 1].T))
            out.append(ConstraintTerms(derivs, tm.rows, dH[v - 1]))
        return nominal, out


def _as_doubles(x: Array) -> Array:
    """x itself when C-contiguous float64 (the kernel's input), else such a copy."""
    if x.dtype == np.float64 and x.flags.c_contiguous:
        return x
    return np.ascontiguousarray(x, dtype=np.float64)
