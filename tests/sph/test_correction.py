"""The Laplacian correction: exact for every quadratic at every particle, dx != dy too.

The operator is applied to fields evaluated at the real positions of the particles and
of their mirrored ghosts (no folding onto sources), so the statement is about the pair
weights alone: 2 sum_j V_j F~_ij (T_i - T_j) = -Laplacian(T) for T = x^2, y^2, xy.
"""

import numpy as np
import pytest

from sssph.config import load_case
from sssph.sph.conduction import (corrected_factors, correction_tensors, lattice_conduction_rates,
                              pair_geometry)
from sssph.sph.smoothing import KERNELS, cubic_spline, get_kernel
from sssph.sph.neighbors import find_neighbors
from sssph.sph.particles import lattice, mirror_ghosts


def _operator_on(size, res, ratio=1.3, kernel=cubic_spline):
    case = load_case("paper-dirichlet", [f"domain.size={list(size)}",
                                         f"domain.resolution={res}"])
    p = lattice(size, res, ratio)
    g = mirror_ghosts(p, size, case.boundary.walls(), depth=kernel.support * p.h * (1 + 1e-9))
    pos = np.vstack([p.positions, g.positions])
    vol = np.concatenate([p.volumes, g.volumes])
    nb = find_neighbors(p.positions, pos, kernel.support * p.h)
    F = pair_geometry(nb, kernel, p.h, 2)
    ghost = nb.indices >= p.n
    col = nb.indices.copy()
    col[ghost] = g.source[nb.indices[ghost] - p.n]
    Ft = corrected_factors(nb, F, correction_tensors(nb, F, vol, 2), col)
    rows = nb.rows()

    w = 2 * vol[nb.indices] * Ft

    def apply(T):
        """(L T)_i and its round-off scale eps * sum_j |w_ij| |T|_max per row."""
        L = np.bincount(rows, weights=w * (T[rows] - T[nb.indices]), minlength=p.n)
        scale = np.finfo(float).eps * np.bincount(rows, weights=np.abs(w), minlength=p.n)
        return L, scale * np.abs(T).max()
    return p, pos, apply


@pytest.mark.parametrize("size,res", [((1.0, 0.7), 24), ((0.1, 0.1), 20),
                                      ((1.0, 0.37), 31), ((0.3, 1.0), 10)])
@pytest.mark.parametrize("ratio", [0.6, 1.3, 2.0])
def test_every_quadratic_is_exact_at_every_particle(size, res, ratio):
    """L(x^2) = L(y^2) = 2 and L(xy) = 0 (in units of the operator) at every particle,
    wall rows and corners included, on lattices with dx != dy (before: 1.99947 and
    2.00053 at [1, 0.7], resolution 24, with the scalar correction)."""
    p, pos, apply = _operator_on(size, res, ratio)
    assert p.spacing[0] != p.spacing[1] or size[0] == size[1]
    x, y = pos.T
    for T, value in ((x**2, 2.0), (y**2, 2.0), (x * y, 0.0), (3 * x - y + 1, 0.0)):
        L, roundoff = apply(T)
        assert np.all(np.abs(L - value) <= 50 * roundoff), np.abs(L - value).max()


def test_square_lattice_tensor_is_the_scalar_correction():
    """On a square lattice the tensor is c I with c = -d / sum_j V_j F_ij r_ij^2."""
    p = lattice((1.0, 1.0), 20)
    pos = p.positions
    nb = find_neighbors(pos, pos, 2 * p.h)
    F = pair_geometry(nb, cubic_spline, p.h, 2)
    C = correction_tensors(nb, F, p.volumes, 2)
    s = np.bincount(nb.rows(), weights=p.volumes[nb.indices] * F * nb.r**2, minlength=p.n)
    inner = np.all(np.abs(pos) < 0.5 - 2 * p.h, axis=1)
    np.testing.assert_allclose(C[inner, 0, 0], -2.0 / s[inner], rtol=1e-12)
    np.testing.assert_allclose(C[inner, 1, 1], -2.0 / s[inner], rtol=1e-12)
    np.testing.assert_allclose(C[inner, 0, 1], 0.0, atol=1e-12 * np.abs(C[inner, 0, 0]).max())
    # one-sided rows (no ghosts) keep a positive definite tensor
    assert np.all(np.linalg.eigvalsh(C)[:, 0] > 0)


@pytest.mark.parametrize("name", sorted(KERNELS))
def test_uncorrected_rate_matches_the_lattice_operator(name):
    """lattice_conduction_rates (the validation's check) against the uncorrected operator
    applied to x^2 and y^2 in the interior of a dx != dy lattice."""
    kernel = get_kernel(name)
    size, res = (1.0, 0.7), 30
    p = lattice(size, res, 1.3)
    pos = p.positions
    nb = find_neighbors(pos, pos, kernel.support * p.h)
    F = pair_geometry(nb, kernel, p.h, 2)
    rows = nb.rows()
    inner = np.all(np.abs(pos) < np.array(size) / 2 - kernel.support * p.h - 1e-9, axis=1)
    rates = lattice_conduction_rates(kernel, p.h, p.spacing)
    for axis in (0, 1):
        T = pos[:, axis] ** 2
        L = np.bincount(rows, weights=2 * p.volumes[nb.indices] * F * (T[rows] - T[nb.indices]),
                        minlength=p.n)
        np.testing.assert_allclose(L[inner] / 2.0, rates[axis], rtol=1e-12)


def test_uncorrected_rate_collapses_below_h_of_one_spacing():
    """The reason the validation refuses small h/dx without the correction: measured
    0.0079, 0.35, 0.98, 0.9998 at h/dx = 0.51, 0.6, 0.9, 1.3."""
    rates = [lattice_conduction_rates(cubic_spline, r, (1.0, 1.0))[0]
             for r in (0.51, 0.6, 0.9, 1.3)]
    np.testing.assert_allclose(rates, [0.00789, 0.3496, 0.9755, 0.99984], rtol=1e-3)
