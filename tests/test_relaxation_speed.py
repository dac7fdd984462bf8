"""The relaxed QP posed in fewer variables and rows (relaxation.relaxed_rows) is the same
problem as the one with a slack per row and pinned slacks on the hard rows."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.typing import NDArray

from invqp.qp.backends.analytic import AnalyticBackend
from invqp.qp.relaxation import relaxed_rows

Array = NDArray[np.float64]

N = 7


def full_relaxed(
    G: Array, h: Array, rho: Array, hard: NDArray[np.bool_], box: tuple[Array, Array] | None
) -> tuple[Array, Array]:
    """The relaxed rows as they were first written: one t per row, t_i = 0 on the hard rows
    by two rows t_i ≤ 0 and −t_i ≤ 0, the box as rows in u."""
    k, n = G.shape
    Gr = np.zeros((k, n + k))
    Gr[:, :n] = G
    Gr[np.arange(k), n + np.arange(k)] = np.where(hard, 0.0, -1.0 / np.sqrt(rho))
    idx = np.flatnonzero(hard)
    pin = np.zeros((2 * len(idx), n + k))
    pin[np.arange(len(idx)), n + idx] = 1.0
    pin[len(idx) + np.arange(len(idx)), n + idx] = -1.0
    Gr, hr = np.vstack((Gr, pin)), np.concatenate((h, np.zeros(2 * len(idx))))
    if box is not None:
        eye = np.zeros((n, n + k))
        eye[:, :n] = np.eye(n)
        Gr, hr = np.vstack((Gr, eye, -eye)), np.concatenate((hr, box[1], -box[0]))
    return Gr, hr


def solve_u(W: Array, u_no: Array, Gr: Array, hr: Array) -> Array:
    """u of min ½(u − u_no)ᵀW(u − u_no) + ½‖t‖² s.t. Gr (u, t) ≤ hr, by the analytic solver."""
    n = len(u_no)
    H = np.eye(Gr.shape[1])
    H[:n, :n] = W
    f = np.zeros(Gr.shape[1])
    f[:n] = -W @ u_no
    x = AnalyticBackend().solve(H, f, Gr, hr).x
    assert x is not None
    return x[:n]


def random_infeasible(
    rng: np.random.Generator,
) -> tuple[Array, Array, Array, Array, NDArray[np.bool_]]:
    """(W, u_no, G, h, hard): contradicting soft rows, some of them repeated (also with
    another priority), and hard bounds |u| ≤ 5 that stay feasible."""
    Q, _ = np.linalg.qr(rng.standard_normal((N, N)))
    W = (Q * rng.uniform(0.5, 5.0, N)) @ Q.T
    Gs = rng.standard_normal((12, N))
    hs = rng.uniform(-1.0, 0.5, 12)
    Gs = np.vstack([Gs, -Gs[:3]])  # opposed rows: infeasible together
    hs = np.concatenate([hs, rng.uniform(-1.0, -0.2, 3)])
    rep = rng.integers(0, len(hs), 5)
    G = np.vstack([Gs, Gs[rep], np.eye(N), -np.eye(N)])
    h = np.concatenate([hs, hs[rep], np.full(2 * N, 5.0)])
    hard = np.r_[np.zeros(len(hs) + 5, bool), np.ones(2 * N, bool)]
    return W, rng.standard_normal(N) * 3, G, h, hard


@pytest.mark.parametrize("with_box", [False, True])
def test_reduced_relaxation_matches_full(with_box: bool) -> None:
    """On 40 random infeasible problems with repeated rows, hard rows and (optionally) a box,
    the reduced rows give the same u and slack as one slack per row with pinned hard slacks,
    and fewer variables and rows."""
    rng = np.random.default_rng(17)
    for _ in range(40):
        W, u_no, G, h, hard = random_infeasible(rng)
        rho = 10.0 ** rng.integers(1, 4, len(h)).astype(float)
        box = (np.full(N, -4.0), np.full(N, 4.5)) if with_box else None
        Gr, hr = relaxed_rows(G, h, rho, hard, box)
        Gf, hf = full_relaxed(G, h, rho, hard, box)
        assert Gr.shape[1] == N + int((~hard).sum()) - 5  # the 5 repeats share a t
        assert Gr.shape[0] < Gf.shape[0]
        u = solve_u(W, u_no, Gr, hr)
        u_full = solve_u(W, u_no, Gf, hf)
        assert np.abs(u - u_full).max() < 1e-9 * (1.0 + np.abs(u_full).max())
        slack, slack_full = np.maximum(G @ u - h, 0.0), np.maximum(G @ u_full - h, 0.0)
        assert slack.max() > 0.1  # really relaxed
        assert np.abs(slack - slack_full).max() < 1e-9
        assert (G[hard] @ u <= h[hard] + 1e-9).all()


def test_repeated_rows_share_one_slack_with_the_summed_weight() -> None:
    """Two copies of a soft row weighing 1 and 3 become one row weighing 4 (σ = ½); a hard
    copy of it stays a separate row without slack; the first rows' order is kept."""
    g = np.array([[1.0, 2.0], [0.0, 1.0], [1.0, 2.0], [1.0, 2.0]])
    h = np.array([0.5, 1.0, 0.5, 0.5])
    hard = np.array([False, False, False, True])
    Gr, hr = relaxed_rows(g, h, np.array([1.0, 9.0, 3.0, 1.0]), hard, None)
    assert np.array_equal(hr, [0.5, 1.0, 0.5])
    assert np.array_equal(Gr[:, :2], g[[0, 1, 3]])
    assert np.allclose(Gr[:, 2:], [[-0.5, 0.0], [0.0, -1.0 / 3.0], [0.0, 0.0]])


def test_updated_factorisation_meets_kkt_through_many_drops() -> None:
    """On 60 random feasible problems whose active set changes many times (rows added and dropped,
    so the QR of the active rows is updated both ways), the analytic solution meets the
    KKT conditions: stationarity, λ ≥ 0, feasibility and complementarity to 1e-9."""
    rng = np.random.default_rng(5)
    dropped = 0
    for _ in range(60):
        n, k = int(rng.integers(3, 15)), int(rng.integers(20, 80))
        Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
        H = (Q * rng.uniform(0.1, 10.0, n)) @ Q.T
        f = rng.standard_normal(n) * 20.0
        G = rng.standard_normal((k, n))
        h = rng.uniform(0.0, 1.0, k)  # x = 0 is feasible
        r = AnalyticBackend().solve_kkt(H, f, G, h)
        assert r.x is not None and r.lam is not None
        dropped += r.iterations > len(r.active)
        scale = 1.0 + np.abs(f).max() + np.abs(r.lam).max() * np.abs(G).max()
        assert np.abs(H @ r.x + f + G.T @ r.lam).max() < 1e-9 * scale
        assert r.lam.min() >= 0.0
        assert (G @ r.x - h).max() < 1e-9
        assert np.abs(r.lam * (G @ r.x - h)).max() < 1e-9 * scale
    assert dropped >= 40
