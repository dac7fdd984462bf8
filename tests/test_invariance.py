"""Tests of invqp.invariance.functions: invariance functions (23)-(25) and policy (26)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import minimize_scalar

from invqp.exceptions import InvalidInput
from invqp.invariance.functions import (
    invariance_function,
    invariance_functions,
    invariance_functions_general,
    validate_gamma,
)
from invqp.invariance.policy import PolicyResult, policy

RTOL = 1e-9


# --------------------------------------------------------------------------- helpers


def p_of_s(d: np.ndarray, gamma: float, s: np.ndarray | float) -> np.ndarray:
    """p(s) = sum_k h^(k) s^k / k! + gamma s^r / r!  (23)."""
    r = len(d)
    s = np.asarray(s, dtype=float)
    out = gamma * s**r / math.factorial(r)
    for k in range(r):
        out = out + d[k] * s**k / math.factorial(k)
    return out


def brute_force_phi(d, gamma: float, n_grid: int = 20001) -> float:
    """max_{s>=0} p(s) by a dense grid on [0, S] plus bounded refinement of every grid
    local maximum; S exceeds the Cauchy bound of the roots of p'."""
    d = np.asarray(d, dtype=float)
    r = len(d)
    if r == 1:
        return float(d[0])
    n = r - 1
    c = [d[j + 1] * math.factorial(n) / (math.factorial(j) * gamma) for j in range(n)]
    S = 1.5 * (1.0 + max(abs(x) for x in c))
    s = np.linspace(0.0, S, n_grid)
    v = p_of_s(d, gamma, s)
    best = max(float(v[0]), float(v.max()))
    interior = np.nonzero((v[1:-1] >= v[:-2]) & (v[1:-1] >= v[2:]))[0] + 1
    for i in [0, *interior]:  # s = 0 too: a maximum may hide inside the first cell
        res = minimize_scalar(
            lambda x: -float(p_of_s(d, gamma, x)),
            bounds=(s[max(i - 1, 0)], s[i + 1]),
            method="bounded",
            options={"xatol": 1e-14},
        )
        best = max(best, -float(res.fun))
    return best


def close(phi: float, ref: float, d) -> bool:
    """Relative agreement at RTOL on the scale of the data."""
    scale = max(1.0, abs(ref), float(np.max(np.abs(d))))
    return abs(phi - ref) <= RTOL * scale


def random_case(rng: np.random.Generator, r: int) -> tuple[np.ndarray, float]:
    """Random derivatives over several decades, some exact zeros; gamma in [-10, -0.1]."""
    d = rng.normal(size=r) * 10.0 ** rng.uniform(-1.0, 1.0, size=r)
    d[rng.random(r) < 0.1] = 0.0
    gamma = -(10.0 ** rng.uniform(-1.0, 1.0))
    return d, gamma


def misprinted_phi3(h: float, hd: float, hdd: float, g: float) -> float:
    """(25) with the paper's misprinted set (II) = {hd^2 - 2 hd gamma < 0}."""
    if (hd <= 0 and hdd <= 0) or hd * hd - 2 * hd * g < 0:
        return h
    with np.errstate(invalid="ignore"):
        t = -hdd / g + np.sqrt(hdd**2 / g**2 - 2 * hd / g)
    return float(h + hd * t + hdd * t**2 / 2 + g * t**3 / 6)


# --------------------------------------------------------------------------- Phi vs brute force


@pytest.mark.parametrize("r", [1, 2, 3, 4, 5])
def test_phi_matches_brute_force_random(r: int) -> None:
    """Phi equals a brute-force maximisation of p over s >= 0 for 300 random cases."""
    rng = np.random.default_rng(1234 + r)
    for _ in range(300):
        d, g = random_case(rng, r)
        phi = invariance_function(d, g)
        ref = brute_force_phi(d, g)
        assert close(phi, ref, d), (d, g, phi, ref)
        assert phi >= d[0]


@settings(max_examples=200, deadline=None)
@given(
    r=st.integers(1, 5),
    data=st.lists(st.floats(-50.0, 50.0), min_size=5, max_size=5),
    gamma=st.floats(-20.0, -0.05),
)
def test_phi_matches_brute_force_hypothesis(r: int, data: list[float], gamma: float) -> None:
    """Hypothesis: Phi equals the brute-force maximum of p for arbitrary inputs, r = 1..5."""
    d = np.array(data[:r])
    phi = invariance_function(d, gamma)
    assert math.isfinite(phi)
    assert close(phi, brute_force_phi(d, gamma), d)


def test_closed_forms_r1_r2() -> None:
    """r = 1 gives Phi = h; r = 2 gives h for hd <= 0 and h - hd^2/(2 gamma) otherwise."""
    assert invariance_function([-0.3], -1.0) == -0.3
    assert invariance_function([-0.3, -2.0], -1.0) == -0.3
    assert invariance_function([-0.3, 0.0], -1.0) == -0.3
    assert invariance_function([-1.0, 1.0], -2.0) == pytest.approx(-0.75, abs=1e-15)


# --------------------------------------------------------------------------- r = 3 borders


@pytest.mark.parametrize(
    ("d", "g"),
    [
        ([0.1, 0.0, 0.0], -1.0),  # hd = 0, hdd = 0: corner of (I)
        ([0.1, 0.0, 2.0], -1.0),  # hd = 0, hdd > 0: roots 0 and 4, max at t_max
        ([0.1, 0.0, -2.0], -1.0),  # hd = 0, hdd < 0: in (I)
        ([0.1, 1e-9, 0.0], -1.0),  # just outside (I) through hd
        ([0.1, -1e-9, 0.0], -1.0),  # just inside (I)
        ([0.1, 0.0, 1e-9], -1.0),  # just outside (I) through hdd
        ([0.1, 0.0, -1e-9], -1.0),  # just inside (I)
        ([0.1, -1.0, 1e-9], -1.0),  # hd < 0, tiny hdd > 0: in (II)
    ],
)
def test_r3_border_of_set_I(d: list[float], g: float) -> None:
    """On and around the border of set (I) (hd = 0, hdd = 0) Phi equals brute force."""
    phi = invariance_function(d, g)
    assert close(phi, brute_force_phi(d, g), d)
    assert phi >= d[0]


def test_r3_hd_zero_hdd_positive_value() -> None:
    """hd = 0, hdd > 0: roots 0 and t = -2 hdd/gamma, Phi = p(t) = h + 2 hdd^3 / (3 gamma^2)."""
    h, hdd, g = -1.0, 2.0, -1.0
    expected = h + 2.0 * hdd**3 / (3.0 * g * g)
    assert invariance_function([h, 0.0, hdd], g) == pytest.approx(expected, rel=1e-14)


@pytest.mark.parametrize("hdd", [0.5, 1.0, 3.0])
@pytest.mark.parametrize("eps", [0.0, 1e-9, -1e-9])
def test_r3_border_of_set_II(hdd: float, eps: float) -> None:
    """At hdd^2 - 2 gamma hd = 0 (double root, inflection) and +-1e-9 around it Phi = h
    up to brute force; the double root alone must not give Phi = p(t_max) < h."""
    g = -1.5
    hd = hdd**2 / (2 * g) + eps  # discriminant = -2 g eps
    d = [0.2, hd, hdd]
    phi = invariance_function(d, g)
    ref = brute_force_phi(d, g)
    assert close(phi, ref, d)
    assert phi == pytest.approx(0.2, abs=1e-8)
    if eps == 0.0:
        assert phi == 0.2


def test_r3_exact_discriminant_zero() -> None:
    """Exact discriminant 0 with representable numbers: hd = -1, hdd = 2, gamma = -2."""
    d = [0.0, -1.0, 2.0]
    assert 2.0**2 - 2 * (-2.0) * (-1.0) == 0.0
    assert invariance_function(d, -2.0) == 0.0
    assert close(invariance_function(d, -2.0), brute_force_phi(d, -2.0), d)


def test_r3_both_roots_positive_max_at_zero_or_tmax() -> None:
    """hd < 0 < hdd with real roots: both roots >= 0; Phi = max(h, p(t_max)) either way."""
    g = -1.0
    low = [0.0, -0.4, 1.0]  # p(t_max) < h: max at s = 0
    high = [0.0, -0.4, 3.0]  # p(t_max) > h
    assert invariance_function(low, g) == 0.0
    assert close(invariance_function(low, g), brute_force_phi(low, g), low)
    assert invariance_function(high, g) > 0.0
    assert close(invariance_function(high, g), brute_force_phi(high, g), high)


def test_r3_misprinted_set_II_disagrees_with_brute_force() -> None:
    """Where the misprinted (II) (hd^2 - 2 hd gamma < 0) and the corrected one disagree the
    corrected Phi matches brute force and the misprinted one does not."""
    h, hd, hdd, g = -1.0, -0.5, 3.0, -1.0
    assert hd * hd - 2 * hd * g < 0  # misprinted (II) holds -> would return h
    assert hdd * hdd - 2 * g * hd >= 0  # corrected (II) does not hold
    ref = brute_force_phi([h, hd, hdd], g)
    phi = invariance_function([h, hd, hdd], g)
    assert close(phi, ref, [h, hd, hdd])
    assert ref > 10.0  # the constraint will be violated by ~14
    assert misprinted_phi3(h, hd, hdd, g) == h  # misprint: "inactive", unsafe
    assert abs(misprinted_phi3(h, hd, hdd, g) - ref) > 10.0

    # the other direction: corrected (II) holds, the misprint would evaluate sqrt(<0)
    h, hd, hdd = 0.5, -3.0, 1.0
    assert hdd * hdd - 2 * g * hd < 0
    assert invariance_function([h, hd, hdd], g) == h
    assert math.isnan(misprinted_phi3(h, hd, hdd, g))


# --------------------------------------------------------------------------- batched, general


@pytest.mark.parametrize("r", [1, 2, 3, 4, 5, 6])
def test_batched_equals_scalar(r: int) -> None:
    """invariance_functions (batched, scalar or per-row gamma) equals invariance_function."""
    rng = np.random.default_rng(77 + r)
    k = 400
    cases = [random_case(rng, r) for _ in range(k)]
    d = np.array([c[0] for c in cases])
    g = np.array([c[1] for c in cases])
    scalar = np.array([invariance_function(d[i], g[i]) for i in range(k)])
    batched = invariance_functions(d, g)
    assert batched.shape == (k,)
    assert batched.dtype == np.float64
    np.testing.assert_allclose(batched, scalar, rtol=1e-12, atol=1e-12)
    batched_scalar_gamma = invariance_functions(d, -1.3)
    scalar_g = np.array([invariance_function(d[i], -1.3) for i in range(k)])
    np.testing.assert_allclose(batched_scalar_gamma, scalar_g, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("r", [1, 2, 3])
def test_general_method_equals_closed_forms(r: int) -> None:
    """The general root method equals the closed forms for r = 1, 2, 3 (incl. zeros)."""
    rng = np.random.default_rng(5 + r)
    d = rng.normal(size=(2000, r)) * 10.0 ** rng.uniform(-1, 1, size=(2000, r))
    d[rng.random(d.shape) < 0.15] = 0.0
    g = -(10.0 ** rng.uniform(-1, 1, size=2000))
    closed = invariance_functions(d, g)
    general = invariance_functions_general(d, g)
    scale = np.maximum(1.0, np.abs(d).max(axis=1))
    assert np.all(np.abs(closed - general) <= 1e-10 * scale)


def test_batched_empty_and_r4_loop_free_shape() -> None:
    """Zero rows give an empty result; r >= 4 works on a large batch with per-row gamma."""
    assert invariance_functions(np.zeros((0, 3)), -1.0).shape == (0,)
    assert invariance_functions(np.zeros((0, 4)), -1.0).shape == (0,)
    rng = np.random.default_rng(0)
    d = rng.normal(size=(500, 4))
    out = invariance_functions(d, -np.ones(500))
    assert out.shape == (500,)
    assert np.all(np.isfinite(out))
    assert np.all(out >= d[:, 0])


def test_batched_does_not_alias_input() -> None:
    """The r = 1 result is a copy: modifying it leaves the input untouched."""
    d = np.array([[0.5], [-0.5]])
    out = invariance_functions(d, -1.0)
    out[0] = 99.0
    assert d[0, 0] == 0.5


# --------------------------------------------------------------------------- invalid input


@pytest.mark.parametrize("bad", [0.0, 1.0, math.nan, math.inf, -math.inf])
def test_bad_gamma_refused(bad: float) -> None:
    """gamma >= 0, NaN or +-inf is refused with InvalidInput('gamma', ...)."""
    with pytest.raises(InvalidInput) as info:
        invariance_function([0.0, 1.0], bad)
    assert info.value.what == "gamma"
    assert "must be < 0" in info.value.expected
    with pytest.raises(InvalidInput):
        invariance_functions(np.zeros((3, 2)), bad)
    with pytest.raises(InvalidInput):
        invariance_functions(np.zeros((3, 2)), np.array([-1.0, bad, -1.0]))
    with pytest.raises(InvalidInput):
        validate_gamma(bad)
    with pytest.raises(InvalidInput):
        validate_gamma(np.array([-1.0, bad]))
    with pytest.raises(InvalidInput):
        policy(np.zeros((1, 2)), np.zeros(1), np.zeros(1), bad)


def test_validate_gamma_accepts_negative() -> None:
    """validate_gamma returns a float for scalars and an array for arrays."""
    assert validate_gamma(-2) == -2.0
    assert isinstance(validate_gamma(-2.0), float)
    out = validate_gamma(np.array([-1.0, -3.0]))
    assert isinstance(out, np.ndarray)
    np.testing.assert_array_equal(out, [-1.0, -3.0])
    with pytest.raises(InvalidInput):
        validate_gamma("fast")


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_nonfinite_derivatives_refused(bad: float) -> None:
    """NaN / inf derivatives are refused with InvalidInput (never a NaN Phi)."""
    with pytest.raises(InvalidInput) as info:
        invariance_function([0.0, bad, 1.0], -1.0)
    assert info.value.what == "derivatives"
    for r in (1, 2, 3, 4):
        d = np.zeros((3, r))
        d[1, r - 1] = bad
        with pytest.raises(InvalidInput):
            invariance_functions(d, -1.0)
        with pytest.raises(InvalidInput):
            policy(d, np.zeros(3), np.zeros(3), -1.0)


def test_bad_shapes_refused() -> None:
    """Empty derivatives, wrong dimensions and mismatched gamma / z_no shapes are refused."""
    with pytest.raises(InvalidInput):
        invariance_function([], -1.0)
    with pytest.raises(InvalidInput):
        invariance_function([[0.0, 1.0]], -1.0)
    with pytest.raises(InvalidInput):
        invariance_functions(np.zeros((3, 0)), -1.0)
    with pytest.raises(InvalidInput):
        invariance_functions(np.zeros(3), -1.0)
    with pytest.raises(InvalidInput):
        invariance_functions(np.zeros((3, 2)), -np.ones(2))
    with pytest.raises(InvalidInput):
        policy(np.zeros((3, 2)), np.zeros(3), np.zeros(2), -1.0)
    with pytest.raises(InvalidInput):
        policy(np.zeros((3, 2)), None, np.zeros(3), -1.0)
    with pytest.raises(InvalidInput):
        policy(np.zeros((3, 2)), np.array([0.0, math.nan, 0.0]), np.zeros(3), -1.0)


# --------------------------------------------------------------------------- policy (26)


def test_policy_rows_r2() -> None:
    """r = 2: inactive rows keep z_no, (IV) rows get min(z_no, gamma), boundary min(z_no, 0)."""
    d = np.array(
        [
            [-1.0, 0.5],  # Phi < 0: inactive
            [0.0, 1.0],  # Phi > 0, hd > 0: (IV)
            [-0.25, 1.0],  # Phi = 0 exactly, hd > 0: (IV)
            [0.0, -1.0],  # Phi = 0, hd < 0: boundary, not (IV)
            [0.0, 0.0],  # Phi = 0, hd = 0: boundary
            [0.3, 0.0],  # Phi > 0, hd = 0: (IV) second part
            [0.3, -1.0],  # Phi > 0, hd < 0: min(z_no, 0)
            [0.0, 1.0],  # (IV) with z_no below gamma: keeps z_no
        ]
    )
    g = np.full(8, -2.0)
    phi = invariance_functions(d, g)
    assert phi[2] == 0.0
    z_no = np.array([5.0, 5.0, 5.0, 5.0, 5.0, 5.0, 5.0, -7.0])
    res = policy(d, phi, z_no, g)
    assert isinstance(res, PolicyResult)
    np.testing.assert_array_equal(res.active, [False, True, True, True, True, True, True, True])
    np.testing.assert_array_equal(res.z_c, [5.0, -2.0, -2.0, 0.0, 0.0, -2.0, 0.0, -7.0])
    # negative z_no on a boundary row is kept (min(z_no, 0))
    res2 = policy(d[3:4], phi[3:4], np.array([-0.5]), -2.0)
    np.testing.assert_array_equal(res2.z_c, [-0.5])


def test_policy_rows_r3() -> None:
    """r = 3: (IV) when hd > 0 or hdd > 0 (Phi >= 0), or Phi > 0 with hd = hdd = 0."""
    d = np.array(
        [
            [0.0, 0.0, 1.0],  # hdd > 0: (IV)
            [0.0, 1.0, -5.0],  # hd > 0: (IV)
            [0.0, -1.0, -1.0],  # Phi = 0, no positive lower derivative: 0
            [0.0, 0.0, 0.0],  # Phi = 0, all zero: 0
            [0.1, 0.0, 0.0],  # Phi > 0, all zero: (IV)
            [-1.0, 0.0, 0.0],  # inactive
        ]
    )
    phi = invariance_functions(d, -1.0)
    res = policy(d, phi, np.full(6, 3.0), -1.0)
    np.testing.assert_array_equal(res.active, [True, True, True, True, True, False])
    np.testing.assert_array_equal(res.z_c, [-1.0, -1.0, 0.0, 0.0, -1.0, 3.0])


def test_policy_r1() -> None:
    """r = 1: Phi = h; (IV) = {h > 0} -> min(z_no, gamma); h = 0 -> min(z_no, 0)."""
    d = np.array([[-0.1], [0.0], [0.2], [0.2]])
    phi = invariance_functions(d, -1.0)
    res = policy(d, phi, np.array([4.0, 4.0, 4.0, -3.0]), -1.0)
    np.testing.assert_array_equal(res.active, [False, True, True, True])
    np.testing.assert_array_equal(res.z_c, [4.0, 0.0, -1.0, -3.0])


def test_policy_r0() -> None:
    """r = 0 (input constraint): active iff z_no >= 0, z_c = min(z_no, 0); phi is ignored."""
    d = np.zeros((4, 0))
    z_no = np.array([-1.0, 0.0, 2.0, -0.0])
    res = policy(d, None, z_no, -1.0)
    np.testing.assert_array_equal(res.active, [False, True, True, True])
    np.testing.assert_array_equal(res.z_c, [-1.0, 0.0, 0.0, 0.0])
    res2 = policy(d, np.array([math.nan] * 4), z_no, -np.ones(4))
    np.testing.assert_array_equal(res2.z_c, res.z_c)


# --------------------------------------------------------------------------- dynamics


def _exact_step(x: np.ndarray, z: np.ndarray, dt: np.ndarray) -> np.ndarray:
    """Exact step of the integrator chain x^(r) = z over per-row durations dt."""
    r = x.shape[1]
    out = np.empty_like(x)
    dtc = dt[:, None]
    for k in range(r):
        acc = z[:, None] * dtc ** (r - k) / math.factorial(r - k)
        for j in range(k, r):
            acc = acc + x[:, j : j + 1] * dtc ** (j - k) / math.factorial(j - k)
        out[:, k] = acc[:, 0]
    return out


def _simulate(r: int, x0: np.ndarray, z_no: float, gamma: float, dt: float, steps: int):
    """Integrate h^(r) = z_c (policy with constant outward z_no) with event location on
    Phi = 0 (bisection of the step length), so the switching happens on the boundary as in
    continuous time. Returns histories of h and Phi."""
    x = x0.copy()
    k = x.shape[0]
    g = np.full(k, gamma)
    zn = np.full(k, z_no)
    h_hist, phi_hist = [x[:, 0].copy()], [invariance_functions(x, g)]
    for _ in range(steps):
        phi = invariance_functions(x, g)
        z = policy(x, phi, zn, g).z_c
        tau = np.full(k, dt)
        x_new = _exact_step(x, z, tau)
        phi_new = invariance_functions(x_new, g)
        cross = (phi < 0.0) & (phi_new > 1e-13)
        if cross.any():
            lo, hi = np.zeros(k), tau.copy()
            for _ in range(40):
                mid = 0.5 * (lo + hi)
                pm = invariance_functions(_exact_step(x, z, mid), g)
                below = pm < 0.0
                lo = np.where(below, mid, lo)
                hi = np.where(below, hi, mid)
            tau = np.where(cross, hi, tau)
            x_new = _exact_step(x, z, tau)
        x = x_new
        h_hist.append(x[:, 0].copy())
        phi_hist.append(invariance_functions(x, g))
    return np.array(h_hist), np.array(phi_hist)


@pytest.mark.parametrize("r", [2, 3])
def test_policy_renders_phi_le_0_invariant(r: int) -> None:
    """Chain of integrators h^(r) = z_c with outward z_no: starting with Phi < 0, h never
    exceeds 1e-6 and Phi stays <= ~0 (invariance of {Phi <= 0}), and the boundary is reached."""
    rng = np.random.default_rng(2024 + r)
    k = 12
    x0 = np.zeros((k, r))
    x0[:, 0] = -rng.uniform(0.2, 2.0, size=k)
    x0[:, 1:] = rng.normal(scale=0.3, size=(k, r - 1))
    gamma = -2.0
    assert np.all(invariance_functions(x0, gamma) < 0.0)
    h, phi = _simulate(r, x0, z_no=1.5, gamma=gamma, dt=5e-3, steps=800)
    assert np.all(np.isfinite(h))
    assert h.max() <= 1e-6
    assert phi.max() <= 1e-6
    # not vacuous: every trajectory came close to the constraint
    assert np.all(h.max(axis=0) > -1e-3)
