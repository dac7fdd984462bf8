"""The lookahead's restoration of rows found outside their augmented safe set (Φ > 0 ≥ h):
`restoring_gamma` and `InvariancePolicy._restore` (invqp/invariance/cycle_policy.py)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import invqp
from invqp.constraints.base import ConstraintTerms
from invqp.invariance.cycle_policy import (
    RESTORE_BRAKING,
    InvariancePolicy,
    RowBlock,
    restoring_gamma,
)
from invqp.invariance.functions import phi_rows

RNG = np.random.default_rng(77)
SCENES = Path(__file__).resolve().parents[1] / "scenes"


def outside_rows(r: int, k: int = 400) -> tuple[np.ndarray, np.ndarray]:
    """k random rows of degree r outside their set but not inside the constraint: h < 0,
    Φ(d, γ) > 0 (some approaching fast), γ (k,) < 0."""
    rows, gammas = [], []
    while len(rows) < k:
        d = RNG.standard_normal(r) * np.array([0.05, 0.5, 5.0, 50.0][:r])
        d[0] = -abs(d[0])
        g = -RNG.uniform(0.5, 20.0)
        if phi_rows(d[None], g)[0] > 0.0:
            rows.append(d)
            gammas.append(g)
    return np.array(rows), np.array(gammas)


@pytest.mark.parametrize("r", [2, 3, 4])
def test_restoring_gamma_is_the_mildest_braking_that_brings_phi_back(r: int) -> None:
    """γ' lies in [2γ, γ]; where braking at 2γ reaches Φ ≤ 0, Φ(d, γ') ≤ 0 and 1e-5 |γ|
    milder does not (the mildest: the tangency's closed form for r = 2, 3, the bisection
    for r = 4), Φ checked by the batched closed forms; elsewhere γ' = 2γ. For r = 2 it is
    γ' = ḣ²/(2h) of Φ = h − ḣ²/(2γ') = 0, from below."""
    d, g = outside_rows(r, 400 if r < 4 else 60)
    got = restoring_gamma(d, g)
    assert np.all(got >= RESTORE_BRAKING * g) and np.all(got <= g)
    reach = phi_rows(d, RESTORE_BRAKING * g) <= 0.0
    assert reach.any() and (~reach).any()  # both cases drawn
    assert np.all(phi_rows(d[reach], got[reach]) <= 0.0)
    assert np.all(phi_rows(d[reach], got[reach] + 1e-5 * np.abs(g[reach])) > 0.0)
    np.testing.assert_array_equal(got[~reach], RESTORE_BRAKING * g[~reach])
    if r == 2:
        exact = d[reach, 1] ** 2 / (2.0 * d[reach, 0])
        assert np.all(got[reach] <= exact)
        np.testing.assert_allclose(got[reach], exact, rtol=0, atol=2e-6 * np.abs(g).max())


def _policy(lookahead: bool) -> InvariancePolicy:
    """One constraint of three rows of degree 3 (augmented distance rows), γ = −2."""
    block = RowBlock("distance", 3, slice(0, 3))
    return InvariancePolicy([block], np.full(3, -2.0), 1, 0.002, lookahead, None, 3.0)


def test_the_policy_lowers_the_bound_of_rows_outside_their_set() -> None:
    """With the lookahead, a row with Φ > 0 ≥ h gets the bound γ' < γ on h⁽ʳ⁾ (and z_c =
    γ' − b on aᵀu), a row inside its set keeps (26)'s, a row inside the constraint (h > 0)
    the recovery law's; without the lookahead (26) as printed: min(z, γ)."""
    d = np.array([[-0.2, 0.3, 0.5], [-0.5, -0.1, 0.0], [0.002, 0.1, 0.0]])
    rows = RNG.standard_normal((3, 7))
    drifts = np.array([0.3, -0.2, 0.1])
    terms = [ConstraintTerms(d, rows, drifts)]
    u_no = np.zeros(7)  # z_nom = the drifts
    g = np.full(1, -2.0)
    expect = restoring_gamma(d[:1], g)[0]
    assert -4.0 < expect < -2.0  # reachable: milder than twice γ
    out = _policy(True).evaluate(terms, u_no)
    assert out.phi[0] > 0.0 and out.active[0]
    assert out.z_pol[0] == pytest.approx(expect, abs=0.0)
    assert out.z_c[0] == pytest.approx(expect - drifts[0], abs=1e-15)
    assert not out.active[1]  # inside its set: untouched
    assert out.recovering[2] and out.z_pol[2] < -2.0  # inside the constraint: recovery
    paper = _policy(False).evaluate(terms, u_no)
    assert paper.z_pol[0] == pytest.approx(min(drifts[0], -2.0), abs=0.0)


def test_the_restoration_keeps_the_multi_obstacle_scene_within_micrometres() -> None:
    """multi_obstacle_lwr4, augmented: the box's row crosses Φ = 0 at 320 mm while a
    correction for ball_low acts; held at Φ = 1.2 mm by (26), it ended 1.19 mm inside
    (2026-12-17, after a 1e-16 change of rounding). Restored, every row stays within
    20 µm; with the restoration off the same run breaks that."""
    scene = invqp.load_scene(SCENES / "multi_obstacle_lwr4.toml")
    kept = invqp.simulate(scene, "augmented", progress=False, duration=7.5).metrics
    assert kept["diverged_at_s"] is None and kept["stopped_at_s"] is None
    assert max(kept["violations"].values()) <= 2e-5
    original = InvariancePolicy._restore
    try:
        InvariancePolicy._restore = lambda *args: None  # type: ignore[method-assign]
        held = invqp.simulate(scene, "augmented", progress=False, duration=7.5).metrics
    finally:
        InvariancePolicy._restore = original  # type: ignore[method-assign]
    assert held["violations"]["collision"] > 2e-5
