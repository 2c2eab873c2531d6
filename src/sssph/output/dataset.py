r"""Post-processing of chaos coefficients and the :class:`Result` of a run.

For :math:`T(x,\xi) = \sum_\alpha T_\alpha(x) \Psi_\alpha(\xi)` with unnormalised
Hermite Ψ (E[Ψ_α²] = α!):

- mean :math:`E[T] = T_0`, variance :math:`D = \sum_{\alpha\ne0} T_\alpha^2 E[\Psi_\alpha^2]`;
- first-order Sobol index of ξ_m: :math:`S_m = \sum_{\alpha \in A_m} T_\alpha^2
  E[\Psi_\alpha^2] / D`, A_m the non-zero multi-indices with only component m non-zero;
- total index: :math:`S^T_m = \sum_{\alpha_m > 0} T_\alpha^2 E[\Psi_\alpha^2] / D`
  (Sudret 2008);
- exceedance P(T > T*) by sampling the chaos surrogate (seeded), with the binomial
  standard error √(p(1-p)/n) and a Wilson score interval at 95 % confidence
  (:func:`exceedance_interval`): the standard error is 0 where the estimate is 0 or 1,
  the interval is not (for 0 exceedances in n samples its upper end is z²/(n + z²)).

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

from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
import xarray as xr
from numpy.typing import NDArray

from sssph.config.case import Case

__all__ = ["Result", "moments", "sobol_indices", "exceedance_probability", "exceedance_interval",
           "exceedance_variables", "EXCEEDANCE_CONFIDENCE", "build_dataset"]

FloatArray = NDArray[np.float64]


def moments(coefficients: FloatArray, norms: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Mean and standard deviation from chaos coefficients (..., P)."""
    c = np.asarray(coefficients, np.float64)
    var = np.einsum("...p,p->...", c[..., 1:] ** 2, norms[1:]) if c.shape[-1] > 1 \
        else np.zeros(c.shape[:-1])
    return c[..., 0].copy(), np.sqrt(var)


def sobol_indices(coefficients: FloatArray, multi_index: NDArray[np.int64],
                  norms: FloatArray, tiny: float = 1e-300) -> tuple[FloatArray, FloatArray]:
    """First-order and total Sobol indices (..., M) of each KL variable.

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
    """P(T > threshold) per (time, particle) from ``samples`` draws ξ ~ N(0, I_dim).

    ``evaluate(xi) -> (n, P)`` evaluates the chaos basis. Returns the probability and
    its standard error √(p(1-p)/n), both of shape coefficients.shape[:-1]. The draws
    are made in chunks (:func:`exceedance_chunk`); the normal stream is consumed in the
    same order whatever the chunk size, so the result does not depend on it.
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
    """
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must lie in (0, 1), not {confidence!r}")
    if samples < 1:
        raise ValueError(f"samples must be >= 1, not {samples!r}")
    from statistics import NormalDist

    p = np.asarray(p, np.float64)
    n = float(samples)
    z2 = NormalDist().inv_cdf(0.5 + 0.5 * confidence) ** 2
    a = 1.0 + z2 / n
    upper = (p + z2 / (2.0 * n) + np.sqrt(z2 * (p * (1.0 - p) / n + z2 / (4.0 * n * n)))) / a
    upper = np.where(p >= 1.0, 1.0, np.minimum(upper, 1.0))
    lower = p * p / (a * upper)
    return lower, upper


def exceedance_variables(p: FloatArray, err: FloatArray, *, threshold: float, samples: int,
                         method: str, seed: int | None = None, exact: bool = False,
                         confidence: float = EXCEEDANCE_CONFIDENCE) -> dict[str, Any]:
    """The dataset variables of an exceedance estimate (time, particle):
    ``exceedance`` (p), ``exceedance_stderr`` (√(p(1-p)/n)) and the ends of its
    :func:`exceedance_interval`, ``exceedance_lower`` and ``exceedance_upper``.

    ``exact``: p is exact (a deterministic run: no sampling), so both ends equal p.
    """
    dims = ("time", "particle")
    p = np.asarray(p, np.float64)
    if exact:
        lower, upper = p.copy(), p.copy()
        how = "exact (deterministic run: no sampling)"
        level = 1.0
    else:
        lower, upper = exceedance_interval(p, samples, confidence)
        how = "Wilson score"
        level = float(confidence)
    pct = f"{100 * level:g} %"
    attrs: dict[str, Any] = {
        "long_name": f"P(T > {threshold:g} degC)", "threshold": threshold, "samples": samples}
    if seed is not None:
        attrs["seed"] = seed
    attrs.update({
        "standard_error_max": float(np.max(err)) if np.size(err) else 0.0, "method": method,
        "units": "1", "ancillary_variables": "exceedance_lower exceedance_upper exceedance_stderr",
        "interval": "exceedance_lower, exceedance_upper", "interval_method": how,
        "confidence": level})
    bound = {"units": "1", "method": how, "confidence": level, "samples": samples}
    return {
        "exceedance": (dims, p, attrs),
        "exceedance_stderr": (dims, np.asarray(err, np.float64), {
            "long_name": "binomial standard error of exceedance", "units": "1",
            "formula": "sqrt(p (1 - p) / n)",
            "comment": "0 where exceedance is 0 or 1, where it says nothing about the "
                       "probability; exceedance_lower and exceedance_upper bound it there too"}),
        "exceedance_lower": (dims, lower, {
            "long_name": f"lower end of the {pct} interval of exceedance", **bound}),
        "exceedance_upper": (dims, upper, {
            "long_name": f"upper end of the {pct} interval of exceedance", **bound}),
    }


def build_dataset(*, case: Case, positions: FloatArray, volumes: FloatArray, times: FloatArray,
                  coefficients: FloatArray, multi_index: NDArray[np.int64], norms: FloatArray,
                  kl_eigenvalues: FloatArray, kl_terms: FloatArray, conductivity_mean: FloatArray,
                  attrs: dict[str, Any], extra: dict[str, Any] | None = None) -> xr.Dataset:
    """Assemble the labelled results (the layout of ``results.nc``, a public contract)."""
    P = coefficients.shape[-1]
    M = multi_index.shape[1]
    mean, std = moments(coefficients, norms)
    ds = xr.Dataset(
        {
            "position": (("particle", "dim"), positions, {"units": "m", "long_name": "particle position"}),
            "volume": ("particle", volumes, {"units": "m2", "long_name": "particle volume (area)"}),
            "coefficients": (("time", "particle", "mode"), coefficients,
                             {"units": "degC", "long_name": "chaos coefficients of temperature "
                              "(unnormalised probabilists' Hermite basis; mode 0 = mean)"}),
            "mean": (("time", "particle"), mean, {"units": "degC", "long_name": "mean temperature"}),
            "std": (("time", "particle"), std,
                    {"units": "degC", "long_name": "standard deviation of temperature"}),
            "multi_index": (("mode", "kl"), np.asarray(multi_index, np.int64),
                            {"long_name": "Hermite degree of each KL variable in each chaos term"}),
            "mode_norm": ("mode", np.asarray(norms, np.float64), {"long_name": "E[Psi^2]"}),
            "mode_degree": ("mode", np.asarray(multi_index, np.int64).sum(axis=1),
                            {"long_name": "total degree of each chaos term"}),
            "kl_eigenvalues": ("kl", np.asarray(kl_eigenvalues, np.float64),
                               {"units": "W2 m-2 K-2 m2", "long_name": "KL eigenvalues lambda_m"}),
            "kl_terms": (("particle", "kl"), np.asarray(kl_terms, np.float64).reshape(positions.shape[0], M),
                         {"units": "W m-1 K-1", "long_name": "sqrt(lambda_m) phi_m at particles"}),
            "conductivity_mean": ("particle", conductivity_mean,
                                  {"units": "W m-1 K-1", "long_name": "mean conductivity"}),
            "conductivity_std": ("particle",
                                 np.sqrt(np.sum(np.asarray(kl_terms).reshape(positions.shape[0], M) ** 2, axis=1)),
                                 {"units": "W m-1 K-1",
                                  "long_name": "std of the truncated conductivity field"}),
        },
        coords={
            "time": ("time", np.asarray(times, np.float64), {"units": "s", "long_name": "time"}),
            "particle": np.arange(positions.shape[0]),
            "dim": ["x", "y", "z"][: positions.shape[1]],
            "mode": np.arange(P),
            "kl": np.arange(1, M + 1),
        },
        attrs={"case": case.to_toml(), "case_name": case.name, **attrs},
    )
    if M > 0:
        first, total = sobol_indices(coefficients, multi_index, norms)
        ds["sobol_first"] = (("time", "particle", "kl"), first,
                             {"long_name": "first-order Sobol index of T per KL variable"})
        ds["sobol_total"] = (("time", "particle", "kl"), total,
                             {"long_name": "total Sobol index of T per KL variable"})
    for name, value in (extra or {}).items():
        ds[name] = value
    return ds


@dataclass
class Result:
    """The outcome of :func:`sssph.run`.

    Attributes
    ----------
    dataset : xarray.Dataset
        Everything written to ``results.nc`` (coordinates time, particle, mode, kl).
    case : Case
        The resolved case.
    timings : dict
        Wall time per phase [s].
    """

    dataset: xr.Dataset
    case: Case
    timings: dict[str, float] = field(default_factory=dict)

    @property
    def mean(self) -> xr.DataArray:
        """Mean temperature (time, particle) [°C]."""
        return self.dataset["mean"]

    @property
    def std(self) -> xr.DataArray:
        """Standard deviation of temperature (time, particle) [°C]."""
        return self.dataset["std"]

    def write(self, directory: str, formats: tuple[str, ...] | None = None) -> list[Any]:
        """Write the requested output formats (default ``case.output.formats``)."""
        from sssph.output.io import write_outputs
        return write_outputs(self.dataset, directory, formats or self.case.output.formats)
