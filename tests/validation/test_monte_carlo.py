"""Monte Carlo against the intrusive Galerkin solver on the same particles, KL terms,
operators and time step: mean and std within their standard errors."""

import numpy as np
from sampling_cases import sampling as _sampling


def test_monte_carlo_mean_and_std_agree_with_galerkin_within_4_standard_errors(galerkin):
    mc = _sampling("method.name=monte-carlo", "method.samples=800", "method.workers=1")
    later = dict(time=slice(1, None))                       # t = 0 has no spread
    z_mean = np.abs(mc["mean"] - galerkin["mean"]) / mc["mean_stderr"]
    z_std = np.abs(mc["std"] - galerkin["std"]) / mc["std_stderr"]
    assert float(z_mean.isel(later).max()) < 4.0
    assert float(z_std.isel(later).max()) < 4.0
    # and the standard errors are those of 800 samples, not vanishingly small
    rel = float((mc["std_stderr"] / mc["std"]).isel(later).median())
    assert 0.5 / np.sqrt(2 * 800) < rel < 2.0 / np.sqrt(2 * 800)
