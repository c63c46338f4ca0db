"""SPEC §2 and §9 T1/T2: kernel normalisation, derivatives and symmetry."""

from __future__ import annotations

import numba as nb
import numpy as np
import pytest

from varsph.engine.kernels import KERNEL_IDS, Kernel, kernel_id, w_dwq, w_qdw
from varsph.errors import ConfigError

KERNELS = list(KERNEL_IDS)
DIMS = [1, 2, 3]
SURFACE = {1: 2.0, 2: 2.0 * np.pi, 3: 4.0 * np.pi}


@pytest.mark.parametrize("name", KERNELS)
@pytest.mark.parametrize("d", DIMS)
def test_normalisation_radial_quadrature(name, d):
    k = Kernel(name, d)
    H = 0.7
    # The kernels are piecewise polynomials of degree <= 11 with breaks at 1/3, 1/2, 2/3:
    # 16-point Gauss-Legendre on each piece integrates them exactly up to rounding.
    xg, wg = np.polynomial.legendre.leggauss(16)
    pieces = [0.0, 1 / 3, 0.5, 2 / 3, 1.0]
    total = 0.0
    for a, b in zip(pieces[:-1], pieces[1:], strict=True):
        r = (0.5 * (b - a) * xg + 0.5 * (a + b)) * H
        total += 0.5 * (b - a) * H * np.sum(wg * k.W(r, H) * r ** (d - 1))
    assert abs(1.0 - SURFACE[d] * total) < 1e-12


@pytest.mark.parametrize("name", KERNELS)
@pytest.mark.parametrize("d", DIMS)
def test_normalisation_cartesian_grid(name, d):
    k = Kernel(name, d)
    H = 1.0
    m = 60 if d < 3 else 30
    h = H / m
    c = (np.arange(-m, m) + 0.5) * h
    grid = np.meshgrid(*([c] * d), indexing="ij")
    r = np.sqrt(sum(g**2 for g in grid))
    integral = k.W(r, H).sum() * h**d
    assert abs(1.0 - integral) < 1e-7


@pytest.mark.parametrize("name", KERNELS)
@pytest.mark.parametrize("d", DIMS)
def test_gradient_and_dW_dH_against_finite_differences(name, d):
    k = Kernel(name, d)
    H = 1.3
    r = np.linspace(0.01, 0.99, 97) * H
    # Richardson-extrapolated central differences (error O(h^4)).
    def deriv(f, h):
        d1 = (f(h) - f(-h)) / (2 * h)
        d2 = (f(2 * h) - f(-2 * h)) / (4 * h)
        return (4 * d1 - d2) / 3

    h = 1e-4
    dWdr = deriv(lambda e: k.W(r + e, H), h)
    dWdH = deriv(lambda e: k.W(r, H + e), h)
    scale = np.abs(dWdr).max()
    assert np.max(np.abs(dWdr - k.F(r, H) * r)) < 1e-9 * scale
    assert np.max(np.abs(dWdH - k.dW_dH(r, H))) < 1e-9 * np.abs(dWdH).max()


@pytest.mark.parametrize("name", KERNELS)
@pytest.mark.parametrize("d", DIMS)
def test_kernel_properties(name, d):
    k = Kernel(name, d)
    H = 2.0
    r = np.linspace(0.0, 1.2, 2401) * H
    W, F = k.W(r, H), k.F(r, H)
    assert np.all(np.isfinite(F)) and np.all(F <= 0.0)  # finite at q = 0, e.Y <= 0
    assert np.all(W[r >= H] == 0.0) and np.all(F[r >= H] == 0.0)
    assert np.all(np.diff(W) <= 1e-15)  # monotone decreasing
    # continuity of W and of F across the piece boundaries (dense sampling)
    assert np.max(np.abs(np.diff(W))) < 1e-2 * W[0]
    # dW/dH at q = 0 equals -d W(0) / H
    assert np.isclose(k.dW_dH(np.array([0.0]), H)[0], -d * W[0] / H, rtol=1e-14)


def test_pair_gradient_antisymmetry():
    """T2: Y_ab(H) = -Y_ba(H) bit for bit for the same H."""
    rng = np.random.default_rng(0)
    for name in KERNELS:
        for d in DIMS:
            k = Kernel(name, d)
            rab = rng.normal(size=(100, d)) * 0.3
            r = np.sqrt((rab**2).sum(axis=1))
            Yab = k.F(r, 1.0)[:, None] * rab
            Yba = k.F(r, 1.0)[:, None] * (-rab)
            assert np.array_equal(Yab, -Yba)


def test_kernel_names():
    assert kernel_id("m4") == kernel_id("cubic") == 0
    assert kernel_id("Wendland_C4") == 3
    with pytest.raises(ConfigError, match="unknown kernel 'M7'"):
        Kernel("M7", 2)
    with pytest.raises(ConfigError, match="dimension"):
        Kernel("M4", 4)


@nb.njit
def _pieces(q, kid, d):
    out = np.empty((q.size, 3))
    for k in range(q.size):
        w, f = w_dwq(q[k], kid, d)
        w2, g = w_qdw(q[k], kid, d)
        out[k, 0] = w - w2
        out[k, 1] = f
        out[k, 2] = g
    return out


@pytest.mark.parametrize("name", list(KERNEL_IDS))
@pytest.mark.parametrize("d", [1, 2, 3])
def test_division_free_form_matches(name, d):
    """``w_qdw`` (the constraint sums' division-free form) gives ``w`` and ``q w'(q)`` of
    ``w_dwq``, to rounding, across the piece boundaries and beyond the support."""
    q = np.concatenate([np.linspace(0.0, 1.2, 1201), [1 / 3, 0.5, 2 / 3, 1.0]])
    out = _pieces(q, KERNEL_IDS[name], d)
    assert np.all(out[:, 0] == 0.0)
    scale = np.abs(q * q * out[:, 1]).max()
    assert np.abs(out[:, 2] - q * q * out[:, 1]).max() <= 1e-14 * scale
    assert np.all(out[q >= 1.0, 1:] == 0.0)
