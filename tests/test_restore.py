"""The lookahead's restoration of rows found outside their augmented safe set (Φ > 0 ≥ h):
`restoring_gamma` and `restore_rows`, in the compiled `policy_blocks` too
(invqp/invariance/cycle_policy.py)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import invqp
from invqp.constraints.base import ConstraintTerms
from invqp.invariance import cycle_policy
from invqp.invariance.cycle_policy import (
    RESTORE_BRAKING,
    RESTORE_SCALE,
    InvariancePolicy,
    RowBlock,
    restoring_gamma,
)
from invqp.invariance.functions import phi_rows
from invqp.invariance.policy import shift_rows

RNG = np.random.default_rng(77)
SCENES = Path(__file__).resolve().parents[1] / "scenes"
DT = 0.002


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


@pytest.mark.parametrize("r", [2, 3])
def test_the_restoring_bound_lowers_phi_in_proportion_to_it(r: int) -> None:
    """γ' = γ (1 + min(1, Φ / 1e-3)): γ at Φ → 0 (continuous), 2γ from Φ = 1e-3 on; held
    over a period, γ' ends every row outside with a lower Φ than (26)'s γ, which holds Φ
    (to its sampling error), by more the further out the row is."""
    d, g = outside_rows(r)
    phi = phi_rows(d, g)
    got = restoring_gamma(phi, g)
    np.testing.assert_allclose(got, g * (1.0 + np.minimum(1.0, phi / RESTORE_SCALE)))
    assert np.all(got < g) and np.all(got >= RESTORE_BRAKING * g)
    np.testing.assert_allclose(restoring_gamma(np.full(3, 1e-15), np.full(3, -2.0)), -2.0)
    taylor = np.array([DT**i / math.factorial(i) for i in range(r + 1)])
    held = phi_rows(shift_rows(d, g, taylor), g)
    restored = phi_rows(shift_rows(d, got, taylor), g)
    assert np.all(restored < held)
    gain = held - restored
    far = phi > np.median(phi)
    assert np.median(gain[far]) > np.median(gain[~far])


def _policy(lookahead: bool) -> InvariancePolicy:
    """One constraint of three rows of degree 3 (augmented distance rows), γ = −2."""
    block = RowBlock("distance", 3, slice(0, 3))
    return InvariancePolicy([block], np.full(3, -2.0), 1, 0.002, lookahead, None, 3.0)


def test_the_policy_lowers_the_bound_of_rows_outside_their_set() -> None:
    """With the lookahead, a row with Φ > 0 ≥ h gets the bound γ' < γ of its Φ on h⁽ʳ⁾
    (and z_c = γ' − b on aᵀu), a row inside its set keeps (26)'s, a row inside the
    constraint (h > 0) the recovery law's; without the lookahead (26) as printed:
    min(z, γ)."""
    d = np.array([[-0.2, 0.3, 0.5], [-0.5, -0.1, 0.0], [0.002, 0.1, 0.0]])
    rows = RNG.standard_normal((3, 7))
    drifts = np.array([0.3, -0.2, 0.1])
    terms = [ConstraintTerms(d, rows, drifts)]
    u_no = np.zeros(7)  # z_nom = the drifts
    out = _policy(True).evaluate(terms, u_no)
    assert out.phi[0] > 0.0 and out.active[0]
    expect = restoring_gamma(out.phi[:1], np.full(1, -2.0))[0]
    assert expect < -2.0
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
    # braking 1: γ' = γ, the bound (26) gives already (the restoration off)
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(cycle_policy, "RESTORE_BRAKING", 1.0)
        held = invqp.simulate(scene, "augmented", progress=False, duration=7.5).metrics
    assert held["violations"]["collision"] > 2e-5
