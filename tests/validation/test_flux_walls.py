"""Heat-flux (Neumann) walls: second order at every particle, exact power in every mode.

The flux enters through the ghosts beyond the wall, T_g = T_src + 2 d q / k, with the
lever k (T_g - T_src) = 2 d q taken independent of k (sssph.sph.conduction.neumann_source).
The references are exact solutions (sssph.sph.analytic.heated_slab: 1-D Fourier series),
independent of the particle discretisation.
"""

import numpy as np
import pytest

from sssph.sph.analytic import heated_slab
from sssph.config import load_case
from sssph.driver.problem import build_problem
from sssph.driver.dispatch import run

K, RHO_C = 50.0, 7850.0 * 490.0
A = K / RHO_C
Q = 1.0e5
INSULATED = '{type="neumann", heat_flux=0.0}'


def _slab_case(extra=()):
    """Left edge heated with Q, right edge at 20 °C, top and bottom insulated."""
    return ["chaos.order=0", "conductivity.std=0",
            'boundary.right={type="dirichlet", temperature=20.0}',
            f"boundary.top={INSULATED}", f"boundary.bottom={INSULATED}", *extra]


@pytest.mark.parametrize("size", [(0.1, 0.1), (0.1, 0.07)])
@pytest.mark.parametrize("res", [10, 20, 40])
def test_linear_profile_is_an_exact_discrete_steady_state(res, size):
    """T = 20 + q (L/2 - x) / k solves the discrete steady problem at every particle,
    the row next to the heated wall included (before: that row was 0.108 q dx / k too
    cold, -2.15 K at resolution 10). dx != dy is covered by size (0.1, 0.07)."""
    prob = build_problem("paper-neumann", _slab_case(
        [f"domain.resolution={res}", f"domain.size={list(size)}"]))
    T = prob.operator.steady_state()[:, 0]
    x = prob.particles.positions[:, 0]
    exact = 20.0 + Q / K * (size[0] / 2 - x)
    np.testing.assert_allclose(T, exact, rtol=0, atol=2e-15 * Q / K * size[0] * res**2)


def _max_error(overrides, exact, res):
    r = run("paper-neumann", [f"domain.resolution={res}", *overrides], progress=False)
    ds = r.dataset
    pos = ds["position"].values
    return max(float(np.abs(ds["mean"].sel(time=t).values - exact(pos, t)).max())
               for t in ds["time"].values[1:])


@pytest.mark.parametrize("setup", ["one flux edge", "two flux edges"])
def test_heated_plate_converges_at_second_order_in_the_max_norm(setup):
    """Transient heated plate against the exact series, max norm over all particles and
    the output times 15..60 s: observed order >= 1.8 (measured 1.99; before 0.96, with
    0.26 K at resolution 80 in the row next to the wall). 'two flux edges' heats the left
    and bottom edges of an otherwise insulated plate: the exact solution is the sum of
    two slabs, and the corner ghosts carry both levers."""
    if setup == "one flux edge":
        overrides = _slab_case()

        def exact(p, t):
            return 20.0 + heated_slab(p[:, 0] + 0.05, t, 0.1, K, A, Q, "dirichlet")
    else:
        q2 = 4.0e4
        overrides = ["chaos.order=0", "conductivity.std=0", f"boundary.right={INSULATED}",
                     f"boundary.top={INSULATED}",
                     f'boundary.bottom={{type="neumann", heat_flux={q2}}}']

        def exact(p, t):
            return (20.0 + heated_slab(p[:, 0] + 0.05, t, 0.1, K, A, Q, "insulated")
                    + heated_slab(p[:, 1] + 0.05, t, 0.1, K, A, q2, "insulated"))
    res = np.array([20, 40, 80])
    err = np.array([_max_error(overrides, exact, n) for n in res])
    order = -np.polyfit(np.log(res), np.log(err), 1)[0]
    assert order >= 1.8, (err, order)
    assert err[-1] < 0.01, err


def test_series_reference_is_consistent():
    """The reference itself: zero at t -> 0, the flux at the face, the steady limit."""
    x = np.linspace(0.0, 0.1, 11)
    for far in ("dirichlet", "insulated"):
        u0 = heated_slab(x[1:], 1e-12, 0.1, K, A, Q, far, n_max=20000)
        np.testing.assert_allclose(u0, 0.0, atol=1e-6)
        eps = 1e-7
        du = (heated_slab(np.array([eps]), 30.0, 0.1, K, A, Q, far)
              - heated_slab(np.array([0.0]), 30.0, 0.1, K, A, Q, far)) / eps
        np.testing.assert_allclose(-K * du, Q, rtol=2e-3)
    far_end = heated_slab(np.array([0.1]), 30.0, 0.1, K, A, Q, "dirichlet")
    np.testing.assert_allclose(far_end, 0.0, atol=1e-12)
    # insulated slab: the mean rise is the heat q t / (rho c L)
    xm = (np.arange(2000) + 0.5) / 2000 * 0.1
    mean = heated_slab(xm, 30.0, 0.1, K, A, Q, "insulated").mean()
    np.testing.assert_allclose(mean, Q * 30.0 / (RHO_C * 0.1), rtol=1e-6)


@pytest.mark.parametrize("overrides", [
    [f"boundary.top={INSULATED}", f"boundary.bottom={INSULATED}"],
    ["domain.size=[0.1, 0.07]", "domain.resolution=24", f"boundary.top={INSULATED}",
     f"boundary.bottom={INSULATED}"],                            # dx != dy
    ['boundary.bottom={type="neumann", heat_flux=3.0e4}', "domain.smoothing_ratio=2.0",
     f"boundary.top={INSULATED}", f"boundary.right={INSULATED}"],
], ids=["insulated-corners", "dx-ne-dy", "two-edges-h2"])
def test_power_is_exactly_q_times_length_in_every_mode(overrides):
    """sum_i V_i s_i = sum of q l over the flux edges (per unit depth), to round-off; in
    a stochastic run (P = 21) the flux's share of the Galerkin source (the source minus
    that of the same case without flux) is that power in the mean and 0 in every other
    chaos mode: the flux is deterministic."""
    case = load_case("paper-neumann", ["domain.resolution=20", *overrides])
    prob = build_problem(case)
    lx, ly = case.domain.size
    power, cold = 0.0, []
    for side, length in (("left", ly), ("right", ly), ("bottom", lx), ("top", lx)):
        b = case.boundary.side(side)
        if b.type == "neumann":
            power += (b.heat_flux or 0.0) * length
            cold.append(f"boundary.{side}={INSULATED}")
    v = prob.particles.volumes
    np.testing.assert_allclose(v @ prob.flux_source, power, rtol=1e-13)
    no_flux = build_problem(load_case("paper-neumann", ["domain.resolution=20", *overrides,
                                                        *cold]))
    assert prob.operator.P == 21
    modes = v @ (prob.operator.source - no_flux.operator.source)
    np.testing.assert_allclose(modes[0], power, rtol=1e-13)
    np.testing.assert_allclose(modes[1:], 0.0, atol=1e-13 * power)


def test_cold_corners_take_the_image_sink_at_first_order():
    """paper-neumann (cold edges meet the heated one): the corner ghosts carry the image
    of the flux across the cold edges, so the source sums to q l minus a part that
    vanishes at first order in dx (0.49 q dx per corner, measured -4.9 % of q l at
    resolution 20 and -1.97 % at 50), while the temperature is second order mid-edge."""
    deficits = []
    for res in (20, 40, 80):
        prob = build_problem("paper-neumann", [f"domain.resolution={res}", "chaos.order=0",
                                               "conductivity.std=0"])
        deficits.append(1.0 - prob.particles.volumes @ prob.flux_source / (Q * 0.1))
    d = np.array(deficits) * np.array([20, 40, 80])       # deficit / (dx / l)
    assert np.all(d > 0.9) and np.ptp(d) < 0.01 * d.mean(), d


def test_uncorrected_flux_keeps_the_linear_profile_exact():
    """Without the Laplacian correction the lever still continues a linear profile
    exactly (the operator is exact for linear fields); the power then carries the
    uncorrected operator's normalisation error, the documented 1.6e-4 at h/dx = 1.3."""
    prob = build_problem("paper-neumann", _slab_case(
        ["domain.resolution=20", "sph.laplacian_correction=false"]))
    T = prob.operator.steady_state()[:, 0]
    x = prob.particles.positions[:, 0]
    np.testing.assert_allclose(T, 20.0 + Q / K * (0.05 - x), rtol=0, atol=1e-9)
    rel = prob.particles.volumes @ prob.flux_source / (Q * 0.1) - 1.0
    assert 1e-4 < abs(rel) < 2e-4, rel
