"""Convection (Robin) walls, −k ∂T/∂n = h (T − T∞), against exact solutions: a slab
between a hot wall and a convective one reaches the exact linear profile (an exact
discrete steady state: round-off), and a slab cooled from both faces follows the exact
Biot-number series at second order in the max norm (every particle, the wall rows
included). A random ambient temperature is an exactly first-order chaos."""

import math

import numpy as np
import pytest
from scipy.optimize import brentq

import sssph
from sssph.driver.problem import build_problem

K, RHO_C, L = 50.0, 7850.0 * 490.0, 0.1
INSULATED_Y = ["boundary.top={type='neumann', heat_flux=0.0}",
               "boundary.bottom={type='neumann', heat_flux=0.0}"]


def _convection(h, t_inf):
    return "{type='convection', heat_transfer_coefficient=%g, ambient_temperature=%s}" % (
        h, t_inf)


@pytest.mark.parametrize("h", [10.0, 2000.0, 1e6])
def test_the_linear_steady_profile_is_exact(h):
    prob = build_problem("paper-dirichlet", ["domain.resolution=12", "conductivity.std=0",
                                             "chaos.order=0", *INSULATED_Y,
                                             f"boundary.right={_convection(h, 20.0)}"])
    x = prob.particles.positions[:, 0]
    grad = -80.0 * h / (K + h * L)                # -k G = h (T(L/2) - T_inf), T(-L/2) = 100
    exact = 100.0 + grad * (x + L / 2)
    np.testing.assert_allclose(prob.operator.steady_state().ravel(), exact, rtol=0,
                               atol=1e-9 * 80.0)


def _biot_series(x, t, h, t0, t_inf, terms=60):
    """A slab |x| <= l cooled from both faces: θ/θ0 = Σ C_n exp(−λ_n² Fo) cos(λ_n x/l)."""
    l = L / 2
    bi = h * l / K
    fo = K / RHO_C * t / l**2
    out = np.zeros_like(x)
    for n in range(terms):
        lam = brentq(lambda z: z * math.tan(z) - bi, n * math.pi + 1e-12,
                     n * math.pi + math.pi / 2 - 1e-12)
        c = 4 * math.sin(lam) / (2 * lam + math.sin(2 * lam))
        out += c * math.exp(-lam * lam * fo) * np.cos(lam * x / l)
    return t_inf + (t0 - t_inf) * out


def test_a_convectively_cooled_slab_follows_the_biot_series_at_second_order():
    h, t0, t_inf = 2000.0, 100.0, 20.0            # Bi = 2, Fo = 0.31 at 60 s
    errs = []
    ns = (10, 20, 40)
    for n in ns:
        ds = sssph.run("paper-dirichlet", [
            f"domain.resolution={n}", "conductivity.std=0", "chaos.order=0", *INSULATED_Y,
            f"boundary.left={_convection(h, t_inf)}", f"boundary.right={_convection(h, t_inf)}",
            f"initial.temperature={t0}", "time.end=60", "time.output_interval=60"],
            progress=False).dataset
        x = ds["position"].values[:, 0]
        exact = _biot_series(x, 60.0, h, t0, t_inf)
        errs.append(float(np.abs(ds["mean"].values[-1] - exact).max()))
    slope = -np.polyfit(np.log(ns), np.log(errs), 1)[0]
    assert slope > 1.8, (errs, slope)


def test_a_random_ambient_temperature_gives_an_exactly_first_order_chaos():
    h, sigma = 500.0, 4.0
    common = ["domain.resolution=10", "conductivity.std=0", "time.end=30",
              "time.output_interval=10", *INSULATED_Y]
    ds = sssph.run("paper-dirichlet", common + [
        f"boundary.right={_convection(h, '{mean=20.0,std=%g}' % sigma)}"],
        progress=False).dataset
    # the response to a unit ambient temperature, every other input 0
    u = sssph.run("paper-dirichlet", common + [
        "chaos.order=0", "initial.temperature=0.0", "boundary.left.temperature=0.0",
        f"boundary.right={_convection(h, 1.0)}"], progress=False).dataset["mean"].values
    np.testing.assert_allclose(ds["std"].values, sigma * np.abs(u), rtol=1e-10,
                               atol=1e-12 * sigma)
    assert list(ds["variable"].values)[-1] == "boundary.right.ambient_temperature"


@pytest.mark.parametrize("table,key", [
    ("{type='convection', ambient_temperature=20.0}", "boundary.right.heat_transfer_coefficient"),
    ("{type='convection', heat_transfer_coefficient=10.0}", "boundary.right.ambient_temperature"),
    ("{type='convection', heat_transfer_coefficient=-1.0, ambient_temperature=20.0}",
     "boundary.right.heat_transfer_coefficient"),
    ("{type='convection', heat_transfer_coefficient=10.0, ambient_temperature=20.0, "
     "temperature=5.0}", "boundary.right.temperature"),
    ("{type='dirichlet', temperature=5.0, ambient_temperature=20.0}",
     "boundary.right.ambient_temperature"),
])
def test_bad_convection_tables_name_the_key(table, key):
    from sssph.config import load_case
    from sssph.errors import CaseError

    with pytest.raises(CaseError) as err:
        load_case("paper-dirichlet", [f"boundary.right={table}"])
    assert err.value.key == key


@pytest.mark.parametrize("distribution", ["uniform", "lognormal"])
def test_a_random_film_coefficient_matches_quadrature_of_exact_solves(distribution):
    """The film coefficient enters the lever c(h) = 2hd/(1 + hd/k̄) non-linearly: its
    projection on the germ's polynomials makes the Galerkin run converge to Gauss
    quadrature of deterministic runs, each with its own plain h (measured, uniform:
    5.1e-4, 8.9e-7 at p = 1, 2, then a floor 1.2e-6 of the lever's 17-term expansion;
    lognormal: 3.4e-3, 1.1e-5, 1.2e-6, 9.0e-7 at p = 1..4)."""
    from sssph.uq.variables import RandomScalar, germ_rule

    h, sd = 500.0, 100.0
    common = ["domain.resolution=10", "time.end=60", "time.output_interval=30",
              "conductivity.std=0", "time.dt=0.5", "method.workers=1", *INSULATED_Y]
    table = (f"{{type='convection',heat_transfer_coefficient={{mean={h},std={sd},"
             f"distribution='{distribution}'}},ambient_temperature=20.0}}")
    x, w = germ_rule(RandomScalar("h", h, sd, distribution).family, 12)
    hs = RandomScalar("h", h, sd, distribution).value(x)
    runs = np.array([sssph.run("paper-dirichlet", common + [
        "chaos.order=0", f"boundary.right={_convection(float(v), 20.0)}"],
        progress=False).dataset["mean"].values for v in hs])
    mean_ref = np.einsum("q,qtn->tn", w, runs)
    std_ref = np.sqrt(np.einsum("q,qtn->tn", w, (runs - mean_ref) ** 2))[-1]
    gaps = []
    for p in (1, 2, 3):
        ds = sssph.run("paper-dirichlet", common + [f"chaos.order={p}",
                                                    f"boundary.right={table}"],
                       progress=False).dataset
        gaps.append(float(np.abs(ds["std"].values[-1] - std_ref).max() / std_ref.max()))
    assert gaps[0] > 10 * gaps[1] and gaps[2] < 1e-5, gaps
    # collocation's samples see the same lever: its direct quadrature is the reference
    c = sssph.run("paper-dirichlet", common + ["chaos.order=3", "method.name=collocation",
                                               "method.level=12", f"boundary.right={table}"],
                  progress=False).dataset
    assert np.abs(c["quadrature_std"].values[-1] - std_ref).max() < 1e-5 * std_ref.max()
