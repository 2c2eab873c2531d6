"""A Gaussian conductivity that is negative with a non-negligible probability at some
particle gets a warning naming that probability; the probability agrees with sampling
the truncated KL field."""

import warnings

import numpy as np
import pytest

from sssph.config import load_case
from sssph.driver.checks import NEGATIVE_PROBABILITY_WARNING, warn_negative_conductivity
from sssph.driver.problem import build_problem
from sssph.uq.statistics import negative_conductivity_probability
from sssph.errors import SssphWarning

SMALL = ["domain.resolution=16", "chaos.order=1", "time.end=15"]


def _problem(std):
    return build_problem(load_case("paper-dirichlet", [*SMALL, f"conductivity.std={std}"]))


def test_probability_agrees_with_sampling_the_field():
    prob = _problem(25.0)                       # CoV 0.5 of k = 50
    kbar, terms = prob.kappa[:, 0], prob.kappa[:, 1:]
    p = negative_conductivity_probability(kbar, terms)
    i = int(np.argmax(p))
    xi = np.random.default_rng(7).standard_normal((400_000, terms.shape[1]))
    k = kbar[i] + xi @ terms[i]
    frac = float(np.mean(k < 0))
    sigma = np.sqrt(p[i] * (1 - p[i]) / xi.shape[0])
    assert abs(frac - p[i]) < 5 * sigma, (frac, p[i], sigma)
    assert 1e-3 < p[i] < 5e-2                    # the issue measured 0.3-1.2 % at CoV 0.5


def test_warning_names_the_probability_and_the_key():
    with pytest.warns(SssphWarning, match=r"negative with probability up to .*conductivity\.std"):
        p = warn_negative_conductivity(_problem(25.0))
    assert p > NEGATIVE_PROBABILITY_WARNING


def test_no_warning_at_the_paper_variance():
    with warnings.catch_warnings():
        warnings.simplefilter("error", SssphWarning)
        p = warn_negative_conductivity(_problem(5.0))     # CoV 0.1: Phi(-10)
    assert p < NEGATIVE_PROBABILITY_WARNING


def test_cli_prints_the_warning_as_one_line(capsys, tmp_path):
    from sssph.cli import main

    rc = main(["run", *[a for s in SMALL for a in ("--set", s)], "--set",
               "conductivity.std=20", "-q", "--out", str(tmp_path / "o"),
               "--set", "output.formats=['netcdf']"])
    err = capsys.readouterr().err.splitlines()
    assert rc == 0
    warn = [ln for ln in err if ln.startswith("sssph: warning: ")]
    assert len(warn) == 1 and "probability" in warn[0], err
