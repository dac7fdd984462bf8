"""The split decay's projector (`invqp.supervisor.augmentation._projector`) with more rows
than joints: the n-dimensional form equals the regularised Gram form."""

from __future__ import annotations

import numpy as np

from invqp.supervisor.augmentation import _projector

RNG = np.random.default_rng(5)


def _gram_form(B: np.ndarray, Minv: np.ndarray) -> np.ndarray:
    """B (Bᵀ M⁻¹ B + δ I)⁻¹ Bᵀ M⁻¹ with δ = 1e-10 trace, by the SVD of L⁻¹ B (M = L Lᵀ)."""
    L = np.linalg.cholesky(np.linalg.inv(Minv))
    U, s, _ = np.linalg.svd(np.linalg.solve(L, B), full_matrices=False)
    w = s**2 / (s**2 + 1e-10 * float(np.sum(s**2)) + 1e-300)
    return L @ (U * w) @ U.T @ np.linalg.inv(L)


def test_many_rows_give_the_same_projector_as_few() -> None:
    """For m > n columns (full rank or rank-deficient, scaled over 6 decades) the projector
    equals the regularised Gram form to 1e-12 and is M⁻¹-orthogonal (M⁻¹ P symmetric);
    for m ≤ n the Gram form itself runs, to 1e-9."""
    for _ in range(100):
        n, m, r = 7, int(RNG.integers(8, 80)), int(RNG.integers(1, 8))
        A = RNG.standard_normal((n, n))
        M = A @ A.T + n * np.eye(n)
        Minv = np.linalg.inv(M)
        B = RNG.standard_normal((n, r)) @ RNG.standard_normal((r, m)) * 10.0 ** RNG.uniform(-3, 3)
        P = _projector(B, M, Minv)
        assert np.abs(P - _gram_form(B, Minv)).max() <= 1e-12 * max(1.0, np.abs(P).max())
        assert np.allclose(Minv @ P, (Minv @ P).T, atol=1e-12 * np.abs(Minv @ P).max())
        few = B[:, : min(r, n)]
        Pf = _projector(few, M, Minv)
        assert np.abs(Pf - _gram_form(few, Minv)).max() <= 1e-9 * max(1.0, np.abs(Pf).max())
