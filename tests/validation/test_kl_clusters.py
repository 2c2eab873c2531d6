"""Whole eigenvalue clusters make the stochastic result independent of arbitrary choices.

The paper's square with bx = by has tied KL pairs λ(i, j) = λ(j, i) (terms 2-3 and 4-5).
With M = 5 the truncated field is invariant in law under the mirror x <-> y, so the
problem with the hot edge at the bottom is the mirror image of the one with the hot edge
on the left, std included, to round-off, for the analytic and the numerical KL; and the
two KL methods converge to each other with resolution. M = 4 (half of the pair 4-5) is
refused; with the cluster rule turned off it breaks the mirror by about 0.1 K, which is
what these tests would see without the rule.

Small runs: resolution 12-32, 15 s of the explicit predictor-corrector (no solver
tolerance, so the mirror holds to round-off).
"""

import numpy as np
import pytest

from sssph.config import load_case
from sssph.errors import CaseError
from sssph.driver.problem import build_problem
from sssph.driver.dispatch import run

SHORT = ["time.end=15", "time.output_interval=15", "time.integrator=predictor-corrector"]
BOTTOM_HOT = ["boundary.left.temperature=20.0", "boundary.bottom.temperature=100.0"]


def _final_std(res, method, extra=()):
    ds = run("paper-dirichlet", [f"domain.resolution={res}", f"conductivity.kl_method={method}",
                                 *SHORT, *extra], progress=False).dataset
    return ds["position"].values, ds["std"].values[-1], ds


def _mirror_map(p_left, p_bottom, res):
    """Index into the bottom-hot particles of the mirror image (y, x) of each left-hot
    particle (lattice positions matched on a half-spacing grid)."""
    dx = 0.1 / res
    key = {tuple(np.rint(p / (0.5 * dx)).astype(int)): i for i, p in enumerate(p_bottom)}
    return np.array([key[tuple(np.rint(p[::-1] / (0.5 * dx)).astype(int))] for p in p_left])


def _mirror_error(res, method, extra=()):
    pl, sl, ds = _final_std(res, method, extra)
    pb, sb, _ = _final_std(res, method, [*BOTTOM_HOT, *extra])
    idx = _mirror_map(pl, pb, res)
    return float(np.abs(sl - sb[idx]).max()), float(sl.max()), ds


@pytest.mark.parametrize("method", ["analytic", "numerical"])
def test_mirrored_problem_has_the_mirrored_std(method):
    """M = 5 (the default): std(x, y) with the hot edge on the left equals std(y, x) with
    the hot edge at the bottom to 1e-12 of the peak std (measured: 4e-15 K of 1.72 K)."""
    err, peak, ds = _mirror_error(20, method)
    assert ds.sizes["kl"] == 5 and ds.attrs["kl_method"] == method
    assert peak > 1.0
    assert err < 1e-12 * peak, (err, peak)


def test_half_a_pair_is_refused_and_would_break_the_mirror():
    """M = 4 is refused for both methods (analytic at validation, numerical when the KL is
    computed); with kl_cluster_tolerance = 0 it runs and the mirrored std differs by
    about 0.09 K of 1.6 K (analytic tie-break), far above round-off."""
    with pytest.raises(CaseError) as err:
        load_case("paper-dirichlet", ["conductivity.kl_terms=4"])
    assert err.value.key == "conductivity.kl_terms"
    numerical = load_case("paper-dirichlet", ["domain.resolution=12", "conductivity.kl_terms=4",
                                              "conductivity.kl_method=numerical"])
    with pytest.raises(CaseError) as err:
        build_problem(numerical)
    assert err.value.key == "conductivity.kl_terms"
    err4, peak, _ = _mirror_error(20, "analytic", ["conductivity.kl_terms=4",
                                                   "conductivity.kl_cluster_tolerance=0"])
    assert err4 > 0.02 * peak, (err4, peak)


def test_analytic_and_numerical_kl_converge_with_resolution():
    """M = 5: the largest difference of the std fields of analytic and Nyström KL at
    t = 15 s falls with resolution at about second order (measured: 4.4e-3, 1.9e-3,
    1.1e-3 K at resolutions 16, 24, 32; peak std 1.7 K). At M = 4 the two methods keep
    different halves of the pair (0.14 K at resolution 50), which the refusal rules out."""
    res = np.array([16, 24, 32])
    diffs = []
    for r in res:
        _, sa, _ = _final_std(int(r), "analytic")
        _, sn, ds = _final_std(int(r), "numerical")
        assert ds.sizes["kl"] == 5
        diffs.append(float(np.abs(sa - sn).max()))
    diffs = np.array(diffs)
    slope = -np.polyfit(np.log(res), np.log(diffs), 1)[0]
    assert np.all(np.diff(diffs) < 0), diffs
    assert slope > 1.5, (diffs, slope)
    assert diffs[-1] < 2e-3, diffs
