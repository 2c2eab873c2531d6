"""Covariance functions: positive semidefinite, unit correlation at zero lag, symmetric,
closed forms, and registry errors."""

import numpy as np
import pytest

from sssph.uq.randomfield.covariance import COVARIANCES, MATERN_NU, make_covariance

CASES = [
    ("exponential", 1.5),
    ("squared_exponential", 1.5),
    ("matern", 1.5),
    ("matern", 2.5),
]


@pytest.mark.parametrize("dim", [1, 2, 3])
@pytest.mark.parametrize("name,nu", CASES)
def test_psd_symmetric_unit_diagonal(name, nu, dim):
    """On 300 random points in the unit cube, C is symmetric, C(x, x) = C0 and the
    smallest eigenvalue is >= -1e-10 C0 (positive semidefinite up to round-off)."""
    rng = np.random.default_rng(100 + dim)
    lengths = [0.3, 0.17, 0.5][:dim]
    cov = make_covariance(name, std=3.0, correlation_length=lengths, nu=nu)
    x = rng.random((300, dim))
    c = cov(x, x)
    assert c.shape == (300, 300)
    np.testing.assert_array_equal(c, c.T)
    np.testing.assert_allclose(np.diag(c), cov.variance, rtol=1e-15)
    assert np.linalg.eigvalsh(c).min() >= -1e-10 * cov.variance
    # Off the diagonal the correlation is strictly between 0 and 1.
    off = c[~np.eye(300, dtype=bool)]
    assert np.all(off < cov.variance) and np.all(off > 0)


def test_closed_forms_at_one_lag():
    """Each family against its formula at a hand-picked lag in 2-D."""
    b = (0.2, 0.5)
    dx, dy = 0.1, -0.3
    x1, x2 = np.array([[0.0, 0.0]]), np.array([[dx, dy]])
    c0 = 4.0
    r = np.hypot(dx / b[0], dy / b[1])
    expected = {
        ("exponential", 1.5): np.exp(-abs(dx) / b[0] - abs(dy) / b[1]),
        ("squared_exponential", 1.5): np.exp(-(dx / b[0]) ** 2 - (dy / b[1]) ** 2),
        ("matern", 1.5): (1 + np.sqrt(3) * r) * np.exp(-np.sqrt(3) * r),
        ("matern", 2.5): (1 + np.sqrt(5) * r + 5 * r * r / 3) * np.exp(-np.sqrt(5) * r),
    }
    for (name, nu), rho in expected.items():
        cov = make_covariance(name, 2.0, b, nu=nu)
        assert cov.std == 2.0 and cov.variance == c0 and cov.correlation_length == b
        np.testing.assert_allclose(cov(x1, x2)[0, 0], c0 * rho, rtol=1e-14)
        np.testing.assert_allclose(cov(x2, x1)[0, 0], c0 * rho, rtol=1e-14)


def test_exponential_is_separable():
    """The paper's eq. (8) kernel is the product of the 1-D kernels in x and y."""
    rng = np.random.default_rng(7)
    x1, x2 = rng.random((20, 2)), rng.random((30, 2))
    c2 = make_covariance("exponential", 1.0, (0.3, 0.7))(x1, x2)
    cx = make_covariance("exponential", 1.0, (0.3,))(x1[:, :1], x2[:, :1])
    cy = make_covariance("exponential", 1.0, (0.7,))(x1[:, 1:], x2[:, 1:])
    np.testing.assert_allclose(c2, cx * cy, rtol=1e-14)


def test_registry_errors_list_valid_names():
    with pytest.raises(ValueError) as err:
        make_covariance("gauss", 1.0, (0.1, 0.1))
    for name in COVARIANCES:
        assert name in str(err.value)
    with pytest.raises(ValueError, match="nu"):
        make_covariance("matern", 1.0, (0.1, 0.1), nu=0.7)
    with pytest.raises(ValueError, match="positive"):
        make_covariance("exponential", 1.0, (0.1, 0.0))
    with pytest.raises(ValueError, match="1 to 3"):
        make_covariance("exponential", 1.0, (0.1,) * 4)
    assert set(MATERN_NU) == {1.5, 2.5}


def test_shape_errors():
    cov = make_covariance("exponential", 1.0, (0.1, 0.1))
    with pytest.raises(ValueError, match="shape"):
        cov(np.zeros((3, 3)), np.zeros((2, 2)))
