"""Smoothing kernels, 2D, support radius 2h: the cubic spline (paper eq. 4) and Wendland C2.

Each formula is written once, as a branch-free @ti.pyfunc of q = r/h and the normalisation
c (callable from Taichi and from Python), with the two operations that differ between the
two passed in: `select(cond, a, b)` and `maximum(a, b)`.  The @ti.func wrappers, which the
solver calls, pass ti.select and ti.max; the NumPy wrappers (`*_np`, for seeding, analysis
and tests) pass np.where and np.maximum.  (ti.select itself is no NumPy select outside a
kernel: it computes a * cond + b * (1 - cond).)

Cubic spline.  The paper writes W(q) = C (2/3 - q^2 + q^3/2) for q < 1 and C (2-q)^3/6 for
1 <= q < 2 with C = 10/(7 pi h^2).  With that C the polynomial integrates to 2/3, not 1 (the
constant belongs to the equivalent form 1 - 3/2 q^2 + 3/4 q^3).  We use the normalised kernel

    W(q) = 10/(7 pi h^2) * (1 - 1.5 q^2 + 0.75 q^3)      0 <= q < 1
         = 10/(7 pi h^2) * 0.25 (2 - q)^3                1 <= q < 2
         = 0                                              q >= 2

which is the paper's eq. 4 multiplied by 3/2, so that the integral of W over the plane is 1.
"""
import math

import numpy as np
import taichi as ti

SIGMA = 10.0 / (7.0 * math.pi)


# ------------------------------------------------------------------- the formulas, once
@ti.pyfunc
def cubic_w(q, c, select: ti.template(), maximum: ti.template()):
    """Cubic spline W = c w(q), c = SIGMA / h^2."""
    w1 = 1.0 - 1.5 * q * q + 0.75 * q * q * q
    t = maximum(2.0 - q, 0.0)
    w2 = 0.25 * t * t * t
    return c * select(q < 1.0, w1, w2)


@ti.pyfunc
def cubic_grad(q, c, inv_q, select: ti.template(), maximum: ti.template()):
    """Cubic spline (1/r) dW/dr = c f(q), c = SIGMA / h^4; inv_q = 1/q, any finite value
    at q = 0 (the q < 1 branch does not use it), so the result is finite at r = 0."""
    f1 = -3.0 + 2.25 * q
    t = maximum(2.0 - q, 0.0)
    f2 = -0.75 * t * t * inv_q
    return c * select(q < 1.0, f1, f2)


@ti.pyfunc
def wendland_w(q, c, maximum: ti.template()):
    """Wendland C2 W = c (1 - q/2)^4 (2q + 1), c = WENDLAND / h^2."""
    t = maximum(1.0 - 0.5 * q, 0.0)
    return c * t * t * t * t * (2.0 * q + 1.0)


@ti.pyfunc
def wendland_grad(q, c, maximum: ti.template()):
    """Wendland C2 (1/r) dW/dr = c (1 - q/2)^3, c = -5 WENDLAND / h^4 (finite at r = 0)."""
    t = maximum(1.0 - 0.5 * q, 0.0)
    return c * t * t * t


# ------------------------------------------------------------------- cubic spline
@ti.func
def w(r, h):
    """W(r, h) of eq. 4 (normalised), branch-free."""
    return cubic_w(r / h, SIGMA / (h * h), ti.select, ti.max)


@ti.func
def grad_factor(r, h):
    """F(r, h) = (1/r) dW/dr, so that grad_i W_ij = F * (x_i - x_j).  Finite at r = 0."""
    q = r / h
    return cubic_grad(q, SIGMA / (h * h * h * h), 1.0 / ti.max(q, 1e-6), ti.select, ti.max)


@ti.func
def grad_factor_fast(r, inv_r, h, inv_h):
    """`grad_factor` from precomputed 1/r and 1/h (one rsqrt per pair, no division)."""
    ih2 = inv_h * inv_h
    return cubic_grad(r * inv_h, SIGMA * ih2 * ih2, h * inv_r, ti.select, ti.max)


def w_np(r, h):
    """NumPy version of `w` for tests and initialisation."""
    q = np.asarray(r, dtype=float) / h
    return cubic_w(q, SIGMA / (h * h), np.where, np.maximum)


def grad_np(r, h):
    """NumPy version of `grad_factor`."""
    q = np.asarray(r, dtype=float) / h
    return cubic_grad(q, SIGMA / (h * h * h * h), 1.0 / np.maximum(q, 1e-6), np.where,
                      np.maximum)


# ------------------------------------------------------------------- Wendland C2 (addition)
# Wendland C2 (Wendland 1995), 2D, the same support 2h:
#     W(q) = 7/(4 pi h^2) (1 - q/2)^4 (2q + 1),   q = r/h < 2
#     (1/r) dW/dr = -35/(4 pi h^4) (1 - q/2)^3
# An addition (Scene.kernel = "wendland_c2"), not a replacement.  Its Fourier transform is
# positive, so it has no pairing instability at any neighbour number (Dehnen & Aly 2012):
# where refinement zones meet, a coarse particle sees the fine lattice with h_ij = 1.5 h_fine,
# i.e. ~2 fine spacings, which is where the cubic spline pairs particles (measured: at a 2:1
# transition of a still tank the cubic spline clumps particles to 0.04 dx by 0.8 s; Wendland
# keeps them above 0.7 dx).  Lattice normalisation sum_j x_j dW/dx_j dx^2: 0.979 at
# h = 1.33 dx, 0.997 at h = 1.5 dx (cubic spline: 1.0145 at 1.33).
KERNELS = ("cubic_spline", "wendland_c2")
WENDLAND = 7.0 / (4.0 * math.pi)


@ti.func
def w_wendland(r, h):
    return wendland_w(r / h, WENDLAND / (h * h), ti.max)


@ti.func
def grad_factor_wendland_fast(r, inv_r, h, inv_h):
    """(1/r) dW/dr of Wendland C2 from precomputed 1/r, 1/h (finite at r = 0)."""
    ih2 = inv_h * inv_h
    return wendland_grad(r * inv_h, (-5.0 * WENDLAND) * ih2 * ih2, ti.max)


def w_np_wendland(r, h):
    """NumPy version of `w_wendland`."""
    q = np.asarray(r, dtype=float) / h
    return wendland_w(q, WENDLAND / (h * h), np.maximum)


def grad_np_wendland(r, h):
    """NumPy version of `grad_factor_wendland_fast` (from r and h)."""
    q = np.asarray(r, dtype=float) / h
    return wendland_grad(q, (-5.0 * WENDLAND) / (h * h * h * h), np.maximum)


# ------------------------------------------------------------------- the solver's kernel
@ti.func
def w_of(s: ti.template(), r, h):
    """W(r, h) of the solver's kernel (s.wendland, static)."""
    out = ti.cast(0.0, s.real)
    if ti.static(s.wendland):
        out = w_wendland(r, h)
    else:
        out = w(r, h)
    return out


@ti.func
def grad_fast_of(s: ti.template(), r, inv_r, h, inv_h):
    """`grad_factor_fast` of the solver's kernel (s.wendland, static)."""
    out = ti.cast(0.0, s.real)
    if ti.static(s.wendland):
        out = grad_factor_wendland_fast(r, inv_r, h, inv_h)
    else:
        out = grad_factor_fast(r, inv_r, h, inv_h)
    return out


NUMPY = {"cubic_spline": (w_np, grad_np), "wendland_c2": (w_np_wendland, grad_np_wendland)}
"""Scene.kernel -> (W, (1/r) dW/dr) as NumPy functions of (r, h)."""
