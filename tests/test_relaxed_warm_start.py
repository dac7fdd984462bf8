"""Relaxed cycles reuse what the last one computed without changing its answer: the
semi-smooth Newton starts from the last cycle's violated set, the weight's Cholesky factor
is kept while W has the same values, and DAQP starts cold after an infeasible problem by
an update instead of a new setup."""

from __future__ import annotations

import daqp
import numpy as np
import pytest
import test_relaxation_speed as trs

from invqp.qp import relaxation
from invqp.qp.backend import INFEASIBLE, SOLVED
from invqp.qp.backends.daqp_direct import DEFAULT_SETTINGS, DaqpBackend
from invqp.qp.relaxation import Problem, relaxed_in_u
from invqp.qp.relaxed_newton import weight_factor


def problems(seed: int, count: int) -> list[tuple[Problem, np.ndarray]]:
    """Random infeasible problems (non-binding hard rows) with slack weights 1e3…1e9."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(count):
        W, u_no, G, h, hard = trs.random_infeasible(rng)
        h[hard] = 50.0
        rho = 1e3 * 1000.0 ** rng.integers(0, 3, len(h)).astype(float)
        out.append((Problem(W, False, lambda W=W: np.linalg.inv(W), u_no, G, h, None, hard), rho))
    return out


def count_qr(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    """A counter of the Householder QRs relaxed_in_u runs."""
    calls = [0]
    qr = relaxation.dgeqrf

    def counted(*args: object, **kwargs: object) -> object:
        calls[0] += 1
        return qr(*args, **kwargs)

    monkeypatch.setattr(relaxation, "dgeqrf", counted)
    return calls


def test_right_guess_gives_the_same_minimiser_in_one_qr(monkeypatch: pytest.MonkeyPatch) -> None:
    """Given the violated set of the minimiser, relaxed_in_u returns the cold start's u bit
    for bit after one QR, where the cold start took more on most problems."""
    calls = count_qr(monkeypatch)
    cold_qr = []
    for problem, rho in problems(31, 30):
        calls[0] = 0
        u_cold = relaxed_in_u(problem, rho, None)
        if u_cold is None:  # not converged from u_no (the relaxation solves the QP then)
            continue
        cold_qr.append(calls[0])
        S = (problem.G @ u_cold - problem.h > 0) & ~problem.hard
        calls[0] = 0
        u_warm = relaxed_in_u(problem, rho, None, S)
        assert calls[0] == 1
        assert u_warm is not None and np.array_equal(u_warm, u_cold)
    assert len(cold_qr) >= 20 and np.mean(cold_qr) > 2.0, cold_qr


def test_wrong_guess_still_gives_the_minimiser() -> None:
    """A random or empty guess, or one of another length, changes the answer by rounding
    only: the same minimiser to 1e-9 (or None, the QP's turn, on at most 1 in 10)."""
    rng = np.random.default_rng(37)
    checked = declined = 0
    for problem, rho in problems(41, 30):
        u_cold = relaxed_in_u(problem, rho, None)
        if u_cold is None:
            continue
        checked += 1
        k = len(problem.h)
        for guess in (rng.random(k) < 0.5, np.zeros(k, bool), np.ones(k + 3, bool)):
            u = relaxed_in_u(problem, rho, None, guess)
            if u is None:
                declined += 1
                continue
            assert np.abs(u - u_cold).max() <= 1e-9 * (1.0 + np.abs(u_cold).max())
    assert checked >= 20 and declined <= 0.1 * 3 * checked


def test_relaxation_remembers_the_violated_set(monkeypatch: pytest.MonkeyPatch) -> None:
    """The same relaxed problem solved twice by one Relaxation: the second solve takes one
    QR and gives the first one's u bit for bit."""
    calls = count_qr(monkeypatch)
    rel = relaxation.Relaxation(DaqpBackend(), 1e3, False)
    monkeypatch.setattr(relaxation, "bounded_relaxed_in_u", lambda *args: None)
    for problem, rho in problems(43, 10):
        priority = np.log10(rho / 1e3) / 3.0
        problem = problem._replace(priority=priority)
        calls[0] = 0
        first = rel.solve(problem, False, 0.0)
        first_qr = calls[0]
        calls[0] = 0
        second = rel.solve(problem, False, 0.0)
        assert first.backend == second.backend == relaxation.NEWTON
        assert calls[0] == 1 <= first_qr
        assert np.array_equal(first.u, second.u)


def test_weight_factor_follows_the_values_of_w() -> None:
    """The factor is kept for equal values (read-only), and computed anew when the same
    array is changed in place."""
    rng = np.random.default_rng(47)
    A = rng.standard_normal((7, 7))
    W = A @ A.T + 7.0 * np.eye(7)
    first = weight_factor(W, False)
    assert first is not None and not first.flags.writeable
    assert weight_factor(W.copy(), False) is first
    np.testing.assert_allclose(first.T @ first, W, rtol=1e-12)
    W += np.eye(7)  # a caller's buffer, refilled in place
    second = weight_factor(W, False)
    assert second is not None and second is not first
    np.testing.assert_allclose(second.T @ second, W, rtol=1e-12)
    assert weight_factor(-W, False) is None  # not positive definite: not factored


def random_qp(rng: np.random.Generator, n: int, k: int, scale: float) -> tuple[np.ndarray, ...]:
    """(H, f, G, h) of a random QP, infeasible for small `scale` on most draws."""
    A = rng.standard_normal((n, n))
    return (
        A @ A.T + n * np.eye(n),
        rng.standard_normal(n),
        rng.standard_normal((k, n)),
        rng.standard_normal(k) * scale,
    )


def test_daqp_after_an_infeasible_problem_is_a_cold_start() -> None:
    """After an infeasible problem the backend keeps its DAQP model, and its next answer
    equals a fresh setup's bit for bit, with the same iterations, over 400 problems."""
    rng = np.random.default_rng(53)
    backend = DaqpBackend()
    compared = 0
    cold = True  # the first problem: a setup
    for i in range(400):
        H, f, G, h = random_qp(rng, 7, 25, (0.02, 0.5, 3.0)[i % 3])
        model = backend._model
        result = backend.solve(H, f, G, h)
        if model is not None:
            assert backend._model is model  # updated, not set up again
        if cold:
            fresh = daqp.Model()
            fresh.settings = dict(DEFAULT_SETTINGS)
            fresh.setup(H, f, G, h)
            x, _, exitflag, info = fresh.solve()
            assert result.iterations == int(info["iterations"])
            assert result.status == (INFEASIBLE if exitflag == -1 else SOLVED)
            if exitflag >= 0:
                assert np.array_equal(result.x, x)
            compared += 1
        cold = result.status == INFEASIBLE
    assert compared > 100
