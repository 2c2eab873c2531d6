"""Nyström KL on particle clouds: against the analytic KL, on a disk, with every
covariance, through the bounded quadrature subset, and through compute_kl."""

import numpy as np
import pytest

from sssph.uq.randomfield.covariance import make_covariance
from sssph.uq.randomfield.kl import (
    KL_METHODS,
    analytic_eigenpairs,
    analytic_kl,
    compute_kl,
    numerical_kl,
    quadrature_subset,
)

# A non-square rectangle, bx != by, whose first 9 eigenvalues are >= 18 % apart.
LX, LY, BX, BY, STD = 1.0, 0.5, 0.8, 0.3, 2.0


def lattice(nx, ny, lx=LX, ly=LY):
    """Cell-centred lattice on [-lx/2, lx/2] x [-ly/2, ly/2] with volumes dx dy."""
    gx = (np.arange(nx) + 0.5) / nx * lx - lx / 2
    gy = (np.arange(ny) + 0.5) / ny * ly - ly / 2
    xy = np.stack(np.meshgrid(gx, gy, indexing="ij"), -1).reshape(-1, 2)
    return xy, np.full(xy.shape[0], lx * ly / xy.shape[0])


def disk(spacing, radius=0.5):
    """Lattice particles inside a disk, volumes spacing²."""
    n = int(np.ceil(radius / spacing)) + 1
    g = (np.arange(-n, n) + 0.5) * spacing
    xy = np.stack(np.meshgrid(g, g, indexing="ij"), -1).reshape(-1, 2)
    xy = xy[np.hypot(xy[:, 0], xy[:, 1]) < radius]
    return xy, np.full(xy.shape[0], spacing**2)


def weighted_l2(f, g, v):
    return float(np.sqrt(np.sum(v * (f - g) ** 2)))


def unit(kl):
    """Eigenfunctions phi = terms / sqrt(lambda)."""
    return kl.terms / np.sqrt(kl.eigenvalues)[None, :]


def test_matches_analytic_on_rectangle():
    """60 x 30 cell-centred lattice (N = 1800, direct Nyström on all particles) on the
    non-square rectangle with bx != by. The first 9 analytic eigenvalues are separated
    by >= 18 % (no degeneracy, and the 8th is far from the 9th), so eigenfunctions
    compare one by one, up to sign: eigenvalues within 2 %, eigenfunctions within 2 % in
    the volume-weighted L² norm."""
    xy, v = lattice(60, 30)
    an9 = analytic_kl((LX, LY), STD, (BX, BY), xy, n_terms=9)
    assert np.all(-np.diff(an9.eigenvalues) / an9.eigenvalues[1:] > 0.18)
    an = analytic_kl((LX, LY), STD, (BX, BY), xy, n_terms=8)
    nu = numerical_kl(make_covariance("exponential", STD, (BX, BY)), xy, v, n_terms=8)
    np.testing.assert_allclose(nu.eigenvalues, an.eigenvalues, rtol=0.02)
    pa, pn = unit(an), unit(nu)
    for m in range(8):
        sign = np.sign(np.sum(v * pa[:, m] * pn[:, m]))
        assert weighted_l2(pa[:, m], sign * pn[:, m], v) < 0.02
    np.testing.assert_allclose(nu.total_variance, STD**2 * LX * LY, rtol=1e-14)
    np.testing.assert_allclose(nu.captured_fraction, an.captured_fraction, rtol=0.02)


def test_matches_analytic_subspaces_on_square():
    """On a square with bx = by the eigenvalues come in degenerate pairs; compare the
    first 6 eigenvalues and the spanned subspace: each analytic eigenfunction's
    component outside the numerical span is below 2 % in the weighted L² norm."""
    xy, v = lattice(40, 40, 0.1, 0.1)
    an = analytic_kl((0.1, 0.1), 5.0, (0.1, 0.1), xy, n_terms=6)
    nu = numerical_kl(make_covariance("exponential", 5.0, (0.1, 0.1)), xy, v, n_terms=6)
    np.testing.assert_allclose(nu.eigenvalues, an.eigenvalues, rtol=0.02)
    pn = unit(nu)
    for m in range(6):
        f = unit(an)[:, m]
        proj = pn @ (pn.T @ (v * f))
        assert weighted_l2(f, proj, v) < 0.02


def test_direct_nystrom_equation_and_orthonormality():
    """Direct path: Σ_j V_j C(x_i, x_j) φ_m(x_j) = λ_m φ_m(x_i) and
    Σ_i V_i φ_m φ_n = δ_mn to round-off; terms_at reproduces the terms."""
    xy, v = lattice(30, 15)
    cov = make_covariance("exponential", STD, (BX, BY))
    kl = numerical_kl(cov, xy, v, n_terms=10)
    phi = unit(kl)
    lhs = cov(xy, xy) @ (v[:, None] * phi)
    np.testing.assert_allclose(lhs, phi * kl.eigenvalues, atol=1e-12 * kl.eigenvalues[0])
    np.testing.assert_allclose(phi.T @ (v[:, None] * phi), np.eye(10), atol=1e-12)
    np.testing.assert_allclose(kl.terms_at(xy), kl.terms, atol=1e-12 * STD)


@pytest.mark.parametrize("name,nu", [("exponential", 1.5), ("squared_exponential", 1.5),
                                     ("matern", 1.5), ("matern", 2.5)])
def test_disk_any_covariance(name, nu):
    """On a disk (N = 716 lattice particles): discrete orthonormality in the
    volume-weighted inner product, positive strictly descending eigenvalues, captured
    fraction in (0, 1], σ_M <= std, total variance C0 Σ V_i, and the Nyström equation
    Σ_j V_j C(x_i, x_j) φ_m(x_j) = λ_m φ_m(x_i) to round-off."""
    xy, v = disk(1 / 30)
    assert xy.shape[0] == 716
    cov = make_covariance(name, 3.0, (0.4, 0.25), nu=nu)
    kl = numerical_kl(cov, xy, v, n_terms=12)
    phi = unit(kl)
    np.testing.assert_allclose(phi.T @ (v[:, None] * phi), np.eye(12), atol=1e-11)
    assert np.all(kl.eigenvalues > 0) and np.all(np.diff(kl.eigenvalues) < 0)
    assert 0 < kl.captured_fraction <= 1
    assert np.all(kl.sigma() <= 3.0 * (1 + 1e-12))
    np.testing.assert_allclose(kl.total_variance, 9.0 * v.sum(), rtol=1e-14)
    lhs = cov(xy, xy) @ (v[:, None] * phi)
    np.testing.assert_allclose(lhs, phi * kl.eigenvalues, atol=1e-12 * kl.eigenvalues[0])


def test_energy_selects_smallest_m():
    """energy picks the smallest M whose captured fraction reaches it (disk, exponential),
    with the same leading eigenvalues as n_terms = M."""
    xy, v = disk(1 / 30)
    cov = make_covariance("exponential", 3.0, (0.4, 0.25))
    ref = numerical_kl(cov, xy, v, n_terms=200)
    frac = np.cumsum(ref.eigenvalues) / ref.total_variance
    for energy in (0.5, 0.9):
        kl = numerical_kl(cov, xy, v, energy=energy)
        m = kl.n_terms
        assert frac[m - 1] >= energy > frac[m - 2]
        assert kl.captured_fraction >= energy
        np.testing.assert_allclose(kl.eigenvalues, ref.eigenvalues[:m], rtol=1e-10)


def test_energy_one_uses_whole_trace():
    xy, v = disk(1 / 16)
    cov = make_covariance("exponential", 1.0, (0.3, 0.3))
    kl = numerical_kl(cov, xy, v, energy=1.0)
    assert kl.n_terms == xy.shape[0]
    np.testing.assert_allclose(kl.captured_fraction, 1.0, rtol=1e-12)


def test_quadrature_subset_is_partition_of_volume():
    """The subset weights add to Σ V_i, each particle is owned by its nearest node, and
    each node is the volume centroid of the particles it owns (up to the last Lloyd
    move)."""
    xy, v = disk(1 / 100)
    q = quadrature_subset(xy, v, 700)
    assert q.points.shape[0] <= 700 and q.points.shape[0] > 500
    np.testing.assert_allclose(q.weights.sum(), v.sum(), rtol=1e-13)
    d = np.linalg.norm(xy[:, None, :] - q.points[None, :, :], axis=2)
    np.testing.assert_array_equal(q.owner, np.argmin(d, axis=1))
    np.testing.assert_allclose(np.bincount(q.owner, weights=v), q.weights, rtol=1e-13)


def test_subset_on_blocked_lattice_equals_coarse_direct():
    """An 80 x 40 lattice whose 2 x 2 blocks are the cells of a 40 x 20 lattice, with
    quadrature_size = 800: the subset is exactly the coarse lattice with weights 4 V, so
    the eigenvalues equal the direct solve on the coarse lattice and the terms equal its
    Nyström extension to the fine particles, to round-off (up to sign)."""
    xf, vf = lattice(80, 40)
    xc, vc = lattice(40, 20)
    cov = make_covariance("exponential", STD, (BX, BY))
    fine = numerical_kl(cov, xf, vf, n_terms=10, quadrature_size=800)
    coarse = numerical_kl(cov, xc, vc, n_terms=10)
    np.testing.assert_allclose(fine.eigenvalues, coarse.eigenvalues, rtol=1e-12)
    ext = coarse.terms_at(xf)
    sign = np.sign(np.sum(ext * fine.terms, axis=0))
    np.testing.assert_allclose(fine.terms, ext * sign, atol=1e-12 * STD)


def test_subset_path_matches_direct_path():
    """Same particles (60 x 30 lattice, N = 1800) with quadrature_size = 1500 (a subset
    of <= 1500 nodes that does not align with the lattice, then Nyström interpolation)
    and with quadrature_size = N (direct): the first 8 eigenvalues within 1 %,
    eigenfunctions within 2 % (weighted L², up to sign), and the interpolated
    eigenfunctions orthonormal on the particles to 2 %."""
    xy, v = lattice(60, 30)
    cov = make_covariance("exponential", STD, (BX, BY))
    direct = numerical_kl(cov, xy, v, n_terms=8, quadrature_size=xy.shape[0])
    sub = numerical_kl(cov, xy, v, n_terms=8, quadrature_size=1500)
    assert 1000 < sub.evaluator.points.shape[0] <= 1500
    np.testing.assert_allclose(sub.eigenvalues, direct.eigenvalues, rtol=0.01)
    pd, ps = unit(direct), unit(sub)
    for m in range(8):
        sign = np.sign(np.sum(v * pd[:, m] * ps[:, m]))
        assert weighted_l2(pd[:, m], sign * ps[:, m], v) < 0.02
    np.testing.assert_allclose(ps.T @ (v[:, None] * ps), np.eye(8), atol=0.02)


def test_subset_converges_to_analytic():
    """N = 7200 particles (120 x 60 lattice) through subsets of 500, 1000 and 2000 nodes:
    the largest relative error of the first 8 eigenvalues and the largest weighted L²
    error of the first 8 eigenfunctions against the analytic KL both fall as the subset
    grows, and are below 2 % with 2000 nodes."""
    xy, v = lattice(120, 60)
    cov = make_covariance("exponential", STD, (BX, BY))
    an = analytic_kl((LX, LY), STD, (BX, BY), xy, n_terms=8)
    pa = unit(an)
    lam_err, fun_err = [], []
    for q in (500, 1000, 2000):
        sub = numerical_kl(cov, xy, v, n_terms=8, quadrature_size=q)
        ps = unit(sub)
        lam_err.append(np.max(np.abs(sub.eigenvalues / an.eigenvalues - 1)))
        fun_err.append(max(weighted_l2(pa[:, m], np.sign(np.sum(v * pa[:, m] * ps[:, m]))
                                       * ps[:, m], v) for m in range(8)))
    assert lam_err[0] > lam_err[1] > lam_err[2] and lam_err[2] < 0.02
    assert fun_err[0] > fun_err[1] > fun_err[2] and fun_err[2] < 0.02


def test_compute_kl_dispatch():
    xy, v = lattice(30, 15)

    def kl(method="analytic", covariance="exponential", std=STD, **kw):
        kw.setdefault("n_terms", 5)
        return compute_kl(method, covariance=covariance, std=std, correlation_length=(BX, BY),
                          positions=xy, volumes=v, size=(LX, LY), **kw)
    an = kl()
    assert an.method == "analytic" and an.n_terms == 5
    np.testing.assert_allclose(
        an.terms, analytic_kl((LX, LY), STD, (BX, BY), xy, n_terms=5).terms, rtol=1e-15)
    num = kl("numerical")
    assert num.method == "numerical"
    np.testing.assert_allclose(num.eigenvalues, an.eigenvalues, rtol=0.05)
    en = kl(n_terms=None, energy=0.6)
    assert en.captured_fraction >= 0.6
    mat = kl("numerical", covariance="matern", nu=2.5, n_terms=3)
    assert mat.n_terms == 3
    empty = kl(std=0.0)
    assert empty.n_terms == 0 and empty.terms.shape == (xy.shape[0], 0)
    np.testing.assert_array_equal(empty.sigma(), 0.0)
    with pytest.raises(ValueError, match="numerical"):
        kl(covariance="matern")
    with pytest.raises(ValueError) as err:
        kl("galerkin")
    assert all(name in str(err.value) for name in KL_METHODS)


def test_numerical_argument_errors():
    xy, v = lattice(6, 4)
    cov = make_covariance("exponential", 1.0, (0.5, 0.5))
    with pytest.raises(ValueError, match="exceeds"):
        numerical_kl(cov, xy, v, n_terms=25)
    with pytest.raises(ValueError, match="shape"):
        numerical_kl(make_covariance("exponential", 1.0, (0.5,)), xy, v, n_terms=2)
    with pytest.raises(ValueError, match="positive"):
        numerical_kl(cov, xy, -v, n_terms=2)
    with pytest.raises(ValueError, match="non-zero"):
        numerical_kl(make_covariance("squared_exponential", 1.0, (50.0, 50.0)), xy, v,
                     n_terms=20)


def test_one_and_three_dimensions():
    """d = 1: a 400-point lattice on [-0.5, 0.5] against the analytic 1-D eigenvalues
    (within 0.5 %). d = 3: the separable exponential kernel on the unit cube has the
    products of the 1-D eigenvalues; a 12³ lattice (direct) gives the 4 largest within
    2 %, and a 24³ lattice through a subset of 1728 nodes (its 2 x 2 x 2 blocks) gives
    the same eigenvalues as the 12³ lattice to round-off."""
    g = (np.arange(400) + 0.5) / 400 - 0.5
    kl1 = numerical_kl(make_covariance("exponential", 1.0, (0.3,)), g[:, None],
                       np.full(400, 1 / 400), n_terms=6)
    exact1 = analytic_eigenpairs(0.5, 0.3, 6).eigenvalues
    np.testing.assert_allclose(kl1.eigenvalues, exact1, rtol=0.005)
    b = (1.0, 0.7, 0.85)
    lam = [analytic_eigenpairs(0.5, bb, 4).eigenvalues for bb in b]
    exact3 = np.sort(np.einsum("i,j,k->ijk", *lam).ravel())[::-1][:4]
    cov = make_covariance("exponential", 1.0, b)
    kls = []
    for n, q in ((12, 2000), (24, 1728)):
        g = (np.arange(n) + 0.5) / n - 0.5
        xyz = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
        kls.append(numerical_kl(cov, xyz, np.full(n**3, 1 / n**3), n_terms=4,
                                quadrature_size=q))
    np.testing.assert_allclose(kls[0].eigenvalues, exact3, rtol=0.02)
    assert kls[1].evaluator.points.shape == (1728, 3)
    np.testing.assert_allclose(kls[1].eigenvalues, kls[0].eigenvalues, rtol=1e-12)
