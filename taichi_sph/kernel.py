"""Cubic spline smoothing kernel (paper eq. 4), support radius 2h, 2D.

The paper writes W(q) = C (2/3 - q^2 + q^3/2) for q < 1 and C (2-q)^3/6 for 1 <= q < 2 with
C = 10/(7 pi h^2).  With that C the polynomial integrates to 2/3, not 1 (the constant belongs
to the equivalent form 1 - 3/2 q^2 + 3/4 q^3).  We use the normalised kernel

    W(q) = 10/(7 pi h^2) * (1 - 1.5 q^2 + 0.75 q^3)      0 <= q < 1
         = 10/(7 pi h^2) * 0.25 (2 - q)^3                1 <= q < 2
         = 0                                              q >= 2

which is the paper's eq. 4 multiplied by 3/2, so that the integral of W over the plane is 1.
"""
import math

import numpy as np
import taichi as ti

SUPPORT = 2.0  # kernel support radius in units of h
SIGMA = 10.0 / (7.0 * math.pi)


@ti.func
def w(r, h):
    """W(r, h) of eq. 4 (normalised), branch-free."""
    q = r / h
    c = SIGMA / (h * h)
    w1 = 1.0 - 1.5 * q * q + 0.75 * q * q * q
    t = ti.max(2.0 - q, 0.0)
    w2 = 0.25 * t * t * t
    return c * ti.select(q < 1.0, w1, w2)


@ti.func
def grad_factor(r, h):
    """F(r, h) = (1/r) dW/dr, so that grad_i W_ij = F * (x_i - x_j).  Finite at r = 0."""
    q = r / h
    c = SIGMA / (h * h * h * h)
    f1 = -3.0 + 2.25 * q
    t = ti.max(2.0 - q, 0.0)
    f2 = -0.75 * t * t / ti.max(q, 1e-6)
    return c * ti.select(q < 1.0, f1, f2)


@ti.func
def grad_factor_fast(r, inv_r, h, inv_h):
    """`grad_factor` from precomputed 1/r and 1/h (one rsqrt per pair, no division)."""
    q = r * inv_h
    ih2 = inv_h * inv_h
    c = SIGMA * ih2 * ih2
    f1 = -3.0 + 2.25 * q
    t = ti.max(2.0 - q, 0.0)
    f2 = -0.75 * t * t * (h * inv_r)
    return c * ti.select(q < 1.0, f1, f2)


def w_np(r, h):
    """NumPy version of `w` for tests and initialisation."""
    q = np.asarray(r, dtype=float) / h
    c = SIGMA / (h * h)
    w1 = 1.0 - 1.5 * q**2 + 0.75 * q**3
    w2 = 0.25 * np.clip(2.0 - q, 0.0, None) ** 3
    return c * np.where(q < 1.0, w1, w2)
