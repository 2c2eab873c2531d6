"""The intrusive stochastic Galerkin solver against independent references."""

import numpy as np
import pytest
import scipy.linalg as sla

from sssph.config import load_case
from sssph.errors import IllPosedError
from sssph.solvers.timestepping import get_integrator
from sssph.uq.quadrature import pseudo_spectral, tensor_gauss_hermite
from sssph.driver.batches import solve_samples
from sssph.driver.checks import check_well_posed
from sssph.driver.problem import build_problem
from sssph.driver.schedule import output_times, time_step
from sssph.driver.dispatch import run

RES = ["domain.resolution=16"]


def _scaled_time_solution(prob):
    """Exact-in-time semi-discrete SPH solution of the deterministic problem with the
    mean conductivity, T(t) = T_s + exp(A t)(T_0 - T_s), via the eigen-decomposition
    of the symmetrised operator. Returns a function t -> (N,)."""
    op = prob.operator
    L0 = op.mean_matrix().toarray()                          # mean conductivity k̄
    b0 = op.source[:, 0]
    rho_c = prob.case.material.density * prob.case.material.specific_heat
    A = L0 / rho_c
    Ts = np.linalg.solve(L0, -b0)
    d = np.sqrt(prob.particles.volumes)
    S = (d[:, None] * A) / d[None, :]
    lam, Q = sla.eigh(0.5 * (S + S.T))
    c0 = Q.T @ (d * (prob.case.initial.temperature - Ts))

    def at(t):
        return Ts + (Q @ (np.exp(lam * t) * c0)) / d

    return at


def test_fully_correlated_conductivity_is_a_time_rescaling():
    """One KL term with correlation length >> L makes k = k̄(1 + cov ξ) uniform in space,
    so T(x, t, ξ) = T_det(x, t (1 + cov ξ)). Mean and std of the Galerkin run agree with
    that exact solution averaged over ξ (Gauss–Hermite, 60 nodes)."""
    case = load_case("paper-dirichlet", RES + [
        "conductivity.kl_terms=1", "conductivity.correlation_length=[1000.0, 1000.0]",
        "chaos.order=6", "time.courant=0.02"])
    r = run(case, progress=False)
    prob = build_problem(case)
    term = prob.kappa[:, 1]
    assert np.ptp(term) < 1e-4 * term.mean()                 # uniform to 1e-4
    cov = float(term.mean()) / case.material.conductivity
    at = _scaled_time_solution(prob)
    x, w = np.polynomial.hermite_e.hermegauss(60)
    w = w / np.sqrt(2 * np.pi)
    for it, t in enumerate(r.dataset["time"].values[1:], start=1):
        vals = np.array([at(t * (1 + cov * xi)) for xi in x])          # (q, N)
        mean = w @ vals
        std = np.sqrt(w @ (vals - mean) ** 2)
        m_g = r.dataset["mean"].values[it]
        s_g = r.dataset["std"].values[it]
        assert np.abs(m_g - mean).max() < 2e-4 * 80, (t, np.abs(m_g - mean).max())
        assert np.abs(s_g - std).max() < 2e-3 * std.max(), (t, np.abs(s_g - std).max())


def _galerkin_and_nisp(order, nodes=8):
    case = load_case("paper-dirichlet", RES + [
        "conductivity.kl_terms=2", "conductivity.kl_cluster_tolerance=0",  # half a pair
        f"chaos.order={order}", "time.end=30",
        "time.output_interval=15"])
    prob = build_problem(case)
    dt = time_step(prob)
    times = output_times(case)
    T0 = np.zeros((prob.operator.n, prob.operator.P))
    T0[:, 0] = case.initial.temperature
    gal = get_integrator("predictor-corrector").integrate(prob.operator, T0, times, dt)
    xi, w = tensor_gauss_hermite(2, nodes)
    batch = solve_samples(prob.operator, xi, times, dt, case.initial.temperature)
    nisp = pseudo_spectral(batch.values, xi, w, prob.basis)            # (t, N, P)
    return prob, gal.snapshots, nisp


def test_galerkin_agrees_with_pseudo_spectral_projection():
    """Same particles, operators and time step; tensor Gauss–Hermite nodes (8 x 8).
    The relative gap in mean and std shrinks with the order and is below 1e-6 at
    order 4 for a CoV of 0.1, M = 2 (measured: std gap 5.0e-3, 1.3e-4, 3.2e-6, 9.3e-8 at
    orders 1-4; mean gap 4.6e-6 ... 2.6e-11)."""
    gaps_mean, gaps_std = [], []
    for order in (1, 2, 3, 4):
        prob, g, n = _galerkin_and_nisp(order)
        norms = prob.basis.norms
        mg, sg = g[..., 0], np.sqrt((g[..., 1:] ** 2 * norms[1:]).sum(-1))
        mn, sn = n[..., 0], np.sqrt((n[..., 1:] ** 2 * norms[1:]).sum(-1))
        gaps_mean.append(np.abs(mg - mn).max() / np.abs(mn).max())
        gaps_std.append(np.abs(sg - sn).max() / np.abs(sn).max())
    assert all(b < a for a, b in zip(gaps_mean, gaps_mean[1:])), gaps_mean
    assert all(b < a for a, b in zip(gaps_std, gaps_std[1:])), gaps_std
    assert gaps_mean[-1] < 1e-6, gaps_mean
    assert gaps_std[-1] < 1e-6, gaps_std


def _insulated(extra=()):
    sides = [f'boundary.{s}={{type="neumann", heat_flux=0.0}}' for s in
             ("left", "right", "bottom", "top")]
    return load_case("paper-dirichlet", RES + sides + list(extra))


def test_each_chaos_mode_conserves_energy_on_an_insulated_plate():
    prob = build_problem(_insulated())
    op = prob.operator
    rng = np.random.default_rng(5)
    T = rng.standard_normal((op.n, op.P))
    per_mode = op.volumes @ op.rhs(T)
    scale = op.volumes @ np.abs(op.rhs(T))
    assert np.all(np.abs(per_mode) < 1e-12 * scale.max())
    out = get_integrator("predictor-corrector").integrate(op, T, np.array([0.0, 5.0, 10.0]),
                                                          time_step(prob))
    heat = np.einsum("tnp,n->tp", out.snapshots, op.volumes)
    np.testing.assert_allclose(heat, np.broadcast_to(heat[0], heat.shape),
                               atol=1e-12 * np.abs(heat).max())


def test_vanishing_cov_gives_the_deterministic_mean():
    det = run("paper-dirichlet", RES + ["chaos.order=0", "time.dt=0.05"], progress=False)
    sto = run("paper-dirichlet", RES + ["conductivity.std=1e-6", "time.dt=0.05"],
              progress=False)
    np.testing.assert_allclose(sto.dataset["mean"].values, det.dataset["mean"].values,
                               rtol=1e-12, atol=1e-10)
    assert float(sto.dataset["std"].max()) < 1e-5


def test_integrators_agree_and_crank_nicolson_is_second_order():
    """Predictor-corrector and Crank-Nicolson converge to the same solution, both at
    second order in dt (stochastic default case, all chaos coefficients, t = 30 s)."""
    base = RES + ["time.end=30", "time.output_interval=30"]

    def final(*extra):
        return run("paper-dirichlet", base + list(extra),
                   progress=False).dataset["coefficients"].values[-1]

    ref = final("time.integrator=crank-nicolson", "time.dt=0.025")
    pc = [np.abs(final(f"time.courant={c}") - ref).max() for c in (0.1, 0.05)]
    assert pc[1] < 1e-3 and 3.5 < pc[0] / pc[1] < 4.5, pc
    dts = np.array([2.0, 1.0, 0.5, 0.25])
    errs = [np.abs(final("time.integrator=crank-nicolson", f"time.dt={dt}") - ref).max()
            for dt in dts]
    slope = np.polyfit(np.log(dts), np.log(errs), 1)[0]
    assert slope > 1.9, (errs, slope)


def test_crank_nicolson_steps_far_above_the_explicit_limit_and_records_iterations():
    explicit = time_step(build_problem(load_case("paper-dirichlet", RES)))
    dt = 5.0
    assert dt > 10 * explicit
    cn = run("paper-dirichlet", RES + ["time.integrator=crank-nicolson", f"time.dt={dt}"],
             progress=False).dataset
    pc = run("paper-dirichlet", RES, progress=False).dataset
    # stable (bounded by the boundary values) and, at t = 60 s, close to the explicit run
    assert float(cn["mean"].min()) >= 20.0 - 1e-9 and float(cn["mean"].max()) <= 100.0
    final = dict(time=-1)
    assert float(np.abs(cn["mean"].isel(final) - pc["mean"].isel(final)).max()) < 0.1
    assert float(np.abs(cn["std"].isel(final) - pc["std"].isel(final)).max()) < 0.01
    it = cn["cg_iterations"].values
    assert it.size == cn.attrs["n_steps"] + 2          # 4 half steps replace 2 steps
    assert 1 <= it.min() and it.max() <= 30


def test_ill_posed_case_is_refused_with_a_useful_message():
    case = load_case("paper-dirichlet", RES + ["conductivity.std=25", "chaos.order=4"])
    with pytest.raises(IllPosedError) as info:
        check_well_posed(build_problem(case))
    msg = str(info.value)
    assert "smallest Galerkin conductivity" in msg and "x =" in msg
    assert "conductivity.std" in msg and "\n" not in msg
    with pytest.raises(IllPosedError):
        run(case, progress=False)


def test_explicit_dt_uses_the_galerkin_bound_and_is_stable():
    prob = build_problem(load_case("paper-dirichlet", RES))
    op = prob.operator
    wp = op.well_posedness()
    det = build_problem(load_case("paper-dirichlet", RES + ["chaos.order=0"]))
    assert time_step(prob) < time_step(det) * 50.0 / wp.maximum * 1.0000001
    assert time_step(prob) * op.spectral_radius() < 2.0
