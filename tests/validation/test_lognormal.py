"""A lognormal conductivity field (issue 15): its chaos to order 2p gives the Galerkin
matrices E[k Ψ_α Ψ_β] exactly, positive definite at any variance, and the Galerkin run
converges to a non-intrusive reference that never sees the chaos expansion: Gauss–Hermite
quadrature over ξ of deterministic solves with the exact field exp(μ_g + a(x) ξ)."""

import math

import numpy as np
import pytest

import sssph
from sssph.driver.problem import build_problem
from sssph.solvers.timestepping import get_integrator
from sssph.uq.randomfield.lognormal import lognormal_parameters

# nearly fully correlated (b = 10 m on a 0.1 m plate), one KL term, CoV 0.5
FIELD = ["domain.resolution=10", "time.end=30", "time.output_interval=15",
         "conductivity.distribution=lognormal", "conductivity.std=25.0",
         "conductivity.kl_terms=1", "conductivity.correlation_length=[10.0, 10.0]",
         "time.integrator=crank-nicolson", "time.dt=0.5"]


def test_the_expansion_gives_the_galerkin_matrices_exactly_and_definite():
    """Σ_γ κ_γ E[Ψ_γ Ψ_α Ψ_β] at a particle equals E[k Ψ_α Ψ_β] of the untruncated
    exponential, by 40-point Gauss–Hermite quadrature in each of M = 2 variables; at
    CoV 1 (refused for a Gaussian field) its eigenvalues are all positive."""
    prob = build_problem("paper-dirichlet", ["domain.resolution=8",
                                             "conductivity.distribution=lognormal",
                                             "conductivity.std=50.0", "conductivity.kl_terms=2",
                                             "conductivity.kl_cluster_tolerance=0",
                                             "chaos.order=2"])
    mu, _ = lognormal_parameters(50.0, 50.0)
    dense = prob.operator.cdata.dense                       # (K, P, P)
    x, w = np.polynomial.hermite_e.hermegauss(40)
    w = w / math.sqrt(2 * math.pi)
    X = np.array(np.meshgrid(x, x, indexing="ij")).reshape(2, -1).T
    W = np.outer(w, w).ravel()
    psi = prob.basis.evaluate(X)
    for i in (0, 17, prob.operator.n - 1):
        a = prob.kl_terms[i]
        k = np.exp(mu + X @ a)
        want = np.einsum("q,q,qa,qb->ab", W, k, psi, psi)
        got = np.einsum("k,kab->ab", prob.kappa[i], dense)
        np.testing.assert_allclose(got, want, rtol=1e-11, atol=1e-11 * np.abs(want).max())
        d = 1 / np.sqrt(prob.basis.norms)
        assert np.linalg.eigvalsh(got * d[:, None] * d[None, :]).min() > 0
    assert prob.operator.well_posedness().ok


def _reference(points=24):
    """Mean and std (n_out, N) by Gauss–Hermite quadrature of deterministic solves."""
    prob = build_problem("paper-dirichlet", FIELD + ["chaos.order=1"])
    case = prob.case
    mu, _ = lognormal_parameters(case.material.conductivity, case.conductivity.std)
    x, w = np.polynomial.hermite_e.hermegauss(points)
    w = w / math.sqrt(2 * math.pi)
    times = np.array([0.0, 15.0, 30.0])
    integ = get_integrator(case.time.integrator)
    runs = []
    for xq in x:
        op = prob.operator_for(np.exp(mu + prob.kl_terms[:, 0] * xq)[:, None])
        T0 = np.full((op.n, 1), 20.0)
        out = integ.integrate(op, T0, times, 0.5, tolerance=1e-12,
                              startup_steps=case.time.startup_steps)
        runs.append(out.snapshots[..., 0])
    runs = np.array(runs)                                   # (Q, n_out, N)
    mean = np.einsum("q,qtn->tn", w, runs)
    std = np.sqrt(np.einsum("q,qtn->tn", w, (runs - mean) ** 2))
    return mean, std


def test_galerkin_converges_to_the_quadrature_of_exact_fields():
    mean_ref, std_ref = _reference()
    gaps = []
    for p in (1, 2, 3, 4):
        ds = sssph.run("paper-dirichlet", FIELD + [f"chaos.order={p}", "time.tolerance=1e-12"],
                       progress=False).dataset
        gap_s = np.abs(ds["std"].values[-1] - std_ref[-1]).max() / std_ref[-1].max()
        gap_m = np.abs(ds["mean"].values[-1] - mean_ref[-1]).max() / std_ref[-1].max()
        gaps.append(max(gap_s, gap_m))
    assert gaps[3] < 0.01, gaps                              # the 1 % at order 4
    # measured 0.101, 0.017, 0.0023, 0.00070 (and 0.00019 at p = 5): geometric
    assert all(b < a / 3 for a, b in zip(gaps, gaps[1:])), gaps


def test_the_truncated_field_moments_are_written():
    ds = sssph.run("paper-dirichlet", FIELD + ["chaos.order=1"], progress=False).dataset
    mu, s = lognormal_parameters(50.0, 25.0)
    # b = 10 m: one term holds nearly all of ln k's variance, so the truncated field's
    # mean and std are close to (slightly below) 50 and 25
    a2 = ds["kl_terms"].values[:, 0] ** 2
    np.testing.assert_allclose(ds["conductivity_mean"].values, np.exp(mu + a2 / 2), rtol=1e-12)
    np.testing.assert_allclose(ds["conductivity_std"].values,
                               np.exp(mu + a2 / 2) * np.sqrt(np.expm1(a2)), rtol=1e-12)
    assert 49.0 < ds["conductivity_mean"].values.min() <= 50.0
    assert 23.0 < ds["conductivity_std"].values.min() <= 25.0
    assert ds.attrs["conductivity_distribution"] == "lognormal"


def test_collocation_samples_the_exact_field():
    """Collocation's direct quadrature of 12 Gauss–Hermite nodes is the reference's with
    the same nodes (independent solves with the exact field, not the sampling path)."""
    mean_ref, std_ref = _reference(12)
    ds = sssph.run("paper-dirichlet", FIELD + ["chaos.order=3", "method.name=collocation",
                                               "method.level=12", "method.workers=1",
                                               "time.tolerance=1e-12"], progress=False).dataset
    scale = std_ref[-1].max()
    assert np.abs(ds["quadrature_std"].values[-1] - std_ref[-1]).max() < 1e-8 * scale
    assert np.abs(ds["quadrature_mean"].values[-1] - mean_ref[-1]).max() < 1e-8 * scale


def test_monte_carlo_agrees_with_galerkin_within_its_standard_error():
    g = sssph.run("paper-dirichlet", FIELD + ["chaos.order=3"], progress=False).dataset
    mc = sssph.run("paper-dirichlet", FIELD + ["chaos.order=3", "method.name=monte-carlo",
                                               "method.samples=400", "method.seed=3",
                                               "method.workers=1"], progress=False).dataset
    g, mc = g.isel(time=-1), mc.isel(time=-1)
    assert float((np.abs(mc["std"] - g["std"]) / mc["std_stderr"]).max()) < 4.5
    assert float((np.abs(mc["mean"] - g["mean"]) / mc["mean_stderr"]).max()) < 4.5


# the combined case: a lognormal field, a uniform random heat flux and a Gaussian
# heat capacity (its non-diagonal mass)
COMBINED = ["domain.resolution=8", "time.end=30", "time.output_interval=15", "time.dt=0.5",
            "method.workers=1", "conductivity.distribution=lognormal",
            "conductivity.std=20.0", "conductivity.kl_terms=1",
            "boundary.left={type='neumann',heat_flux={mean=5e4,std=1e4,distribution='uniform'}}",
            "material.specific_heat={mean=490.0,std=49.0}"]


def test_combined_galerkin_and_collocation_approach_each_other_geometrically():
    gaps = []
    for p in (1, 2, 3, 4):
        g = sssph.run("paper-dirichlet", COMBINED + [f"chaos.order={p}"],
                      progress=False).dataset
        c = sssph.run("paper-dirichlet", COMBINED + [f"chaos.order={p}",
                                                     "method.name=collocation",
                                                     f"method.level={p + 3}"],
                      progress=False).dataset
        gaps.append(float(np.abs(g["std"].values[-1] - c["std"].values[-1]).max()
                          / c["std"].values[-1].max()))
    # measured 1.7e-2, 5.0e-4, 2.8e-5, 3.7e-6
    assert all(b < a / 5 for a, b in zip(gaps, gaps[1:])), gaps


def test_combined_monte_carlo_agrees_within_its_standard_error():
    g = sssph.run("paper-dirichlet", COMBINED + ["chaos.order=3"], progress=False).dataset
    mc = sssph.run("paper-dirichlet", COMBINED + ["chaos.order=3", "method.name=monte-carlo",
                                                  "method.samples=400", "method.seed=7"],
                   progress=False).dataset
    g, mc = g.isel(time=-1), mc.isel(time=-1)
    assert float((np.abs(mc["std"] - g["std"]) / mc["std_stderr"]).max()) < 4.5
    assert float((np.abs(mc["mean"] - g["mean"]) / mc["mean_stderr"]).max()) < 4.5
