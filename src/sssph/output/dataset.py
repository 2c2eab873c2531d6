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
from sssph.output.layers import coordinate_layers
from sssph.uq.statistics import EXCEEDANCE_CONFIDENCE, exceedance_interval, moments, sobol_indices

__all__ = ["Result", "exceedance_variables", "build_dataset", "lattice_grid"]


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
                  attrs: dict[str, Any], extra: dict[str, Any] | None = None,
                  variables: Any = None, conductivity_std: FloatArray | None = None
                  ) -> xr.Dataset:
    """Assemble the labelled results (the layout of ``results.nc``, a public contract).

    ``variables``: the :class:`~sssph.uq.variables.RandomVariable` of every germ (the
    columns of ``multi_index``; default: every column a KL variable). They label the
    ``variable`` coordinate (with ``variable_distribution``, ``variable_family`` and
    ``variable_group``), and give the Sobol indices per variable and per input group
    (``group``: all KL terms are ``conductivity``). ``conductivity_std``: the truncated
    field's std per particle (default the root sum of squares of ``kl_terms``, a
    Gaussian field's)."""
    from sssph.uq.variables import RandomVariable

    P = coefficients.shape[-1]
    V = multi_index.shape[1]
    M = int(np.asarray(kl_eigenvalues).size)
    if variables is None:
        variables = [RandomVariable(f"kl{m + 1}", case.conductivity.distribution, "hermite",
                                    "conductivity") for m in range(V)]
    variables = list(variables)
    if len(variables) != V:
        raise ValueError(f"{len(variables)} variables for {V} multi-index columns")
    family = "; ".join(sorted({v.family for v in variables})) or "hermite"
    mean, std = moments(coefficients, norms)
    ds = xr.Dataset(
        {
            "position": (("particle", "dim"), positions, {"units": "m", "long_name": "particle position"}),
            "volume": ("particle", volumes, {"units": "m2", "long_name": "particle volume (area)"}),
            "coefficients": (("time", "particle", "mode"), coefficients,
                             {"units": "degC", "long_name": "chaos coefficients of temperature "
                              "(unnormalised probabilists' Hermite basis; Legendre for "
                              "uniform variables; mode 0 = mean)", "families": family}),
            "mean": (("time", "particle"), mean, {"units": "degC", "long_name": "mean temperature"}),
            "std": (("time", "particle"), std,
                    {"units": "degC", "long_name": "standard deviation of temperature"}),
            "multi_index": (("mode", "variable"), np.asarray(multi_index, np.int64),
                            {"long_name": "polynomial degree of each random variable in each "
                             "chaos term"}),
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
                                 np.sqrt(np.sum(np.asarray(kl_terms).reshape(positions.shape[0], M) ** 2, axis=1))
                                 if conductivity_std is None else np.asarray(conductivity_std),
                                 {"units": "W m-1 K-1",
                                  "long_name": "std of the truncated conductivity field"}),
        },
        coords={
            "time": ("time", np.asarray(times, np.float64), {"units": "s", "long_name": "time"}),
            "particle": np.arange(positions.shape[0]),
            "dim": ["x", "y", "z"][: positions.shape[1]],
            "mode": np.arange(P),
            "kl": np.arange(1, M + 1),
            "variable": ("variable", [v.name for v in variables],
                         {"long_name": "random variables (germs): KL terms kl1.., then "
                          "random scalar inputs by case key"}),
            "variable_distribution": ("variable", [v.distribution for v in variables]),
            "variable_family": ("variable", [v.family for v in variables],
                                {"long_name": "polynomial family of the germ"}),
            "variable_group": ("variable", [v.group for v in variables],
                               {"long_name": "input each variable belongs to"}),
        },
        attrs={"case": case.to_toml(), "case_name": case.name, **attrs},
    )
    if V > 0:
        first, total = sobol_indices(coefficients, multi_index, norms)
        if M > 0:
            ds["sobol_first"] = (("time", "particle", "kl"), first[..., :M],
                                 {"long_name": "first-order Sobol index of T per KL variable"})
            ds["sobol_total"] = (("time", "particle", "kl"), total[..., :M],
                                 {"long_name": "total Sobol index of T per KL variable"})
        ds["sobol_first_variable"] = (("time", "particle", "variable"), first, {
            "long_name": "first-order Sobol index of T per random variable"})
        ds["sobol_total_variable"] = (("time", "particle", "variable"), total, {
            "long_name": "total Sobol index of T per random variable"})
        groups = list(dict.fromkeys(v.group for v in variables))
        member = np.array([[v.group == g for g in groups] for v in variables])   # (V, G)
        gfirst, gtotal = sobol_indices(coefficients, multi_index, norms, groups=member)
        ds = ds.assign_coords(group=("group", groups, {
            "long_name": "uncertain inputs (all KL terms of the conductivity are one)"}))
        ds["sobol_first_group"] = (("time", "particle", "group"), gfirst, {
            "long_name": "first-order Sobol index of T per uncertain input (its variables "
                         "alone)"})
        ds["sobol_total_group"] = (("time", "particle", "group"), gtotal, {
            "long_name": "total Sobol index of T per uncertain input (every term with one "
                         "of its variables)"})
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
    interrupted : str
        The signal (``"SIGINT"``) that arrived while the finished run's results were
        being completed, which :func:`sssph.run` held until the result was whole; empty
        if none. The command line writes the results and then exits with status 130.
    """

    dataset: xr.Dataset
    case: Case
    timings: dict[str, float] = field(default_factory=dict)
    interrupted: str = ""

    @property
    def mean(self) -> xr.DataArray:
        """Mean temperature (time, particle) [°C]."""
        return self.dataset["mean"]

    @property
    def std(self) -> xr.DataArray:
        """Standard deviation of temperature (time, particle) [°C]."""
        return self.dataset["std"]

    @property
    def surrogate(self) -> Any:
        """The run's chaos expansion as a :class:`sssph.Surrogate` (evaluate, sample,
        quantiles, chaospy)."""
        from sssph.output.surrogate import Surrogate

        return Surrogate.from_dataset(self.dataset)

    def grid(self, name: str = "mean", time: float | None = None) -> xr.DataArray:
        """A particle variable on the lattice (a 2-D array; 3-D for a box): see
        :func:`lattice_grid`.

        Examples
        --------
        >>> import sssph
        >>> res = sssph.run("paper-dirichlet", ["domain.resolution=12", "time.end=15"],
        ...                 progress=False)
        >>> res.grid("mean", time=15.0).dims
        ('y', 'x')
        """
        return lattice_grid(self.dataset, name, time)

    def write(self, directory: str, formats: tuple[str, ...] | None = None) -> list[Any]:
        """Write the requested output formats (default ``case.output.formats``)."""
        from sssph.output.write import write_outputs
        return write_outputs(self.dataset, directory, formats or self.case.output.formats)


def lattice_grid(ds: xr.Dataset, name: str = "mean", time: float | None = None) -> xr.DataArray:
    """Variable ``name`` of a lattice run's dataset on its (y, x) grid ((z, y, x) in 3-D).

    Particles are stored in a space-filling-curve order, not row by row, so
    ``values.reshape(ny, nx)`` scrambles them; this places particle i at the row of its
    y and the column of its x (``position``), with coordinates ``x`` and ``y`` [m] (and
    the layer of its z, coordinate ``z``, for a box). The
    other dimensions of the variable (``time`` unless ``time`` is given, ``mode``,
    ``kl``, …) come first.

    Parameters
    ----------
    ds : xarray.Dataset
        A results dataset (:attr:`Result.dataset`, or ``results.nc`` opened).
    name : str
        A variable with a ``particle`` dimension (``mean``, ``std``, ``modes``, …).
    time : float, optional
        An output time [s] to select (must be one of ``ds.time``).

    Raises
    ------
    ValueError
        ``name`` is not a particle variable, ``time`` is not an output time, or the
        particles are not a full rectangular lattice.
    """
    if name not in ds or "particle" not in ds[name].dims:
        choices = ", ".join(str(v) for v in ds.data_vars if "particle" in ds[v].dims)
        raise ValueError(f"{name!r} is not a particle variable of this dataset; choose one "
                         f"of {choices}")
    da = ds[name]
    if time is not None:
        if "time" not in da.dims:
            raise ValueError(f"{name!r} has no time dimension; leave time out")
        times = ds["time"].values
        k = int(np.argmin(np.abs(times - time)))
        if abs(times[k] - time) > 1e-9 * max(1.0, abs(float(times[-1]))):
            raise ValueError(f"time {time:g} s is not an output time; output times: "
                             + ", ".join(f"{t:g}" for t in times))
        da = da.isel(time=k)
    pos = ds["position"].values
    names = ("x", "y", "z")[:pos.shape[1]]
    axes = [coordinate_layers(pos[:, a]) for a in range(pos.shape[1])]
    counts = [v.size for v, _ in axes]
    site = np.zeros(pos.shape[0], np.int64)
    for (values, index) in reversed(axes):
        site = site * values.size + index
    if int(np.prod(counts)) != pos.shape[0] or np.unique(site).size != pos.shape[0]:
        shape = " x ".join(str(c) for c in reversed(counts))
        raise ValueError(f"the {pos.shape[0]} particles are not a full {shape} "
                         "lattice; use the particle positions instead")
    other = [d for d in da.dims if d != "particle"]
    vals = da.transpose(*other, "particle").values
    out = np.empty(vals.shape[:-1] + tuple(reversed(counts)), vals.dtype)
    key: tuple[Any, ...] = (Ellipsis, *(index for _, index in reversed(axes)))
    out[key] = vals
    coords = {d: da.coords[d] for d in other if d in da.coords}
    coords.update({n: (n, v, {"units": "m"}) for n, (v, _) in reversed(list(zip(names, axes)))})
    return xr.DataArray(out, dims=(*other, *reversed(names)), coords=coords, name=name,
                        attrs=dict(da.attrs))
