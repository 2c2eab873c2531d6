"""The a-posteriori chaos truncation estimate (chaos.error_estimate) tracks the true
error of the std, measured against an order p + 2 run, within a factor of 3.

Dirichlet and Neumann plates, CoV 0.05, 0.1 and 0.3, orders p = 1…4 (at CoV 0.3 up to
p = 3: the order-6 reference is not well posed there). The runs share one implicit step
so that the orders differ in their chaos truncation only. Measured ratios
(estimate / true, largest over the particles): 0.45–1.18, the low end at CoV 0.3,
where the orders above p + 1 still add to the error."""

import numpy as np
import pytest

import sssph
from sssph.errors import SssphWarning

CASES = [(base, cov, p) for base in ("paper-dirichlet", "paper-neumann")
         for cov, orders in ((0.05, (1, 2, 3, 4)), (0.1, (1, 2, 3, 4)), (0.3, (1, 2, 3)))
         for p in orders]


def _runs(base, cov, p):
    ov = ["domain.resolution=14", "time.end=30", "time.output_interval=10",
          "conductivity.kl_terms=3", f"conductivity.std={50 * cov}",
          'time.integrator="crank-nicolson"', "time.dt=0.5"]
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SssphWarning)  # CoV 0.3: P(k < 0) ~ 1e-4
        run = sssph.run(base, ov + [f"chaos.order={p}", "chaos.error_estimate=true"],
                        progress=False).dataset
        ref = sssph.run(base, ov + [f"chaos.order={p + 2}"], progress=False).dataset
    return run, ref


@pytest.mark.parametrize("base, cov, p", CASES)
def test_the_estimate_tracks_the_true_error(base, cov, p):
    run, ref = _runs(base, cov, p)
    est = run["chaos_error_estimate"].values
    true = np.abs(ref["std"].values - run["std"].values)
    assert np.all(est[0] == 0.0)                       # t = 0: deterministic start
    for k in range(1, est.shape[0]):
        ratio = est[k].max() / true[k].max()
        assert 1 / 3 < ratio < 3, (k, ratio)
        # and in the mean square over the particles (the field, not one point)
        l2 = np.linalg.norm(est[k]) / np.linalg.norm(true[k])
        assert 1 / 3 < l2 < 3, (k, l2)
    np.testing.assert_allclose(run["chaos_error_estimate_max"].values, est.max(axis=1))
    # the estimate is of the std error, not of the std itself: far below it
    assert est[-1].max() < 0.5 * run["std"].values[-1].max()


def test_the_estimate_needs_the_symmetric_form_and_galerkin(capsys, tmp_path):
    from sssph.cli import main

    for setting, msg in (("sph.conductivity_mean='neighbour'", "needs sph.conductivity_mean"),
                         ("method.name='monte-carlo'", "galerkin method only"),
                         ("chaos.order=0", "a deterministic run")):
        code = main(["run", "--set", "chaos.error_estimate=true", "--set", setting,
                     "--out", str(tmp_path)])
        err = capsys.readouterr().err
        assert code == 2 and "case key 'chaos.error_estimate'" in err and msg in err, err
