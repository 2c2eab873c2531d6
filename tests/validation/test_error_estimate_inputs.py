"""The truncation estimate takes the chaos that every random input has above the run's
order p (issue 26, item 2): the initial state's margin modes (c(0) = T0_{p+1} −
(T0_p, 0)), a lognormal wall's or heat source's margin sources, a film coefficient's
lever expansion, a lognormal field's chaos to 2p + 2, a random heat capacity's
order-(p+1) mass. Each estimate is held within a factor of 3 of the true error at
t = 10, 20, 30 s and p = 1, 2, the true error measured against plain deterministic runs
(their inputs ordinary numbers) where the problem allows it, else against an order
p + 2 run. All runs share the implicit step, so the orders differ in their chaos
truncation only.

Measured (estimate ÷ true error, largest over the particles, t = 10, 20, 30 s, p = 1
and 2; docs/validation.md has the table): lognormal initial temperature 0.83–0.89 (k
deterministic, against the exact std of two plain runs), 0.85–0.90 (k random, against
order p + 2); lognormal wall 0.91–0.97, heat source 0.89–0.93; lognormal film
coefficient 0.96–1.23; lognormal specific heat 0.78–0.98, with the initial temperature
too 0.84–0.93; lognormal field 0.89–1.08."""

import math

import numpy as np
import pytest

import sssph
from sssph.cli import main

BASE = ["domain.resolution=14", "time.end=30", "time.output_interval=10",
        "time.integrator=crank-nicolson", "time.dt=0.5"]
COLD = ["boundary.left.temperature=20.0"]               # every wall at 20 °C
INITIAL = "initial.temperature={mean=100.0,std=80.0,distribution='lognormal'}"
FILM = ["boundary.left.temperature=100.0", "boundary.top.temperature=100.0",
        "boundary.bottom.temperature=100.0", "initial.temperature=100.0"]


def _run(*ov):
    return sssph.run("paper-dirichlet", [*BASE, *ov], progress=False).dataset


def _plain(*ov):
    """The temperature (time, particle) of a deterministic run: every input a number."""
    return _run("chaos.order=0", "conductivity.std=0", *ov)["mean"].values


def _lognormal_nodes(mean, std, points):
    """Gauss–Hermite nodes (values of the lognormal law) and weights (sum 1)."""
    x, w = np.polynomial.hermite_e.hermegauss(points)
    s2 = math.log1p((std / mean) ** 2)
    return np.exp(math.log(mean) - s2 / 2 + math.sqrt(s2) * x), w / math.sqrt(2 * math.pi)


def _quadrature_std(values, weights, setting, *fixed):
    """The std (time, particle) of plain runs, one per node: ``fixed`` and
    ``setting % value``."""
    runs = np.array([_plain(*fixed, setting % float(v)) for v in values])
    mean = np.einsum("q,qtn->tn", weights, runs)
    return np.sqrt(np.einsum("q,qtn->tn", weights, (runs - mean) ** 2))


def _affine_std(key, std, *ov):
    """The exact std of a run that is affine in the input ``key`` (T = h + g X): two
    plain runs give g, and σ_T = std(X) |g| (what Gauss–Hermite quadrature of plain
    runs over X's germ converges to)."""
    a, b = _plain(*ov, f"{key}=0.0"), _plain(*ov, f"{key}=100.0")
    return std * np.abs(b - a) / 100.0


def _assert_tracks(est, true, low=1 / 3, high=3):
    """The estimate (time, particle) within [low, high] × the true error at every output
    time after the first, largest over the particles and in the mean square."""
    for k in range(1, est.shape[0]):
        ratio = est[k].max() / true[k].max()
        assert low < ratio < high, (k, ratio, est[k].max(), true[k].max())
        l2 = np.linalg.norm(est[k]) / np.linalg.norm(true[k])
        assert low < l2 < high, (k, l2)


def _lognormal_sigma(mean, std, order):
    """The std of a lognormal law's chaos truncated at ``order``: the coefficients of
    He_n are mean s^n / n! (s² = ln(1 + CoV²)), E[He_n²] = n!."""
    s = math.sqrt(math.log1p((std / mean) ** 2))
    return math.sqrt(sum((mean * s ** n / math.factorial(n)) ** 2 * math.factorial(n)
                         for n in range(1, order + 1)))


@pytest.mark.parametrize("p", [1, 2])
def test_the_initial_states_margin_enters_the_estimate(p):
    """The issue's case: k deterministic, every wall at 20 °C, a lognormal initial
    temperature 100 ± 80 °C. Before the fix the estimate read 0 (the correction started
    from zero) while the true error was 9.3 K at p = 1."""
    ds = _run(*COLD, "conductivity.std=0", INITIAL, f"chaos.order={p}",
              "chaos.error_estimate=true")
    exact = _affine_std("initial.temperature", 80.0, *COLD)
    est = ds["chaos_error_estimate"].values
    true = np.abs(ds["std"].values - exact)
    # t = 0: the std change of the initial state's next chaos order, in closed form
    step = _lognormal_sigma(100.0, 80.0, p + 1) - _lognormal_sigma(100.0, 80.0, p)
    np.testing.assert_allclose(est[0], step, rtol=1e-12)
    np.testing.assert_allclose(true[0], 80.0 - _lognormal_sigma(100.0, 80.0, p), rtol=1e-9)
    _assert_tracks(est, true)


@pytest.mark.parametrize("p", [1, 2])
def test_the_initial_states_margin_and_a_random_conductivity(p):
    """With k random too (std 5, M = 3) the true error is measured against order p + 2
    (before the fix the ratio was 0.013–0.035)."""
    ov = [*COLD, "conductivity.std=5.0", "conductivity.kl_terms=3", INITIAL]
    ds = _run(*ov, f"chaos.order={p}", "chaos.error_estimate=true")
    ref = _run(*ov, f"chaos.order={p + 2}")
    _assert_tracks(ds["chaos_error_estimate"].values,
                   np.abs(ref["std"].values - ds["std"].values))


def test_the_adaptive_order_reaches_its_tolerance_in_the_true_error():
    """From [[0], [1]] (where the run used to stop with an estimate of 0 and a true
    error of 9.67 K) the enrichment goes on to degree 5 in the initial state's germ;
    measured: estimates 8.2, 1.3, 0.16, 0.015, 1.3e-3 °C, true error 1.4e-3 °C."""
    tol = 0.01
    ds = _run(*COLD, "conductivity.std=0", INITIAL, "chaos.order=1", "chaos.adaptive=true",
              f"chaos.tolerance={tol}")
    exact = _affine_std("initial.temperature", 80.0, *COLD)
    true = np.abs(ds["std"].values - exact).max()
    est = ds["adaptive_estimate"].values
    assert ds.attrs["chaos_tolerance_reached"] and est[0] > tol >= est[-1], est
    assert np.all(np.diff(est) < 0), est
    assert true < tol, true
    # the estimate of the last run is honest about it: within a factor 3
    assert 1 / 3 < est[-1] / true < 3, (est[-1], true)


@pytest.mark.parametrize("key, mean, std", [("boundary.left.temperature", 100.0, 30.0),
                                             ("source.power_density", 1e6, 5e5)])
@pytest.mark.parametrize("p", [1, 2])
def test_a_lognormal_wall_or_sources_margin_modes_enter_the_estimate(p, key, mean, std):
    """The hot wall 100 ± 30 °C, or a heat source 10⁶ ± 5 × 10⁵ W/m³, lognormal, k
    deterministic: T is affine in the input, so two plain runs give the exact std."""
    table = f"{key}={{mean={mean},std={std},distribution='lognormal'}}"
    ds = _run("conductivity.std=0", table, f"chaos.order={p}", "chaos.error_estimate=true")
    exact = _affine_std(key, std)
    est = ds["chaos_error_estimate"].values
    assert np.all(est[0] == 0.0)                  # a deterministic initial state
    _assert_tracks(est, np.abs(ds["std"].values - exact))


@pytest.fixture(scope="module")
def film_std():
    """Gauss–Hermite quadrature (16 nodes) of plain runs, each with its own number for h."""
    values, weights = _lognormal_nodes(2000.0, 1000.0, 16)
    return _quadrature_std(values, weights, "boundary.right={type='convection',"
                           "heat_transfer_coefficient=%r,ambient_temperature=20.0}", *FILM)


@pytest.mark.parametrize("p", [1, 2])
def test_a_film_coefficients_lever_expansion_enters_the_estimate(p, film_std):
    """A convection wall (x = 0.05 m) with a lognormal film coefficient 2000 ± 1000
    W/(m² K) cooling a plate at 100 °C towards 20 °C: the lever 2hd/(1 + hd/k̄) is not
    linear in h, and its expansion couples the margin modes (the operator is not
    symmetric: GMRES). Before the fix the estimate was refused with a convection wall."""
    film = ("boundary.right={type='convection',heat_transfer_coefficient={mean=2000.0,"
            "std=1000.0,distribution='lognormal'},ambient_temperature=20.0}")
    ds = _run(*FILM, "conductivity.std=0", film, f"chaos.order={p}",
              "chaos.error_estimate=true")
    _assert_tracks(ds["chaos_error_estimate"].values, np.abs(ds["std"].values - film_std))


@pytest.fixture(scope="module")
def heat_capacity_std():
    """Gauss–Hermite quadrature (20 nodes) of plain runs, each with its own specific heat."""
    values, weights = _lognormal_nodes(490.0, 147.0, 20)
    return _quadrature_std(values, weights, "material.specific_heat=%r")


@pytest.mark.parametrize("p", [1, 2])
def test_a_random_heat_capacitys_mass_enters_the_estimate(p, heat_capacity_std):
    """A lognormal specific heat 490 ± 147 J/(kg K): the order-(p+1) mass is not the
    order-p one padded, and the runs' transformed states are not nested (the residual
    takes the margin rows of the order-(p+1) mass times dT_p/dt). Before the fix the
    estimate was refused with a random heat capacity."""
    cap = "material.specific_heat={mean=490.0,std=147.0,distribution='lognormal'}"
    ds = _run("conductivity.std=0", cap, f"chaos.order={p}", "chaos.error_estimate=true")
    _assert_tracks(ds["chaos_error_estimate"].values,
                   np.abs(ds["std"].values - heat_capacity_std))


def test_a_random_heat_capacity_and_the_initial_states_margin():
    """Both at once (two germs, the start of the correction through the order-(p+1)
    transform), against order p + 2."""
    ov = [*COLD, "conductivity.std=0", INITIAL,
          "material.specific_heat={mean=490.0,std=147.0,distribution='lognormal'}"]
    for p in (1, 2):
        ds = _run(*ov, f"chaos.order={p}", "chaos.error_estimate=true")
        ref = _run(*ov, f"chaos.order={p + 2}")
        _assert_tracks(ds["chaos_error_estimate"].values,
                       np.abs(ref["std"].values - ds["std"].values))


@pytest.mark.parametrize("p", [1, 2])
def test_a_lognormal_fields_chaos_to_2p_plus_2_enters_the_estimate(p):
    """A lognormal conductivity (CoV 0.3, M = 3): the order-(p+1) system takes the
    field's chaos to degree 2p + 2; against order p + 2."""
    ov = ['conductivity.distribution="lognormal"', "conductivity.std=15.0",
          "conductivity.kl_terms=3"]
    ds = _run(*ov, f"chaos.order={p}", "chaos.error_estimate=true")
    ref = _run(*ov, f"chaos.order={p + 2}")
    _assert_tracks(ds["chaos_error_estimate"].values,
                   np.abs(ref["std"].values - ds["std"].values))


def _refusal(capsys, tmp_path, *settings, case="paper-dirichlet"):
    args = ["run", case, "--out", str(tmp_path), "--quiet"]
    for s in ("domain.resolution=14", "time.end=10", "time.output_interval=10", *settings):
        args += ["--set", s]
    code = main(args)
    err = capsys.readouterr().err
    assert code == 2 and "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    return err


@pytest.mark.parametrize("settings, key, what", [
    (["chaos.error_estimate=true"], "chaos.error_estimate", "domain.shape = 'polygon'"),
    (["chaos.adaptive=true", "chaos.tolerance=0.1"], "chaos.adaptive",
     "domain.shape = 'polygon'"),
])
def test_a_shape_is_refused_in_one_line_naming_the_key(capsys, tmp_path, settings, key, what):
    err = _refusal(capsys, tmp_path, *settings, case="plate-holes")
    assert f"case key '{key}'" in err and what in err, err


def test_jittered_particles_are_refused_in_one_line_naming_the_key(capsys, tmp_path):
    err = _refusal(capsys, tmp_path, "domain.jitter=0.1", "chaos.error_estimate=true")
    assert "case key 'chaos.error_estimate'" in err and "domain.jitter > 0" in err, err


def test_a_film_lever_beyond_its_expansion_is_refused_in_one_line_naming_the_key(
        capsys, tmp_path):
    """The lever is expanded to degree 16: an order-9 margin needs degree 18."""
    film = ("boundary.right={type='convection',heat_transfer_coefficient={mean=500.0,"
            "std=50.0},ambient_temperature=20.0}")
    err = _refusal(capsys, tmp_path, "conductivity.std=0", film, "chaos.order=8",
                   "chaos.error_estimate=true")
    assert ("case key 'chaos.error_estimate'" in err
            and "boundary.right.heat_transfer_coefficient" in err and "degree 18" in err), err


def test_an_indefinite_next_order_heat_capacity_is_refused_in_one_line_naming_the_key(
        capsys, tmp_path):
    """A Gaussian specific heat of CoV 0.7: the order-1 mass has eigenvalues 1 ± 0.7
    (definite), the order-2 one 1 ± 0.7 √3 (not)."""
    err = _refusal(capsys, tmp_path, "conductivity.std=0", "chaos.order=1",
                   "material.specific_heat={mean=490.0,std=343.0}",
                   "chaos.error_estimate=true")
    assert ("case key 'chaos.error_estimate'" in err and "order 2" in err
            and "material.specific_heat" in err), err
