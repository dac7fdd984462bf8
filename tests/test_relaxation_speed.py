"""The relaxed QP made cheap: posed in fewer variables and rows (relaxation.relaxed_rows)
it is the same problem as with a slack per row and pinned slacks on the hard rows; solved in
u alone (relaxation.relaxed_in_u, and relaxed_newton.bounded_relaxed_in_u with its bounds
kept) it gives the QP's answer; the analytic solver's updated factorisation still meets
the KKT conditions."""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import pytest
import test_qp
from numpy.typing import NDArray

from invqp import kernels
from invqp.qp import relaxation
from invqp.qp.backends.analytic import AnalyticBackend
from invqp.qp.registry import get_backend
from invqp.qp.relaxation import NEWTON, Problem, Relaxation, relaxed_in_u, relaxed_rows
from invqp.qp.relaxed_newton import BOUNDED_SPREAD, bounded_relaxed_in_u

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


def weighted(W: Array, u_no: Array, G: Array, h: Array, hard: NDArray[np.bool_]) -> Problem:
    """The corrective QP in the weight W (not the identity, W⁻¹ on demand), all rows of one
    priority."""
    return Problem(W, False, lambda W=W: np.linalg.inv(W), u_no, G, h, None, hard)


def far_apart(
    rng: np.random.Generator, levels: int
) -> tuple[Array, Array, Array, Array, NDArray[np.bool_], Array]:
    """(W, u_no, G, h, hard, ρ): `random_infeasible` with its hard rows far away (they do
    not bind) and slack weights 1e3 · 1000^(0 … levels − 1), as priorities give them."""
    W, u_no, G, h, hard = random_infeasible(rng)
    h[hard] = 50.0
    rho = 1e3 * 1000.0 ** rng.integers(0, levels, len(h)).astype(float)
    return W, u_no, G, h, hard, rho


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


def relaxed_objective(W: Array, u_no: Array, G: Array, h: Array, rho: Array, u: Array) -> float:
    """½ (u − u_no)ᵀ W (u − u_no) + ½ Σ ρ max(0, G u − h)² (all rows soft)."""
    d = u - u_no
    return float(0.5 * d @ W @ d + 0.5 * np.sum(rho * np.maximum(G @ u - h, 0.0) ** 2))


@pytest.mark.parametrize("identity", [False, True])
def test_newton_in_u_matches_the_qp_in_u_and_t(identity: bool) -> None:
    """On 40 random infeasible problems with non-binding hard rows, the semi-smooth Newton
    solution in u (relaxed_in_u) is the (u, t) QP's to 1e-9, with the same slack."""
    rng = np.random.default_rng(23)
    rel = Relaxation(get_backend("daqp"), 1e3, False)
    solved = 0
    for _ in range(40):
        W, u_no, G, h, hard = random_infeasible(rng)
        h[hard] = 50.0  # far away: the hard rows do not bind
        W = np.eye(N) if identity else W
        rho = 10.0 ** rng.integers(1, 5, len(h)).astype(float)
        problem = Problem(W, identity, lambda W=W: np.linalg.inv(W), u_no, G, h, None, hard)
        u = relaxed_in_u(problem, rho, None)
        assert u is not None
        u_qp, used, status = rel._solve_qp(problem, rho)
        assert status == "relaxed" and used == "daqp"
        assert np.abs(u - u_qp).max() < 1e-9 * (1.0 + np.abs(u_qp).max())
        assert np.maximum(G @ u - h, 0.0).max() > 0.1  # really relaxed
        solved += 1
    assert solved == 40


def exact_minimiser(
    W: Array, u_no: Array, G: Array, h: Array, rho: Array, u_guess: Array
) -> Array | None:
    """The minimiser of ½ (u − u_no)ᵀ W (u − u_no) + ½ Σ ρ max(0, G u − h)² in rational
    arithmetic, for the rows u_guess violates; None when it does not violate the same rows
    (so the guess's set is not the optimum's)."""
    n = len(u_no)
    Wf = [[Fraction(x) for x in r] for r in W]
    Gf = [[Fraction(x) for x in r] for r in G]
    hf, rf = [Fraction(x) for x in h], [Fraction(x) for x in rho]
    S = [i for i in range(len(h)) if G[i] @ u_guess > h[i]]
    A = [
        [Wf[a][c] + sum(rf[i] * Gf[i][a] * Gf[i][c] for i in S) for c in range(n)] for a in range(n)
    ]
    b = [
        sum(Wf[a][c] * Fraction(u_no[c]) for c in range(n))
        + sum(rf[i] * hf[i] * Gf[i][a] for i in S)
        for a in range(n)
    ]
    for c in range(n):  # Gauss–Jordan elimination, exact (A is SPD: no pivoting needed)
        for r in range(n):
            if r != c and A[r][c]:
                m = A[r][c] / A[c][c]
                A[r] = [x - m * y for x, y in zip(A[r], A[c], strict=True)]
                b[r] -= m * b[c]
    u = [b[c] / A[c][c] for c in range(n)]
    violated = [i for i in range(len(h)) if sum(Gf[i][j] * u[j] for j in range(n)) > hf[i]]
    return np.array([float(x) for x in u]) if violated == S else None


def test_the_compiled_newton_repeats_its_reference_bit_for_bit_on_crowded_rows() -> None:
    """relaxed_newton and its scalar reference give the same bits on 1500 crowded problems:
    n = 1…3 inputs, 8…30 soft rows, half of them repeated or opposed copies of their
    neighbour, weights up to 1e5 apart, bounds ±0.3 that bind, 1 or 20 Newton steps (the
    kernel's bounded least squares once wrote past its work space into the merge's
    weights, a 1-ulp difference in 1 of 6000 such calls)."""
    from invqp.qp.relaxed_newton_reference import relaxed_newton_reference

    assert kernels.compiled is not None
    kernel = kernels.compiled.relaxed_newton
    rng = np.random.default_rng(0)
    solved = 0
    for _ in range(750):
        n, k = int(rng.integers(1, 4)), int(rng.integers(8, 31))
        Lt = np.eye(n) * rng.uniform(0.5, 2.0, n)
        u_no = 3.0 * rng.standard_normal(n)
        G = rng.standard_normal((k, n))
        for i in range(1, k, 2):
            if rng.random() < 0.6:
                G[i] = -G[i - 1] if rng.random() < 0.7 else G[i - 1]
        h = rng.standard_normal(k) - 2.0
        rho = 10.0 ** rng.integers(0, 6, k).astype(float)
        soft, lo, hi = np.ones(k, bool), np.full(n, -0.3), np.full(n, 0.3)
        for steps in (1, 20):
            got, want = np.empty(n), np.empty(n)
            a = kernel(n, k, Lt, u_no, G, h, rho, soft, lo, hi, steps, got)
            b = relaxed_newton_reference(n, k, Lt, u_no, G, h, rho, soft, lo, hi, steps, want)
            assert a == b and got.tobytes() == want.tobytes(), (n, k, steps, got, want)
            solved += a
    g = [-2.04, 2.04, -2.69, -2.08, 2.73, -0.79, 1.59, 2.28, -0.27, -2.56, -2.18, 2.41]
    h = np.array([-1.61, -2.05, -1.71, -0.6, -2.52, -2.43, -0.73, 0.13, -0.65, 0.31, -2.01, -1.76])
    rho = np.array([1e3, 10, 10, 10, 10, 10, 10, 1e3, 1e3, 100, 10, 10], dtype=float)
    args = (1, 12, np.eye(1), np.array([-0.17]), np.array(g)[:, None].copy(), h, rho,
            np.ones(12, bool), np.array([-0.5]), np.array([0.5]), 25)  # fmt: skip
    got, want = np.empty(1), np.empty(1)
    assert kernel(*args, got) == relaxed_newton_reference(*args, want)
    assert got.tobytes() == want.tobytes()
    assert solved > 300  # the Newton did settle on many


@pytest.mark.parametrize("implementation", ["compiled", "numpy"])
def test_newton_in_u_is_exact_for_weights_1e15_apart_with_opposed_rows(
    implementation: str,
) -> None:
    """Slack weights 1e3…1e15 (five priorities 1000× apart, where the (u, t) QP loses
    digits) on rows of which some are repeated or opposed (g and −g both violated: a joint
    speed's two bounds when the set between them is empty): the compiled Newton in u and
    its reference give the exact (rational-arithmetic) minimiser to 1e-11 relative on at
    least 8 of 10 problems; unmerged, such a pair is a rank-deficient block of the
    heaviest rows and the QR lost 1e-9…1e-7 of u."""
    rng = np.random.default_rng(29)
    checked = merged = 0
    for _ in range(10):
        W, u_no, G, h, hard, rho = far_apart(rng, 5)
        problem = weighted(W, u_no, G, h, hard)
        with kernels.using(implementation):
            u = relaxed_in_u(problem, rho, None)
        if u is None:  # not settled in NEWTON_STEPS (the relaxation then solves the QP)
            continue
        soft = ~hard
        u_exact = exact_minimiser(W, u_no, G[soft], h[soft], rho[soft], u)
        if u_exact is None:  # a row at its bound to rounding: Newton's set is off by it
            continue
        assert np.abs(u - u_exact).max() < 1e-11 * (1.0 + np.abs(u_exact).max())
        violated = np.flatnonzero(soft & (G @ u > h))
        merged += int(any((G[i] == -G[j]).all() for i in violated for j in violated if i < j))
        checked += 1
    assert checked >= 8
    assert merged >= 3  # opposed rows were violated together


def test_binding_hard_rows_leave_the_newton_path() -> None:
    """When the minimiser without the hard rows breaks one (a tight bound |u| ≤ 0.05, or a
    box), relaxed_in_u gives None, and the relaxation's answer keeps them: the bounded
    Newton's (these are bounds on single inputs), which is the QP's to 1e-7."""
    rng = np.random.default_rng(31)
    for with_box in (False, True):
        W, u_no, G, h, hard = random_infeasible(rng)
        h[hard] = 50.0 if with_box else 0.05
        box = (np.full(N, -0.05), np.full(N, 0.05)) if with_box else None
        problem = weighted(W, u_no, G, h, hard)
        rho = np.full(len(h), 1e3)
        assert relaxed_in_u(problem, rho, box) is None
        rel = Relaxation(get_backend("daqp"), 1e3, False)
        rel.box = box
        sol = rel.solve(problem, False, 0.0)
        assert sol.status == "relaxed" and sol.backend == NEWTON
        assert np.abs(sol.u - qp_answer(problem, rho, box)).max() <= 1e-7
        assert (G[hard] @ sol.u <= h[hard] + 1e-6).all()
        assert np.abs(sol.u).max() <= 0.05 + 1e-6


@pytest.mark.parametrize("name", test_qp.EXPECTED_BACKENDS)
def test_the_qp_path_still_relaxes_with_every_backend(
    name: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """With the Newton path switched off, each backend's (u, t) QP (then the analytic
    solver, then the ladder) still passes test_qp's relaxation tests: they keep testing the
    backends, which the Newton path would otherwise bypass."""
    monkeypatch.setattr(relaxation, "relaxed_in_u", lambda *args: None)
    for soften in (False, True):
        test_qp.test_infeasible_is_relaxed_by_priority(name, soften)
        test_qp.test_infeasible_many_rows(name, soften)
    if name in ("daqp", "proxqp", "clarabel", "analytic", "quadprog"):
        test_qp.test_relaxation_over_five_priorities_is_solved(name)


def qp_answer(problem: Problem, rho: Array, box: tuple[Array, Array] | None) -> Array:
    """u of the relaxed problem as the (u, t) QP gives it (the analytic solver)."""
    rel = Relaxation(AnalyticBackend(), 1e3, False)
    rel.box = box
    u, used, status = rel._solve_qp(problem, rho)
    assert status == "relaxed", used
    return u


def test_the_bounded_newton_keeps_binding_bounds() -> None:
    """Binding hard rows on one input (|u| ≤ 0.05, as torque limits are) and a binding box
    (the plain supervisor's step box), weights within BOUNDED_SPREAD: bounded_relaxed_in_u
    keeps them to rounding, gives the QP's u to 1e-7 and meets the KKT conditions of f
    within the bounds (zero gradient on the free inputs, pointing out at the others)."""
    rng = np.random.default_rng(31)
    kept = 0
    for trial in range(12):
        W, u_no, G, h, hard = random_infeasible(rng)
        with_box = trial % 2 == 1
        h[hard] = 50.0 if with_box else 0.05
        box = (np.full(N, -0.05), np.full(N, 0.05)) if with_box else None
        problem = weighted(W, u_no, G, h, hard)
        rho = np.full(len(h), 1e3) * 10.0 ** rng.integers(0, 4, len(h))
        assert relaxed_in_u(problem, rho, box) is None  # the LAPACK Newton declines
        u = bounded_relaxed_in_u(problem, rho, box)
        assert u is not None
        assert np.abs(u).max() <= 0.05 + 1e-12
        assert np.abs(u - qp_answer(problem, rho, box)).max() <= 1e-7
        soft = ~hard
        e = G[soft] @ u - h[soft]
        grad = W @ (u - u_no) + G[soft].T @ (rho[soft] * np.maximum(e, 0.0))
        at_upper, at_lower = u >= 0.05 - 1e-12, u <= -0.05 + 1e-12
        free = ~(at_upper | at_lower)
        scale = 1.0 + np.abs(grad).max()
        assert np.abs(grad[free]).max(initial=0.0) <= 1e-8 * scale
        assert (grad[at_upper] <= 1e-8 * scale).all() and (grad[at_lower] >= -1e-8 * scale).all()
        kept += int((~free).sum())
    assert kept >= 12  # the bounds did bind


def test_the_bounded_newton_declines_far_apart_weights_and_other_hard_rows() -> None:
    """Soft weights more than BOUNDED_SPREAD apart, or a binding hard row on two inputs
    (not a bound): bounded_relaxed_in_u gives None (the LAPACK Newton or the QP solves it),
    and the relaxation's answer keeps the hard row."""
    rng = np.random.default_rng(32)
    W, u_no, G, h, hard = random_infeasible(rng)
    problem = weighted(W, u_no, G, h, hard)
    rho = np.full(len(h), 1e3)
    spread = rho.copy()
    spread[0] *= 10.0 * BOUNDED_SPREAD
    assert bounded_relaxed_in_u(problem, spread, None) is None
    free = bounded_relaxed_in_u(problem, rho, None)
    assert free is not None
    row = np.zeros(N)
    row[:2] = np.sign(free[:2].sum())  # binding: the answer without it breaks it
    G2, h2 = np.vstack([G, row]), np.append(h, 0.5 * abs(free[:2].sum()))
    hard2 = np.append(hard, True)
    problem = weighted(W, u_no, G2, h2, hard2)
    rho2 = np.full(len(h2), 1e3)
    assert bounded_relaxed_in_u(problem, rho2, None) is None
    sol = Relaxation(get_backend("daqp"), 1e3, False).solve(problem, False, 0.0)
    assert sol.status == "relaxed"
    assert (G2[hard2] @ sol.u <= h2[hard2] + 1e-6).all()


def test_an_infinite_slack_weight_leaves_the_newton_to_the_qp() -> None:
    """A weight that overflowed to inf (a conflict's weight times the priorities' factor):
    both Newton variants give None (the QP solves it) instead of the kernel's refusal."""
    rng = np.random.default_rng(33)
    W, u_no, G, h, hard = random_infeasible(rng)
    problem = weighted(W, u_no, G, h, hard)
    rho = np.full(len(h), 1e3)
    assert relaxed_in_u(problem, rho, None) is not None  # finite: answered
    rho[0] = np.inf
    assert relaxed_in_u(problem, rho, None) is None
    assert bounded_relaxed_in_u(problem, rho, None) is None


@pytest.mark.parametrize("implementation", ["compiled", "numpy"])
def test_newton_in_u_settles_with_rows_exactly_on_their_bounds(implementation: str) -> None:
    """Two rows put exactly on their bounds at the optimum (a kink of f: the quadratics with
    and without them share the minimiser, and by rounding the violated set would cycle
    between them; 36 of 58 such problems went unsettled): the Newton in u settles on at
    least 55 of them, at the (u, t) QP's answer to 1e-6."""
    rng = np.random.default_rng(41)
    settled = tried = 0
    for _ in range(60):
        W, u_no, G, h, hard, rho = far_apart(rng, 3)
        problem = weighted(W, u_no, G, h, hard)
        with kernels.using(implementation):
            u = relaxed_in_u(problem, rho, None)
        free = np.flatnonzero(~hard & (G @ u - h < 0)) if u is not None else []
        if not len(free):
            continue
        for j in free[:2]:
            h[j] = G[j] @ u  # on its bound at the optimum, to rounding
        problem = weighted(W, u_no, G, h, hard)
        tried += 1
        with kernels.using(implementation):
            u = relaxed_in_u(problem, rho, None)
        if u is not None:
            settled += 1
            want = qp_answer(problem, rho, None)
            assert np.abs(u - want).max() <= 1e-6 * (1.0 + np.abs(want).max())
    assert tried >= 50 and settled >= tried - 3
