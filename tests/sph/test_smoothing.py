"""Kernel moments in 1, 2 and 3 dimensions, with checks that fail for a wrong kernel.

* zeroth moment: ∫ W dV = 1 by scipy quadrature, and Σ_j V_j W(x - x_j) = 1 on a lattice
  to the lattice's accuracy (exactly, for the 1-D cubic B-spline at integer h/dx);
* first moments: Σ_j V_j x_j W = 0 and Σ_j V_j x_j ⊗ ∇W = -I on a fine lattice;
* second moment: ∫ r² W dV by scipy quadrature equals the closed form derived below;
* the derivative W' against a central difference of W, at several h.

A kernel whose normalisation constant is off by 1 % fails every zeroth- and second-moment
check (tested on such a kernel).

Second moments ∫ r² W dV = S_d h², with W = α_d/h^d f(r/h) and the d-sphere area A_d
(2, 2π, 4π): S_d = A_d α_d ∫_0^2 q^(d+1) f(q) dq.

* cubic B-spline, f = 2/3 - q² + q³/2 on [0, 1], (2 - q)³/6 on [1, 2]:
  ∫_0^1 q^k f dq + (1/6) ∫_0^1 (2 - u)^k u³ du gives for k = 2, 3, 4:
  19/180 + 11/180 = 1/6, 1/14 + 8/105 = 31/210, 89/1680 + 163/1680 = 3/20, so
  S_1 = 2 · 1 · 1/6 = 1/3 (the variance of a sum of four uniform variables on
  [-h/2, h/2]: the 1-D cubic B-spline is their density), S_2 = 2π · 15/(7π) · 31/210
  = 31/49, S_3 = 4π · 3/(2π) · 3/20 = 9/10;
* Wendland C2, f = (1 - q/2)⁴ (2q + 1): with q = 2t, ∫_0^2 q^k f dq
  = 2^(k+1) [4 B(k+2, 5) + B(k+1, 5)] (B the beta function) = 10/63 (k = 3), 16/105
  (k = 4), so S_2 = 2π · 7/(4π) · 10/63 = 5/9, S_3 = 4π · 21/(16π) · 16/105 = 4/5.
"""

import dataclasses
import math

import numpy as np
import pytest
from scipy import integrate

from sssph.sph.smoothing import KERNELS, get_kernel

SECOND_MOMENT = {("cubic_spline", 1): 1 / 3, ("cubic_spline", 2): 31 / 49,
                 ("cubic_spline", 3): 9 / 10, ("wendland_c2", 2): 5 / 9,
                 ("wendland_c2", 3): 4 / 5}

CASES = [(name, d) for name, k in KERNELS.items() for d in sorted(k.norm)]


def _radial_integral(f, dim, h, support):
    """∫ f(r) dV over the ball of radius support*h, with the d-sphere surface area."""
    area = {1: 2.0, 2: 2.0 * math.pi, 3: 4.0 * math.pi}[dim]
    val, _ = integrate.quad(lambda r: f(r) * r ** (dim - 1), 0.0, support * h,
                            points=[h], epsabs=1e-13, epsrel=1e-13, limit=200)
    return area * val


def _lattice_sums(k, dim, ratio, shifts=12, seed=0):
    """Σ_j dx^d W(x - x_j) on the lattice dx = h / ratio, at a lattice point and at
    ``shifts`` random points of a cell."""
    h = 1.0
    dx = h / ratio
    m = int(math.ceil(k.support * ratio)) + 2
    g = np.arange(-m, m + 1) * dx
    x = np.stack(np.meshgrid(*([g] * dim), indexing="ij"), axis=-1).reshape(-1, dim)
    points = np.vstack([np.zeros((1, dim)),
                        np.random.default_rng(seed).uniform(0.0, dx, (shifts, dim))])
    return np.array([k.w(np.linalg.norm(x - s, axis=1), h, dim).sum() * dx**dim
                     for s in points])


# ------------------------------------------------------------------ the checks
def check_normalisation(k, dim, h):
    total = _radial_integral(lambda r: float(k.w(r, h, dim)), dim, h, k.support)
    assert total == pytest.approx(1.0, abs=1e-10)


#: |Σ_j V_j W - 1| at h = 4 dx, measured: cubic spline 7.2e-6 (2-D), 7.6e-6 (3-D);
#: Wendland C2 3.9e-5 (2-D), 8.7e-6 (3-D). At h = 2 dx the errors are 10-60 times larger.
LATTICE_TOLERANCE = 1e-4


def check_lattice_partition_of_unity(k, dim):
    err4 = np.abs(_lattice_sums(k, dim, 4.0) - 1.0).max()
    err2 = np.abs(_lattice_sums(k, dim, 2.0) - 1.0).max()
    assert err4 < LATTICE_TOLERANCE
    assert err4 < err2 or err4 < 1e-13            # the lattice error shrinks with h/dx


def check_second_moment(k, dim, h):
    value = _radial_integral(lambda r: r**2 * float(k.w(r, h, dim)), dim, h, k.support)
    assert value == pytest.approx(SECOND_MOMENT[(k.name, dim)] * h**2, rel=1e-10)


# ------------------------------------------------------------------ the tests
@pytest.mark.parametrize("name,dim", CASES)
@pytest.mark.parametrize("h", [0.3, 1.0, 2.5])
def test_normalisation(name, dim, h):
    check_normalisation(get_kernel(name), dim, h)


@pytest.mark.parametrize("name,dim", CASES)
def test_lattice_sum_is_one(name, dim):
    """Σ_j V_j W(x_i - x_j) = 1 on a lattice, to the lattice's accuracy (see
    LATTICE_TOLERANCE), at lattice points and between them."""
    check_lattice_partition_of_unity(get_kernel(name), dim)


@pytest.mark.parametrize("ratio", [1, 2, 3, 4])
def test_cubic_spline_is_a_partition_of_unity_in_1d(ratio):
    """The 1-D cubic B-spline is the cardinal B-spline of knot spacing h, whose Fourier
    transform (sin(ωh/2)/(ωh/2))⁴ vanishes at every non-zero multiple of 2π/h: on a
    lattice with h/dx an integer, Σ_j dx W(x - x_j) = 1 exactly."""
    sums = _lattice_sums(get_kernel("cubic_spline"), 1, float(ratio), shifts=50)
    np.testing.assert_allclose(sums, 1.0, rtol=0, atol=1e-14)


@pytest.mark.parametrize("name,dim", CASES)
@pytest.mark.parametrize("h", [0.4, 1.0, 1.7])
def test_second_moment_equals_its_closed_form(name, dim, h):
    """∫ r² W dV by quadrature equals the closed form S_d h² of the module docstring."""
    check_second_moment(get_kernel(name), dim, h)


@pytest.mark.parametrize("name,dim", CASES)
def test_first_moment_vanishes_and_gradient_moment(name, dim):
    """On a fine symmetric grid, Σ V x W = 0 (true of any radial kernel) and
    Σ V x ⊗ ∇W = -I (the identity used by the SPH Laplacian; by parts it is -∫W dV I,
    so it also needs the normalisation)."""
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
@pytest.mark.parametrize("h", [0.37, 1.0, 1.6])
def test_derivative_matches_finite_difference(name, dim, h):
    k = get_kernel(name)
    r = np.linspace(0.01, 1.99, 57) * h
    eps = 1e-6 * h
    fd = (k.w(r + eps, h, dim) - k.w(r - eps, h, dim)) / (2 * eps)
    scale = np.abs(fd).max()
    np.testing.assert_allclose(k.dwdr(r, h, dim), fd, rtol=0, atol=1e-7 * scale)
    assert np.all(k.dwdr(r, h, dim) <= 0.0)
    assert np.all(k.w(np.array([2.0, 2.5]) * h, h, dim) == 0.0)


@pytest.mark.parametrize("name,dim", CASES)
def test_the_checks_fail_for_a_kernel_one_percent_off(name, dim):
    """The same kernel with its normalisation constant 1 % too large is rejected by the
    quadrature, the lattice sum and the second moment."""
    good = get_kernel(name)
    bad = dataclasses.replace(good, norm={d: 1.01 * v for d, v in good.norm.items()})
    for check in (lambda k: check_normalisation(k, dim, 1.0),
                  lambda k: check_lattice_partition_of_unity(k, dim),
                  lambda k: check_second_moment(k, dim, 1.0)):
        check(good)
        with pytest.raises(AssertionError):
            check(bad)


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
