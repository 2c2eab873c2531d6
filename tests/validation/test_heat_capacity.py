"""A random heat capacity (issue 15): the Galerkin mass E[ρc Ψ_α Ψ_β] is not diagonal in
the modes; the run goes through the change of variables T = U Qᵀ that makes it so
(:meth:`sssph.operator.stochastic.StochasticModel.heat_capacity_transform`). With a deterministic
conductivity and a uniform ρc the solution is a time rescaling of the deterministic one,
T(x, t; ξ) = T_det(x, t ρc̄/ρc(ξ)): the reference is Gauss quadrature over ξ of
independent deterministic runs, each with its own plain number for the specific heat."""

import math

import numpy as np
import pytest

import sssph

BASE = ["domain.resolution=10", "time.end=30", "time.output_interval=15",
        "conductivity.std=0", "time.integrator=crank-nicolson", "time.dt=0.25",
        "time.tolerance=1e-12"]


def _reference(distribution, mean, std, points=20):
    if distribution == "uniform":
        x, w = np.polynomial.legendre.leggauss(points)
        values, w = mean + math.sqrt(3) * std * x, w / 2
    else:
        x, w = np.polynomial.hermite_e.hermegauss(points)
        w = w / math.sqrt(2 * math.pi)
        if distribution == "gaussian":
            values = mean + std * x
        else:
            s2 = math.log1p((std / mean) ** 2)
            values = np.exp(math.log(mean) - s2 / 2 + math.sqrt(s2) * x)
    runs = np.array([sssph.run("paper-dirichlet", BASE + ["chaos.order=0",
                                                          f"material.specific_heat={float(v)!r}"],
                               progress=False).dataset["mean"].values for v in values])
    mean_ref = np.einsum("q,qtn->tn", w, runs)
    std_ref = np.sqrt(np.einsum("q,qtn->tn", w, (runs - mean_ref) ** 2))
    return mean_ref, std_ref


@pytest.mark.parametrize("distribution,std", [("gaussian", 49.0), ("uniform", 98.0),
                                              ("lognormal", 147.0)])
def test_a_random_heat_capacity_is_a_time_rescaling(distribution, std):
    mean_ref, std_ref = _reference(distribution, 490.0, std)
    key = f"material.specific_heat={{mean=490.0,std={std},distribution='{distribution}'}}"
    gaps = []
    for p in (1, 2, 3, 4):
        ds = sssph.run("paper-dirichlet", BASE + [f"chaos.order={p}", key],
                       progress=False).dataset
        scale = std_ref[-1].max()
        gaps.append(max(np.abs(ds["std"].values[-1] - std_ref[-1]).max(),
                        np.abs(ds["mean"].values[-1] - mean_ref[-1]).max()) / scale)
    # measured at p = 1..4: gaussian 1.2e-2 .. 9.6e-7, uniform 1.9e-2 .. 6.9e-7,
    # lognormal (CoV 0.3) 3.3e-2 .. 8.2e-5
    assert gaps[-1] < 0.01, gaps                    # the 1 % at order 4
    assert all(b < a / 2 for a, b in zip(gaps, gaps[1:])), gaps


@pytest.mark.parametrize("integrator", ["predictor-corrector", "crank-nicolson"])
def test_collocation_and_monte_carlo_take_the_random_heat_capacity(integrator):
    """With a random conductivity too: each sample has its own ρc (a diagonal change of
    variables); collocation at level p + 2 agrees to 1e-5 (measured 5.0e-6), Monte
    Carlo within 4.5 standard errors."""
    common = ["domain.resolution=10", "time.end=30", "time.output_interval=15",
              "conductivity.std=5.0", "conductivity.kl_terms=1", "chaos.order=3",
              "method.workers=1", "time.dt=0.25", f"time.integrator={integrator}",
              "material.specific_heat={mean=490.0,std=49.0}"]
    g = sssph.run("paper-dirichlet", common, progress=False).dataset.isel(time=-1)
    c = sssph.run("paper-dirichlet", common + ["method.name=collocation", "method.level=5"],
                  progress=False).dataset.isel(time=-1)
    mc = sssph.run("paper-dirichlet", common + ["method.name=monte-carlo",
                                                "method.samples=300"],
                   progress=False).dataset.isel(time=-1)
    assert float(np.abs(c["std"] - g["std"]).max() / g["std"].max()) < 1e-5
    assert float((np.abs(mc["std"] - g["std"]) / mc["std_stderr"]).max()) < 4.5


def test_a_too_wide_gaussian_heat_capacity_is_refused_naming_the_key():
    from sssph.driver.problem import build_problem
    from sssph.errors import CaseError

    with pytest.raises(CaseError) as err:
        build_problem("paper-dirichlet", BASE + [
            "chaos.order=4", "material.density={mean=7850.0,std=4000.0}"])
    assert err.value.key == "material.density"


def _plain_quadrature(case, keys, points=20):
    """Mean and std at the last output of plain deterministic runs, one per Gauss–Hermite
    node of a Gaussian specific heat 490 ± 49 (the problem is linear and time-invariant
    in T for each c, so the quadrature is exact to the order of the rule)."""
    x, w = np.polynomial.hermite_e.hermegauss(points)
    w = w / w.sum()
    runs = np.array([sssph.run(case, keys + ["chaos.order=0",
                                             f"material.specific_heat={490.0 + 49.0 * float(v)!r}"],
                               progress=False).dataset["mean"].values[-1] for v in x])
    mean = w @ runs
    return mean, np.sqrt(w @ (runs - mean) ** 2)


def _convection_walls(h):
    return [f'boundary.left={{type="convection",heat_transfer_coefficient={h},'
            f'ambient_temperature=100.0}}',
            f'boundary.right={{type="convection",heat_transfer_coefficient={h},'
            f'ambient_temperature=20.0}}',
            'boundary.top={type="neumann",heat_flux=0.0}',
            'boundary.bottom={type="neumann",heat_flux=0.0}']


@pytest.mark.parametrize("extra", [
    _convection_walls(500.0),
    _convection_walls(20000.0),
    # the artificial diffusion: with the default signal velocity its coefficient
    # α k̄/L does not depend on c, with a given one it is ρc α v_sig
    _convection_walls(500.0)[:1] + _convection_walls(500.0)[2:]
    + ["sph.artificial_diffusion=1.0"],
    _convection_walls(500.0)[:1] + _convection_walls(500.0)[2:]
    + ["sph.artificial_diffusion=1.0", "sph.signal_velocity=1e-4"],
], ids=["convection-500", "convection-20000", "diffusion", "diffusion-signal-velocity"])
def test_a_random_heat_capacity_with_terms_that_do_not_scale_with_it(extra):
    """Issue 26, item 1: convection levers and the artificial diffusion act on the state
    through a coefficient that is not the random ρc; in the variables U of T = U Qᵀ they
    couple through Qᵀ D Q (for a sample, ρc̄/ρc_s), not D. Before the fix the std was off
    by 0.636 of the largest std (h = 500) and a collocation sample left the maximum
    principle at h = 20 000. Measured against 20-point quadrature of plain runs
    (convection h = 500): Galerkin p = 3, 4, 5: 7.1e-5, 1.03e-5, 1.5e-6 (geometric: the
    chaos truncation), collocation level 6: 3.2e-6; h = 20 000: p = 5 below 1e-6."""
    keys = BASE[:2] + ["time.output_interval=30"] + BASE[3:] + extra
    mean_ref, std_ref = _plain_quadrature("paper-dirichlet", keys)
    scale = std_ref.max()
    key = "material.specific_heat={mean=490.0,std=49.0}"
    gaps = []
    for p in (3, 4, 5):
        ds = sssph.run("paper-dirichlet", keys + [key, f"chaos.order={p}"],
                       progress=False).dataset
        gaps.append(float(np.abs(ds["std"].values[-1] - std_ref).max() / scale))
        assert float(np.abs(ds["mean"].values[-1] - mean_ref).max()) < 1e-3 * scale
    assert gaps[1] < 2e-5 and gaps[2] < 3e-6, gaps
    assert gaps[2] < gaps[1] / 3 < gaps[0] / 9, gaps
    # collocation: every sample its own ρc (and the guard checks each sample)
    c = sssph.run("paper-dirichlet", keys + [key, "chaos.order=4", "method.name=collocation",
                                            "method.level=6", "method.workers=1"],
                  progress=False).dataset
    assert float(np.abs(c["std"].values[-1] - std_ref).max() / scale) < 1e-5
