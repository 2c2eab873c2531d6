"""The KL truncation report: the captured variance fraction per particle and a rough
estimate of the std that the dropped KL terms would add (kl_std_lost_estimate), against
runs with many more terms."""

import numpy as np
import pytest

import sssph

BASE = ["domain.resolution=16", "time.end=40", "time.output_interval=20", "chaos.order=1"]


@pytest.fixture(scope="module")
def reference():
    return {b: sssph.run(b, BASE + ["conductivity.kl_terms=41"], progress=False).dataset
            for b in ("paper-dirichlet", "paper-neumann")}


@pytest.mark.parametrize("base", ["paper-dirichlet", "paper-neumann"])
@pytest.mark.parametrize("M", [3, 5])
def test_the_lost_std_estimate_is_within_a_factor_of_3(reference, base, M):
    ds = sssph.run(base, BASE + [f"conductivity.kl_terms={M}"], progress=False).dataset
    ref = reference[base]
    true = ref["std"].values[-1] - ds["std"].values[-1]
    est = ds["kl_std_lost_estimate"].values[-1]
    assert true.max() > 0.05                      # there is something to estimate
    ratio = est.max() / true.max()
    assert 1 / 3 < ratio < 3, ratio
    assert np.all(est >= 0) and np.all(ds["kl_std_lost_estimate"].values[0] == 0)


def test_the_fraction_per_particle_averages_to_the_captured_fraction():
    ds = sssph.run("paper-dirichlet", BASE + ["conductivity.kl_terms=5"],
                   progress=False).dataset
    frac = ds["kl_variance_fraction"].values
    v = ds["volume"].values
    assert np.all((frac > 0) & (frac <= 1 + 1e-12))
    assert np.sum(v * frac) / v.sum() == pytest.approx(ds.attrs["kl_captured_fraction"],
                                                       abs=2e-3)
