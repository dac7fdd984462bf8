"""The NumPy references of the policy's and the chain's kernels against the compiled ones."""

from __future__ import annotations

import math

import numpy as np
import pytest

from invqp import kernels
from invqp.constraints.base import ConstraintTerms
from invqp.exceptions import NumericalFailure
from invqp.invariance.cycle_policy import RESTORE_BRAKING, RESTORE_SCALE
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


def _policy_call(terms: list, v: int, margin: np.ndarray | None) -> list:
    """policy_blocks' arguments for `terms` (one block per term, degrees from their shapes)."""
    n = terms[0][1].shape[1]
    blocks, start = [], 0
    for d, _, _ in terms:
        blocks.append((d.shape[1], start, start + len(d)))
        start += len(d)
    K = start
    taylor = np.array([DT**i / math.factorial(i) for i in range(8)])
    return [
        terms, np.array(blocks, np.int64), n, v, True, RNG.standard_normal(n),
        np.full(K, -5.0), taylor, margin, np.empty((K, n)), np.empty(K), np.empty(K),
        np.empty(K), np.empty(K, bool), np.empty(K), np.empty(K), np.zeros(K, bool),
        np.empty(len(terms), np.int64), RESTORE_BRAKING, RESTORE_SCALE,
    ]  # fmt: skip


def _terms(r: int, k: int = 3, n: int = 7, dtype: type = np.float64) -> ConstraintTerms:
    """Random terms of k rows of degree r in `dtype`."""
    parts = (0.1 * RNG.standard_normal((k, r)), RNG.standard_normal((k, n)), RNG.standard_normal(k))
    return ConstraintTerms(*(np.asarray(x, dtype) for x in parts))


def test_policy_blocks_leaves_what_it_does_not_read_to_the_reference() -> None:
    """The compiled policy returns −1 (the caller runs the reference) for float32 terms, a
    negative stride and a relative degree above 3 (0 for views with positive strides, and
    for a plain supervisor's margin, as the reference), and −2 − b for a non-finite
    derivative in block b, as the reference does."""
    from invqp.invariance.cycle_policy import policy_blocks_reference

    assert kernels.compiled is not None
    run = kernels.compiled.policy_blocks
    assert run(*_policy_call([_terms(2), _terms(0)], 1, None)) == 0
    assert run(*_policy_call([_terms(2), _terms(1, dtype=np.float32)], 1, None)) == -1
    reversed_rows = _terms(1)._replace(rows=_terms(1).rows[::-1])  # a negative stride
    assert run(*_policy_call([_terms(2), reversed_rows], 1, None)) == -1
    wide = RNG.standard_normal((3, 3))  # derivatives and drifts as views: read as they are
    assert (
        run(
            *_policy_call(
                [_terms(0), _terms(1)._replace(derivatives=wide[:, :2], drifts=wide[:, 2])], 1, None
            )
        )
        == 0
    )
    assert run(*_policy_call([_terms(2), _terms(4)], 1, None)) == -1
    for call in (run, policy_blocks_reference):
        assert call(*_policy_call([_terms(2), _terms(1)], 0, np.ones(7))) == 0
    bad = _terms(3)
    bad[0][1, 2] = np.nan
    for call in (run, policy_blocks_reference):
        assert call(*_policy_call([_terms(2), _terms(0), bad], 1, None)) == -2 - 2


def test_the_policy_names_a_constraint_with_non_finite_terms_in_either_implementation() -> None:
    """InvariancePolicy.evaluate raises NumericalFailure naming the block whose derivatives
    are not finite, compiled or not, and gives the same rows for float32 terms as for
    float64 ones."""
    from invqp.invariance.cycle_policy import InvariancePolicy, RowBlock

    blocks = [RowBlock("speed", 1, slice(0, 3)), RowBlock("reach", 2, slice(3, 6))]
    policy = InvariancePolicy(blocks, np.full(6, -5.0), 1, DT, True, None, 0.0)
    good = [_terms(1), _terms(2)]
    u = RNG.standard_normal(7)
    want = policy.evaluate(good, u)
    low = [
        ConstraintTerms(*(np.asarray(x, np.float32).astype(np.float64) for x in t)) for t in good
    ]
    as32 = [ConstraintTerms(*(np.asarray(x, np.float32) for x in t)) for t in good]
    with kernels.using("numpy"):
        ref = policy.evaluate(low, u)
    got = policy.evaluate(as32, u)
    for a, b in zip((got.z_c, got.phi, got.active), (ref.z_c, ref.phi, ref.active), strict=True):
        assert np.array_equal(a, b)
    assert np.allclose(want.z_nom, ref.z_nom, atol=1e-5)
    bad = ConstraintTerms(good[1][0].copy(), good[1][1], good[1][2])
    bad[0][0, 1] = np.inf
    for selection in ("compiled", "numpy"):
        with kernels.using(selection), pytest.raises(NumericalFailure, match="reach"):
            policy.evaluate([good[0], bad], u)


@pytest.mark.parametrize("lookahead", [False, True])
def test_a_plain_margin_lowers_the_bounds_as_the_reference_does(lookahead: bool) -> None:
    """With the plain supervisor's margin (γ, −h/Δt and the restoration lowered by ε_i), the
    compiled policy writes the reference's Φ, active rows and bounds (to rounding: both sum
    aᵀu_no and ε_i, in their own orders) on random constraints of degree 1 to 3, rows
    outside their set included, and the margin lowers the bounds of active rows against
    the same call without it."""
    from invqp.invariance.cycle_policy import policy_blocks_reference

    assert kernels.compiled is not None
    lowered = 0
    for _ in range(40):
        terms = [_terms(int(r), k=int(RNG.integers(1, 70))) for r in RNG.integers(1, 4, 3)]
        for tm in terms:
            tm.derivatives[::3, 0] = -np.abs(tm.derivatives[::3, 0])
        margin = RNG.uniform(0.0, 2.0, 7)
        calls = [_policy_call(terms, 0, margin) for _ in range(3)]
        for call in calls[1:]:
            call[:9] = calls[0][:9]  # the same inputs
        calls[2][8] = None  # no margin
        for call in calls:
            call[4] = lookahead
        assert kernels.compiled.policy_blocks(*calls[0]) == 0
        assert policy_blocks_reference(*calls[1]) == 0
        assert kernels.compiled.policy_blocks(*calls[2]) == 0
        assert np.array_equal(calls[0][13], calls[1][13])  # active
        for i in (12, 14, 15):  # Φ, z_c, z_pol
            assert np.allclose(calls[0][i], calls[1][i], rtol=1e-12, atol=1e-12), i
        active = calls[0][13]
        lowered += int((calls[0][15][active] < calls[2][15][active] - 1e-9).sum())
    assert lowered > 100
