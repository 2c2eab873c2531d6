"""Analytic KL of the separable exponential covariance (ERRATA.md's corrected eq. 10)."""

import math

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.linalg import eigvalsh

from sssph.uq.randomfield.kl import (
    analytic_eigenpairs,
    analytic_kl,
    exponential_kl_roots,
)

EPS = np.finfo(float).eps

# A non-square rectangle with bx != by (c*a = 1 along x, 1.5 along y).
LX, LY, BX, BY, STD = 1.0, 0.6, 0.5, 0.2, 2.0

# (half length a, correlation length b): c*a from 0.025 to 100.
HALF_AND_B = [(0.5, 0.5), (0.3, 0.2), (0.05, 0.1), (0.5, 20.0), (1.0, 0.01)]


def _residual(family, w, a, c):
    """The transcendental equation as printed in ERRATA.md, its round-off scale, and
    the brackets of its roots."""
    t = np.tan(w * a)
    sec2 = 1.0 + t * t
    if family == "cosine":
        f = c - w * t
        # |f| caused by a relative perturbation eps of w and by evaluating f.
        scale = abs(c) + np.abs(w * t) + np.abs(w * (t + w * a * sec2))
    else:
        f = w + c * t
        scale = np.abs(w) + np.abs(c * t) + np.abs(w * (1.0 + c * a * sec2))
    return f, scale


@pytest.mark.parametrize("a,b", HALF_AND_B)
@pytest.mark.parametrize("family", ["cosine", "sine"])
def test_roots_in_brackets_and_to_round_off(family, a, b):
    """Each of the first 3000 roots lies strictly inside its bracket, the equation
    holds to a few ulps of its condition scale, and the equation changes sign across
    [w(1 - 1e-13), w(1 + 1e-13)] (so the root is located to 1e-13 relative)."""
    n = 3000
    c = 1.0 / b
    w = exponential_kl_roots(a, b, n, family)
    k = np.arange(n)
    lo, hi = ((k * np.pi / a, (k + 0.5) * np.pi / a) if family == "cosine"
              else ((k + 0.5) * np.pi / a, (k + 1) * np.pi / a))
    assert np.all(lo < w) and np.all(w < hi)
    f, scale = _residual(family, w, a, c)
    assert np.all(np.abs(f) <= 8 * EPS * scale)
    f_lo, _ = _residual(family, w * (1 - 1e-13), a, c)
    f_hi, _ = _residual(family, w * (1 + 1e-13), a, c)
    # On (k pi, k pi + pi/2) the cosine equation decreases; the sine one increases.
    if family == "cosine":
        assert np.all(f_lo > 0) and np.all(f_hi < 0)
    else:
        assert np.all(f_lo < 0) and np.all(f_hi > 0)


def test_first_cosine_root_is_below_pi_over_2a():
    w = exponential_kl_roots(0.05, 0.1, 1, "cosine")[0]
    assert 0 < w < np.pi / (2 * 0.05)
    np.testing.assert_allclose(10.0 - w * np.tan(w * 0.05), 0.0, atol=1e-12)


def _trapezoid_nystrom(a, b, n, k):
    """k largest eigenvalues of the trapezoid-rule Nyström matrix W^1/2 K W^1/2 of
    exp(-|x - y|/b) on n + 1 equispaced nodes of [-a, a]."""
    x = np.linspace(-a, a, n + 1)
    h = 2 * a / n
    w = np.full(n + 1, h)
    w[[0, -1]] = h / 2
    sw = np.sqrt(w)
    mat = np.exp(-np.abs(x[:, None] - x[None, :]) / b) * sw[:, None] * sw[None, :]
    return eigvalsh(mat, subset_by_index=[n + 1 - k, n])[::-1]


def test_eigenvalues_match_independent_nystrom():
    """Against a Nyström solve that never uses the transcendental equations.

    The 1-D trapezoid-rule Nyström eigenvalues of exp(-|x-y|/b) have an error expansion
    in even powers of the spacing h (Euler–Maclaurin on each side of the kink at y = x,
    which sits on a node), so one Richardson step (4 λ_{h/2} − λ_h)/3 on 800 and 1600
    intervals is accurate to ~1e-8. The 2-D Nyström matrix on the tensor grid of the
    separable kernel is the Kronecker product of the 1-D ones, so its eigenvalues are
    C0 times the products of the 1-D ones: sorting those products and keeping the 15
    largest is the fine-grid 2-D solve. It must agree with ``analytic_kl`` to 1e-4
    relative (it does to ~1e-8)."""
    k = 15
    one_d = []
    for a, b in [(LX / 2, BX), (LY / 2, BY)]:
        coarse, fine = _trapezoid_nystrom(a, b, 800, k), _trapezoid_nystrom(a, b, 1600, k)
        extrapolated = (4 * fine - coarse) / 3
        exact = analytic_eigenpairs(a, b, k).eigenvalues
        np.testing.assert_allclose(extrapolated, exact, rtol=1e-7)
        one_d.append(extrapolated)
    products = np.sort(np.multiply.outer(*one_d).ravel())[::-1][:k] * STD**2
    kl = analytic_kl((LX, LY), STD, (BX, BY), np.zeros((1, 2)), n_terms=k)
    np.testing.assert_allclose(kl.eigenvalues, products, rtol=1e-4)
    # The 2-D ordering interleaves the two directions (not all x first).
    assert {tuple(ij) for ij in kl.evaluator.index[:4]} == {(0, 0), (0, 1), (1, 0), (0, 2)}


@pytest.mark.parametrize("a,b", [(0.5, 0.5), (0.3, 0.2)])
def test_integral_equation_holds(a, b):
    """∫_{-a}^{a} exp(-|x-y|/b) φ_k(y) dy = λ_k φ_k(x), by adaptive quadrature split at
    the kink y = x, for the first 6 eigenpairs at 5 points."""
    e = analytic_eigenpairs(a, b, 6)
    for x in np.linspace(-a, a, 5):
        lhs = []
        for kk in range(6):
            def integrand(y, kk=kk):
                return np.exp(-abs(x - y) / b) * e.eigenfunctions(np.array([y]))[0, kk]
            left = quad(integrand, -a, x, epsabs=1e-14, epsrel=1e-13)[0] if x > -a else 0.0
            right = quad(integrand, x, a, epsabs=1e-14, epsrel=1e-13)[0] if x < a else 0.0
            lhs.append(left + right)
        rhs = e.eigenvalues * e.eigenfunctions(np.array([x]))[0]
        np.testing.assert_allclose(lhs, rhs, atol=1e-11 * e.eigenvalues[0])


def test_orthonormal_in_L2_of_rectangle():
    """Gram matrix of the 2-D eigenfunctions by 100 x 100 Gauss–Legendre quadrature
    (exact to round-off for these entire functions) is the identity to 1e-12."""
    m = 20
    kl = analytic_kl((LX, LY), STD, (BX, BY), np.zeros((1, 2)), n_terms=m)
    g, w = np.polynomial.legendre.leggauss(100)
    x, y = g * LX / 2, g * LY / 2
    xy = np.stack(np.meshgrid(x, y, indexing="ij"), -1).reshape(-1, 2)
    ww = np.outer(w * LX / 2, w * LY / 2).ravel()
    phi = kl.evaluator.eigenfunctions(xy)
    gram = phi.T @ (phi * ww[:, None])
    np.testing.assert_allclose(gram, np.eye(m), atol=1e-12)
    # The terms are sqrt(lambda) phi, and sigma^2 = sum of the squared terms.
    np.testing.assert_allclose(kl.evaluator.terms(xy), phi * np.sqrt(kl.eigenvalues),
                               rtol=1e-14)


def _one_d_trace(a, b, n_pairs):
    """Sum of the first 2 n_pairs 1-D eigenvalues, and the asymptotic tail estimate.

    For large combined index j the roots are θ_j = ω_j a = jπ/2 + ca/(jπ/2) + O(j⁻³),
    so λ_j = 2ca²/(θ_j² + (ca)²) = (8ca²/π²)/(j² + β²) + O(j⁻⁶) with
    β² = 4(2ca + (ca)²)/π², and Σ_{j≥J} 1/(j²+β²) is the integral plus the
    Euler–Maclaurin end corrections, accurate to O(J⁻⁵)."""
    c = 1.0 / b
    e = analytic_eigenpairs(a, b, 2 * n_pairs)
    head = math.fsum(e.eigenvalues)
    jj = 2 * n_pairs
    ca = c * a
    beta = math.sqrt(4 * (2 * ca + ca * ca)) / math.pi
    s = ((math.pi / 2 - math.atan(jj / beta)) / beta + 0.5 / (jj**2 + beta**2)
         + jj / (6 * (jj**2 + beta**2) ** 2))
    return head, 8 * c * a * a / math.pi**2 * s


@pytest.mark.parametrize("a,b", [(LX / 2, BX), (LY / 2, BY), (0.05, 0.1)])
def test_all_eigenvalues_sum_to_trace(a, b):
    """Σ_all λ = ∫ C(x, x) dx = 2a (unit variance): 10⁵ roots plus the tail estimate
    give it to 1e-10 relative, while the 10⁵ roots alone miss by the (much larger)
    tail. In 2-D the eigenvalues are C0 λ^x_i λ^y_j, so their sum is C0 Lx Ly."""
    head, tail = _one_d_trace(a, b, 50_000)
    assert abs(head + tail - 2 * a) <= 1e-10 * 2 * a
    assert 2 * a - head > 1e4 * abs(head + tail - 2 * a)


def test_all_2d_eigenvalues_sum_to_trace():
    """C0 Σ_ij λ^x_i λ^y_j = C0 (Σ_i λ^x_i)(Σ_j λ^y_j) = C0 Lx Ly to 1e-10 relative, each
    1-D sum from 10⁵ roots plus its tail estimate; analytic_kl's total_variance is it."""
    sx, sy = (sum(_one_d_trace(a, b, 50_000)) for a, b in [(LX / 2, BX), (LY / 2, BY)])
    kl = analytic_kl((LX, LY), STD, (BX, BY), np.zeros((1, 2)), n_terms=1)
    assert STD**2 * sx * sy == pytest.approx(kl.total_variance, rel=1e-10)
    assert kl.total_variance == pytest.approx(STD**2 * LX * LY, rel=1e-15)


def test_captured_fraction_and_energy():
    """energy picks the smallest M whose captured fraction reaches it, with the same
    leading eigenvalues as n_terms = M. Targets up to 0.97 need up to ~350 terms, far
    beyond the first 16 x 16 products, so the enlargement of the root set is exercised."""
    kl = analytic_kl((LX, LY), STD, (BX, BY), np.zeros((3, 2)), n_terms=600)
    frac = np.cumsum(kl.eigenvalues) / (STD**2 * LX * LY)
    np.testing.assert_allclose(kl.captured_fraction, frac[-1], rtol=1e-14)
    assert kl.total_variance == pytest.approx(STD**2 * LX * LY, rel=1e-15)
    assert frac[-1] < 0.99
    for energy in (0.3, 0.8, 0.9, 0.95, 0.97):
        ke = analytic_kl((LX, LY), STD, (BX, BY), np.zeros((3, 2)), energy=energy)
        m = ke.n_terms
        assert frac[m - 1] >= energy > (frac[m - 2] if m > 1 else 0.0)
        np.testing.assert_allclose(ke.eigenvalues, kl.eigenvalues[:m], rtol=1e-14)
        np.testing.assert_allclose(ke.captured_fraction, frac[m - 1], rtol=1e-13)
    assert m > 256


def test_terms_sigma_and_samples():
    """sigma² = Σ_m terms² <= C0, and sample() is the linear combination of terms."""
    rng = np.random.default_rng(3)
    xy = (rng.random((50, 2)) - 0.5) * [LX, LY]
    kl = analytic_kl((LX, LY), STD, (BX, BY), xy, n_terms=8)
    s = kl.sigma()
    assert s.shape == (50,) and np.all(s < STD) and np.all(s > 0)
    xi = rng.standard_normal((7, 8))
    np.testing.assert_allclose(kl.sample(xi), xi @ kl.terms.T, rtol=1e-14)
    np.testing.assert_allclose(kl.terms_at(xy), kl.terms, rtol=1e-14)
    with pytest.raises(ValueError, match="shape"):
        kl.sample(np.zeros((2, 3)))


def test_argument_errors():
    xy = np.zeros((2, 2))
    with pytest.raises(ValueError, match="exactly one"):
        analytic_kl((1, 1), 1.0, (1, 1), xy)
    with pytest.raises(ValueError, match="exactly one"):
        analytic_kl((1, 1), 1.0, (1, 1), xy, n_terms=2, energy=0.5)
    with pytest.raises(ValueError, match="infinitely"):
        analytic_kl((1, 1), 1.0, (1, 1), xy, energy=1.0)
    with pytest.raises(ValueError, match="valid names: cosine, sine"):
        exponential_kl_roots(1.0, 1.0, 3, "tangent")
