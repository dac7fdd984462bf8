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

from invqp.robot.kinematics import _cross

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


_LEIBNIZ: dict[int, Array] = {}


def _leibniz(order: int) -> Array:
    """W (N + 1, N + 1, N + 1): W[m, i, j] = C(m, i) where i + j = m (Leibniz' rule)."""
    w = _LEIBNIZ.get(order)
    if w is None:
        w = np.zeros((order + 1,) * 3)
        for m in range(order + 1):
            for i in range(m + 1):
                w[m, i, m - i] = comb(m, i)
        _LEIBNIZ[order] = w
    return w


def dot(a: Jet, b: Jet) -> Jet:
    """aᵀb of vector jets: a scalar jet."""
    pairs = np.einsum("kid,kjd->kij", a.d, b.d)  # every a⁽ⁱ⁾ᵀb⁽ʲ⁾
    d = np.einsum("mij,kij->km", _leibniz(a.order), pairs)
    u = np.einsum("ki,kin->kn", a.d[:, 0], b.u) + np.einsum("ki,kin->kn", b.d[:, 0], a.u)
    return Jet(d, u)


def _cross_map(x: Array, m: Array) -> Array:
    """x × (each column of m): x (k, 3), m (k, 3, n) → (k, 3, n)."""
    return np.swapaxes(_cross(x[:, None, :], np.swapaxes(m, 1, 2)), 1, 2)


def cross(a: Jet, b: Jet) -> Jet:
    """a × b of vector jets."""
    pairs = _cross(a.d[:, :, None, :], b.d[:, None, :, :])  # every a⁽ⁱ⁾ × b⁽ʲ⁾
    d = np.einsum("mij,kijd->kmd", _leibniz(a.order), pairs)
    u = _cross_map(a.d[:, 0], b.u) - _cross_map(b.d[:, 0], a.u)
    return Jet(d, u)


def mul(s: Jet, x: Jet) -> Jet:
    """s·x with s a scalar jet and x a scalar or vector jet."""
    w = _leibniz(s.order)
    if x.d.ndim == 3:
        pairs = s.d[:, :, None, None] * x.d[:, None, :, :]
        d = np.einsum("mij,kijd->kmd", w, pairs)
        u = s.d[:, 0, None, None] * x.u + x.d[:, 0, :, None] * s.u[:, None, :]
    else:
        d = np.einsum("mij,kij->km", w, s.d[:, :, None] * x.d[:, None, :])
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
