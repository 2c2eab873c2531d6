"""Random scalar inputs (issue 15): wall temperatures, heat fluxes, the initial temperature
and the heat source as random variables of their own.

The problem is linear in each of these inputs, so with a deterministic conductivity the
chaos of the temperature is exactly T = ū + (X − μ) u, u the response to a unit value of
the input alone: its std is σ_X |u| at every particle, its Sobol indices follow from the
responses of independent deterministic solves (which never see the input machinery: they
set the unit value as a plain number). With a random conductivity too, the Galerkin
solution and tensor collocation approach each other as the order grows, and Monte Carlo
agrees within its standard error.
"""

import math

import numpy as np
import pytest

import sssph

BASE = ["domain.resolution=10", "time.end=30", "time.output_interval=10",
        "conductivity.std=0", "method.workers=1"]
COLD = [f"boundary.{s}.temperature=0.0" for s in ("left", "right", "bottom", "top")]


def _run(*extra, case="paper-dirichlet"):
    return sssph.run(case, [*BASE, *extra], progress=False).dataset


def _unit_response(*setting, case="paper-dirichlet"):
    """The deterministic temperature for a unit value of one input, every other input 0."""
    return _run("chaos.order=0", *COLD, "initial.temperature=0.0", *setting,
                case=case)["mean"].values


@pytest.mark.parametrize("distribution", ["gaussian", "uniform"])
def test_a_random_wall_temperature_gives_an_exactly_first_order_chaos(distribution):
    sigma = 5.0
    ds = _run(f"boundary.left.temperature={{mean=100.0,std={sigma},"
              f"distribution='{distribution}'}}")
    u = _unit_response("boundary.left.temperature=1.0")
    std = ds["std"].values
    np.testing.assert_allclose(std, sigma * np.abs(u), rtol=1e-10, atol=1e-12 * sigma)
    # every mode beyond the first is zero, and the mean is the deterministic run's
    assert np.abs(ds["coefficients"].values[..., 2:]).max() < 1e-10 * sigma
    det = _run("chaos.order=0")["mean"].values
    np.testing.assert_allclose(ds["mean"].values, det, rtol=1e-12)
    assert list(ds["variable"].values) == ["boundary.left.temperature"]
    family = "legendre" if distribution == "uniform" else "hermite"
    assert list(ds["variable_family"].values) == [family]


def test_a_random_initial_temperature_gives_an_exactly_first_order_chaos():
    sigma = 3.0
    ds = _run("initial.temperature={mean=20.0,std=3.0}")
    u = _unit_response("initial.temperature=1.0")
    assert abs(u[0]).max() == pytest.approx(1.0)           # the unit initial state
    np.testing.assert_allclose(ds["std"].values, sigma * np.abs(u), rtol=1e-10,
                               atol=1e-12 * sigma)


def test_a_random_heat_flux_and_heat_source_each_give_their_own_response():
    q, s = 2.0e4, 1.0e6                                      # W/m^2, W/m^3
    flux = "boundary.left={type='neumann', heat_flux={mean=%g,std=%g}}" % (q, 0.2 * q)
    src = "source.power_density={mean=%g,std=%g,distribution='uniform'}" % (s, 0.3 * s)
    ds = _run(flux, src)
    uq = _unit_response("boundary.left={type='neumann', heat_flux=1.0}")
    us = _unit_response("boundary.left={type='neumann', heat_flux=0.0}",
                        "source.power_density=1.0")
    a, b = (0.2 * q * uq) ** 2, (0.3 * s * us) ** 2
    np.testing.assert_allclose(ds["std"].values, np.sqrt(a + b), rtol=1e-10,
                               atol=1e-12 * np.sqrt(a + b).max())
    # Sobol indices per input: exact shares of two independent linear responses
    last = ds.isel(time=-1)
    share = a[-1] / (a[-1] + b[-1])
    first = last["sobol_first_group"].sel(group="boundary.left.heat_flux").values
    total = last["sobol_total_group"].sel(group="boundary.left.heat_flux").values
    np.testing.assert_allclose(first, share, rtol=1e-9)
    np.testing.assert_allclose(total, share, rtol=1e-9)
    np.testing.assert_allclose(last["sobol_first_variable"].sum("variable").values, 1.0,
                               rtol=1e-9)
    assert list(ds["group"].values) == ["boundary.left.heat_flux", "source.power_density"]


def test_a_lognormal_wall_has_the_truncated_lognormal_variance():
    mu, sigma, p = 100.0, 30.0, 3
    ds = _run(f"chaos.order={p}",
              f"boundary.left.temperature={{mean={mu},std={sigma},distribution='lognormal'}}")
    u = _unit_response("boundary.left.temperature=1.0")
    s2 = math.log1p((sigma / mu) ** 2)
    # X = mu sum_n s^n/n! He_n: the order-p chaos keeps mu^2 sum_{n<=p} s^{2n}/n! of sigma^2
    kept = mu * math.sqrt(sum(s2 ** n / math.factorial(n) for n in range(1, p + 1)))
    assert kept < sigma
    np.testing.assert_allclose(ds["std"].values, kept * np.abs(u), rtol=1e-10,
                               atol=1e-12 * sigma)


COMBINED = ["domain.resolution=8", "time.end=30", "time.output_interval=15", "time.dt=0.5",
            "conductivity.std=4.0", "conductivity.kl_terms=1", "method.workers=1",
            "boundary.left.temperature={mean=100.0,std=5.0,distribution='uniform'}",
            "initial.temperature={mean=20.0,std=2.0,distribution='lognormal'}"]


def _combined(*extra):
    return sssph.run("paper-dirichlet", [*COMBINED, *extra], progress=False).dataset


def test_galerkin_and_collocation_approach_each_other_as_the_order_grows():
    gaps = []
    for p in (1, 2, 3):
        g = _combined(f"chaos.order={p}")
        c = _combined(f"chaos.order={p}", "method.name=collocation",
                      f"method.level={p + 3}")
        scale = float(c["std"].values[-1].max())
        gaps.append(float(np.abs(g["std"].values[-1] - c["std"].values[-1]).max()) / scale)
    # geometric: measured 3.1e-4, 4.1e-6, 3.3e-8 (4.4e-10 at p = 4)
    assert gaps[1] < gaps[0] / 30 and gaps[2] < gaps[1] / 30, gaps


def test_monte_carlo_agrees_within_its_standard_error():
    g = _combined("chaos.order=3").isel(time=-1)
    mc = _combined("chaos.order=3", "method.name=monte-carlo", "method.samples=400",
                   "method.seed=7").isel(time=-1)
    z_mean = np.abs(mc["mean"] - g["mean"]) / mc["mean_stderr"]
    z_std = np.abs(mc["std"] - g["std"]) / mc["std_stderr"]
    assert float(z_mean.max()) < 4.5 and float(z_std.max()) < 4.5


@pytest.mark.parametrize("order", [1, 2])
def test_the_truncation_estimate_sees_a_lognormal_wall(order):
    """A lognormal wall's chaos reaches every degree: the margin modes get sources, and
    the estimate must follow the change to order p + 2 (measured 0.89-0.96 of it)."""
    wall = "boundary.left.temperature={mean=100.0,std=30.0,distribution='lognormal'}"
    common = ["time.dt=0.5", wall]
    ds = _run(f"chaos.order={order}", "chaos.error_estimate=true", *common)
    ref = _run(f"chaos.order={order + 2}", *common)
    true = float(np.abs(ref["std"] - ds["std"]).isel(time=-1).max())
    est = float(ds["chaos_error_estimate_max"].isel(time=-1))
    assert 0.7 < est / true < 1.3, (est, true)
