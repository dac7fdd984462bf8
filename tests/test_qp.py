"""Tests of the corrective QP (7), its fast path (8), backends and relaxation."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.typing import NDArray
from scipy.optimize import nnls

from invqp.exceptions import InvalidInput, UnknownName
from invqp.qp import CorrectiveQP, available_backends, get_backend
from invqp.qp.backends.analytic import AnalyticBackend
from invqp.qp.problem import CONFLICT_WEIGHT
from invqp.qp.registry import KNOWN_BACKENDS

Array = NDArray[np.float64]

#: every backend `make test` installs; parametrising over this (not available_backends())
#: makes a missing library fail its tests instead of silently skipping them.
EXPECTED_BACKENDS = [
    "analytic",
    "daqp",
    "quadprog",
    "proxqp",
    "osqp",
    "piqp",
    "clarabel",
    "qpsolvers-daqp",
]

#: max |u_backend − u_exact| (absolute, |u| ~ 1…5) each backend must reach. Worst errors
#: measured over 300 random problems of both kinds (settings in
#: invqp/qp/backends/qpsolvers_backend.py):
#:   analytic 1e-13, daqp 3e-14, quadprog 1e-13, qpsolvers-daqp 2e-14 (exact active set),
#:   proxqp 2e-11, piqp 2e-11, osqp 5e-10 (polished),
#:   clarabel 1e-9 on fast-path problems but 3e-8 on degenerate vertices with 50–200 rows.
#: So every backend meets 1e-8 against the fast path; clarabel gets 1e-7 on many rows.
TOL_FAST = dict.fromkeys(
    ["analytic", "daqp", "quadprog", "proxqp", "osqp", "piqp", "clarabel", "qpsolvers-daqp"],
    1e-8,
)
TOL = {**TOL_FAST, "clarabel": 1e-7}

N = 7


def random_spd(rng: np.random.Generator, n: int) -> Array:
    """A random SPD matrix with condition number ≲ 100 (like a scaled M⁻¹)."""
    Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    return (Q * rng.uniform(0.1, 10.0, n)) @ Q.T


def fast_path_problem(
    rng: np.random.Generator, m: int, W: Array | None, n_inactive: int = 8
) -> tuple[Array, Array, Array, Array]:
    """(u_no, G, h, u_star): exactly the m rows violated by u_no are active at u_star."""
    n = N
    Winv = np.eye(n) if W is None else np.linalg.inv(W)
    C = np.linalg.cholesky(Winv)  # W⁻¹ = C Cᵀ
    Cinv = np.linalg.inv(C)
    while True:
        B, _ = np.linalg.qr(rng.standard_normal((n, n)))
        B = B[:m] + 0.2 * rng.standard_normal((m, n))
        GK = rng.uniform(0.5, 3.0, (m, 1)) * (B @ Cinv.T)  # G_K W⁻¹ G_Kᵀ ≈ diag
        lam = rng.uniform(0.2, 2.0, m)
        S = GK @ Winv @ GK.T
        v = S @ lam  # violations G_K u_no − h_K
        if v.min() > 1e-2:
            break
    u_star = rng.uniform(-2.0, 2.0, n)
    u_no = u_star + Winv @ GK.T @ lam
    hK = GK @ u_star
    Gi = rng.standard_normal((n_inactive, n))
    hi = np.maximum(Gi @ u_star, Gi @ u_no) + rng.uniform(0.05, 1.0, n_inactive)
    G = np.vstack([GK, Gi])
    h = np.concatenate([hK, hi])
    perm = rng.permutation(G.shape[0])
    return u_no, G[perm], h[perm], u_star


def vertex_problem(
    rng: np.random.Generator, k: int, W: Array | None, n_degenerate: int = 0
) -> tuple[Array, Array, Array, Array]:
    """(u_no, G, h, u_star): n rows active with λ > 0, n_degenerate more rows through u_star
    (λ = 0), the other k − n − n_degenerate rows inactive (some violated by u_no)."""
    n = N
    Winv = np.eye(n) if W is None else np.linalg.inv(W)
    GA = rng.standard_normal((n, n)) + 2.0 * np.eye(n)
    u_star = rng.uniform(-2.0, 2.0, n)
    lam = rng.uniform(0.2, 2.0, n)
    u_no = u_star + Winv @ GA.T @ lam
    Gd = rng.standard_normal((n_degenerate, n))
    # degenerate rows: tight at u_star, direction kept outside the cone so λ stays unique
    Gi = rng.standard_normal((k - n - n_degenerate, n))
    hi = Gi @ u_star + rng.uniform(0.05, 1.0, Gi.shape[0])
    G = np.vstack([GA, Gd, Gi])
    h = np.concatenate([GA @ u_star, Gd @ u_star, hi])
    perm = rng.permutation(k)
    return u_no, G[perm], h[perm], u_star


def kkt_residuals(u: Array, u_no: Array, G: Array, h: Array, W: Array | None) -> dict:
    """Primal violation, min multiplier and stationarity residual of u (λ by NNLS on the
    rows active at u)."""
    Wm = np.eye(u.size) if W is None else W
    r = G @ u - h
    act = r >= -1e-6
    grad = Wm @ (u - u_no)
    if act.any():
        lam, res = nnls(G[act].T, -grad)
    else:
        lam, res = np.zeros(0), float(np.linalg.norm(grad))
    return {
        "violation": max(float(r.max()), 0.0),
        "lam_min": float(lam.min()) if lam.size else 0.0,
        "stationarity": res / (1.0 + np.linalg.norm(grad)),
    }


# --------------------------------------------------------------------------- registry


def test_all_expected_backends_available() -> None:
    """Every backend `make test` installs imports here (a missing one fails, not skips)."""
    assert available_backends()[0] == "analytic"
    missing = set(EXPECTED_BACKENDS) - set(available_backends())
    assert not missing, f"backends missing: {sorted(missing)}"
    assert set(KNOWN_BACKENDS) == set(EXPECTED_BACKENDS)


def test_unknown_backend_lists_valid_names() -> None:
    """An unknown backend name raises UnknownName carrying every valid name."""
    with pytest.raises(UnknownName) as err:
        get_backend("cplex")
    assert err.value.valid == list(KNOWN_BACKENDS)
    for name in EXPECTED_BACKENDS:
        assert name in str(err.value)
    with pytest.raises(UnknownName):
        CorrectiveQP(N, backend="nope")


@pytest.mark.parametrize("name", EXPECTED_BACKENDS)
def test_get_backend_returns_new_instances(name: str) -> None:
    """get_backend gives a fresh instance named as asked."""
    a, b = get_backend(name), get_backend(name)
    assert a is not b
    assert a.name == name


# --------------------------------------------------------------------------- fast path


@pytest.mark.parametrize("weighted", [False, True], ids=["W=I", "W=SPD"])
def test_fast_path_is_exact(weighted: bool) -> None:
    """The fast path (8) returns the known optimum for 1…n−1 violated rows."""
    rng = np.random.default_rng(10 + weighted)
    for m in range(1, N):
        for _ in range(10):
            W = random_spd(rng, N) if weighted else None
            u_no, G, h, u_star = fast_path_problem(rng, m, W)
            sol = CorrectiveQP(N, backend="analytic", weight=W).solve(u_no, G, h)
            assert sol.backend == "fast_path"
            assert not sol.fell_back and not sol.relaxed and sol.status == "solved"
            np.testing.assert_allclose(sol.u, u_star, atol=1e-10, rtol=0)
            assert sol.max_violation <= 1e-9


@pytest.mark.parametrize("weighted", [False, True], ids=["W=I", "W=SPD"])
@pytest.mark.parametrize("name", EXPECTED_BACKENDS)
def test_fast_path_equals_backend(name: str, weighted: bool) -> None:
    """Each backend (fast path off) returns the fast path's answer to its tolerance."""
    rng = np.random.default_rng(20 + weighted)
    W0 = random_spd(rng, N) if weighted else None
    fast = CorrectiveQP(N, backend="analytic", weight=W0)
    slow = CorrectiveQP(N, backend=name, weight=W0, fast_path=False)
    for m in range(1, N):
        for _ in range(5):
            u_no, G, h, u_star = fast_path_problem(rng, m, W0)
            a = fast.solve(u_no, G, h)
            b = slow.solve(u_no, G, h)
            assert a.backend == "fast_path"
            assert b.backend == name and not b.relaxed and b.status == "solved"
            assert np.abs(a.u - b.u).max() <= TOL_FAST[name], (m, np.abs(a.u - b.u).max())
            assert np.abs(a.u - u_star).max() <= 1e-10


# --------------------------------------------------------------------------- many rows


@pytest.mark.parametrize("weighted", [False, True], ids=["W=I", "W=SPD"])
@pytest.mark.parametrize("name", EXPECTED_BACKENDS)
def test_backends_agree_many_rows(name: str, weighted: bool) -> None:
    """With ≥ n active rows and 10/50/200 rows, each backend meets KKT and the reference."""
    rng = np.random.default_rng(30 + weighted)
    W0 = random_spd(rng, N) if weighted else None
    H = np.eye(N) if W0 is None else W0
    ref = AnalyticBackend()
    qp = CorrectiveQP(N, backend=name, weight=W0)
    for k in (10, 50, 200):
        for n_deg in (0, 2):
            for _ in range(3):
                u_no, G, h, u_star = vertex_problem(rng, k, W0, n_deg)
                r = ref.solve_kkt(H, -H @ u_no, G, h)
                assert r.status == "solved" and r.x is not None and r.lam is not None
                # the reference itself satisfies KKT exactly
                assert np.abs(r.x - u_star).max() <= 1e-9
                assert (G @ r.x - h).max() <= 1e-10
                assert r.lam.min() >= 0.0
                assert np.abs(H @ (r.x - u_no) + G.T @ r.lam).max() <= 1e-9
                assert np.abs(r.lam * (G @ r.x - h)).max() <= 1e-9
                sol = qp.solve(u_no, G, h)
                assert not sol.relaxed and sol.status == "solved"
                assert sol.fell_back and sol.backend == name
                assert np.abs(sol.u - r.x).max() <= TOL[name], np.abs(sol.u - r.x).max()
                kkt = kkt_residuals(sol.u, u_no, G, h, W0)
                assert kkt["violation"] <= max(TOL[name], 1e-9)
                assert kkt["lam_min"] >= 0.0
                assert kkt["stationarity"] <= 10 * TOL[name], kkt


@pytest.mark.parametrize("name", EXPECTED_BACKENDS)
def test_warm_start_sequence(name: str) -> None:
    """Repeated solves on changing problems (same and different row counts) stay exact."""
    rng = np.random.default_rng(40)
    ref = AnalyticBackend()
    qp = CorrectiveQP(N, backend=name, fast_path=False)
    for i in range(30):
        k = 20 if i % 7 else 25
        u_no, G, h, _ = vertex_problem(rng, k, None)
        r = ref.solve(np.eye(N), -u_no, G, h)
        sol = qp.solve(u_no, G, h)
        assert r.x is not None
        assert np.abs(sol.u - r.x).max() <= TOL[name]


# --------------------------------------------------------------------------- rejection


@pytest.mark.parametrize("name", EXPECTED_BACKENDS)
def test_fast_path_rejected_negative_multiplier(name: str) -> None:
    """Two violated, nearly parallel rows give λ < 0 in (8): the backend finds the optimum."""
    G = np.zeros((2, N))
    G[0, 0] = 1.0
    G[1, 0], G[1, 1] = 1.0, 0.2
    h = np.array([-1.0, -0.1])  # u_no = 0 violates both
    sol = CorrectiveQP(N, backend=name).solve(np.zeros(N), G, h)
    assert sol.fell_back and sol.backend == name and not sol.relaxed
    expected = np.zeros(N)
    expected[0] = -1.0
    assert np.abs(sol.u - expected).max() <= TOL[name]


@pytest.mark.parametrize("name", EXPECTED_BACKENDS)
def test_fast_path_rejected_other_row_violated(name: str) -> None:
    """The projection on the violated row breaks another row: the backend finds the optimum."""
    G = np.zeros((2, N))
    G[0, 0] = 1.0  # u0 ≤ −1, violated by u_no = 0
    G[1, 0], G[1, 1] = -1.0, 1.0  # −u0 + u1 ≤ 0.5, holds at 0, broken at (−1, 0)
    h = np.array([-1.0, 0.5])
    sol = CorrectiveQP(N, backend=name).solve(np.zeros(N), G, h)
    assert sol.fell_back and sol.backend == name and not sol.relaxed
    expected = np.zeros(N)
    expected[:2] = -1.0, -0.5
    assert np.abs(sol.u - expected).max() <= TOL[name]


@pytest.mark.parametrize("name", EXPECTED_BACKENDS)
def test_fast_path_rejected_rank_deficient(name: str) -> None:
    """Duplicated violated rows (G_K rank deficient) go to the backend, answer still exact."""
    rng = np.random.default_rng(50)
    u_no, G, h, u_star = fast_path_problem(rng, 2, None)
    viol = np.flatnonzero(G @ u_no > h)
    G2 = np.vstack([G, G[viol]])
    h2 = np.concatenate([h, h[viol]])
    sol = CorrectiveQP(N, backend=name).solve(u_no, G2, h2)
    assert sol.fell_back and sol.backend == name and not sol.relaxed
    assert np.abs(sol.u - u_star).max() <= TOL[name]


def test_nominal_when_nothing_violated() -> None:
    """No violated row (or no row at all) returns u_no itself, labelled nominal."""
    u_no = np.arange(N, dtype=float)
    qp = CorrectiveQP(N)
    G = np.eye(N)
    sol = qp.solve(u_no, G, u_no + 1.0)
    assert sol.backend == "nominal" and np.array_equal(sol.u, u_no) and not sol.fell_back
    sol = qp.solve(u_no, np.zeros((0, N)), np.zeros(0))
    assert sol.backend == "nominal" and np.array_equal(sol.u, u_no)


# --------------------------------------------------------------------------- relaxation


@pytest.mark.parametrize("soften", [False, True])
@pytest.mark.parametrize("name", EXPECTED_BACKENDS)
def test_infeasible_is_relaxed_by_priority(name: str, soften: bool) -> None:
    """u0 ≤ −1 and −u0 ≤ −1: finite u, relaxed, and the higher-priority row relaxes less,
    with and without the conflicting rows' slack re-priced (soften_conflicts)."""
    G = np.zeros((2, N))
    G[0, 0], G[1, 0] = 1.0, -1.0
    h = np.array([-1.0, -1.0])
    qp = CorrectiveQP(N, backend=name, soften_conflicts=soften)
    for prio, favoured in (([0, 1], 1), ([1, 0], 0)):
        sol = qp.solve(np.full(N, 0.3), G, h, priority=np.array(prio))
        assert np.all(np.isfinite(sol.u))
        assert sol.relaxed and sol.status == "relaxed" and sol.relaxation > 0
        assert sol.slack is not None
        assert sol.slack[favoured] < 0.01 * sol.slack[1 - favoured]
        assert abs(sol.slack.sum() - 2.0) < 1e-6  # the two rows conflict by exactly 2
        assert sol.max_violation == pytest.approx(sol.slack.max())
    sol = qp.solve(np.full(N, 0.3), G, h)  # equal priority: split evenly, up to the pull
    # of u_no (the conflicting rows' slack costs CONFLICT_WEIGHT units of their correction)
    assert sol.slack is not None
    assert abs(sol.slack[0] - sol.slack[1]) < 2 * 0.3 / CONFLICT_WEIGHT + 1e-6


@pytest.mark.parametrize("soften", [False, True])
@pytest.mark.parametrize("name", EXPECTED_BACKENDS)
def test_infeasible_many_rows(name: str, soften: bool) -> None:
    """A squeeze among 50 rows is relaxed to a finite u with small violations elsewhere,
    also when the conflicting rows are re-priced (only they are)."""
    rng = np.random.default_rng(60)
    G = rng.standard_normal((50, N))
    h = np.abs(rng.standard_normal(50)) + 0.1  # feasible (u = 0) ...
    G = np.vstack([G, np.eye(N)[:1], -np.eye(N)[:1]])
    h = np.concatenate([h, [-1.0, -1.0]])  # ... until two rows contradict
    sol = CorrectiveQP(N, backend=name, soften_conflicts=soften).solve(
        rng.standard_normal(N) * 3, G, h
    )
    assert np.all(np.isfinite(sol.u)) and sol.relaxed and sol.relaxation > 0.5
    assert sol.slack is not None and sol.slack[:50].max() < 1e-3


# --------------------------------------------------------------------------- validation


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
@pytest.mark.parametrize("where", ["u_no", "G", "h"])
def test_non_finite_input_rejected(where: str, bad: float) -> None:
    """NaN/inf in u_no, G or h raises InvalidInput naming that argument."""
    rng = np.random.default_rng(70)
    u_no, G, h, _ = fast_path_problem(rng, 2, None)
    args = {"u_no": u_no.copy(), "G": G.copy(), "h": h.copy()}
    args[where].flat[1] = bad
    with pytest.raises(InvalidInput) as err:
        CorrectiveQP(N).solve(args["u_no"], args["G"], args["h"])
    assert err.value.what == where
    with pytest.raises(InvalidInput):  # also with no rows
        CorrectiveQP(N).solve(np.full(N, bad), np.zeros((0, N)), np.zeros(0))


def test_bad_shapes_rejected() -> None:
    """Wrong shapes of u_no, G, h, priority, weight raise InvalidInput naming them."""
    qp = CorrectiveQP(N)
    G, h, u = np.ones((3, N)), np.ones(3), np.zeros(N)
    cases = {
        "u_no": (np.zeros(N + 1), G, h, None),
        "G": (u, np.ones((3, N - 1)), h, None),
        "h": (u, G, np.ones(4), None),
        "priority": (u, G, h, np.zeros(2, dtype=int)),
    }
    for what, args in cases.items():
        with pytest.raises(InvalidInput) as err:
            qp.solve(*args)
        assert err.value.what == what
    with pytest.raises(InvalidInput) as err:
        CorrectiveQP(N, weight=-np.eye(N))
    assert err.value.what == "weight"
    with pytest.raises(InvalidInput) as err:
        CorrectiveQP(N, relax_weight=0.0)
    assert err.value.what == "relax_weight"


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    k=st.integers(0, 40),
    scale=st.sampled_from([1e-6, 1.0, 1e4]),
    name=st.sampled_from(["analytic", "daqp", "quadprog"]),
)
def test_never_raises_always_finite(seed: int, k: int, scale: float, name: str) -> None:
    """Any finite problem (feasible or not, any scale) gives a finite u without raising."""
    rng = np.random.default_rng(seed)
    G = rng.standard_normal((k, N)) * scale
    G[rng.random(k) < 0.1] = 0.0  # some zero rows
    h = rng.standard_normal(k) * scale
    sol = CorrectiveQP(N, backend=name).solve(rng.standard_normal(N) * scale, G, h)
    assert np.all(np.isfinite(sol.u))
    if not sol.relaxed:
        assert sol.max_violation <= 1e-6


@pytest.mark.parametrize("name", ["analytic", "daqp"])
def test_set_weight_changes_metric(name: str) -> None:
    """set_weight(W) per cycle gives the W-optimum (fast path and backend) and validates W."""
    rng = np.random.default_rng(80)
    qp = CorrectiveQP(N, backend=name)
    slow = CorrectiveQP(N, backend=name, fast_path=False)
    for m in (1, 3, N):
        W = random_spd(rng, N)
        u_no, G, h, u_star = fast_path_problem(rng, m, W) if m < N else vertex_problem(rng, 20, W)
        for q in (qp, slow):
            q.set_weight(W)
            sol = q.solve(u_no, G, h)
            assert np.abs(sol.u - u_star).max() <= 1e-8
        qp.set_weight(None)
        assert np.abs(qp.solve(u_no, G, h).u - u_star).max() > 1e-6  # other metric
    with pytest.raises(InvalidInput) as err:
        qp.set_weight(np.triu(random_spd(rng, N)))  # e.g. an unsymmetrised M⁻¹
    assert err.value.what == "weight"


DATA = Path(__file__).resolve().parent / "data"


@pytest.mark.parametrize("backend", ["daqp", "proxqp", "clarabel", "analytic", "quadprog"])
def test_relaxation_over_five_priorities_is_solved(backend: str) -> None:
    """A relaxed problem met by a fuzzed LWR4+ scene at t = 4 ms (39 rows: distance,
    joint position and speed rows of priorities 4, 3, 1 and hard torque-rate rows): with
    slack weights 1e12 apart daqp, proxqp, clarabel and the analytic solver all failed it
    and the supervisor had nothing but the nominal input; now every backend relaxes it,
    keeps the hard rows and leaves no row more broken than its slack says."""
    d = np.load(DATA / "relaxed_qp_five_priorities.npz")
    G, h, hard = d["G"], d["h"], d["hard"].astype(bool)
    qp = CorrectiveQP(G.shape[1], backend=backend)
    qp.set_weight(d["W"])
    sol = qp.solve(d["u_no"], G, h, d["priority"], hard=hard)
    assert sol.status == "relaxed" and sol.slack is not None
    assert (G[hard] @ sol.u <= h[hard] + 1e-6).all()
    assert (G @ sol.u - h <= sol.slack + 1e-6).all()
    # the rows of the highest relaxable priority (the distance rows) give way least
    prio = d["priority"]
    assert sol.slack[prio == 4].max() <= sol.slack[prio == 1].max() + 1e-9


def test_soften_conflicts_stops_buying_slack_with_torque() -> None:
    """Two nearly opposed rows (1e-3 apart) that only an input of 1000 would separate,
    beyond the hard bound |u| ≤ 500: the stiff relaxation spends the whole bound to shave
    the slack; re-priced (the plain supervisor's), it gives way with an input of the size
    of the violation."""
    G = np.zeros((2, N))
    G[0, 0], G[0, 1] = 1.0, 1e-3
    G[1, 0], G[1, 1] = -1.0, 1e-3
    h = np.array([-1.0, -1.0])  # u0 ≤ −1 and u0 ≥ 1, unless u1 is about 1000
    hard = np.zeros(2, bool)
    G = np.vstack([G, np.eye(N), -np.eye(N)])  # |u| ≤ 500
    h = np.concatenate([h, np.full(2 * N, 500.0)])
    hard = np.concatenate([hard, np.ones(2 * N, bool)])
    stiff = CorrectiveQP(N).solve(np.zeros(N), G, h, hard=hard)
    soft = CorrectiveQP(N, soften_conflicts=True).solve(np.zeros(N), G, h, hard=hard)
    assert stiff.relaxed and soft.relaxed
    assert np.abs(stiff.u).max() > 499.0
    assert np.abs(soft.u).max() < 5.0


def test_a_scene_naming_one_backend_imports_no_other_solver_library() -> None:
    """Loading the paper scene and building its supervisor (daqp) imports none of the
    qpsolvers backends' libraries (each backend's imports are tried on its own first use;
    before, the scene check imported all of them, 0.1 s of every `invqp run`)."""
    import subprocess
    import sys

    scene = Path(__file__).resolve().parents[1] / "scenes" / "paper_lwr4.toml"
    code = (
        "import sys, invqp\n"
        f"sc = invqp.load_scene({str(scene)!r})\n"
        "sup = sc.build_supervisor()\n"
        "print(sorted(m for m in ('qpsolvers', 'osqp', 'proxsuite', 'clarabel', 'piqp',"
        " 'quadprog') if m in sys.modules))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]", out.stdout + out.stderr
    assert "daqp" in available_backends() and "analytic" in available_backends()
