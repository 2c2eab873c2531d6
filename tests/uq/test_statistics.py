"""Post-processing from chaos coefficients: moments, Sobol indices, exceedance; the API.

The Sobol references are closed forms and a Gauss–Hermite quadrature of the conditional
variances (numpy.polynomial.hermite_e), which shares nothing with ``sobol_indices`` but
the list of multi-indices; the exceedance interval is checked against its closed forms
at p = 0 and p = 1 and as the roots of the Wilson equation."""

import math

import numpy as np
import pytest
from numpy.polynomial import hermite_e
from scipy.stats import norm

import sssph
from sssph.uq.chaos.basis import ChaosBasis
from sssph.output.dataset import exceedance_variables
from sssph.uq.statistics import exceedance_interval, exceedance_probability, moments, sobol_indices

Z95 = float(norm.ppf(0.975))          # 1.959963984540054


def _coefficients(basis, terms):
    c = np.zeros(basis.size)
    for index, value in terms.items():
        row = int(np.flatnonzero((basis.multi_indices == index).all(axis=1))[0])
        c[row] = value
    return c


def test_sobol_indices_of_a_known_polynomial():
    """T = 3 + a ξ1 + b ξ2 + c ξ1 ξ2 + d (ξ2² - 1): D = a² + b² + c² + 2 d²,
    S1 = a²/D, S2 = (b² + 2d²)/D, S1T = (a² + c²)/D, S2T = (b² + c² + 2d²)/D."""
    basis = ChaosBasis.create(2, 2)
    a, b, c, d = 1.0, 2.0, 0.5, 0.3
    coef = _coefficients(basis, {(0, 0): 3.0, (1, 0): a, (0, 1): b, (1, 1): c, (0, 2): d})
    D = a**2 + b**2 + c**2 + 2 * d**2
    mean, std = moments(coef[None], basis.norms)
    assert mean[0] == 3.0 and std[0] == pytest.approx(np.sqrt(D))
    first, total = sobol_indices(coef[None], basis.multi_indices, basis.norms)
    np.testing.assert_allclose(first[0], [a**2 / D, (b**2 + 2 * d**2) / D])
    np.testing.assert_allclose(total[0], [(a**2 + c**2) / D, (b**2 + c**2 + 2 * d**2) / D])
    # against a Monte Carlo estimate of Var(E[T | ξ1]) / Var(T)
    rng = np.random.default_rng(0)
    x1 = rng.standard_normal(200_000)
    cond = 3.0 + a * x1          # E[T | ξ1]: the ξ2 terms average out
    assert cond.var() / D == pytest.approx(first[0, 0], rel=0.02)


def _factorial_norms(multi_index):
    """E[Ψ_α²] = Π_m α_m! (independent of the basis' own norms)."""
    return np.array([float(np.prod([math.factorial(int(a)) for a in row]))
                     for row in multi_index])


def test_sobol_indices_of_an_additive_chaos():
    """T = a0 + Σ_m a_m He_1(ξ_m) + b_m He_2(ξ_m): no interactions, so first = total =
    (a_m² + 2 b_m²) / D with D = Σ_m (a_m² + 2 b_m²) (E[He_2²] = 2)."""
    M = 4
    basis = ChaosBasis.create(M, 2)
    rng = np.random.default_rng(21)
    a, b = rng.standard_normal(M), rng.standard_normal(M)
    terms = {(0,) * M: 7.0}
    for m in range(M):
        e = np.zeros(M, int)
        e[m] = 1
        terms[tuple(e)] = a[m]
        terms[tuple(2 * e)] = b[m]
    coef = _coefficients(basis, terms)
    norms = _factorial_norms(basis.multi_indices)
    share = a**2 + 2 * b**2
    first, total = sobol_indices(coef[None], basis.multi_indices, norms)
    np.testing.assert_allclose(first[0], share / share.sum(), rtol=1e-14)
    np.testing.assert_allclose(total[0], share / share.sum(), rtol=1e-14)


@pytest.mark.parametrize("c", [0.0, 0.5, 3.0])
def test_sobol_indices_with_an_interaction(c):
    """T = ξ1 + ξ2 + c ξ1 ξ2: D = 2 + c², S_1 = S_2 = 1/D, S_1^T = S_2^T = (1 + c²)/D;
    the interaction share c²/D is counted in both totals and in neither first index."""
    basis = ChaosBasis.create(2, 2)
    coef = _coefficients(basis, {(1, 0): 1.0, (0, 1): 1.0, (1, 1): c})
    D = 2.0 + c**2
    first, total = sobol_indices(coef[None], basis.multi_indices,
                                 _factorial_norms(basis.multi_indices))
    np.testing.assert_allclose(first[0], [1 / D, 1 / D], rtol=1e-14)
    np.testing.assert_allclose(total[0], [(1 + c**2) / D] * 2, rtol=1e-14)
    assert 1.0 - first[0].sum() == pytest.approx(c**2 / D, abs=1e-14)


def _quadrature_sobol(coef, multi_index, nodes):
    """First and total Sobol indices of T(ξ) = Σ_α c_α Π_m He_{α_m}(ξ_m) by a tensor
    Gauss–HermiteE rule: S_m = Var(E[T | ξ_m]) / D, S_m^T = E[Var(T | ξ_~m)] / D."""
    M = multi_index.shape[1]
    x, w = hermite_e.hermegauss(nodes)
    w = w / w.sum()                                        # N(0, 1) weights
    he = np.stack([hermite_e.hermeval(x, np.eye(multi_index.max() + 1)[d])
                   for d in range(multi_index.max() + 1)])  # he[d, q] = He_d(x_q)
    grid = np.ones((len(multi_index),) + (nodes,) * M)
    for a, row in enumerate(multi_index):
        for m, d in enumerate(row):
            shape = [1] * M
            shape[m] = nodes
            grid[a] = grid[a] * he[d].reshape(shape)
    T = np.tensordot(coef, grid, axes=([-1], [0]))         # (..., nodes^M)
    lead = T.ndim - M
    axes = tuple(range(lead, lead + M))

    def expect(f, over):                                   # E over the axes `over`
        for ax in over:
            shape = [1] * f.ndim
            shape[ax] = nodes
            f = np.sum(f * w.reshape(shape), axis=ax, keepdims=True)
        return f

    mean = expect(T, axes)
    D = expect((T - mean) ** 2, axes)[(...,) + (0,) * M]
    first, total = [], []
    for m in range(M):
        others = [ax for ax in axes if ax != lead + m]
        cond = expect(T, others)                           # E[T | ξ_m]
        first.append(expect((cond - mean) ** 2, axes)[(...,) + (0,) * M] / D)
        cmean = expect(T, [lead + m])                      # E[T | ξ_~m]
        total.append(expect((T - cmean) ** 2, axes)[(...,) + (0,) * M] / D)
    return np.stack(first, -1), np.stack(total, -1)


@pytest.mark.parametrize("M,order", [(2, 4), (3, 3), (4, 2)])
def test_sobol_indices_of_random_chaos_against_quadrature(M, order):
    """Random coefficients on a (time, particle) batch: the indices equal the
    conditional variances integrated exactly by Gauss–HermiteE quadrature
    (order + 2 nodes per variable integrate T² exactly)."""
    basis = ChaosBasis.create(M, order)
    rng = np.random.default_rng(10 * M + order)
    coef = rng.standard_normal((2, 3, basis.size)) * rng.uniform(0.1, 2.0, basis.size)
    first, total = sobol_indices(coef, basis.multi_indices,
                                 _factorial_norms(basis.multi_indices))
    ref_first, ref_total = _quadrature_sobol(coef, basis.multi_indices, order + 2)
    np.testing.assert_allclose(first, ref_first, rtol=1e-11, atol=1e-13)
    np.testing.assert_allclose(total, ref_total, rtol=1e-11, atol=1e-13)
    assert np.all(total - first > 1e-6)                    # random: every pair interacts


def test_sobol_is_nan_where_there_is_no_variance():
    basis = ChaosBasis.create(3, 2)
    first, total = sobol_indices(np.zeros((2, basis.size)), basis.multi_indices, basis.norms)
    assert np.isnan(first).all() and np.isnan(total).all()


def test_exceedance_of_a_gaussian_surrogate():
    """T = 10 + 2 ξ1 - ξ2: P(T > 12) = 1 - Φ(2 / √5), within 4 standard errors."""
    basis = ChaosBasis.create(2, 1)
    coef = _coefficients(basis, {(0, 0): 10.0, (1, 0): 2.0, (0, 1): -1.0})
    p, err = exceedance_probability(coef[None, None], basis.evaluate, 2, 12.0, 40_000, seed=3)
    exact = 1.0 - norm.cdf(2.0 / np.sqrt(5.0))
    assert abs(p[0, 0] - exact) < 4 * err[0, 0]
    again, _ = exceedance_probability(coef[None, None], basis.evaluate, 2, 12.0, 40_000, seed=3)
    assert again[0, 0] == p[0, 0]                        # seeded


@pytest.mark.parametrize("n", [1, 20, 2000, 20_000, 10**8])
def test_wilson_interval_at_zero_and_one(n):
    """No sample above the threshold: [0, z²/(n + z²)], not the standard error's [0, 0];
    all above: [n/(n + z²), 1] (the mirror image)."""
    lower, upper = exceedance_interval(np.array([0.0, 1.0]), n)
    assert lower[0] == 0.0 and upper[1] == 1.0
    assert upper[0] == pytest.approx(Z95**2 / (n + Z95**2), rel=1e-13)
    assert lower[1] == pytest.approx(n / (n + Z95**2), rel=1e-13)
    assert upper[0] > 0.0 and lower[1] < 1.0
    assert 1.0 - upper[0] == pytest.approx(lower[1], rel=1e-13)
    z99 = float(norm.ppf(0.995))
    lo99, up99 = exceedance_interval(np.array([0.0]), n, confidence=0.99)
    assert up99[0] == pytest.approx(z99**2 / (n + z99**2), rel=1e-13)
    assert lo99[0] == 0.0 and up99[0] > upper[0]                 # wider at 99 %


@pytest.mark.parametrize("n", [7, 100, 5000])
def test_wilson_interval_solves_its_equation_and_contains_p(n):
    """For every count k of n, the ends are the roots π of (p - π)² = z² π (1 - π) / n,
    lower ≤ p ≤ upper, and the interval of 1 - p is the mirror image of that of p."""
    p = np.arange(n + 1) / n
    lower, upper = exceedance_interval(p, n)
    for end in (lower, upper):
        residual = (p - end) ** 2 - Z95**2 * end * (1.0 - end) / n
        assert np.abs(residual).max() < 1e-14
    assert np.all(lower <= p) and np.all(p <= upper)
    assert np.all(0.0 <= lower) and np.all(upper <= 1.0)
    assert np.all(upper - lower > 0.0)
    np.testing.assert_allclose(lower, 1.0 - upper[::-1], rtol=0, atol=1e-15)
    # the middle of the interval is pulled towards 1/2 by z²/2n (the Wilson centre)
    np.testing.assert_allclose(0.5 * (lower + upper), (p + Z95**2 / (2 * n)) / (1 + Z95**2 / n),
                               rtol=0, atol=1e-14)


def test_exceedance_variables_of_a_deterministic_run_are_exact():
    p = np.array([[0.0, 1.0, 1.0]])
    v = exceedance_variables(p, np.zeros_like(p), threshold=30.0, samples=20000,
                             method="m", exact=True)
    assert np.array_equal(v["exceedance_lower"][1], p)
    assert np.array_equal(v["exceedance_upper"][1], p)
    assert v["exceedance"][2]["confidence"] == 1.0
    with pytest.raises(ValueError, match="confidence"):
        exceedance_interval(p, 10, confidence=1.0)


def test_deterministic_run_has_an_exact_exceedance():
    ds = sssph.run("paper-dirichlet", ["domain.resolution=12", "time.end=15", "chaos.order=0",
                                       "output.threshold=30.0"], progress=False).dataset
    p = ds["exceedance"].values
    assert set(np.unique(p)) == {0.0, 1.0}
    np.testing.assert_array_equal(ds["exceedance_lower"].values, p)
    np.testing.assert_array_equal(ds["exceedance_upper"].values, p)
    assert ds["exceedance"].attrs["interval_method"].startswith("exact")


def test_run_returns_the_dataset_that_is_written(tmp_path):
    res = sssph.run("paper-dirichlet", ["domain.resolution=12", "time.end=30",
                                        "output.threshold=30.0", "output.exceedance_samples=2000"],
                    progress=False)
    ds = res.dataset
    for name in ("position", "coefficients", "mean", "std", "multi_index", "kl_eigenvalues",
                 "sobol_first", "sobol_total", "exceedance"):
        assert name in ds
    assert ds.sizes["mode"] == 21 and ds.sizes["kl"] == 5
    # layout only (true of any index pair in the right order; the values are tested above)
    s1, st = ds["sobol_first"].isel(time=-1), ds["sobol_total"].isel(time=-1)
    assert float((s1 - st).max()) <= 1e-12 and float(s1.sum("kl").max()) <= 1 + 1e-12
    ex = ds["exceedance"]
    assert float(ex.min()) >= 0 and float(ex.max()) <= 1 and ex.attrs["standard_error_max"] > 0
    assert float(ex.isel(time=0).max()) == 0.0            # all at 20 °C at t = 0
    # the interval: named on exceedance, honest where p = 0 (the standard error is 0 there)
    lo, up, err = ds["exceedance_lower"], ds["exceedance_upper"], ds["exceedance_stderr"]
    assert lo.dims == up.dims == ("time", "particle")
    assert ex.attrs["interval"] == "exceedance_lower, exceedance_upper"
    assert ex.attrs["interval_method"] == "Wilson score" and ex.attrs["confidence"] == 0.95
    assert up.attrs["method"] == "Wilson score" and up.attrs["confidence"] == 0.95
    assert "0 where exceedance is 0 or 1" in err.attrs["comment"]
    assert bool((lo <= ex).all()) and bool((ex <= up).all())
    zero, one = ex.values == 0.0, ex.values == 1.0
    inside = ~zero & ~one
    assert zero.sum() > 0 and one.sum() > 0 and inside.sum() > 0   # all three kinds occur
    assert np.all(err.values[zero] == 0.0)
    np.testing.assert_allclose(up.values[zero], Z95**2 / (2000 + Z95**2), rtol=1e-13)
    np.testing.assert_allclose(lo.values[one], 2000 / (2000 + Z95**2), rtol=1e-13)
    assert np.all(lo.values[inside] < ex.values[inside])
    res.write(str(tmp_path), ("netcdf",))
    from sssph.output.netcdf import read_results
    back = read_results(tmp_path)
    np.testing.assert_array_equal(back["coefficients"].values, ds["coefficients"].values)
    np.testing.assert_array_equal(back["exceedance_upper"].values, up.values)
    assert back["exceedance"].attrs["interval_method"] == "Wilson score"
    assert back.attrs["case"] == ds.attrs["case"]
    assert sssph.load_case(sssph.config.case_from_dict(
        __import__("tomllib").loads(back.attrs["case"])).to_dict()) == res.case


def test_exceedance_does_not_depend_on_the_chunk_size():
    """The chunks only bound the memory: the same normal stream is drawn in order."""
    import numpy as np

    from sssph.uq.statistics import exceedance_chunk, exceedance_probability

    c = np.random.default_rng(1).standard_normal((3, 50, 5))

    def ev(xi):
        return np.column_stack([np.ones(len(xi)), xi, xi ** 2 - 1])

    a = exceedance_probability(c, ev, 2, 0.3, 1000, 7, chunk=2000)
    b = exceedance_probability(c, ev, 2, 0.3, 1000, 7, chunk=37)
    np.testing.assert_array_equal(a[0], b[0])
    assert exceedance_chunk(5 * 10**6, 20000) * 5 * 10**6 * 17 <= 256 * 2**20
    assert exceedance_chunk(100, 20000) == 2000
