r"""A lognormal conductivity field and its polynomial chaos expansion.

:math:`k(x, \xi) = \exp g(x, \xi)` with g a Gaussian field. The case gives the mean
:math:`\bar k` and standard deviation σ of the *untruncated* k, so g has

.. math:: \sigma_g^2 = \ln(1 + \sigma^2/\bar k^2), \qquad \mu_g = \ln \bar k - \sigma_g^2/2,

and its KL expansion :math:`g = \mu_g + \sum_{m \le M} a_m(x)\, \xi_m`,
:math:`a_m = \sqrt{\lambda_m}\phi_m` (eigenpairs of g's covariance σ_g² ρ). From the
generating function :math:`e^{a\xi - a^2/2} = \sum_n He_n(\xi)\, a^n/n!`,

.. math:: k = e^{\mu_g + \sigma_M^2(x)/2} \sum_\gamma \prod_m \frac{a_m^{\gamma_m}}{\gamma_m!}
          He_{\gamma_m}(\xi_m), \qquad \sigma_M^2 = \sum_m a_m^2 .

Truncated at total degree 2p, this gives the Galerkin matrices
:math:`E[k\, \Psi_\alpha \Psi_\beta]` of the order-p basis *exactly* (the products
:math:`\Psi_\alpha \Psi_\beta` have degree ≤ 2p, so the higher terms are orthogonal to
them); as k > 0 they are positive definite at any σ. The truncated field has mean
:math:`\bar k\, e^{-(\sigma_g^2 - \sigma_M^2)/2}` and variance
:math:`E[k_M]^2 (e^{\sigma_M^2} - 1)`: the KL truncation lowers both, as it lowers a
Gaussian field's variance (no renormalisation).

Examples
--------
>>> mu, s = lognormal_parameters(50.0, 25.0)
>>> round(float(np.exp(mu + s * s / 2)), 12)
50.0
>>> lognormal_terms(np.array([[0.1]]), mu, np.array([[0], [1], [2]])).round(4).tolist()
[[44.9455, 4.4946, 0.2247]]
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["lognormal_parameters", "lognormal_terms", "lognormal_moments"]

FloatArray = NDArray[np.float64]


def lognormal_parameters(mean: float, std: float) -> tuple[float, float]:
    """(μ_g, σ_g) of the Gaussian g = ln k for k of this mean and std."""
    if not mean > 0:
        raise ValueError(f"a lognormal field needs a positive mean, got {mean:g}")
    s2 = math.log1p((float(std) / float(mean)) ** 2)
    return math.log(float(mean)) - 0.5 * s2, math.sqrt(s2)


def lognormal_terms(log_terms: ArrayLike, mu: float, multi_indices: ArrayLike) -> FloatArray:
    r"""(N, K) chaos coefficients :math:`\kappa_\gamma(x_i) = e^{\mu_g + \sigma_M^2/2}
    \prod_m a_m^{\gamma_m}/\gamma_m!` of k = exp(μ_g + Σ a_m ξ_m).

    Parameters
    ----------
    log_terms : (N, M) array
        a_m(x_i) = √λ_m φ_m(x_i) of g's KL [1].
    mu : float
        μ_g.
    multi_indices : (K, M) int array
        The terms γ (in the KL variables).
    """
    a = np.atleast_2d(np.asarray(log_terms, np.float64))
    mi = np.atleast_2d(np.asarray(multi_indices, np.int64))
    if mi.shape[1] != a.shape[1]:
        raise ValueError(f"multi-indices have {mi.shape[1]} variables, the terms {a.shape[1]}")
    top = int(mi.max(initial=0))
    fact = np.array([math.factorial(n) for n in range(top + 1)], np.float64)
    out = np.broadcast_to(np.exp(mu + 0.5 * np.sum(a * a, axis=1))[:, None],
                          (a.shape[0], mi.shape[0])).copy()
    for m in range(a.shape[1]):
        powers = a[:, m:m + 1] ** np.arange(top + 1)[None, :] / fact[None, :]   # (N, top+1)
        out *= powers[:, mi[:, m]]
    return out


def lognormal_moments(log_terms: ArrayLike, mu: float) -> tuple[FloatArray, FloatArray]:
    """Mean and std of the truncated field exp(μ_g + Σ_{m ≤ M} a_m ξ_m) at each point:
    exp(μ_g + σ_M²/2) and that times √(exp(σ_M²) − 1)."""
    a = np.atleast_2d(np.asarray(log_terms, np.float64))
    s2 = np.sum(a * a, axis=1)
    mean = np.exp(mu + 0.5 * s2)
    return mean, mean * np.sqrt(np.expm1(s2))
