"""Collocation (pseudo-spectral projection on tensor and Smolyak Gauss–Hermite grids)
against the intrusive Galerkin solver on the same particles, KL terms, operators and
time step."""

from pathlib import Path

import numpy as np
import pytest
from sampling_cases import sampling as _sampling


@pytest.mark.parametrize("grid", ["tensor", "smolyak"])
def test_collocation_coefficients_agree_with_galerkin(galerkin, grid):
    """Order 3, CoV 0.1. Level L has L Gauss–Hermite points per variable (exact to degree
    2L − 1): level 4 = p + 1 is the first rule exact for the degree-2p integrands of the
    projection, and agrees to 1e-5 relative (max coefficient gap / max coefficient);
    level 3 = p aliases the degree-3 modes at the 1e-4 level."""
    g = galerkin["coefficients"].values
    gaps = {}
    for level in (3, 4):
        c = _sampling("method.name=collocation", f"method.grid={grid}", f"method.level={level}",
                      "method.workers=1")
        assert c["coefficients"].dims == galerkin["coefficients"].dims
        np.testing.assert_array_equal(c["multi_index"], galerkin["multi_index"])
        gaps[level] = np.abs(c["coefficients"].values - g).max() / np.abs(g).max()
        for v in ("mean", "std", "sobol_first", "sobol_total"):
            assert v in c
    assert gaps[4] < 1e-5, gaps
    assert gaps[3] < 1e-4, gaps
    assert gaps[4] < gaps[3] / 10


def test_sampling_results_plot_like_galerkin_results(tmp_path):
    from sssph.output.figures import write_figures

    ds = _sampling("method.name=collocation", "method.level=2", "method.workers=1",
                   "domain.resolution=12")
    paths = write_figures(ds, tmp_path)
    assert paths and all(Path(p).stat().st_size > 1000 for p in paths)
