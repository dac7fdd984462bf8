"""Relaxed cycles reuse what the last one computed without changing its answer: the
weight's Cholesky factor is kept while W has the same values, and DAQP starts cold after
an infeasible problem by an update instead of a new setup."""

from __future__ import annotations

import daqp
import numpy as np

from invqp.qp.backend import INFEASIBLE, SOLVED
from invqp.qp.backends.daqp_direct import DEFAULT_SETTINGS, DaqpBackend
from invqp.qp.relaxed_newton import weight_factor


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
