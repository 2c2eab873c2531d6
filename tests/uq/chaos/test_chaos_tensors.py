"""Galerkin tensors against Gauss–Hermite quadrature, and the spectral bound."""

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.polynomial import hermite_e as H

from sssph.uq.chaos.basis import make_basis
from sssph.uq.chaos.tensors import (
    hermite_max_root,
    hermite_triple,
    hermite_triple_table,
    linear_tensor,
    lookup_indices,
    triple_tensor,
)


def gauss_hermite(dim, n):
    """Tensor Gauss–Hermite rule for E[f(ξ)], ξ ~ N(0, I); weights / √(2π) per variable.
    Exact for polynomials of degree <= 2n - 1 in each variable."""
    x, w = H.hermegauss(n)
    w = w / np.sqrt(2 * np.pi)
    nodes = np.array(list(itertools.product(x, repeat=dim))).reshape(-1, dim)
    weights = np.prod(np.array(list(itertools.product(w, repeat=dim))).reshape(-1, dim),
                      axis=1)
    return nodes, weights


def he(n, x):
    return H.hermeval(x, np.eye(n + 1)[n])


def test_hermite_triple_against_quadrature():
    """E[He_a He_b He_c] for a, b, c <= 8 by 14-point Gauss–Hermite (exact for degree
    <= 27 >= 24): equal to 1e-12 relative where non-zero, and the formula gives exactly 0
    where the quadrature is 0 to round-off (1e-13 of Σ w |He_a He_b He_c|)."""
    x, w = H.hermegauss(14)
    w = w / np.sqrt(2 * np.pi)
    table = hermite_triple_table(8)
    for a, b, c in itertools.product(range(9), repeat=3):
        prod = w * he(a, x) * he(b, x) * he(c, x)
        quad = float(np.sum(prod))
        exact = hermite_triple(a, b, c)
        assert table[a, b, c] == exact
        if exact == 0:
            assert abs(quad) < 1e-13 * float(np.sum(np.abs(prod)))
            assert (a + b + c) % 2 == 1 or c < abs(a - b) or c > a + b
        else:
            assert quad == pytest.approx(exact, rel=1e-12)


def test_hermite_triple_special_values():
    """E[He_a He_b] = δ_ab a! (c = 0) and E[ξ He_n He_{n+1}] = (n+1)!."""
    import math
    for a in range(10):
        for b in range(10):
            assert hermite_triple(a, b, 0) == (math.factorial(a) if a == b else 0.0)
        assert hermite_triple(1, a, a + 1) == math.factorial(a + 1)


@settings(derandomize=True)
@given(st.integers(0, 12), st.integers(0, 12), st.integers(0, 12))
def test_hermite_triple_symmetric(a, b, c):
    v = hermite_triple(a, b, c)
    for perm in itertools.permutations((a, b, c)):
        assert hermite_triple(*perm) == v
    assert v >= 0


@pytest.mark.parametrize("dim,order", [(1, 4), (2, 3), (3, 3), (4, 2)])
def test_linear_tensor_against_quadrature(dim, order):
    """c[k, α, β] = E[ξ_k Ψ_α Ψ_β] (ξ_0 = 1) by tensor Gauss–Hermite with p + 1 nodes
    per variable (exact for degree 2p + 1), to 1e-12 of the largest entry."""
    basis = make_basis(dim, order)
    c = linear_tensor(basis)
    assert c.shape == (dim + 1, basis.size, basis.size)
    nodes, weights = gauss_hermite(dim, order + 1)
    psi = basis.evaluate(nodes)
    xi = np.concatenate([np.ones((nodes.shape[0], 1)), nodes], axis=1)
    quad = np.einsum("q,qk,qa,qb->kab", weights, xi, psi, psi)
    dense = c.to_dense()
    np.testing.assert_allclose(dense, quad, rtol=0, atol=1e-12 * np.abs(quad).max())
    np.testing.assert_array_equal(dense[0], np.diag(basis.norms))
    np.testing.assert_array_equal(dense, dense.transpose(0, 2, 1))
    # Coordinate form without duplicates, and matrices() agree with to_dense().
    assert len(set(zip(c.k.tolist(), c.alpha.tolist(), c.beta.tolist()))) == c.nnz
    for k, mat in enumerate(c.matrices()):
        np.testing.assert_array_equal(mat.toarray(), dense[k])


@pytest.mark.parametrize("dim,order,input_order", [(1, 4, 4), (2, 3, 3), (3, 2, 2),
                                                   (2, 2, 4)])
def test_triple_tensor_against_quadrature(dim, order, input_order):
    """E[Ψ_a Ψ_α Ψ_β] by Gauss–Hermite with enough nodes for degree q + 2p (here exact),
    to 1e-12 of the largest entry; the last case has an input basis of order 2p."""
    basis = make_basis(dim, order)
    inp = make_basis(dim, input_order)
    t = triple_tensor(basis, None if input_order == order else inp)
    assert t.shape == (inp.size, basis.size, basis.size)
    n = (input_order + 2 * order) // 2 + 1
    nodes, weights = gauss_hermite(dim, n)
    psi, psi_in = basis.evaluate(nodes), inp.evaluate(nodes)
    quad = np.einsum("q,qk,qa,qb->kab", weights, psi_in, psi, psi)
    dense = t.to_dense()
    np.testing.assert_allclose(dense, quad, rtol=0, atol=1e-12 * np.abs(quad).max())
    assert np.all(t.value != 0)
    # Ψ_0 = 1 gives the mass matrix; a first-order input gives the linear tensor.
    np.testing.assert_array_equal(dense[0], np.diag(basis.norms))
    np.testing.assert_array_equal(dense[1:dim + 1], linear_tensor(basis).to_dense()[1:])


@pytest.mark.parametrize("order", [1, 2, 3, 4, 5])
@pytest.mark.parametrize("dim", [1, 2, 3, 5])
def test_spectral_bound(dim, order):
    """For random a (seeded), N^{-1/2} (Σ_k a_k C_k) N^{-1/2} has spectral radius
    ‖a‖₂ r_{p+1} to 1e-10, and every eigenvalue is ‖a‖₂ times a root of some He_j,
    j <= p + 1 (ERRATA.md: rotation invariance of the total-degree space)."""
    rng = np.random.default_rng(1000 * dim + order)
    basis = make_basis(dim, order)
    mats = linear_tensor(basis).to_dense()
    s = 1 / np.sqrt(basis.norms)
    roots = np.concatenate([H.hermeroots(np.eye(j + 1)[j]) for j in range(1, order + 2)])
    for _ in range(3):
        a = rng.standard_normal(dim)
        g = np.einsum("k,kab->ab", a, mats[1:]) * s[:, None] * s[None, :]
        ev = np.linalg.eigvalsh(g)
        norm = np.linalg.norm(a)
        assert abs(np.abs(ev).max() - norm * hermite_max_root(order + 1)) < 1e-10 * norm
        dist = np.abs(ev[:, None] - norm * roots[None, :]).min(axis=1)
        assert np.all(dist < 1e-10 * norm)


def test_hermite_max_root_matches_numpy():
    assert hermite_max_root(1) == 0.0
    for n in range(2, 25):
        ref = H.hermeroots(np.eye(n + 1)[n]).max()
        assert hermite_max_root(n) == pytest.approx(ref, rel=1e-12)
        r = hermite_max_root(n)
        # He_n changes sign across [r (1 - 1e-13), r (1 + 1e-13)]: r is a root to 1e-13.
        assert he(n, r * (1 - 1e-13)) < 0 < he(n, r * (1 + 1e-13))
    with pytest.raises(ValueError):
        hermite_max_root(0)


def test_lookup_indices():
    mi = make_basis(3, 3).multi_indices
    perm = np.random.default_rng(0).permutation(mi.shape[0])
    np.testing.assert_array_equal(lookup_indices(mi, mi[perm]), perm)
    assert lookup_indices(mi, np.array([[4, 0, 0], [0, 0, 3]])).tolist() == [-1, 19]


def test_deterministic_tensors():
    c = linear_tensor(make_basis(0, 2))
    assert c.shape == (1, 1, 1) and c.to_dense().tolist() == [[[1.0]]]
    c = linear_tensor(make_basis(3, 0))
    assert c.shape == (4, 1, 1) and c.nnz == 1
    t = triple_tensor(make_basis(0, 0))
    assert t.to_dense().tolist() == [[[1.0]]]
