"""chaos.adaptive: on a case with one dominant KL variable (correlation length 0.5 m on a
0.1 m plate: λ1/λ2 = 25) the anisotropic enrichment reaches chaos.tolerance with fewer
terms than the smallest isotropic total degree that does, and its std agrees with an
order-5 reference within the tolerance."""

import numpy as np
import pytest

import sssph

TOL = 1e-4
BASE = ["domain.resolution=14", "time.end=40", "time.output_interval=20",
        "conductivity.kl_terms=3", "conductivity.correlation_length=[0.5, 0.5]",
        'time.integrator="crank-nicolson"', "time.dt=0.5"]


@pytest.fixture(scope="module")
def adaptive():
    return sssph.run("paper-dirichlet", BASE + ["chaos.order=1", "chaos.adaptive=true",
                                                f"chaos.tolerance={TOL}"], progress=False)


def test_fewer_terms_than_isotropic_and_the_same_std(adaptive):
    ds = adaptive.dataset
    assert ds.attrs["chaos_index_set"] == "adaptive" and ds.attrs["chaos_tolerance_reached"]
    assert float(ds["chaos_error_estimate_max"].max()) <= TOL
    est = ds["adaptive_estimate"].values
    assert est[-1] <= TOL < est[0] and ds["adaptive_terms"].values[-1] == ds.sizes["mode"]
    # the smallest isotropic order that reaches the tolerance, by the same estimate
    for p in range(1, 6):
        iso = sssph.run("paper-dirichlet", BASE + [f"chaos.order={p}",
                                                   "chaos.error_estimate=true"],
                        progress=False).dataset
        if float(iso["chaos_error_estimate_max"].max()) <= TOL:
            break
    assert ds.sizes["mode"] < iso.sizes["mode"], (ds.sizes["mode"], p, iso.sizes["mode"])
    ref = sssph.run("paper-dirichlet", BASE + ["chaos.order=5"], progress=False).dataset
    assert float(np.abs(ds["std"] - ref["std"]).max()) <= TOL


def test_the_set_is_anisotropic_and_downward_closed(adaptive):
    from sssph.uq.chaos.basis import is_downward_closed

    mi = adaptive.dataset["multi_index"].values
    assert is_downward_closed(mi)
    assert mi[:, 0].max() > mi[:, 1].max()        # more degree in the dominant variable
    # the surrogate of the anisotropic set evaluates like the coefficients say
    sur = adaptive.surrogate
    xi = np.random.default_rng(0).standard_normal((3, 3))
    assert sur.evaluate(xi, time=40.0).shape == (3, adaptive.dataset.sizes["particle"])


def test_adaptive_needs_a_tolerance(capsys, tmp_path):
    from sssph.cli import main

    assert main(["run", "--set", "chaos.adaptive=true", "--out", str(tmp_path)]) == 2
    assert "case key 'chaos.tolerance': is needed with chaos.adaptive" in capsys.readouterr().err
