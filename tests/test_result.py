"""Post-processing from chaos coefficients: moments, Sobol indices, exceedance; the API."""

import numpy as np
import pytest
from scipy.stats import norm

import sssph
from sssph.chaos.basis import ChaosBasis
from sssph.result import exceedance_probability, moments, sobol_indices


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


def test_run_returns_the_dataset_that_is_written(tmp_path):
    res = sssph.run("paper-dirichlet", ["domain.resolution=12", "time.end=30",
                                        "output.threshold=30.0", "output.exceedance_samples=2000"],
                    progress=False)
    ds = res.dataset
    for name in ("position", "coefficients", "mean", "std", "multi_index", "kl_eigenvalues",
                 "sobol_first", "sobol_total", "exceedance"):
        assert name in ds
    assert ds.sizes["mode"] == 21 and ds.sizes["kl"] == 5
    s1, st = ds["sobol_first"].isel(time=-1), ds["sobol_total"].isel(time=-1)
    assert float((s1 - st).max()) <= 1e-12 and float(s1.sum("kl").max()) <= 1 + 1e-12
    ex = ds["exceedance"]
    assert float(ex.min()) >= 0 and float(ex.max()) <= 1 and ex.attrs["standard_error_max"] > 0
    assert float(ex.isel(time=0).max()) == 0.0            # all at 20 °C at t = 0
    res.write(str(tmp_path), ("netcdf",))
    from sssph.io import read_results
    back = read_results(tmp_path)
    np.testing.assert_array_equal(back["coefficients"].values, ds["coefficients"].values)
    assert back.attrs["case"] == ds.attrs["case"]
    assert sssph.load_case(sssph.case.case_from_dict(
        __import__("tomllib").loads(back.attrs["case"])).to_dict()) == res.case


def test_exceedance_does_not_depend_on_the_chunk_size():
    """The chunks only bound the memory: the same normal stream is drawn in order."""
    import numpy as np

    from sssph.result import exceedance_chunk, exceedance_probability

    c = np.random.default_rng(1).standard_normal((3, 50, 5))

    def ev(xi):
        return np.column_stack([np.ones(len(xi)), xi, xi ** 2 - 1])

    a = exceedance_probability(c, ev, 2, 0.3, 1000, 7, chunk=2000)
    b = exceedance_probability(c, ev, 2, 0.3, 1000, 7, chunk=37)
    np.testing.assert_array_equal(a[0], b[0])
    assert exceedance_chunk(5 * 10**6, 20000) * 5 * 10**6 * 17 <= 256 * 2**20
    assert exceedance_chunk(100, 20000) == 2000
