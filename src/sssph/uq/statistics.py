r"""Statistics of a chaos expansion: moments, Sobol indices and exceedance probabilities.

For :math:`T(x,\xi) = \sum_\alpha T_\alpha(x) \Psi_\alpha(\xi)` with unnormalised
Hermite Ψ (E[Ψ_α²] = α!):

- mean :math:`E[T] = T_0`, variance :math:`D = \sum_{\alpha\ne0} T_\alpha^2 E[\Psi_\alpha^2]`
  (:func:`moments`);
- first-order Sobol index of ξ_m: :math:`S_m = \sum_{\alpha \in A_m} T_\alpha^2
  E[\Psi_\alpha^2] / D`, A_m the non-zero multi-indices with only component m non-zero;
- total index: :math:`S^T_m = \sum_{\alpha_m > 0} T_\alpha^2 E[\Psi_\alpha^2] / D`
  (Sudret 2008; :func:`sobol_indices`);
- quantiles of T per value from one seeded set of surrogate samples
  (:func:`surrogate_quantiles`, which can give the exceedance from the same samples);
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

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from statistics import NormalDist  # the standard library's
from typing import Any

import numpy as np

from sssph._typing import FloatArray, IntArray

__all__ = ["moments", "sobol_indices", "dominant_shares", "exceedance_probability", "exceedance_chunk",
           "exceedance_interval", "EXCEEDANCE_CHUNK_BYTES", "EXCEEDANCE_CONFIDENCE",
           "BatchStats", "batch_statistics", "merge_stats", "SampleMoments",
           "monte_carlo_moments", "projection_coefficients",
           "negative_conductivity_probability", "surrogate_quantiles", "kl_dropped_std"]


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
                  norms: FloatArray, tiny: float = 1e-300,
                  groups: Any = None) -> tuple[FloatArray, FloatArray]:
    r"""First-order and total Sobol indices (..., M) of each random variable (or group).

    :math:`S_m = \sum_{\alpha \in A_m} T_\alpha^2 E[\Psi_\alpha^2] / D`, A_m the
    non-zero multi-indices with only component m non-zero, and
    :math:`S^T_m = \sum_{\alpha_m > 0} T_\alpha^2 E[\Psi_\alpha^2] / D`
    (Sudret 2008), D the variance (:func:`moments`). With ``groups`` (M, G) bool, a
    variable's membership of each group, the indices are those of each group u:
    :math:`S_u` over the α whose non-zero components all lie in u, :math:`S^T_u` over
    the α with a non-zero component in u.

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
    groups : bool array (M, G), optional
        Group membership of each variable.

    Returns
    -------
    first, total : arrays (..., M) or (..., G)
        NaN where the variance is zero (e.g. at t = 0).
    """
    c = np.asarray(coefficients, np.float64)
    mi = np.asarray(multi_index)
    contrib = c**2 * norms                                  # (..., P)
    contrib[..., 0] = 0.0
    var = contrib.sum(axis=-1, keepdims=True)
    nonzero = mi > 0                                        # (P, M)
    if groups is not None:
        g = np.asarray(groups, bool).reshape(mi.shape[1], -1)
        touches = (nonzero.astype(np.int64) @ g.astype(np.int64)) > 0          # (P, G)
        inside = touches & ~((nonzero.astype(np.int64) @ (~g).astype(np.int64)) > 0)
        nonzero, only = touches, inside & nonzero.any(axis=1, keepdims=True)
    else:
        only = nonzero & (nonzero.sum(axis=1, keepdims=True) == 1)
    M = nonzero.shape[1]
    first = contrib @ only.astype(np.float64)
    total = contrib @ nonzero.astype(np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        bad = var <= tiny
        first = np.where(bad, np.nan, first / np.where(bad, 1.0, var))
        total = np.where(bad, np.nan, total / np.where(bad, 1.0, var))
    if M == 0:
        return first[..., :0], total[..., :0]
    return first, total


def dominant_shares(total: FloatArray, volumes: FloatArray) -> FloatArray:
    """(G,) share of the domain (by particle volume) where each group's total Sobol index
    (``total`` (N, G)) is the largest; particles without variance (NaN) are left out.

    >>> dominant_shares(np.array([[0.9, 0.2], [0.1, 0.8], [0.6, 0.5]]), np.ones(3)).tolist()
    [0.6666666666666666, 0.3333333333333333]
    """
    t = np.asarray(total, np.float64)
    v = np.asarray(volumes, np.float64)
    ok = np.isfinite(t).all(axis=1)
    out = np.zeros(t.shape[1])
    if not ok.any():
        return out
    np.add.at(out, np.argmax(t[ok], axis=1), v[ok])
    return out / float(v[ok].sum())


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


# ----------------------------------------------------------------------------- sample batches
@dataclass(frozen=True)
class BatchStats:
    r"""Sufficient statistics of a batch of samples, over (time, particle).

    Attributes
    ----------
    n : int
        Number of samples (deterministic solves).
    mean : (n_out, N)
        Sample mean [°C] (Monte Carlo; weighted mean for collocation).
    m2, m3, m4 : (n_out, N) or None
        Sums of the 2nd, 3rd, 4th powers of deviations from ``mean`` (Monte Carlo).
    wsum, wsq : (n_out, N) or None
        :math:`\sum_q w_q (T_q - T_0)` and :math:`\sum_q w_q (T_q - T_0)^2` with
        T_0 = ``shift`` (collocation's direct quadrature moments).
    proj : (n_out, N, P)
        :math:`\sum_q w_q T_q \Psi_\alpha(\xi_q)` (w = 1 for Monte Carlo).
    gram : (P, P)
        :math:`\sum_q w_q \Psi(\xi_q) \Psi(\xi_q)^T`.
    exceed : (n_out, N) or None
        Number of samples with T > threshold (Monte Carlo).
    weight : float
        Σ w_q.
    iterations : int
        Krylov iterations of the batch's implicit steps (0 for explicit schemes).
    steps : int
        Time steps.
    seconds : float
        Wall time of the batch's solve [s].
    shift : float
        T_0 [°C] of ``wsum`` and ``wsq``.
    """

    n: int
    mean: FloatArray
    proj: FloatArray
    gram: FloatArray
    weight: float
    m2: FloatArray | None = None
    m3: FloatArray | None = None
    m4: FloatArray | None = None
    wsum: FloatArray | None = None
    wsq: FloatArray | None = None
    exceed: FloatArray | None = None
    iterations: int = 0
    steps: int = 0
    seconds: float = 0.0
    shift: float = 0.0

    def arrays(self) -> dict[str, Any]:
        """The fields as a flat dict of arrays (None left out), for ``np.savez``."""
        return {f: np.asarray(getattr(self, f)) for f in self.__dataclass_fields__
                if getattr(self, f) is not None}

    @classmethod
    def from_arrays(cls, data: Any) -> "BatchStats":
        """Inverse of :meth:`arrays`."""
        kw: dict[str, Any] = {}
        for f in cls.__dataclass_fields__:
            if f in data:
                v = np.asarray(data[f])
                kw[f] = v.item() if v.ndim == 0 else v
        kw["n"] = int(kw["n"])
        kw["iterations"] = int(kw.get("iterations", 0))
        kw["steps"] = int(kw.get("steps", 0))
        for f in ("weight", "seconds", "shift"):
            if f in kw:
                kw[f] = float(kw[f])
        return cls(**kw)


def batch_statistics(values: FloatArray, xi: FloatArray, weights: FloatArray | None,
                     basis: Any, kind: str, shift: float = 0.0,
                     threshold: float | None = None) -> BatchStats:
    """Reduce sample values (n_out, N, S) at points ``xi`` (S, M) to :class:`BatchStats`
    (``weights`` None: equal weights 1, Monte Carlo)."""
    S = values.shape[-1]
    psi = np.asarray(basis.evaluate(xi), np.float64)                 # (S, P)
    w = np.ones(S) if weights is None else np.asarray(weights, np.float64)
    proj = np.einsum("tns,s,sp->tnp", values, w, psi, optimize=True)
    gram = (psi * w[:, None]).T @ psi
    if kind == "monte-carlo":
        mean = values.mean(axis=-1)
        d = values - mean[..., None]
        d2 = d * d
        exceed = None if threshold is None else (values > threshold).sum(axis=-1).astype(float)
        return BatchStats(S, mean, proj, gram, float(S), m2=d2.sum(-1), m3=(d2 * d).sum(-1),
                          m4=(d2 * d2).sum(-1), exceed=exceed)
    d = values - shift
    W = float(w.sum())
    wsum = d @ w
    mean = wsum / W + shift if W != 0 else np.full(values.shape[:-1], shift)
    return BatchStats(S, mean, proj, gram, W, wsum=wsum, wsq=(d * d) @ w, shift=shift)


def merge_stats(a: BatchStats, b: BatchStats) -> BatchStats:
    r"""Statistics of the union of two batches.

    Central sums combine exactly (Chan, Golub & LeVeque 1979; Pébay 2008): with
    δ = mean_b − mean_a and n = n_a + n_b,

    .. math::

        M_2 &= M_{2a} + M_{2b} + \delta^2 n_a n_b / n, \\
        M_3 &= M_{3a} + M_{3b} + \delta^3 n_a n_b (n_a - n_b)/n^2
               + 3\delta (n_a M_{2b} - n_b M_{2a})/n, \\
        M_4 &= M_{4a} + M_{4b} + \delta^4 n_a n_b (n_a^2 - n_a n_b + n_b^2)/n^3
               + 6\delta^2 (n_a^2 M_{2b} + n_b^2 M_{2a})/n^2
               + 4\delta (n_a M_{3b} - n_b M_{3a})/n;

    projection sums, Gram matrices, weighted sums and counts add.

    >>> rng = np.random.default_rng(0); x = rng.standard_normal((1, 1, 50)) ** 3
    >>> class B:  # the constant basis
    ...     def evaluate(self, xi): return np.ones((len(xi), 1))
    >>> s = [batch_statistics(x[..., i:j], np.zeros((j - i, 1)), None, B(), "monte-carlo")
    ...      for i, j in ((0, 17), (17, 50))]
    >>> m = merge_stats(*s); d = x - x.mean()
    >>> got = [float(m.m2[0, 0]), float(m.m3[0, 0]), float(m.m4[0, 0])]
    >>> bool(np.allclose(got, [(d**2).sum(), (d**3).sum(), (d**4).sum()]))
    True
    """
    n = a.n + b.n
    exceed = None if a.exceed is None or b.exceed is None else a.exceed + b.exceed
    common = dataclasses.replace(
        a, n=n, proj=a.proj + b.proj, gram=a.gram + b.gram, weight=a.weight + b.weight,
        iterations=a.iterations + b.iterations, steps=a.steps + b.steps,
        seconds=a.seconds + b.seconds, exceed=exceed)
    if a.m2 is None or b.m2 is None:                         # collocation: plain sums
        if a.wsum is None or b.wsum is None or a.wsq is None or b.wsq is None:
            raise ValueError("cannot merge Monte Carlo and collocation statistics")
        if a.shift != b.shift:
            raise ValueError("batches with different shifts cannot be merged")
        wsum = a.wsum + b.wsum
        W = common.weight
        mean = wsum / W + a.shift if W != 0 else a.mean
        return dataclasses.replace(common, mean=mean, wsum=wsum, wsq=a.wsq + b.wsq)
    assert a.m3 is not None and a.m4 is not None and b.m3 is not None and b.m4 is not None
    na, nb = float(a.n), float(b.n)
    nf = na + nb
    delta = b.mean - a.mean
    mean = a.mean + delta * (nb / nf)
    m2 = a.m2 + b.m2 + delta**2 * (na * nb / nf)
    m3 = (a.m3 + b.m3 + delta**3 * (na * nb * (na - nb) / nf**2)
          + 3.0 * delta * (na * b.m2 - nb * a.m2) / nf)
    m4 = (a.m4 + b.m4 + delta**4 * (na * nb * (na * na - na * nb + nb * nb) / nf**3)
          + 6.0 * delta**2 * (na * na * b.m2 + nb * nb * a.m2) / nf**2
          + 4.0 * delta * (na * b.m3 - nb * a.m3) / nf)
    return dataclasses.replace(common, mean=mean, m2=m2, m3=m3, m4=m4)


@dataclass(frozen=True)
class SampleMoments:
    """Moments of the merged samples (time, particle), with standard errors for
    Monte Carlo (NaN for collocation)."""

    mean: FloatArray
    std: FloatArray
    mean_stderr: FloatArray
    std_stderr: FloatArray


def monte_carlo_moments(stats: BatchStats) -> SampleMoments:
    r"""Sample mean and standard deviation with their standard errors.

    :math:`s^2 = M_2/(n-1)`; :math:`\mathrm{se}(\bar T) = s/\sqrt n`; for the standard
    deviation the delta method on the large-sample variance of :math:`s^2`,
    :math:`\mathrm{Var}(s^2) \approx (\mu_4 - \tfrac{n-3}{n-1} s^4)/n` with
    :math:`\mu_4 = M_4/n`, gives :math:`\mathrm{se}(s) = \sqrt{\mathrm{Var}(s^2)}/(2s)`
    (0 where s = 0). For Gaussian T this is :math:`s/\sqrt{2(n-1)}`. Both formulas
    assume independent samples; for Latin hypercube and scrambled Sobol points they
    overestimate the error.
    """
    n = stats.n
    if n < 2:
        raise ValueError("Monte Carlo moments need at least 2 samples")
    var = stats.m2 / (n - 1)                                  # type: ignore[operator]
    std = np.sqrt(var)
    mu4 = stats.m4 / n                                        # type: ignore[operator]
    var_s2 = np.maximum(mu4 - (n - 3) / (n - 1) * var**2, 0.0) / n
    with np.errstate(invalid="ignore", divide="ignore"):
        se_std = np.where(std > 0, np.sqrt(var_s2) / (2.0 * np.where(std > 0, std, 1.0)), 0.0)
    return SampleMoments(stats.mean.copy(), std, std / np.sqrt(n), se_std)


def projection_coefficients(stats: BatchStats, basis: Any, kind: str) -> tuple[FloatArray, str]:
    r"""Chaos coefficients (n_out, N, P) from merged statistics, and how they were got.

    Collocation: pseudo-spectral projection :math:`T_\alpha = \sum_q w_q T_q
    \Psi_\alpha(\xi_q) / E[\Psi_\alpha^2]`. Monte Carlo: least-squares regression
    :math:`(\Psi^T\Psi)\,T = \Psi^T \mathbf T` on the samples when n >= 2P (and the Gram
    matrix is well conditioned), else the sample-average projection
    :math:`T_\alpha = \tfrac1n \sum_s T_s \Psi_\alpha(\xi_s)/E[\Psi_\alpha^2]`.
    """
    norms = np.asarray(basis.norms, np.float64)
    P = norms.size
    if kind == "collocation":
        return np.asarray(stats.proj / norms, np.float64), \
            "pseudo-spectral projection on the collocation grid"
    if stats.n >= 2 * P and np.linalg.cond(stats.gram) < 1e10:
        flat = stats.proj.reshape(-1, P)
        coef = np.asarray(np.linalg.solve(stats.gram, flat.T).T.reshape(stats.proj.shape),
                          np.float64)
        return coef, (f"least-squares regression of the {stats.n} samples on the chaos "
                      f"basis (P = {P})")
    avg = np.asarray(stats.proj / (stats.n * norms), np.float64)
    return avg, (f"sample-average projection of the {stats.n} samples on the chaos basis "
                 f"(P = {P})")


def negative_conductivity_probability(kbar: FloatArray, terms: FloatArray) -> FloatArray:
    r"""P(k_i < 0) per particle for the truncated Gaussian field
    :math:`k_i = \bar k_i + \sum_m \kappa_{m,i} \xi_m`, ξ standard normal:
    :math:`\Phi(-\bar k_i / s_i)` with :math:`s_i^2 = \sum_m \kappa_{m,i}^2`."""
    from scipy.special import ndtr

    s = np.sqrt(np.sum(np.asarray(terms) ** 2, axis=1))
    return np.where(s > 0, ndtr(-np.asarray(kbar) / np.where(s > 0, s, 1.0)), 0.0)


def surrogate_quantiles(coefficients: FloatArray, psi: FloatArray, levels: FloatArray,
                        threshold: float | None = None, chunk_bytes: int | None = None,
                        ) -> tuple[FloatArray, FloatArray | None]:
    r"""Quantiles of the chaos surrogate per value, from the samples Ψ(ξ_s).

    The surrogate's n values :math:`T^{(s)} = \sum_\alpha T_\alpha \Psi_\alpha(\xi_s)` of
    each entry of ``coefficients`` are sorted and the empirical quantile at level q is
    interpolated linearly between order statistics (:func:`numpy.quantile`'s default,
    Hyndman–Fan type 7). The entries are done in chunks, each with all n samples, so
    the result does not depend on the chunk size. With ``threshold`` the same samples
    also give the exceedance fraction count / n (as :func:`exceedance_probability` for
    the same draws).

    Parameters
    ----------
    coefficients : array (..., P)
        Chaos coefficients T_α.
    psi : array (n, P)
        The chaos basis at the n samples.
    levels : array (Q,)
        Quantile levels in [0, 1].
    threshold : float, optional
        T* for the exceedance fraction P(T > T*).
    chunk_bytes : int, optional
        Memory of one chunk's sample values (default :data:`EXCEEDANCE_CHUNK_BYTES`).

    Returns
    -------
    quantiles : array (..., Q)
    exceedance : array (...) or None
    """
    c = np.asarray(coefficients, np.float64)
    psi = np.asarray(psi, np.float64)
    q = np.asarray(levels, np.float64)
    shape = c.shape[:-1]
    flat = c.reshape(-1, c.shape[-1])
    n = psi.shape[0]
    budget = EXCEEDANCE_CHUNK_BYTES if chunk_bytes is None else int(chunk_bytes)
    step = int(max(1, budget // max(16 * n, 1)))   # the values and np.quantile's copy
    out = np.empty((flat.shape[0], q.size))
    exceed = None if threshold is None else np.empty(flat.shape[0])
    psi_t = np.ascontiguousarray(psi.T)
    for a in range(0, flat.shape[0], step):
        # (chunk, n): each value's samples contiguous (np.quantile partitions rows 1.8x
        # faster than strided columns)
        values = flat[a:a + step] @ psi_t
        out[a:a + step] = np.quantile(values, q, axis=1).T
        if exceed is not None and threshold is not None:
            exceed[a:a + step] = np.count_nonzero(values > threshold, axis=1) / n
    return out.reshape(shape + (q.size,)), None if exceed is None else exceed.reshape(shape)


def kl_dropped_std(coefficients: FloatArray, norms: FloatArray, first_modes: IntArray,
                   eigenvalues: FloatArray, total_variance: float,
                   cluster_tolerance: float = 1e-8) -> FloatArray:
    r"""A rough estimate of the std of T that the dropped KL terms would add.

    The first-order chaos coefficient of :math:`\xi_m` is, to first order in the
    conductivity's fluctuation, proportional to :math:`\sqrt{\lambda_m}`, so
    :math:`s_m = T_{e_m}^2 / \lambda_m` is the variance of T per unit KL variance that
    term m brings. Assuming that every dropped term brings as much per unit variance as
    the last kept cluster (the kept terms whose eigenvalue ties with the last, relative
    gap below ``cluster_tolerance``), the dropped variance
    :math:`\Lambda = \mathrm{tr}\,C - \sum_{m \le M} \lambda_m` (``total_variance`` is
    :math:`\mathrm{tr}\,C = \int \sigma^2 dx`) adds :math:`\bar s \Lambda` to the
    variance:

    .. math:: \delta\sigma = \sqrt{\sigma^2 + \bar s\, \Lambda} - \sigma .

    Parameters
    ----------
    coefficients : array (..., P)
    norms : array (P,)
    first_modes : int array (M,)
        The mode of :math:`\Psi_{e_m} = \xi_m` for each KL term.
    eigenvalues : array (M,)
        :math:`\lambda_m`, descending.
    total_variance : float
        :math:`\int \sigma^2 dx` (σ² times the area for a stationary field).
    """
    c = np.asarray(coefficients, np.float64)
    lam = np.asarray(eigenvalues, np.float64)
    _, std = moments(c, norms)
    if lam.size == 0:
        return np.zeros_like(std)
    dropped = max(float(total_variance) - float(lam.sum()), 0.0)
    last = np.flatnonzero(lam <= lam[-1] * (1.0 + cluster_tolerance))
    s = np.mean([c[..., first_modes[m]] ** 2 / lam[m] for m in last], axis=0)
    return np.sqrt(std * std + s * dropped) - std
