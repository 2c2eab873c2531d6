"""Points, quadrature rules, batch statistics, checkpoints and run_sampling's contract."""

import itertools
import math

import numpy as np
import pytest

from sssph.config import load_case
from sssph.uq.chaos.basis import ChaosBasis
from sssph.driver.distributed import BatchCache, case_key, default_cache_dir, run_batches
from sssph.errors import CaseError
from sssph.driver.batches import default_batch_size
from sssph.driver.sampling import run_sampling
from sssph.uq.quadrature import collocation_rule, sample_points, smolyak_gauss_hermite
from sssph.uq.statistics import (BatchStats, batch_statistics, merge_stats, monte_carlo_moments,
                                 projection_coefficients)

# M = 2 keeps one half of the tied pair λ2 = λ3 of the square (refused by default); every
# method here sees the same truncated field, so the cluster rule is turned off.
SMALL = ["domain.resolution=12", "conductivity.kl_terms=2", "time.end=30", "chaos.order=2",
         "time.dt=0.5", "conductivity.kl_cluster_tolerance=0"]


def _gauss_moment(k):
    return 0.0 if k % 2 else float(math.prod(range(k - 1, 0, -2)))


# ----------------------------------------------------------------------------- points
@pytest.mark.parametrize("sampling", ["random", "latin-hypercube", "sobol"])
def test_points_are_seeded_standard_normal(sampling):
    a = sample_points(512, 3, sampling, seed=7)
    assert a.shape == (512, 3) and np.all(np.isfinite(a))
    np.testing.assert_array_equal(a, sample_points(512, 3, sampling, seed=7))
    assert not np.array_equal(a, sample_points(512, 3, sampling, seed=8))
    assert np.all(np.abs(a.mean(axis=0)) < 0.15) and np.all(np.abs(a.std(axis=0) - 1) < 0.1)


def test_random_points_are_prefixes_and_lhs_is_stratified():
    np.testing.assert_array_equal(sample_points(100, 2, "random", 3),
                                  sample_points(1000, 2, "random", 3)[:100])
    from scipy.stats import norm

    u = norm.cdf(sample_points(50, 4, "latin-hypercube", 1))
    for col in u.T:                                  # one point in each of the 50 strata
        assert sorted(np.floor(col * 50).astype(int)) == list(range(50))


def test_unknown_sampling_and_grid_are_refused_with_the_choices():
    with pytest.raises(ValueError, match="latin-hypercube"):
        sample_points(4, 2, "halton")
    with pytest.raises(ValueError, match="smolyak"):
        collocation_rule(2, 2, "sparse")


# ----------------------------------------------------------------------------- rules
@pytest.mark.parametrize("level", [1, 2, 3, 4])
def test_smolyak_rule_is_exact_for_total_degree_2L_minus_1(level):
    dim = 3
    x, w = smolyak_gauss_hermite(dim, level)
    assert abs(w.sum() - 1) < 1e-12
    for a in itertools.product(range(2 * level + 1), repeat=dim):
        if sum(a) > 2 * level:
            continue
        exact = np.prod([_gauss_moment(k) for k in a])
        got = w @ np.prod(x ** np.array(a), axis=1)
        if sum(a) <= 2 * level - 1:
            assert abs(got - exact) < 1e-9 * max(1.0, exact), (a, got, exact)


def test_tensor_and_smolyak_share_the_finest_rule_and_node_counts():
    for L in (1, 2, 3, 4):
        xt, _ = collocation_rule(2, L, "tensor")
        xs, _ = collocation_rule(2, L, "smolyak")
        assert xt.shape[0] == L**2
        axis = set(np.round(xs[np.abs(xs[:, 1]) < 1e-12, 0], 10))
        assert set(np.round(xt[:, 0], 10)) <= axis       # the axis carries the L-point rule
    assert [collocation_rule(4, L, "smolyak")[0].shape[0] for L in (1, 2, 3, 4)] == \
        [1, 9, 45, 165]


# ----------------------------------------------------------------------------- statistics
class _Const:
    def evaluate(self, xi):
        return np.ones((len(xi), 1))


def test_merged_batch_moments_equal_the_moments_of_all_samples():
    rng = np.random.default_rng(1)
    x = 50.0 + rng.gamma(2.0, 1.0, size=(2, 3, 101))     # skewed, offset
    xi = np.zeros((101, 1))
    splits = [0, 1, 40, 41, 101]
    parts = [batch_statistics(x[..., a:b], xi[a:b], None, _Const(), "monte-carlo")
             for a, b in zip(splits, splits[1:])]
    m = parts[0]
    for p in parts[1:]:
        m = merge_stats(m, p)
    d = x - x.mean(-1, keepdims=True)
    assert m.n == 101
    np.testing.assert_allclose(m.mean, x.mean(-1), rtol=1e-14)
    for got, k in ((m.m2, 2), (m.m3, 3), (m.m4, 4)):
        np.testing.assert_allclose(got, (d**k).sum(-1), rtol=1e-10, atol=1e-10)


def test_std_standard_error_matches_the_spread_of_repeated_estimates():
    """Delta method: se(s) = sqrt((m4 - (n-3)/(n-1) s^4)/n) / (2 s); for draws from a
    skewed law the spread of s over 4000 repetitions matches the mean reported se."""
    rng = np.random.default_rng(2)
    n = 200
    x = rng.exponential(1.0, size=(4000, n))          # kurtosis 9
    st = batch_statistics(x[None], np.zeros((n, 1)), None, _Const(), "monte-carlo")
    # one (time=1, particle=4000) field of independent estimates
    mom = monte_carlo_moments(st)
    spread = mom.std[0].std()
    assert abs(mom.std_stderr[0].mean() / spread - 1) < 0.1
    assert abs(mom.mean_stderr[0].mean() / mom.mean[0].std() - 1) < 0.05
    # Gaussian limit: s / sqrt(2(n-1))
    g = batch_statistics(rng.standard_normal((1, 1, 20000)), np.zeros((20000, 1)), None,
                         _Const(), "monte-carlo")
    mg = monte_carlo_moments(g)
    assert abs(mg.std_stderr[0, 0] / (mg.std[0, 0] / math.sqrt(2 * 19999)) - 1) < 0.05


def test_zero_variance_has_zero_standard_errors():
    st = batch_statistics(np.full((1, 2, 10), 20.0), np.zeros((10, 1)), None, _Const(),
                          "monte-carlo")
    mom = monte_carlo_moments(st)
    assert np.all(mom.std == 0) and np.all(mom.std_stderr == 0)


def test_regression_recovers_a_chaos_polynomial_from_samples():
    basis = ChaosBasis.create(2, 2)
    coef = np.array([3.0, 1.0, -2.0, 0.5, 0.25, 0.1])
    xi = sample_points(40, 2, "random", 0)
    values = (basis.evaluate(xi) @ coef)[None, None, :]
    st = batch_statistics(values, xi, None, basis, "monte-carlo")
    got, how = projection_coefficients(st, basis, "monte-carlo")
    assert "regression" in how
    np.testing.assert_allclose(got[0, 0], coef, atol=1e-10)
    few = batch_statistics(values[..., :8], xi[:8], None, basis, "monte-carlo")
    assert "sample-average" in projection_coefficients(few, basis, "monte-carlo")[1]


def test_collocation_projection_is_exact_for_a_polynomial():
    basis = ChaosBasis.create(2, 2)
    coef = np.array([3.0, 1.0, -2.0, 0.5, 0.25, 0.1])
    xi, w = collocation_rule(2, 3, "smolyak")
    st = batch_statistics((basis.evaluate(xi) @ coef)[None, None, :], xi, w, basis,
                          "collocation", shift=3.0)
    got, _ = projection_coefficients(st, basis, "collocation")
    np.testing.assert_allclose(got[0, 0], coef, atol=1e-12)
    var = float(st.wsq[0, 0] / st.weight - (st.wsum[0, 0] / st.weight) ** 2)
    assert abs(var - (coef[1:] ** 2 * basis.norms[1:]).sum()) < 1e-10


def test_batch_stats_round_trip_through_arrays():
    st = batch_statistics(np.random.default_rng(0).random((2, 3, 5)), np.zeros((5, 1)), None,
                          _Const(), "monte-carlo")
    back = BatchStats.from_arrays(st.arrays())
    for f in st.__dataclass_fields__:
        a, b = getattr(st, f), getattr(back, f)
        assert (a is None and b is None) or np.array_equal(a, b)


def test_default_batch_size():
    assert default_batch_size(10, 2) == 2
    assert default_batch_size(10_000, 2) == 64
    assert default_batch_size(1, 8) == 1


# ----------------------------------------------------------------------------- cache
def test_case_key_ignores_output_and_execution_keys_only():
    a = load_case("paper-dirichlet", SMALL + ["method.name=monte-carlo"])
    same = load_case("paper-dirichlet", SMALL + ["method.name=monte-carlo", "method.workers=3",
                                                 'method.scheduler="tcp://x:1"',
                                                 'output.formats=["png"]'])
    other = load_case("paper-dirichlet", SMALL + ["method.name=monte-carlo",
                                                  "conductivity.std=4.0"])
    assert case_key(a, 0.5) == case_key(same, 0.5)
    assert case_key(a, 0.5) != case_key(other, 0.5)
    assert case_key(a, 0.5) != case_key(a, 0.25)


def test_cache_round_trip_and_corrupt_files_count_as_missing(tmp_path):
    cache = BatchCache.open(tmp_path, "abc")
    st = batch_statistics(np.ones((1, 2, 3)), np.zeros((3, 1)), None, _Const(), "monte-carlo")
    key = cache.key(np.zeros((3, 1)), None)
    assert cache.load(key) is None
    cache.save(key, st)
    assert np.array_equal(cache.load(key).mean, st.mean)
    assert not list((tmp_path / "abc").glob(".tmp-*"))
    (tmp_path / "abc" / f"batch-{key}.npz").write_bytes(b"not a zip")
    assert cache.load(key) is None
    cache.finish([key])
    assert not (tmp_path / "abc").exists()


def test_cache_dir_from_environment(monkeypatch, tmp_path):
    monkeypatch.setenv("SSSPH_CACHE_DIR", str(tmp_path))
    assert default_cache_dir() == tmp_path
    monkeypatch.setenv("SSSPH_CACHE_DIR", "off")
    assert default_cache_dir() is None
    assert BatchCache.open(False, "x").directory is None


# ----------------------------------------------------------------------------- runs
def test_run_sampling_refuses_galerkin_and_deterministic_cases():
    with pytest.raises(CaseError, match="method.name"):
        run_sampling(load_case("paper-dirichlet", SMALL), progress=False)
    with pytest.raises(CaseError, match="conductivity.std"):
        run_sampling(load_case("paper-dirichlet", SMALL + ["conductivity.std=0",
                                                           "method.name=collocation"]))


def test_serial_run_reports_progress_and_the_dataset_contract():
    calls = []
    case = load_case("paper-dirichlet", SMALL + ["method.name=monte-carlo", "method.samples=20",
                                                 "method.batch_size=8", "method.workers=1",
                                                 "output.threshold=40"])
    ds = run_sampling(case, progress=lambda d, t: calls.append((d, t)), cache_dir=False).dataset
    assert calls == [(8, 20), (16, 20), (20, 20)]
    for v in ("coefficients", "mean", "std", "mean_stderr", "std_stderr", "sobol_first",
              "sobol_total", "exceedance"):
        assert v in ds, v
    assert ds.attrs["method"] == "monte-carlo" and ds.attrs["n_samples"] == 20
    assert ds.attrs["sampling"] == "random" and ds.attrs["n_batches"] == 3
    assert ds["coefficients"].sizes["mode"] == 6
    assert float(ds["std_stderr"].isel(time=-1).max()) > 0
    p = ds["exceedance"].values
    assert np.all((p >= 0) & (p <= 1)) and np.allclose(p * 20, np.round(p * 20))


def test_run_batches_counts_cached_batches(tmp_path):
    from sssph.driver.batches import SamplingSetup, solve_batch  # noqa: F401

    case = load_case("paper-dirichlet", SMALL + ["method.name=collocation", "method.level=2",
                                                 "method.batch_size=1", "method.workers=1"])
    first = run_sampling(case, progress=False, cache_dir=tmp_path, keep_cache=True)
    assert first.dataset.attrs["cached_batches"] == 0
    again = run_sampling(case, progress=False, cache_dir=tmp_path)
    assert again.dataset.attrs["cached_batches"] == 4
    np.testing.assert_array_equal(first.dataset["coefficients"], again.dataset["coefficients"])
    assert not any(tmp_path.iterdir())                # removed after the complete run
    assert run_batches  # public
