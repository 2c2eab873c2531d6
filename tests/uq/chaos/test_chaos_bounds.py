"""Definiteness bound of the Galerkin conductivity."""

import numpy as np
import pytest

from sssph.uq.chaos.basis import make_basis
from sssph.uq.chaos.bounds import galerkin_conductivity_bounds, galerkin_radius
from sssph.uq.chaos.tensors import linear_tensor


def test_radius_values():
    assert galerkin_radius(0) == 0.0
    assert galerkin_radius(1) == pytest.approx(1.0, rel=1e-15)
    assert galerkin_radius(2) == pytest.approx(np.sqrt(3.0), rel=1e-15)
    assert galerkin_radius(3) == pytest.approx(np.sqrt(3 + np.sqrt(6)), rel=1e-14)
    with pytest.raises(ValueError):
        galerkin_radius(-1)


def test_small_constructed_example():
    """Four points, M = 2, p = 2: σ = (5, 1, 0, 2), k̄ = (50, 20, 10, 30), so
    k̄ ∓ √3 σ = (41.34, 18.27, 10, 26.54) / (58.66, 21.73, 10, 33.46)."""
    mean = np.array([50.0, 20.0, 10.0, 30.0])
    terms = np.array([[3.0, 4.0], [0.6, -0.8], [0.0, 0.0], [0.0, -2.0]])
    b = galerkin_conductivity_bounds(mean, terms, order=2)
    r = np.sqrt(3.0)
    assert b.radius == pytest.approx(r, rel=1e-15)
    assert b.argmin == 2 and b.minimum == 10.0
    assert b.argmax == 0 and b.maximum == pytest.approx(50 + 5 * r, rel=1e-15)
    assert b.definite
    # Raising the spread at point 1 moves the minimum there.
    b2 = galerkin_conductivity_bounds(mean, terms * [[1, 1], [15, 15], [1, 1], [1, 1]], 2)
    assert b2.argmin == 1 and b2.minimum == pytest.approx(20 - 15 * r, rel=1e-14)
    assert not b2.definite
    # Scalar mean, order 0 (radius 0), and M = 0 terms.
    b3 = galerkin_conductivity_bounds(7.0, terms, order=0)
    assert (b3.minimum, b3.maximum, b3.radius) == (7.0, 7.0, 0.0)
    b4 = galerkin_conductivity_bounds(mean, np.zeros((4, 0)), order=3)
    assert (b4.minimum, b4.argmin, b4.maximum, b4.argmax) == (10.0, 2, 50.0, 0)


@pytest.mark.parametrize("order", [1, 2, 3])
def test_bound_is_the_galerkin_spectrum(order):
    """At one point the Galerkin conductivity matrix N^{-1/2}(k̄ N + Σ a_k C_k)N^{-1/2}
    has smallest and largest eigenvalues exactly k̄ ∓ r_{p+1} σ (the bound is sharp)."""
    rng = np.random.default_rng(order)
    dim = 3
    basis = make_basis(dim, order)
    c = linear_tensor(basis).to_dense()
    s = 1 / np.sqrt(basis.norms)
    a = rng.standard_normal(dim)
    kbar = 10.0
    g = (kbar * c[0] + np.einsum("k,kab->ab", a, c[1:])) * s[:, None] * s[None, :]
    ev = np.linalg.eigvalsh(g)
    b = galerkin_conductivity_bounds(kbar, a[None, :], order)
    assert ev[0] == pytest.approx(b.minimum, rel=1e-12)
    assert ev[-1] == pytest.approx(b.maximum, rel=1e-12)


def test_errors():
    with pytest.raises(ValueError, match="shape"):
        galerkin_conductivity_bounds(1.0, np.zeros(3), 2)
