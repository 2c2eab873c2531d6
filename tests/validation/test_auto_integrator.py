"""``time.integrator = "auto"`` (issue 32, item 1): the explicit scheme when its stable
step reaches the end in at most 10⁴ steps, else Crank–Nicolson with dt = output_interval
/ 30. The rule's accuracy is checked against explicit runs of the same cases (which are
the semi-discrete solution to far better than that accuracy: their step is the
stability limit's): the mean within 2e-4 of the temperature rise and the std within 5e-4
of its largest value, at every particle and output time."""

import warnings

import numpy as np
import pytest

import sssph
from sssph.driver.schedule import AUTO_EXPLICIT_STEPS
from sssph.errors import SssphWarning

#: A slender aluminium fin whose explicit step is small: 60 × 5 mm, resolution 64
FIN = ["domain.size=[0.06, 0.005]", "domain.resolution=64", "material.conductivity=200.0",
       "material.density=2700.0", "material.specific_heat=900.0",
       "conductivity.std=20.0", "conductivity.kl_terms=1", "chaos.order=2",
       "time.end=20", "time.output_interval=5", "output.formats=[]"] + [
    f"boundary.{s}={{type='convection',heat_transfer_coefficient=25.0,"
    f"ambient_temperature=20.0}}" for s in ("right", "top", "bottom")]


def _errors(a, b):
    rise = float(np.abs(b["mean"].values - b["mean"].values[0]).max())
    em = float(np.abs(a["mean"].values[1:] - b["mean"].values[1:]).max()) / rise
    es = float(np.abs(a["std"].values[1:] - b["std"].values[1:]).max() / b["std"].values.max())
    return em, es


def test_auto_takes_the_explicit_scheme_where_it_serves_the_run():
    ds = sssph.run("paper-dirichlet", ["time.integrator=auto", "domain.resolution=20",
                                       "output.formats=[]"], progress=False).dataset
    assert ds.attrs["integrator"] == "predictor-corrector"
    assert ds.attrs["n_steps"] <= AUTO_EXPLICIT_STEPS
    assert ds.attrs["integrator_choice"].startswith("auto: explicit")
    named = sssph.run("paper-dirichlet", ["domain.resolution=20", "output.formats=[]"],
                      progress=False).dataset
    np.testing.assert_array_equal(ds["coefficients"].values, named["coefficients"].values)
    assert named.attrs["integrator_choice"] == "given by time.integrator"


def test_auto_takes_crank_nicolson_on_a_slender_part_and_matches_the_explicit_run():
    """The fin's explicit step is 1.76 ms: 11 348 steps to 20 s. auto takes 120
    Crank–Nicolson steps of 1/6 s; against the explicit run (measured): mean 9.1e-5 of
    the rise, std 3.3e-4 of the largest std."""
    auto = sssph.run("paper-dirichlet", FIN + ["time.integrator=auto"], progress=False).dataset
    assert auto.attrs["integrator"] == "crank-nicolson"
    assert auto.attrs["n_steps"] == 120 and auto.attrs["dt"] == pytest.approx(5 / 30)
    assert "more than 10000" in auto.attrs["integrator_choice"]
    with pytest.warns(SssphWarning, match=r"takes \d+ steps .* \(more than 10000\); "
                                          r"time.integrator = \"crank-nicolson\""):
        explicit = sssph.run("paper-dirichlet", FIN + ["time.integrator=predictor-corrector"],
                             progress=False).dataset
    assert explicit.attrs["n_steps"] > AUTO_EXPLICIT_STEPS
    em, es = _errors(auto, explicit)
    assert em < 2e-4 and es < 5e-4, (em, es)


@pytest.mark.parametrize("case", ["paper-dirichlet", "paper-neumann"])
def test_the_implicit_step_rule_against_explicit_runs(case):
    """The rule's step on the paper's cases (resolution 20, where both run): measured
    9.6e-5 / 4.9e-4 (Dirichlet) and 6.5e-5 / 9.1e-5 (Neumann); three times the step is
    about ten times the error (second order)."""
    keys = ["domain.resolution=20", "output.formats=[]"]
    explicit = sssph.run(case, keys, progress=False).dataset
    errs = []
    for n in (10, 30):
        cn = sssph.run(case, keys + ["time.integrator=crank-nicolson",
                                     f"time.dt={15.0 / n!r}"], progress=False).dataset
        errs.append(_errors(cn, explicit))
    assert errs[1][0] < 2e-4 and errs[1][1] < 5e-4, errs
    assert errs[1][0] < errs[0][0] / 4 and errs[1][1] < errs[0][1] / 4, errs


def test_auto_with_a_given_step():
    base = ["domain.resolution=20", "output.formats=[]", "time.integrator=auto"]
    small = sssph.run("paper-dirichlet", base + ["time.dt=0.1"], progress=False).dataset
    assert small.attrs["integrator"] == "predictor-corrector" and small.attrs["dt"] == 0.1
    big = sssph.run("paper-dirichlet", base + ["time.dt=5.0"], progress=False).dataset
    assert big.attrs["integrator"] == "crank-nicolson" and big.attrs["dt"] == 5.0
    assert "above the explicit stability limit" in big.attrs["integrator_choice"]


def test_sampling_runs_resolve_auto_too():
    ds = sssph.run("paper-dirichlet", FIN + ["time.integrator=auto", "method.name=collocation",
                                            "method.level=2", "method.workers=1"],
                   progress=False).dataset
    assert ds.attrs["integrator"] == "crank-nicolson" and ds.attrs["dt"] == pytest.approx(5 / 30)


def test_the_run_says_its_plan_and_an_early_eta(tmp_path, capsys):
    from sssph.cli import main

    assert main(["run", "paper-dirichlet", "--out", str(tmp_path), "--progress", "log",
                 "--set", "time.integrator=auto", "--set", "domain.resolution=20",
                 "--set", "output.formats=['netcdf']"]) == 0
    err = capsys.readouterr().err.splitlines()
    plan = [e for e in err if "216 steps of 0.2778 s to t = 60 s, predictor-corrector; auto: "
            "explicit" in e]
    eta = [e for e in err if "steps to go at" in e and "(measured over 3)" in e]
    assert plan and eta, err
    assert err.index(plan[0]) < err.index(eta[0]) < min(
        i for i, e in enumerate(err) if "(10%)" in e)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sssph.run("paper-dirichlet", ["domain.resolution=20", "output.formats=[]"],
                  progress=False)     # an explicit run within the rule: no note
