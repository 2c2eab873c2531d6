"""sssph.Surrogate: the chaos expansion of a run, read back from its results alone.

evaluate against the Hermite basis of numpy.polynomial.hermite_e (an independent
implementation of He_n) applied to the stored coefficients, and against deterministic
solves at the same germ values; mean/std against the run's; the chaospy adapter's
moments and values; quantiles of a linear expansion against the exact normal ones."""

import math

import numpy as np
import pytest
import xarray as xr
from numpy.polynomial import hermite_e

import sssph
from sssph.output.surrogate import Surrogate, SurrogateError

CASE = ["domain.resolution=14", "time.end=20", "time.output_interval=10",
        "conductivity.kl_terms=3", "chaos.order=3"]


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    res = sssph.run("paper-dirichlet", CASE, progress=False)
    out = tmp_path_factory.mktemp("sur")
    res.write(str(out), ("netcdf",))
    return res, out


def _psi_reference(mi, xi):
    """Ψ_α(ξ) = Π He_{α_m}(ξ_m) from numpy's HermiteE series (not our recurrence)."""
    out = np.ones((xi.shape[0], mi.shape[0]))
    for a, row in enumerate(mi):
        for m, d in enumerate(row):
            c = np.zeros(d + 1)
            c[d] = 1.0
            out[:, a] *= hermite_e.hermeval(xi[:, m], c)
    return out


def test_evaluate_is_the_expansion_and_the_moments_are_the_runs(run):
    res, out = run
    sur = Surrogate.open(out / "results.nc")
    assert sur.variables == ("xi_1", "xi_2", "xi_3") and sur.dim == 3 and sur.size == 20
    xi = np.random.default_rng(4).standard_normal((7, 3))
    ref = np.einsum("tip,sp->sti", res.dataset["coefficients"].values,
                    _psi_reference(sur.multi_index, xi))
    got = sur.evaluate(xi)
    assert got.dims == ("sample", "time", "particle")
    np.testing.assert_allclose(got.values, ref, rtol=1e-13, atol=1e-10)
    one = sur.evaluate(xi[2], time=20.0)
    assert one.dims == ("sample", "particle")
    np.testing.assert_allclose(one.values[0], ref[2, -1], rtol=1e-13)
    np.testing.assert_allclose(sur.mean().values, res.mean.values, rtol=1e-14)
    np.testing.assert_allclose(sur.std(time=10.0).values, res.std.sel(time=10.0).values,
                               rtol=1e-12)
    # the norms are products of factorials, from the multi-indices alone
    assert sur.norms.tolist() == [math.prod(math.factorial(int(a)) for a in r)
                                  for r in sur.multi_index]
    # Result.surrogate is the same expansion
    np.testing.assert_array_equal(res.surrogate.evaluate(xi).values, got.values)


def test_sample_is_seeded(run):
    sur = run[0].surrogate
    a_xi, a = sur.sample(5, seed=11, time=20.0)
    b_xi, b = sur.sample(5, seed=11, time=20.0)
    assert np.array_equal(a_xi, b_xi) and np.array_equal(a.values, b.values)
    assert not np.array_equal(sur.sample(5, seed=12)[0], a_xi)


def test_evaluate_matches_deterministic_solves(run):
    """At sampled germ values the surrogate is the deterministic run with that
    conductivity field, up to the chaos truncation (order 3 at CoV 0.1: small against
    the std)."""
    from sssph.driver.batches import solve_samples
    from sssph.driver.problem import build_problem

    res, _ = run
    case = res.case
    prob = build_problem(case)
    xi = np.random.default_rng(8).standard_normal((4, 3))
    times = res.dataset["time"].values
    dt = float(res.dataset.attrs["dt"])
    det = solve_samples(prob.operator, xi, times, dt, case.initial.temperature)
    sur = res.surrogate.evaluate(xi, time=20.0).values          # (sample, particle)
    diff = np.abs(sur - det.values[-1].T)
    std = res.std.sel(time=20.0).values
    assert diff.max() < 0.005 * std.max(), (diff.max(), std.max())    # measured 0.0016


def test_chaospy_adapter(run):
    import chaospy

    sur = run[0].surrogate
    parts = [0, 50, 120]
    poly, dist = sur.to_chaospy(20.0, particles=parts)
    np.testing.assert_allclose(chaospy.E(poly, dist), sur.mean(20.0).values[parts],
                               rtol=1e-12)
    np.testing.assert_allclose(chaospy.Std(poly, dist), sur.std(20.0).values[parts],
                               rtol=1e-9, atol=1e-12)
    xi = np.random.default_rng(2).standard_normal((6, 3))
    np.testing.assert_allclose(poly(*xi.T).T, sur.evaluate(xi, 20.0).values[:, parts],
                               rtol=1e-12)


def test_quantiles_of_a_linear_expansion_are_the_normal_ones():
    """T = 50 + 2 ξ1 - ξ2: quantiles 50 + √5 Φ⁻¹(q), within 5 sampling standard errors."""
    from scipy.stats import norm

    mi = np.array([[0, 0], [1, 0], [0, 1]])
    ds = xr.Dataset({"coefficients": (("time", "particle", "mode"),
                                      np.array([[[50.0, 2.0, -1.0], [10.0, 0.0, 0.0]]])),
                     "multi_index": (("mode", "kl"), mi),
                     "position": (("particle", "dim"), np.zeros((2, 2)))},
                    coords={"time": [1.0], "kl": [1, 2]})
    sur = Surrogate.from_dataset(ds)
    q = np.array([0.05, 0.5, 0.95])
    n = 40000
    got = sur.quantile(q, time=1.0, samples=n, seed=3)
    assert got.dims == ("particle", "q")
    s = math.sqrt(5.0)
    exact = 50.0 + s * norm.ppf(q)
    se = s * np.sqrt(q * (1 - q) / n) / norm.pdf(norm.ppf(q))
    assert np.all(np.abs(got.values[0] - exact) < 5 * se), (got.values[0], exact)
    np.testing.assert_array_equal(got.values[1], 10.0)      # deterministic particle


def test_bad_input_is_refused(run, tmp_path):
    sur = run[0].surrogate
    with pytest.raises(SurrogateError, match=r"shape \(n, 3\)"):
        sur.evaluate(np.zeros((2, 4)))
    with pytest.raises(SurrogateError, match="not an output time; the results have 0, 10, 20"):
        sur.mean(time=15.0)
    with pytest.raises(SurrogateError, match=r"levels must lie in \[0, 1\]"):
        sur.quantile(1.5)
    with pytest.raises(SurrogateError, match="no results file"):
        Surrogate.open(tmp_path / "nothing")
    ds = run[0].dataset.drop_vars("coefficients")
    with pytest.raises(SurrogateError, match="no chaos coefficients"):
        Surrogate.from_dataset(ds)


@pytest.mark.parametrize("inputs", [
    ['boundary.left={type="dirichlet",temperature={mean=100.0,std=10.0,'
     'distribution="uniform"}}'],
    ['boundary.left={type="dirichlet",temperature={mean=100.0,std=10.0,'
     'distribution="lognormal"}}', "initial.temperature={mean=20.0,std=3.0,"
     "distribution='uniform'}"],
    ["conductivity.kl_terms=1", "initial.temperature={mean=20.0,std=3.0}",
     "material.specific_heat={mean=490.0,std=49.0,distribution='uniform'}"],
], ids=["uniform-wall", "lognormal-wall-uniform-initial", "kl-gaussian-initial-uniform-c"])
def test_distributions_are_the_germs_own_laws(inputs, tmp_path):
    """Issue 26, item 3: sampling ``distributions`` and calling ``evaluate`` gives the
    std of results.nc (before: N(0, 1) for a uniform germ, so √3 too wide: 13.53 K
    against 7.81 K), for every family; ``to_chaospy``'s moments are those of
    results.nc too. Sampling error: 40 000 draws, 5 standard errors of the std."""
    import chaospy

    keys = ["domain.resolution=10", "time.end=20", "time.output_interval=20",
            "chaos.order=3", "conductivity.std=0"] + inputs
    if any(k.startswith("conductivity.kl_terms") for k in inputs):
        keys[4] = "conductivity.std=5.0"
    sssph.run("paper-dirichlet", keys, progress=False).write(str(tmp_path), ("netcdf",))
    sur = Surrogate.open(tmp_path)
    std_nc = xr.open_dataset(tmp_path / "results.nc")["std"].values[-1]
    fams = sur.families
    assert len(sur.distributions) == sur.dim == len(fams)
    n = 40000
    rng = np.random.default_rng(17)
    xi = np.column_stack([d.rvs(size=n, random_state=rng) for d in sur.distributions])
    for d, f in zip(sur.distributions, fams):
        lo, hi = d.support()
        assert (lo, hi) == ((-1.0, 1.0) if f == "legendre" else (-np.inf, np.inf))
    T = sur.evaluate(xi, time=20.0).values
    hot = int(np.argmax(std_nc))
    s = T[:, hot].std()
    # the standard error of a sample std: σ √((κ − 1)/(4n)) with κ the kurtosis
    kurt = np.mean((T[:, hot] - T[:, hot].mean()) ** 4) / s ** 4
    assert abs(s - std_nc[hot]) < 5 * s * math.sqrt((kurt - 1) / (4 * n)), (s, std_nc[hot])
    poly, dist = sur.to_chaospy(20.0, particles=[hot, 0])
    np.testing.assert_allclose(chaospy.Std(poly, dist), std_nc[[hot, 0]], rtol=1e-9,
                               atol=1e-12)
    np.testing.assert_allclose(poly(*xi[:5].T).T, T[:5, [hot, 0]], rtol=1e-12)
