"""How much of the curvature term to keep near a feature switch (docs/geometry.md).

The switch-safe second derivative is d̈′ = nᵀÿ + κ·K with K = ẏᵀ∇²φẏ ≥ 0 the curvature
term and κ = Π gᵢ(δᵢ/ρ) ∈ [0, 1]: δᵢ ≥ 0 the distances [m] of the point y (in the shape's
frame) to the planes or cylinders that bound its feature's region, ρ the band [m], and
g(x) = 35x⁴ − 84x⁵ + 70x⁶ − 20x⁷ on [0, 1] (1 beyond). κ = 0 on every region boundary,
so d̈′ is continuous where the feature changes; κ = 1 farther than ρ from every
boundary, where d̈′ = d̈ exactly. g(|x|) is C³ at 0 and at 1, so κ(t) is C³ and its rate
κ̇ (in d⃛′) is exact.

Regions and their boundaries (only those with K ≠ 0 matter):

* box edge (free axis j) and vertex: δᵢ = ||yᵢ| − hᵢ| for every axis;
* capsule core and end: δ = ||z| − L/2|;
* cylinder side: δ = ||z| − L/2|; rim: that and |ρ − R|;
* convex and triangle meshes: κ = 0 everywhere (the curvature term is always left out).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from invqp.geometry import Shape

Array = NDArray[np.float64]


def _g(x: Array) -> tuple[Array, Array]:
    """g and g′ of the band profile at x ≥ 0."""
    c = np.clip(x, 0.0, 1.0)
    g = c**4 * (35.0 - 84.0 * c + 70.0 * c**2 - 20.0 * c**3)
    return g, np.where(x < 1.0, 140.0 * c**3 * (1.0 - c) ** 3, 0.0)


def keep_weight(
    shape: Shape, kinds: NDArray[np.int_], y: Array, dy: Array, band: float
) -> tuple[Array, Array]:
    """κ (k,) and κ̇ (k,) [1/s] for points y (k, 3) [m] with velocities dy (k, 3) [m/s] in
    the shape's frame, nearest features of the given kinds (`invqp.geometry.features`)."""
    k = y.shape[0]
    if band <= 0.0:
        return np.zeros(k), np.zeros(k)
    deltas = shape.region_boundaries(kinds, y, dy, band)  # `Shape.region_boundaries`
    if deltas is None:
        return np.zeros(k), np.zeros(k)
    if not deltas:
        return np.ones(k), np.zeros(k)
    g = [_g(d / band) for d, _ in deltas]
    keep = np.prod([gi for gi, _ in g], axis=0)
    rate = np.zeros(k)
    for i, (_, rd) in enumerate(deltas):
        others = np.prod([g[j][0] for j in range(len(g)) if j != i], axis=0) if len(g) > 1 else 1.0
        rate += g[i][1] * rd / band * others
    return keep, rate
