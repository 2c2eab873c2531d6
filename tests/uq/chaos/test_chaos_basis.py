"""Total-degree Hermite chaos basis: size, graded order, norms, orthogonality."""

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.polynomial import hermite_e as H

from sssph.uq.chaos.basis import ChaosBasis, hermite_he, make_basis, total_degree_indices


def gauss_hermite(dim, n):
    """Tensor Gauss–Hermite rule for E[f(ξ)], ξ ~ N(0, I_dim): nodes (n^dim, dim) and
    weights normalised by √(2π) per variable (they sum to 1). Exact for polynomials of
    degree <= 2n - 1 in each variable."""
    x, w = H.hermegauss(n)
    w = w / np.sqrt(2 * np.pi)
    nodes = np.array(list(itertools.product(x, repeat=dim))).reshape(-1, dim)
    weights = np.prod(np.array(list(itertools.product(w, repeat=dim))).reshape(-1, dim),
                      axis=1)
    return nodes, weights


@pytest.mark.parametrize("dim,order", [(0, 0), (0, 3), (1, 0), (1, 5), (2, 2), (3, 4),
                                       (4, 2), (6, 3), (10, 2), (5, 5)])
def test_size_is_binomial(dim, order):
    basis = make_basis(dim, order)
    assert basis.size == math.comb(dim + order, order)
    assert basis.multi_indices.shape == (basis.size, dim)
    assert basis.multi_indices.dtype == np.int64


@settings(max_examples=40, deadline=None, derandomize=True)
@given(st.integers(0, 6), st.integers(0, 5))
def test_graded_complete_order(dim, order):
    """Degrees are non-decreasing; within a degree rows strictly decrease
    lexicographically (so they are distinct); every |α| <= p appears (the count is the
    binomial and all rows are distinct and admissible); degree 1 is e_1..e_M in order."""
    mi = total_degree_indices(dim, order)
    deg = mi.sum(axis=1)
    assert np.all(mi >= 0) and np.all(deg <= order)
    assert np.all(np.diff(deg) >= 0)
    for d in range(order + 1):
        block = [tuple(r) for r in mi[deg == d]]
        assert all(a > b for a, b in zip(block, block[1:]))
    assert len({tuple(r) for r in mi}) == mi.shape[0] == math.comb(dim + order, order)
    assert np.all(mi[0] == 0)
    if order >= 1:
        np.testing.assert_array_equal(mi[1:dim + 1], np.eye(dim, dtype=np.int64))
        basis = make_basis(dim, order)
        np.testing.assert_array_equal(basis.first_order_modes(), np.arange(1, dim + 1))
        np.testing.assert_array_equal(mi[basis.first_order_modes()], np.eye(dim))


def test_reverse_lexicographic_within_degree_two():
    mi = total_degree_indices(3, 2).tolist()
    assert mi[4:] == [[2, 0, 0], [1, 1, 0], [1, 0, 1], [0, 2, 0], [0, 1, 1], [0, 0, 2]]


def test_norms_and_degree():
    basis = make_basis(3, 4)
    expected = [math.prod(math.factorial(int(a)) for a in row) for row in basis.multi_indices]
    np.testing.assert_array_equal(basis.norms, expected)
    np.testing.assert_array_equal(basis.degree, basis.multi_indices.sum(axis=1))


@pytest.mark.parametrize("dim,order", [(1, 8), (2, 5), (3, 4), (4, 2)])
def test_orthogonality_by_gauss_hermite(dim, order):
    """E[Ψ_α Ψ_β] = δ_αβ α! by tensor Gauss–Hermite quadrature with p + 1 nodes per
    variable (exact for the degree-2p products), to 1e-12 relative."""
    basis = make_basis(dim, order)
    nodes, weights = gauss_hermite(dim, order + 1)
    psi = basis.evaluate(nodes)
    gram = psi.T @ (psi * weights[:, None])
    np.testing.assert_allclose(gram, np.diag(basis.norms), rtol=0,
                               atol=1e-12 * basis.norms.max())
    np.testing.assert_allclose(np.diag(gram), basis.norms, rtol=1e-12)


def test_evaluate_matches_numpy_hermite_e():
    rng = np.random.default_rng(11)
    xi = rng.standard_normal((50, 3))
    basis = make_basis(3, 4)
    psi = basis.evaluate(xi)
    for j, alpha in enumerate(basis.multi_indices):
        ref = np.ones(50)
        for m, a in enumerate(alpha):
            ref = ref * H.hermeval(xi[:, m], np.eye(a + 1)[a])
        np.testing.assert_allclose(psi[:, j], ref, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(basis.evaluate(xi[0]), psi[0], rtol=1e-15)
    table = hermite_he(xi[:, 0], 6)
    for n in range(7):
        np.testing.assert_allclose(table[:, n], H.hermeval(xi[:, 0], np.eye(7)[n]),
                                   rtol=1e-12, atol=1e-12)


def test_deterministic_bases():
    for basis in (make_basis(0, 3), make_basis(4, 0), ChaosBasis.create(0, 0)):
        assert basis.size == 1
        np.testing.assert_array_equal(basis.norms, [1.0])
        np.testing.assert_array_equal(basis.evaluate(np.zeros((3, basis.dim))), 1.0)
    assert make_basis(4, 0).first_order_modes().shape == (0,)


def test_errors():
    with pytest.raises(ValueError, match="shape"):
        make_basis(2, 2).evaluate(np.zeros((3, 3)))
    with pytest.raises(ValueError, match=">= 0"):
        total_degree_indices(-1, 2)
