"""Batched time jets: a quantity, its time derivatives and the input map of the top one.

A jet of order N holds x, ẋ, …, x⁽ᴺ⁾ for k rows at once, where the top derivative is affine
in the input u: x⁽ᴺ⁾ = (drift) + U u. `d` stores the derivatives with the drift (u = 0) at
index N, `u` stores U. Products follow Leibniz' rule and functions of a scalar Faà di Bruno's
formula; the top derivative of any such expression is again affine in u, its input map being
linear in the operands' maps (d⁽ᴺ⁾(fg)/du = f g_u + g f_u at order zero of the others). So
any closed-form distance between moving features gets its exact derivatives and its row
∂d⁽ᴺ⁾/∂u by writing the formula with these operations. Orders N ≤ 3.
"""

from __future__ import annotations

from math import comb
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from invqp.kinematics import _cross

Array = NDArray[np.float64]


class Jet(NamedTuple):
    """Derivatives and top input map of k quantities.

    Attributes:
        d: (k, N + 1) scalars or (k, N + 1, 3) vectors: x, ẋ, …, x⁽ᴺ⁾ (top: drift).
        u: (k, n) or (k, 3, n): ∂x⁽ᴺ⁾/∂u.
    """

    d: Array
    u: Array

    @property
    def order(self) -> int:
        return self.d.shape[1] - 1

    def take(self, index: NDArray[np.int_] | NDArray[np.float64]) -> Jet:
        """The rows `index`."""
        return Jet(self.d[index], self.u[index])


def constant(values: Array, order: int, n: int) -> Jet:
    """Jets of fixed vectors (k, 3) or scalars (k,): no derivatives, no input."""
    k = values.shape[0]
    d = np.zeros((k, order + 1, *values.shape[1:]))
    d[:, 0] = values
    return Jet(d, np.zeros((k, *values.shape[1:], n)))


def translating(values: Array, motion: Array, n: int) -> Jet:
    """Jets of points (k, 3) moving with a translation whose derivatives are motion
    (k, N, 3) (velocity, acceleration, …): no input."""
    k, order = values.shape[0], motion.shape[1]
    d = np.empty((k, order + 1, 3))
    d[:, 0] = values
    d[:, 1:] = motion
    return Jet(d, np.zeros((k, 3, n)))


def add(a: Jet, b: Jet) -> Jet:
    return Jet(a.d + b.d, a.u + b.u)


def sub(a: Jet, b: Jet) -> Jet:
    return Jet(a.d - b.d, a.u - b.u)


def neg(a: Jet) -> Jet:
    return Jet(-a.d, -a.u)


def scale(c: Array | float, a: Jet) -> Jet:
    """c·a with c a constant per row (k,) or a number."""
    c = np.asarray(c, float)
    if c.ndim == 0:
        return Jet(c * a.d, c * a.u)
    cd = c.reshape((-1,) + (1,) * (a.d.ndim - 1))
    cu = c.reshape((-1,) + (1,) * (a.u.ndim - 1))
    return Jet(cd * a.d, cu * a.u)


def dot(a: Jet, b: Jet) -> Jet:
    """aᵀb of vector jets: a scalar jet."""
    N = a.order
    d = np.zeros(a.d.shape[:2])
    for m in range(N + 1):
        for j in range(m + 1):
            d[:, m] += comb(m, j) * (a.d[:, j] * b.d[:, m - j]).sum(axis=1)
    u = np.einsum("ki,kin->kn", a.d[:, 0], b.u) + np.einsum("ki,kin->kn", b.d[:, 0], a.u)
    return Jet(d, u)


def _skew(x: Array) -> Array:
    """[x]× of (k, 3) vectors: (k, 3, 3)."""
    z = np.zeros(x.shape[0])
    return np.stack(
        (
            np.stack((z, -x[:, 2], x[:, 1]), axis=1),
            np.stack((x[:, 2], z, -x[:, 0]), axis=1),
            np.stack((-x[:, 1], x[:, 0], z), axis=1),
        ),
        axis=1,
    )


def cross(a: Jet, b: Jet) -> Jet:
    """a × b of vector jets."""
    N = a.order
    d = np.zeros(a.d.shape)
    for m in range(N + 1):
        for j in range(m + 1):
            d[:, m] += comb(m, j) * _cross(a.d[:, j], b.d[:, m - j])
    u = _skew(a.d[:, 0]) @ b.u - _skew(b.d[:, 0]) @ a.u
    return Jet(d, u)


def mul(s: Jet, x: Jet) -> Jet:
    """s·x with s a scalar jet and x a scalar or vector jet."""
    N = s.order
    vec = x.d.ndim == 3
    sd = s.d[:, :, None] if vec else s.d
    d = np.zeros(x.d.shape)
    for m in range(N + 1):
        for j in range(m + 1):
            d[:, m] += comb(m, j) * sd[:, j] * x.d[:, m - j]
    if vec:
        u = s.d[:, 0, None, None] * x.u + x.d[:, 0, :, None] * s.u[:, None, :]
    else:
        u = s.d[:, 0, None] * x.u + x.d[:, 0, None] * s.u
    return Jet(d, u)


def compose(g: Jet, f: Array) -> Jet:
    """f(g) for a scalar jet g, given f (k, 4): f, f′, f″, f‴ at g's value."""
    N = g.order
    if N >= 4:  # pragma: no cover - orders are bounded by the kinematics
        raise ValueError("jets of order > 3 are not supported")
    d = np.empty(g.d.shape)
    d[:, 0] = f[:, 0]
    if N >= 1:
        g1 = g.d[:, 1]
        d[:, 1] = f[:, 1] * g1
        if N >= 2:
            g2 = g.d[:, 2]
            d[:, 2] = f[:, 2] * g1**2 + f[:, 1] * g2
            if N >= 3:
                d[:, 3] = f[:, 3] * g1**3 + 3.0 * f[:, 2] * g1 * g2 + f[:, 1] * g.d[:, 3]
    return Jet(d, f[:, 1, None] * g.u)


def sqrt(g: Jet) -> Jet:
    """√g (g > 0)."""
    x = np.maximum(g.d[:, 0], 1e-300)
    r = np.sqrt(x)
    f = np.column_stack((r, 0.5 / r, -0.25 / (x * r), 0.375 / (x * x * r)))
    return compose(g, f)


def reciprocal(g: Jet) -> Jet:
    """1/g (g ≠ 0)."""
    x = g.d[:, 0]
    i = 1.0 / x
    f = np.column_stack((i, -(i**2), 2.0 * i**3, -6.0 * i**4))
    return compose(g, f)


def norm(a: Jet) -> Jet:
    """‖a‖ of a vector jet (a ≠ 0)."""
    return sqrt(dot(a, a))
