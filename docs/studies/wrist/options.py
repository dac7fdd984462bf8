"""The options of step 2 as Supervisor subclasses (prototypes for the core).

`SplitDecay`: the augmented nominal input (27) with the decay of e = τ_c − τ_no split in
two by the M⁻¹-orthogonal projector P onto span{M a_i} of the watched rows:

    u_no = τ̇_no − k₀ P e − k_fast (I − P) e,

so the part of e that the rows need (a Cartesian force along the current contact normal
for a distance row) keeps the paper's k₀, and the rest — the memory of past Jacobians,
which no row watches and the impedance may not resist — decays at k_fast. aᵢᵀ(I − P) = 0
for every watched row i: the faster decay does not move any watched row's h⁽ʳ⁾. The
implicit step is taken with the same split: (I + Δt K_e − Δt (∂τ̇_no/∂q̈) M⁻¹) x = u_no,
K_e = k₀ P + k_fast (I − P).

watch = "active": the rows active this cycle (none active: all of e decays at k_fast);
watch = "state": every row on the state (relative degree r > v; not torque or torque-rate
rows), active or not.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from invqp.supervisor.supervisor import Supervisor


class SplitDecay(Supervisor):
    """Augmented supervisor whose unwatched part of τ_c − τ_no decays at `k_fast` [1/s]."""

    k_fast: float = 20.0
    watch: str = "state"

    def __init__(self, *a: Any, **k: Any) -> None:
        super().__init__(*a, **k)
        ctrl = self.controller
        original = ctrl.torques
        self._last_nominal: np.ndarray | None = None

        def torques(t: float, q: Any, dq: Any, ddq: Any, order: int) -> Any:
            out = original(t, q, dq, ddq, order)
            self._last_nominal = np.array(out)
            return out

        ctrl.torques = torques  # type: ignore[method-assign]
        self._last_terms: list[Any] = []
        self._prev_active: np.ndarray | None = None

    def _terms(
        self,
        t: float,
        q: Any,
        dq: Any,
        dyn: Any,
        chain: Any,
        states: Any,
        degree: int,
        previous_torque: Any = None,
    ) -> Any:
        out = super()._terms(t, q, dq, dyn, chain, states, degree, previous_torque)
        if degree == 1:
            self._last_terms = out
        return out

    def _watched_rows(self) -> np.ndarray:
        rows = []
        for (_, r, sl), tm in zip(self._rows_of, self._last_terms, strict=True):
            if r <= self.degree:  # torque and torque-rate rows: not on the state
                continue
            a = np.asarray(tm.rows)
            if self.watch == "active":
                act = self._prev_active
                if act is None:
                    continue
                a = a[act[sl]]
            rows.append(a)
        return np.vstack(rows) if rows else np.zeros((0, self.robot.n))

    def _implicit_step(self, gain: Any, Minv: Any, u_no: Any) -> Any:
        assert self._chain is not None and self._last_nominal is not None
        n = self.robot.n
        k0 = float(self.gains[-1])
        e = self._chain[0] - self._last_nominal[0]
        A = self._watched_rows()
        M = np.linalg.inv(Minv)
        if len(A):
            B = M @ A.T  # span{M aᵢ}; P = B (Bᵀ M⁻¹ B)⁺ Bᵀ M⁻¹
            P = B @ np.linalg.pinv(B.T @ Minv @ B, rcond=1e-10) @ B.T @ Minv
        else:
            P = np.zeros((n, n))
        Ke = k0 * P + self.k_fast * (np.eye(n) - P)
        rhs = u_no - (Ke - k0 * np.eye(n)) @ e
        return np.linalg.solve(np.eye(n) + self.dt * Ke - self.dt * (gain @ Minv), rhs)

    def step(self, *a: Any, **k: Any) -> Any:
        tau, rep = super().step(*a, **k)
        self._prev_active = np.array(rep.active)
        return tau, rep


def split_decay(k_fast: float, watch: str) -> type[SplitDecay]:
    """A SplitDecay class with these settings (picklable by name through `OPTIONS`)."""
    return type(f"SplitDecay_{watch}_{k_fast:g}", (SplitDecay,), {"k_fast": k_fast, "watch": watch})


class PowerGated(SplitDecay):
    """SplitDecay whose fast decay acts only while the unwatched part e_⊥ = (I − P) e does
    positive work on the arm (e_⊥ᵀ q̇ > 0 [W]): a stale torque that drives a motion no row
    watches is removed at k_fast, one that does not is left to the paper's k₀."""

    def _implicit_step(self, gain: Any, Minv: Any, u_no: Any) -> Any:
        assert self._chain is not None and self._last_nominal is not None
        n = self.robot.n
        k0 = float(self.gains[-1])
        e = self._chain[0] - self._last_nominal[0]
        A = self._watched_rows()
        M = np.linalg.inv(Minv)
        if len(A):
            B = M @ A.T
            P = B @ np.linalg.pinv(B.T @ Minv @ B, rcond=1e-10) @ B.T @ Minv
        else:
            P = np.zeros((n, n))
        e_perp = e - P @ e
        k = self.k_fast if float(e_perp @ self._dq) > 0.0 else k0
        Ke = k0 * P + k * (np.eye(n) - P)
        rhs = u_no - (Ke - k0 * np.eye(n)) @ e
        return np.linalg.solve(np.eye(n) + self.dt * Ke - self.dt * (gain @ Minv), rhs)

    def _terms(self, t: float, q: Any, dq: Any, *a: Any, **k: Any) -> Any:
        self._dq = np.asarray(dq)
        return super()._terms(t, q, dq, *a, **k)


def power_gated(k_fast: float, watch: str) -> type[PowerGated]:
    return type(f"PowerGated_{watch}_{k_fast:g}", (PowerGated,), {"k_fast": k_fast, "watch": watch})
