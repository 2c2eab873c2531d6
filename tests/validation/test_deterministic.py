"""Deterministic SPH conduction against exact solutions: convergence, energy, steady state."""

import numpy as np
import pytest

from sssph.sph.analytic import hot_edge_plate
from sssph.config import load_case
from sssph.driver.problem import build_problem
from sssph.driver.dispatch import run

A = 50.0 / (7850.0 * 490.0)       # thermal diffusivity of the paper cases [m^2/s]


def _far_field_error(res):
    r = run("paper-dirichlet", ["chaos.order=0", f"domain.resolution={res}"], progress=False)
    pos = r.dataset["position"].values
    exact = hot_edge_plate(pos, 60.0, (0.1, 0.1), A, 100.0, 20.0)
    far = np.all(np.abs(pos) <= 0.04 + 1e-12, axis=1)          # >= 10 % of L from each edge
    T = r.dataset["mean"].isel(time=-1).values
    return float(np.sqrt(np.mean((T[far] - exact[far]) ** 2)))


def test_far_field_converges_at_second_order():
    """paper-dirichlet, chaos.order = 0, t = 60 s: observed order >= 1.8 over
    resolutions 25, 50, 100 and RMS error <= 0.01 K at 100."""
    res = np.array([25, 50, 100])
    err = np.array([_far_field_error(n) for n in res])
    order = -np.polyfit(np.log(res), np.log(err), 1)[0]
    assert order >= 1.8, (err, order)
    assert err[-1] <= 0.01, err


def test_exact_series_is_consistent():
    """The reference itself: converged in the far field, right edge values, symmetric."""
    g = np.linspace(-0.04, 0.04, 9)
    far = np.stack(np.meshgrid(g, g), axis=-1).reshape(-1, 2)
    a = hot_edge_plate(far, 60.0, (0.1, 0.1), A, 100.0, 20.0, n_max=4001)
    b = hot_edge_plate(far, 60.0, (0.1, 0.1), A, 100.0, 20.0, n_max=1001)
    np.testing.assert_allclose(a, b, atol=1e-10)
    mirrored = hot_edge_plate(far * [1, -1], 60.0, (0.1, 0.1), A, 100.0, 20.0)
    np.testing.assert_allclose(a, mirrored, atol=1e-10)
    y = np.linspace(-0.03, 0.03, 5)
    edge = hot_edge_plate(np.column_stack([np.full_like(y, -0.05), y]), 60.0, (0.1, 0.1), A,
                          100.0, 20.0)
    np.testing.assert_allclose(edge, 100.0, atol=0.02)
    right = hot_edge_plate(np.column_stack([np.full_like(y, 0.05), y]), 60.0, (0.1, 0.1), A,
                           100.0, 20.0)
    np.testing.assert_allclose(right, 20.0, atol=1e-9)


def _insulate_all_but_left(extra=()):
    return [f'boundary.{s}={{type="neumann", heat_flux=0.0}}' for s in ("right", "bottom", "top")] \
        + list(extra)


def test_neumann_plate_gains_exactly_the_imposed_power():
    """paper-neumann with the other edges insulated: d/dt Σ ρ c V T = q * edge length
    (per unit depth), to round-off, at every output time."""
    case = load_case("paper-neumann", _insulate_all_but_left(
        ["domain.resolution=20", "chaos.order=0", "time.end=30", "time.output_interval=10"]))
    r = run(case, progress=False)
    ds = r.dataset
    rho_c = 7850.0 * 490.0
    heat = rho_c * (ds["mean"] * ds["volume"]).sum("particle").values      # J/m
    power = np.diff(heat) / np.diff(ds["time"].values)
    np.testing.assert_allclose(power, 1.0e5 * 0.1, rtol=1e-10)


def test_insulated_plate_keeps_its_heat():
    sides = [f'boundary.{s}={{type="neumann", heat_flux=0.0}}' for s in
             ("left", "right", "bottom", "top")]
    case = load_case("paper-dirichlet", [*sides, "domain.resolution=16", "chaos.order=0",
                                         "time.end=20", "time.output_interval=10"])
    prob = build_problem(case)
    x = prob.particles.positions
    T0 = (20.0 + 60.0 * np.exp(-((x[:, 0] + 0.02) ** 2 + x[:, 1] ** 2) / 2e-4))[:, None]
    from sssph.solvers.timestepping import get_integrator
    out = get_integrator("predictor-corrector").integrate(
        prob.operator, T0, np.array([0.0, 10.0, 20.0]), 0.05)
    heat = np.einsum("tn,n->t", out.snapshots[..., 0], prob.particles.volumes)
    np.testing.assert_allclose(heat, heat[0], rtol=1e-13)
    assert out.snapshots[-1, :, 0].std() < 0.5 * out.snapshots[0, :, 0].std()   # it diffused


@pytest.mark.parametrize("res", [16, 32])
def test_steady_centre_is_forty_degrees(res):
    """Superposing the four rotations of the hot-edge plate gives 100 everywhere, so
    the steady centre is 20 + 80/4 = 40 °C; on the lattice the error is second order."""
    prob = build_problem(load_case("paper-dirichlet", ["chaos.order=0",
                                                       f"domain.resolution={res}"]))
    T = prob.operator.steady_state()[:, 0]
    centre = np.linalg.norm(prob.particles.positions, axis=1)
    near = centre < 0.75 * prob.particles.spacing[0]     # the 4 particles around the centre
    assert near.sum() == 4
    assert abs(T[near].mean() - 40.0) < 0.02


def test_time_integration_reaches_the_steady_state():
    case = load_case("paper-dirichlet", ["chaos.order=0", "domain.resolution=16",
                                         "time.end=3000", "time.output_interval=1000",
                                         "time.integrator=crank-nicolson", "time.dt=20"])
    r = run(case, progress=False)
    prob = build_problem(case)
    steady = prob.operator.steady_state()[:, 0]
    T = r.dataset["mean"].values
    assert np.abs(T[-1] - steady).max() < 1e-6 * 80
    centre = np.linalg.norm(r.dataset["position"].values, axis=1) < 0.75 * 0.1 / 16
    assert centre.sum() == 4
    assert abs(T[-1][centre].mean() - 40.0) < 0.05


def test_artificial_diffusion_is_a_first_order_error():
    """sph.artificial_diffusion adds an O(h) diffusion: with α_u = 1 the far-field error
    converges at first order (and is larger than without it)."""
    res = np.array([20, 40, 80])
    errs = []
    for n in res:
        r = run("paper-dirichlet", ["chaos.order=0", f"domain.resolution={n}",
                                    "sph.artificial_diffusion=1.0"], progress=False)
        pos = r.dataset["position"].values
        far = np.all(np.abs(pos) <= 0.04 + 1e-12, axis=1)
        exact = hot_edge_plate(pos, 60.0, (0.1, 0.1), A, 100.0, 20.0)
        errs.append(np.sqrt(np.mean((r.dataset["mean"].values[-1][far] - exact[far]) ** 2)))
    order = -np.polyfit(np.log(res), np.log(errs), 1)[0]
    assert 0.8 < order < 1.3, (errs, order)
    assert errs[-1] > 0.01       # without it: 0.0037 K at resolution 80
