r"""Statistics of a chaos expansion: moments, Sobol indices and exceedance probabilities.

For :math:`T(x,\xi) = \sum_\alpha T_\alpha(x) \Psi_\alpha(\xi)` with unnormalised
Hermite Ψ (E[Ψ_α²] = α!):

- mean :math:`E[T] = T_0`, variance :math:`D = \sum_{\alpha\ne0} T_\alpha^2 E[\Psi_\alpha^2]`
  (:func:`moments`);
- first-order Sobol index of ξ_m: :math:`S_m = \sum_{\alpha \in A_m} T_\alpha^2
  E[\Psi_\alpha^2] / D`, A_m the non-zero multi-indices with only component m non-zero;
- total index: :math:`S^T_m = \sum_{\alpha_m > 0} T_\alpha^2 E[\Psi_\alpha^2] / D`
  (Sudret 2008; :func:`sobol_indices`);
- exceedance P(T > T*) by sampling the chaos surrogate (seeded), with the binomial
  standard error √(p(1-p)/n) (:func:`exceedance_probability`) and a Wilson score
  interval at 95 % confidence (:func:`exceedance_interval`): the standard error is 0
  where the estimate is 0 or 1, the interval is not (for 0 exceedances in n samples its
  upper end is z²/(n + z²)).

Plain NumPy on arrays of coefficients: no SPH, no case, no dataset.

Examples
--------
>>> import numpy as np
>>> c = np.array([[[10.0, 1.0, 2.0]]])           # (time, particle, mode): T = 10 + ξ1 + 2ξ2
>>> mi = np.array([[0, 0], [1, 0], [0, 1]]); norms = np.ones(3)
>>> mean, std = moments(c, norms)
>>> round(float(std[0, 0]) ** 2, 12)
5.0
>>> first, total = sobol_indices(c, mi, norms)
>>> first[0, 0].tolist()
[0.2, 0.8]
"""

from __future__ import annotations

from collections.abc import Callable
from statistics import NormalDist  # the standard library's

import numpy as np

from sssph._typing import FloatArray, IntArray

__all__ = ["moments", "sobol_indices", "exceedance_probability", "exceedance_chunk",
           "exceedance_interval", "EXCEEDANCE_CHUNK_BYTES", "EXCEEDANCE_CONFIDENCE"]


def moments(coefficients: FloatArray, norms: FloatArray) -> tuple[FloatArray, FloatArray]:
    r"""Mean and standard deviation from chaos coefficients (..., P).

    Mean :math:`E[T] = T_0`; variance
    :math:`D = \sum_{\alpha\ne0} T_\alpha^2 E[\Psi_\alpha^2]`.

    Parameters
    ----------
    coefficients : array (..., P)
        Chaos coefficients T_α, mode 0 the mean.
    norms : array (P,)
        E[Ψ_α²] of each mode.

    Returns
    -------
    mean, std : arrays (...)
        T_0 (a copy) and √D (0 for a single mode).
    """
    c = np.asarray(coefficients, np.float64)
    var = np.einsum("...p,p->...", c[..., 1:] ** 2, norms[1:]) if c.shape[-1] > 1 \
        else np.zeros(c.shape[:-1])
    return c[..., 0].copy(), np.sqrt(var)


def sobol_indices(coefficients: FloatArray, multi_index: IntArray,
                  norms: FloatArray, tiny: float = 1e-300) -> tuple[FloatArray, FloatArray]:
    r"""First-order and total Sobol indices (..., M) of each KL variable.

    :math:`S_m = \sum_{\alpha \in A_m} T_\alpha^2 E[\Psi_\alpha^2] / D`, A_m the
    non-zero multi-indices with only component m non-zero, and
    :math:`S^T_m = \sum_{\alpha_m > 0} T_\alpha^2 E[\Psi_\alpha^2] / D`
    (Sudret 2008), D the variance (:func:`moments`).

    Parameters
    ----------
    coefficients : array (..., P)
        Chaos coefficients T_α.
    multi_index : int array (P, M)
        Hermite degree of each KL variable in each mode.
    norms : array (P,)
        E[Ψ_α²] of each mode.
    tiny : float
        Variances at or below this are treated as zero.

    Returns
    -------
    first, total : arrays (..., M)
        NaN where the variance is zero (e.g. at t = 0).
    """
    c = np.asarray(coefficients, np.float64)
    mi = np.asarray(multi_index)
    M = mi.shape[1]
    contrib = c**2 * norms                                  # (..., P)
    contrib[..., 0] = 0.0
    var = contrib.sum(axis=-1, keepdims=True)
    nonzero = mi > 0                                        # (P, M)
    only = nonzero & (nonzero.sum(axis=1, keepdims=True) == 1)
    first = contrib @ only.astype(np.float64)
    total = contrib @ nonzero.astype(np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        bad = var <= tiny
        first = np.where(bad, np.nan, first / np.where(bad, 1.0, var))
        total = np.where(bad, np.nan, total / np.where(bad, 1.0, var))
    if M == 0:
        return first[..., :0], total[..., :0]
    return first, total


#: Working memory of one chunk of :func:`exceedance_probability` [bytes].
EXCEEDANCE_CHUNK_BYTES = 256 * 2**20


def exceedance_chunk(n_values: int, samples: int, chunk: int = 2000) -> int:
    """Samples per chunk of :func:`exceedance_probability` for ``n_values`` (time,
    particle) values: at most ``chunk``, and small enough that the chunk's values, their
    transposed copy and the comparison (17 bytes per value and sample) stay within
    :data:`EXCEEDANCE_CHUNK_BYTES`."""
    fit = EXCEEDANCE_CHUNK_BYTES // max(17 * int(n_values), 1)
    return int(max(1, min(chunk, samples, fit)))


def exceedance_probability(coefficients: FloatArray, evaluate: Callable[[FloatArray], FloatArray],
                           dim: int, threshold: float, samples: int, seed: int,
                           chunk: int = 2000) -> tuple[FloatArray, FloatArray]:
    r"""P(T > threshold) per (time, particle) from ``samples`` draws ξ ~ N(0, I_dim).

    The estimate is the fraction p = count / n of the n draws ξ for which the surrogate
    :math:`\sum_\alpha T_\alpha \Psi_\alpha(\xi)` exceeds the threshold, with the
    binomial standard error √(p(1-p)/n). The draws are made in chunks
    (:func:`exceedance_chunk`); the normal stream is consumed in the same order whatever
    the chunk size, so the result does not depend on it.

    Parameters
    ----------
    coefficients : array (..., P)
        Chaos coefficients T_α.
    evaluate : callable
        ``evaluate(xi) -> (n, P)``: the chaos basis Ψ_α at the rows of ``xi`` (n, dim).
    dim : int
        Number of random variables ξ.
    threshold : float
        T* [the unit of the coefficients].
    samples : int
        n, the number of draws.
    seed : int
        Seed of :func:`numpy.random.default_rng`.
    chunk : int
        Most draws per chunk.

    Returns
    -------
    p, stderr : arrays (...)
        The probability and its standard error, of shape ``coefficients.shape[:-1]``.
    """
    c = np.asarray(coefficients, np.float64)
    rng = np.random.default_rng(seed)
    count = np.zeros(c.shape[:-1])
    chunk = exceedance_chunk(int(np.prod(c.shape[:-1])), samples, chunk)
    done = 0
    while done < samples:
        n = min(chunk, samples - done)
        psi = evaluate(rng.standard_normal((n, dim)))       # (n, P)
        values = np.einsum("...p,sp->s...", c, psi)          # (n, ...)
        count += np.sum(values > threshold, axis=0)
        done += n
    p = count / samples
    return p, np.sqrt(p * (1.0 - p) / samples)


#: Confidence level of the exceedance interval (``exceedance_lower``, ``exceedance_upper``).
EXCEEDANCE_CONFIDENCE = 0.95


def exceedance_interval(p: FloatArray, samples: int,
                        confidence: float = EXCEEDANCE_CONFIDENCE) -> tuple[FloatArray, FloatArray]:
    r"""Wilson score interval (lower, upper) of a binomial proportion p = count / n.

    The bounds are the two roots π of :math:`(p - \pi)^2 = z^2 \pi (1 - \pi) / n`,
    z = Φ⁻¹((1 + confidence) / 2) (1.96 at 95 %):

    .. math:: \frac{p + z^2/2n \pm z \sqrt{p(1-p)/n + z^2/4n^2}}{1 + z^2/n}.

    Unlike the standard error √(p(1-p)/n), which is 0 there, the interval is honest at
    p = 0 and p = 1: [0, z²/(n + z²)] and [n/(n + z²), 1]. It always contains p. The
    lower root is evaluated as the product of the roots over the upper one,
    p² / ((1 + z²/n) upper), so that it has no cancellation (exactly 0 at p = 0).

    Parameters
    ----------
    p : array
        Estimated probabilities count / n in [0, 1].
    samples : int
        n, the number of samples behind each estimate (>= 1).
    confidence : float
        Confidence level in (0, 1).

    Returns
    -------
    lower, upper : arrays
        The ends of the interval, of the shape of `p`.

    Raises
    ------
    ValueError
        If `confidence` is not in (0, 1) or `samples` < 1.
    """
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must lie in (0, 1), not {confidence!r}")
    if samples < 1:
        raise ValueError(f"samples must be >= 1, not {samples!r}")
    p = np.asarray(p, np.float64)
    n = float(samples)
    z2 = NormalDist().inv_cdf(0.5 + 0.5 * confidence) ** 2
    a = 1.0 + z2 / n
    upper = (p + z2 / (2.0 * n) + np.sqrt(z2 * (p * (1.0 - p) / n + z2 / (4.0 * n * n)))) / a
    upper = np.where(p >= 1.0, 1.0, np.minimum(upper, 1.0))
    lower = p * p / (a * upper)
    return lower, upper
