"""The results dataset of a run (the layout of ``results.nc``) and its :class:`Result`.

:func:`build_dataset` assembles the labelled :class:`xarray.Dataset` from the chaos
coefficients: dims ``time``, ``particle``, ``dim``, ``mode`` and ``kl``; per-particle
fields such as ``mean(time, particle)`` [degC] and ``coefficients(time, particle,
mode)`` [degC]; the Sobol indices and, from :func:`exceedance_variables`, the
exceedance probabilities. The statistics themselves are computed by
:mod:`sssph.uq.statistics`; :func:`sssph.output.modes.first_order_modes` reads back
which modes are the linear responses to the KL variables. :class:`Result` holds the
dataset of a run and writes it (:func:`sssph.output.write.write_outputs`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import xarray as xr

from sssph._typing import FloatArray, IntArray
from sssph.config import Case
from sssph.uq.statistics import EXCEEDANCE_CONFIDENCE, exceedance_interval, moments, sobol_indices

__all__ = ["Result", "exceedance_variables", "build_dataset"]


def exceedance_variables(p: FloatArray, err: FloatArray, *, threshold: float, samples: int,
                         method: str, seed: int | None = None, exact: bool = False,
                         confidence: float = EXCEEDANCE_CONFIDENCE) -> dict[str, Any]:
    """The dataset variables of an exceedance estimate (time, particle):
    ``exceedance`` (p), ``exceedance_stderr`` (√(p(1-p)/n)) and the ends of its
    :func:`~sssph.uq.statistics.exceedance_interval`, ``exceedance_lower`` and
    ``exceedance_upper``.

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
                  coefficients: FloatArray, multi_index: IntArray, norms: FloatArray,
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
        from sssph.output.write import write_outputs
        return write_outputs(self.dataset, directory, formats or self.case.output.formats)
