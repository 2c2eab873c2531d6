"""Kernel moments: normalisation, first moment and derivative in 1, 2 and 3 dimensions."""

import math

import numpy as np
import pytest
from scipy import integrate

from sssph.kernels import KERNELS, get_kernel


def _radial_integral(f, dim, h, support):
    """∫ f(r) dV over the ball of radius support*h, with the d-sphere surface area."""
    area = {1: 2.0, 2: 2.0 * math.pi, 3: 4.0 * math.pi}[dim]
    val, _ = integrate.quad(lambda r: f(r) * r ** (dim - 1), 0.0, support * h,
                            points=[h], epsabs=1e-13, epsrel=1e-13, limit=200)
    return area * val


CASES = [(name, d) for name, k in KERNELS.items() for d in sorted(k.norm)]


@pytest.mark.parametrize("name,dim", CASES)
@pytest.mark.parametrize("h", [0.3, 1.0, 2.5])
def test_normalisation(name, dim, h):
    k = get_kernel(name)
    total = _radial_integral(lambda r: float(k.w(r, h, dim)), dim, h, k.support)
    assert total == pytest.approx(1.0, abs=1e-10)


@pytest.mark.parametrize("name,dim", CASES)
def test_first_moment_vanishes_and_gradient_moment(name, dim):
    """On a fine symmetric grid, Σ V x W = 0 and Σ V x ⊗ ∇W = -I (the identity used
    by the SPH Laplacian)."""
    k = get_kernel(name)
    h, n = 1.0, {1: 4001, 2: 401, 3: 81}[dim]
    g = np.linspace(-2.2, 2.2, n)
    dv = (g[1] - g[0]) ** dim
    x = np.stack(np.meshgrid(*([g] * dim), indexing="ij"), axis=-1).reshape(-1, dim)
    x = x + 1e-3 * (g[1] - g[0])        # off the origin: r > 0 everywhere
    r = np.linalg.norm(x, axis=1)
    w = k.w(r, h, dim)
    assert np.abs((x * w[:, None]).sum(axis=0) * dv).max() < 1e-3
    grad = (k.dwdr(r, h, dim) / r)[:, None] * x
    m = np.einsum("na,nb->ab", x, grad) * dv
    tol = {1: 1e-6, 2: 1e-3, 3: 2e-2}[dim]
    np.testing.assert_allclose(m, -np.eye(dim), atol=tol)


@pytest.mark.parametrize("name,dim", CASES)
def test_derivative_matches_finite_difference(name, dim):
    k = get_kernel(name)
    r = np.linspace(0.01, 1.99, 57)
    eps = 1e-6
    fd = (k.w(r + eps, 1.0, dim) - k.w(r - eps, 1.0, dim)) / (2 * eps)
    np.testing.assert_allclose(k.dwdr(r, 1.0, dim), fd, atol=1e-7)
    assert np.all(k.dwdr(r, 1.0, dim) <= 0.0)
    assert np.all(k.w(np.array([2.0, 2.5]), 1.0, dim) == 0.0)


def test_cubic_spline_constants():
    """The normalisation constants of the paper's eq. (4)."""
    k = get_kernel("cubic_spline")
    h = 0.7
    assert float(k.w(0.0, h, 1)) == pytest.approx(1 / h * 2 / 3)
    assert float(k.w(0.0, h, 2)) == pytest.approx(15 / (7 * math.pi * h**2) * 2 / 3)
    assert float(k.w(0.0, h, 3)) == pytest.approx(3 / (2 * math.pi * h**3) * 2 / 3)


def test_unknown_kernel_lists_valid_names():
    with pytest.raises(ValueError, match="cubic_spline"):
        get_kernel("gauss")
