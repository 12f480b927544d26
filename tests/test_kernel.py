"""Cubic spline kernel (paper eq. 4, docs/theory.md section 4): normalisation, compact support,
gradient antisymmetry and consistency with a finite difference of W; for both kernels (cubic
spline and Wendland C2), the NumPy and Taichi versions of W and (1/r) dW/dr against each
other (one formula each, kernel.py) and the gradient against a finite difference of W.

The Taichi functions (`kernel.w`, `kernel.grad_factor`, ...) are evaluated through the small
kernels below (float64 arguments); the NumPy ones (`kernel.w_np`, ...) directly.
"""
import math

import numpy as np
import pytest
import taichi as ti

from taichi_sph.core import kernel

C2D = 10.0 / (7.0 * math.pi)  # paper eq. 4: C = 10 / (7 pi h^2)


@ti.kernel
def _eval_grad(xi: ti.types.ndarray(dtype=ti.f64, ndim=2),
               xj: ti.types.ndarray(dtype=ti.f64, ndim=2), h: ti.f64,
               gij: ti.types.ndarray(dtype=ti.f64, ndim=2),
               gji: ti.types.ndarray(dtype=ti.f64, ndim=2)):
    """grad_i W_ij = F(|r_ij|) r_ij and grad_j W_ji = F(|r_ji|) r_ji, for each pair row."""
    for k in range(xi.shape[0]):
        rij = ti.Vector([xi[k, 0] - xj[k, 0], xi[k, 1] - xj[k, 1]])
        rji = -rij
        fij = kernel.grad_factor(rij.norm(), h)
        fji = kernel.grad_factor(rji.norm(), h)
        gij[k, 0], gij[k, 1] = fij * rij[0], fij * rij[1]
        gji[k, 0], gji[k, 1] = fji * rji[0], fji * rji[1]


@ti.kernel
def _eval_all(r: ti.types.ndarray(dtype=ti.f64, ndim=1), h: ti.f64,
              out: ti.types.ndarray(dtype=ti.f64, ndim=2)):
    """Columns: w, grad_factor, grad_factor_fast, w_wendland, grad_factor_wendland_fast."""
    for i in range(r.shape[0]):
        ri = r[i]
        inv_r = 1.0 / ti.max(ri, 1e-300)
        out[i, 0] = kernel.w(ri, h)
        out[i, 1] = kernel.grad_factor(ri, h)
        out[i, 2] = kernel.grad_factor_fast(ri, inv_r, h, 1.0 / h)
        out[i, 3] = kernel.w_wendland(ri, h)
        out[i, 4] = kernel.grad_factor_wendland_fast(ri, inv_r, h, 1.0 / h)


def all_ti(r, h):
    """The columns of _eval_all at the distances r."""
    r = np.ascontiguousarray(np.asarray(r, dtype=np.float64).ravel())
    out = np.zeros((r.size, 5))
    _eval_all(r, float(h), out)
    return out


def w_ti(r, h):
    return all_ti(r, h)[:, 0]


def grad_ti(xi, xj, h):
    xi = np.ascontiguousarray(xi, dtype=np.float64)
    xj = np.ascontiguousarray(xj, dtype=np.float64)
    gij = np.zeros_like(xi)
    gji = np.zeros_like(xi)
    _eval_grad(xi, xj, float(h), gij, gji)
    return gij, gji


def _lattice(h, spacing, offset):
    """Points of a square lattice of the given spacing covering the support disc 2h."""
    m = int(math.ceil(2.0 * h / spacing)) + 2
    ax = (np.arange(-m, m + 1) + offset) * spacing
    X, Y = np.meshgrid(ax, ax, indexing="xy")
    return np.hypot(X, Y).ravel()


@pytest.mark.parametrize("h", [0.013, 1.0, 2.5])
@pytest.mark.parametrize("offset", [0.0, 0.37])
def test_integral_is_one(h, offset):
    """sum_lattice W(|x|) dA = 1 within 1e-3 on a fine lattice, for W_np and the ti.func."""
    spacing = h / 40.0
    r = _lattice(h, spacing, offset)
    area = spacing * spacing
    i_np = kernel.w_np(r, h).sum() * area
    i_ti = w_ti(r, h).sum() * area
    assert abs(i_np - 1.0) < 1e-3, i_np
    assert abs(i_ti - 1.0) < 1e-3, i_ti


def test_paper_normalisation_and_shape():
    """W(0) = C = 10/(7 pi h^2); W is continuous at q = 1 and decreasing on [0, 2h)."""
    for h in (0.02, 1.0):
        assert kernel.w_np(0.0, h) == pytest.approx(C2D / h**2, rel=1e-12)
        assert w_ti([0.0], h)[0] == pytest.approx(C2D / h**2, rel=1e-6)
        below, above = kernel.w_np([h * (1 - 1e-9), h * (1 + 1e-9)], h)
        assert below == pytest.approx(above, rel=1e-6)
        r = np.linspace(0.0, 2.0 * h, 400, endpoint=False)
        assert np.all(np.diff(kernel.w_np(r, h)) < 0)


@pytest.mark.parametrize("h", [0.02, 1.0])
def test_ti_func_matches_numpy(h):
    r = np.linspace(0.0, 2.5 * h, 1001)
    np.testing.assert_allclose(w_ti(r, h), kernel.w_np(r, h), rtol=1e-6,
                               atol=1e-9 * C2D / h**2)


@pytest.mark.parametrize("h", [0.02, 1.0])
def test_zero_beyond_support(h):
    r = np.concatenate([[2.0 * h], 2.0 * h * (1 + np.logspace(-9, 1, 50))])
    assert np.all(kernel.w_np(r, h) == 0.0)
    assert np.all(w_ti(r, h) == 0.0)
    # the gradient vanishes there too
    xi = np.stack([r, np.zeros_like(r)], axis=1)
    gij, gji = grad_ti(xi, np.zeros_like(xi), h)
    assert np.all(gij == 0.0) and np.all(gji == 0.0)
    # and inside the support W > 0
    rin = np.linspace(0.0, 2.0 * h, 200, endpoint=False)
    assert np.all(kernel.w_np(rin, h) > 0.0) and np.all(w_ti(rin, h) > 0.0)


def _random_pairs(h, n, seed):
    rng = np.random.default_rng(seed)
    xi = rng.uniform(-3 * h, 3 * h, (n, 2))
    d = rng.uniform(0.0, 2.2 * h, n)
    ang = rng.uniform(0, 2 * math.pi, n)
    xj = xi + np.stack([d * np.cos(ang), d * np.sin(ang)], axis=1)
    return xi, xj


@pytest.mark.parametrize("h", [0.02, 1.0])
def test_gradient_antisymmetric(h):
    """grad_i W_ij = -grad_j W_ji, pair by pair."""
    xi, xj = _random_pairs(h, 2000, seed=1)
    gij, gji = grad_ti(xi, xj, h)
    scale = C2D / h**3
    assert np.abs(gij).max() > 0.1 * scale  # not trivially zero
    np.testing.assert_allclose(gij, -gji, rtol=0, atol=1e-12 * scale)


@pytest.mark.parametrize("h", [0.02, 1.0])
def test_gradient_matches_finite_difference(h):
    """grad_i W(|x_i - x_j|) against a central difference of W in x_i (both components)."""
    xi, xj = _random_pairs(h, 2000, seed=2)
    r = np.hypot(*(xi - xj).T)
    # stay off the non-smooth points r = 0 and r = 2h (W'' jumps at q = 1 but W' is continuous)
    keep = (r > 0.05 * h) & (r < 1.95 * h)
    xi, xj = xi[keep], xj[keep]
    gij, _ = grad_ti(xi, xj, h)
    eps = 1e-6 * h
    fd = np.zeros_like(xi)
    for c in range(2):
        e = np.zeros(2)
        e[c] = eps
        wp = w_ti(np.hypot(*(xi + e - xj).T), h)
        wm = w_ti(np.hypot(*(xi - e - xj).T), h)
        fd[:, c] = (wp - wm) / (2 * eps)
    scale = C2D / h**3
    np.testing.assert_allclose(gij, fd, rtol=0, atol=1e-5 * scale)
    # the same finite difference with the NumPy kernel: dW/dr
    rr = np.hypot(*(xi - xj).T)
    dwdr = (kernel.w_np(rr + eps, h) - kernel.w_np(rr - eps, h)) / (2 * eps)
    np.testing.assert_allclose(np.hypot(*gij.T), np.abs(dwdr), rtol=0, atol=1e-5 * scale)
    # grad_i W_ij points from j to i with dW/dr < 0: towards j
    assert np.all(np.einsum("ij,ij->i", gij, xi - xj) < 0)


def test_gradient_first_moment_is_identity():
    """sum_j (x_j - x_i) (x) grad_i W_ij dA = I within 1e-3 on a fine lattice (the continuum
    value), a global check of the gradient's scale."""
    h = 1.0
    spacing = h / 40.0
    m = int(math.ceil(2.0 * h / spacing)) + 2
    ax = (np.arange(-m, m + 1) + 0.5) * spacing
    X, Y = np.meshgrid(ax, ax, indexing="xy")
    xj = np.stack([X.ravel(), Y.ravel()], axis=1)
    xi = np.zeros_like(xj)
    gij, _ = grad_ti(xi, xj, h)
    rji = xj - xi
    M = (rji[:, :, None] * gij[:, None, :]).sum(axis=0) * spacing**2
    np.testing.assert_allclose(M, np.eye(2), atol=1e-3)


# ------------------------------------------------ both kernels: NumPy and Taichi, W and dW/dr
KERNEL_COLUMNS = {"cubic_spline": (0, (1, 2)), "wendland_c2": (3, (4,))}


@pytest.mark.parametrize("name", kernel.KERNELS)
@pytest.mark.parametrize("h", [0.0187, 1.0])
def test_numpy_and_taichi_agree(name, h):
    """The NumPy wrappers (np.where, np.maximum) and the ti.funcs (ti.select, ti.max) of the
    one formula give the same W and (1/r) dW/dr over [0, 2.5h]: to the float32 rounding of
    the formula's constants in Taichi (default_fp = f32 makes Python floats f32 constants)."""
    r = np.linspace(0.0, 2.5 * h, 1001)
    out = all_ti(r, h)
    w_np, grad_np = kernel.NUMPY[name]
    iw, igrads = KERNEL_COLUMNS[name]
    np.testing.assert_allclose(out[:, iw], w_np(r, h), rtol=1e-6, atol=1e-12 / h**2)
    for ig in igrads:
        np.testing.assert_allclose(out[:, ig], grad_np(r, h), rtol=1e-6, atol=1e-12 / h**4)
    assert np.all(w_np(r[r >= 2 * h], h) == 0.0) and np.all(grad_np(r[r >= 2 * h], h) == 0.0)
    assert np.all(w_np(r[r < 2 * h], h) > 0.0) and np.all(grad_np(r[r < 2 * h], h) < 0.0)


@pytest.mark.parametrize("name", kernel.KERNELS)
@pytest.mark.parametrize("offset", [0.0, 0.37])
def test_numpy_integral_is_one(name, offset):
    """sum_lattice W(|x|) dA = 1 within 1e-3 on a fine lattice, for either kernel."""
    h = 1.0
    spacing = h / 40.0
    w_np, _ = kernel.NUMPY[name]
    assert abs(w_np(_lattice(h, spacing, offset), h).sum() * spacing**2 - 1.0) < 1e-3


@pytest.mark.parametrize("name", kernel.KERNELS)
@pytest.mark.parametrize("h", [0.0187, 1.0])
def test_numpy_gradient_is_derivative_of_w(name, h):
    """r (1/r) dW/dr against a central difference of W in r, off r = 0 and r = 2h."""
    w_np, grad_np = kernel.NUMPY[name]
    r = np.linspace(0.05 * h, 1.95 * h, 500)
    eps = 1e-6 * h
    fd = (w_np(r + eps, h) - w_np(r - eps, h)) / (2 * eps)
    np.testing.assert_allclose(r * grad_np(r, h), fd, rtol=0, atol=1e-6 / h**3)
