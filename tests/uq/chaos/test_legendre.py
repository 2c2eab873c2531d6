"""Mixed Hermite–Legendre chaos (Wiener–Askey): norms, the linear tensor and the triple
tensor against Gauss quadrature of the polynomials written with numpy's own series
(``numpy.polynomial.legendre``/``hermite_e``), to 1e-12."""

import itertools

import numpy as np
import pytest
from numpy.polynomial import hermite_e, legendre

from sssph.uq.chaos.basis import ChaosBasis
from sssph.uq.chaos.tensors import linear_tensor, triple_tensor

FAMILIES = ("hermite", "legendre", "hermite")


def _poly(family, n, x):
    c = np.zeros(n + 1)
    c[n] = 1.0
    return legendre.legval(x, c) if family == "legendre" else hermite_e.hermeval(x, c)


def _rule(families, points=12):
    rules = []
    for f in families:
        if f == "legendre":
            x, w = legendre.leggauss(points)
            rules.append((x, w / 2.0))
        else:
            x, w = hermite_e.hermegauss(points)
            rules.append((x, w / np.sqrt(2 * np.pi)))
    nodes = np.array(list(itertools.product(*[r[0] for r in rules])))
    weights = np.array([np.prod(c) for c in itertools.product(*[r[1] for r in rules])])
    return nodes, weights


def _psi(basis, nodes):
    out = np.ones((nodes.shape[0], basis.size))
    for m, f in enumerate(FAMILIES):
        for a in range(basis.size):
            out[:, a] *= _poly(f, int(basis.multi_indices[a, m]), nodes[:, m])
    return out


@pytest.fixture(scope="module")
def mixed():
    basis = ChaosBasis.create(3, 3, FAMILIES)
    nodes, w = _rule(FAMILIES)
    return basis, nodes, w, _psi(basis, nodes)


def test_evaluate_and_norms_match_numpy_series(mixed):
    basis, nodes, w, psi = mixed
    np.testing.assert_allclose(basis.evaluate(nodes), psi, rtol=1e-12, atol=1e-12)
    gram = np.einsum("q,qa,qb->ab", w, psi, psi)
    np.testing.assert_allclose(gram, np.diag(basis.norms), atol=1e-12)


def test_linear_tensor_of_mixed_germs_matches_quadrature(mixed):
    basis, nodes, w, psi = mixed
    t = linear_tensor(basis).to_dense()
    for k in range(4):
        xk = np.ones(nodes.shape[0]) if k == 0 else nodes[:, k - 1]
        want = np.einsum("q,q,qa,qb->ab", w, xk, psi, psi)
        np.testing.assert_allclose(t[k], want, atol=1e-12)
    # only the first variable multiplies when asked
    assert linear_tensor(basis, 1).shape == (2, basis.size, basis.size)


def test_triple_tensor_of_mixed_germs_matches_quadrature(mixed):
    basis, nodes, w, psi = mixed
    inp = ChaosBasis.create(3, 2, FAMILIES)
    t = triple_tensor(basis, inp).to_dense()
    phi = _psi(inp, nodes)
    want = np.einsum("q,qk,qa,qb->kab", w, phi, psi, psi)
    np.testing.assert_allclose(t, want, atol=1e-12)


def test_from_normal_maps_a_legendre_germ_to_the_uniform():
    basis = ChaosBasis.create(2, 1, ("hermite", "legendre"))
    z = np.random.default_rng(3).standard_normal((20000, 2))
    xi = basis.from_normal(z)
    np.testing.assert_array_equal(xi[:, 0], z[:, 0])
    assert xi[:, 1].min() > -1 and xi[:, 1].max() < 1
    assert abs(xi[:, 1].mean()) < 0.02 and abs(xi[:, 1].var() - 1 / 3) < 0.01
