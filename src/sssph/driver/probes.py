r"""Probes: the temperature's chaos expansion at sensor points, recorded during a run.

A probe at x records :math:`T_\alpha(x, t) = \sum_j \phi_j(x) T_{j\alpha}(t)` (the
linearly corrected interpolation of :mod:`sssph.sph.interpolation`, mode by mode) after
the steps it is due at, so its time series resolves every step (or
``output.probe_interval``), not only the output times. The statistics follow from the
recorded coefficients: mean and std exactly, the quantiles at ``output.quantiles`` from
``output.exceedance_samples`` seeded samples of the surrogate.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import xarray as xr
from numpy.typing import NDArray

from sssph.config import Case
from sssph.driver.problem import Problem
from sssph.sph.interpolation import interpolation_matrix
from sssph.uq.statistics import moments, surrogate_quantiles

__all__ = ["ProbeRecorder", "MAX_PROBE_RECORDS", "probe_names"]

FloatArray = NDArray[np.float64]

#: Without ``output.probe_interval`` every step is recorded, thinned evenly to at most
#: this many records (memory: records x probes x P x 8 bytes; the quantiles cost
#: about 0.8 ms per record and probe at 20 000 samples).
MAX_PROBE_RECORDS = 2_000


def probe_names(case: Case) -> tuple[str, ...]:
    """``output.probe_names``, or ``p0``, ``p1``, … ."""
    out = case.output
    return tuple(out.probe_names) or tuple(f"p{k}" for k in range(len(out.probes)))


class ProbeRecorder:
    """Records the probes' chaos coefficients (records, probe, mode) during a run.

    Parameters
    ----------
    case : Case
    problem : Problem
    dt : float
        The step actually used [s].
    n_total : int
        Steps of the run.
    """

    def __init__(self, case: Case, problem: Problem, dt: float, n_total: int) -> None:
        pts = np.asarray(case.output.probes, np.float64).reshape(-1, case.domain.dim)
        parts = problem.particles
        self.names = probe_names(case)
        self.points = pts
        try:
            self.phi = interpolation_matrix(pts, parts.positions, parts.volumes, parts.h,
                                            case.domain.kernel)
        except ValueError as exc:        # a point on the domain's edge without support
            from sssph.errors import CaseError
            raise CaseError("output.probes", str(exc)) from None
        interval = case.output.probe_interval
        if interval is None:
            steps = np.arange(0, n_total + 1, max(1, math.ceil(n_total / MAX_PROBE_RECORDS)))
        else:
            # the step nearest to each multiple of the interval (records at step times)
            want = np.arange(0.0, n_total * dt + 0.5 * interval, interval)
            steps = np.unique(np.clip(np.rint(want / dt), 0, n_total).astype(np.int64))
        if steps[-1] != n_total:
            steps = np.append(steps, n_total)
        self.steps = steps
        self.times = steps * dt
        self._slot = {int(s): k for k, s in enumerate(steps)}
        P = problem.operator.P
        self.P = P
        self.coefficients = np.full((steps.size, pts.shape[0], P), np.nan)

    def record(self, step: int, T: FloatArray) -> None:
        """Record step ``step``'s state T (N, P or padded), if a record is due."""
        k = self._slot.get(int(step))
        if k is not None:
            self.coefficients[k] = self.phi @ T[:, : self.P]

    def variables(self, evaluate: Any, dim: int, norms: FloatArray, levels: FloatArray,
                  samples: int, seed: int) -> dict[str, xr.DataArray]:
        """The dataset variables ``probe_position``, ``probe_coefficients``,
        ``probe_mean``, ``probe_std`` and ``probe_quantile`` (a record not made is NaN:
        none, as the records before a resumed step come back from the checkpoint)."""
        c = self.coefficients
        mean, std = moments(c, norms)
        levels = np.asarray(levels, np.float64)
        if dim > 0:
            xi = np.random.default_rng(seed).standard_normal((int(samples), dim))
            quant, _ = surrogate_quantiles(np.nan_to_num(c), evaluate(xi), levels)
            quant[np.isnan(c[..., 0])] = np.nan
        else:
            quant = np.repeat(c[..., :1], levels.size, axis=-1)
        coords = {"probe_time": ("probe_time", self.times, {"units": "s",
                                                             "long_name": "probe record time"}),
                  "probe": list(self.names)}
        dims = ("probe_time", "probe")
        return {
            "probe_position": xr.DataArray(self.points, dims=("probe", "dim"),
                                           coords={"probe": list(self.names)},
                                           attrs={"units": "m", "long_name": "probe position"}),
            "probe_coefficients": xr.DataArray(
                c, dims=dims + ("mode",), coords=coords,
                attrs={"units": "degC", "long_name": "chaos coefficients of temperature at "
                       "the probe (linearly corrected SPH interpolation)"}),
            "probe_mean": xr.DataArray(mean, dims=dims, coords=coords,
                                       attrs={"units": "degC", "long_name": "mean temperature "
                                              "at the probe"}),
            "probe_std": xr.DataArray(std, dims=dims, coords=coords,
                                      attrs={"units": "degC", "long_name": "std of temperature "
                                             "at the probe"}),
            "probe_quantile": xr.DataArray(
                quant, dims=dims + ("q",), coords={**coords, "q": levels},
                attrs={"units": "degC", "samples": int(samples), "seed": int(seed),
                       "long_name": "quantiles of temperature at the probe (sampled "
                       "surrogate)"}),
        }
