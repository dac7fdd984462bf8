"""The NumPy references of the policy's and the chain's kernels against the compiled ones."""

from __future__ import annotations

import math

import numpy as np
import pytest

from invqp import kernels
from invqp.exceptions import NumericalFailure
from invqp.invariance.policy import invariance_rows_reference
from invqp.supervisor.augmentation import implicit_nominal_reference, implicit_nominal_step

RNG = np.random.default_rng(2024)
DT = 0.002
TAYLOR = np.array([DT**i / math.factorial(i) for i in range(4)])


@pytest.mark.parametrize("lookahead", [False, True])
@pytest.mark.parametrize("r", [1, 2, 3])
def test_invariance_rows_reference_matches_the_compiled_kernel(r: int, lookahead: bool) -> None:
    """On random rows (zero lower derivatives and rows ahead included) the reference writes
    the compiled kernel's Φ, active rows and bounds and returns its count of rows inside."""
    assert kernels.compiled is not None
    for _ in range(20):
        k = 60
        d = RNG.standard_normal((k, r)) * np.array([0.01, 0.1, 1.0][:r])
        d[::7, 1:] = 0.0
        z = RNG.standard_normal(k) * 10.0 ** (r - 1)
        g = -RNG.uniform(0.5, 20.0, k)
        d_pol = d + 1e-3 * RNG.standard_normal((k, r))
        out_c = (np.empty(k), np.empty(k, bool), np.empty(k))
        out_r = (np.empty(k), np.empty(k, bool), np.empty(k))
        args = (k, r, lookahead, d, d_pol, z, g, TAYLOR[: r + 1])
        n_c = kernels.compiled.invariance_rows(*args, *out_c)
        n_r = invariance_rows_reference(*args, *out_r)
        assert n_c == n_r == int((d_pol[:, 0] > 0.0).sum())
        assert np.array_equal(out_c[1], out_r[1])
        for a, b in ((out_c[0], out_r[0]), (out_c[2], out_r[2])):
            assert (np.abs(a - b) <= 1e-13 * (1.0 + np.abs(b))).all()


def test_invariance_rows_reference_refuses_non_finite_rows_like_the_kernel() -> None:
    """A NaN derivative makes both return −1 and write nothing."""
    assert kernels.compiled is not None
    d = np.array([[0.1, np.nan]])
    for run in (kernels.compiled.invariance_rows, invariance_rows_reference):
        phi = np.full(1, 7.0)
        out = run(1, 2, True, d, d, np.zeros(1), np.full(1, -1.0), TAYLOR[:3], phi,
                  np.zeros(1, bool), np.zeros(1))  # fmt: skip
        assert out == -1 and phi[0] == 7.0


def test_implicit_nominal_reference_matches_the_compiled_step() -> None:
    """On random well-posed steps (c I − Δt G M⁻¹) x = u both solutions agree to 1e-10."""
    assert kernels.compiled is not None
    for n in (1, 3, 7, 12):
        for _ in range(10):
            gain = 50.0 * RNG.standard_normal((n, n))
            B = RNG.standard_normal((n, n))
            Minv = B @ B.T / n + 0.1 * np.eye(n)
            u = 100.0 * RNG.standard_normal(n)
            c = 1.0 + DT * RNG.uniform(0.5, 50.0)
            x_c, x_r = np.empty(n), np.empty(n)
            kernels.compiled.implicit_nominal(n, c, DT, gain, Minv, u, x_c)
            implicit_nominal_reference(n, c, DT, gain, Minv, u, x_r)
            assert np.abs(x_c - x_r).max() <= 1e-10 * (1.0 + np.abs(x_r).max())


@pytest.mark.parametrize("name", ["compiled", "numpy"])
def test_a_singular_implicit_step_raises_numerical_failure(name: str) -> None:
    """A step matrix with a NaN raises NumericalFailure naming the step, either way."""
    n = 4
    with kernels.using(name), pytest.raises(NumericalFailure, match="implicit nominal"):
        implicit_nominal_step(np.zeros((n, n)), np.full((n, n), np.nan), np.ones(n), 1.0, DT)
