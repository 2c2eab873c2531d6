r"""Batches of deterministic samples on the Galerkin operator: the non-intrusive methods'
unit of work.

A sample ξ is one deterministic conductivity field :math:`k = \kappa_0 + \sum_m
\kappa_m \xi_m`, i.e. the Galerkin system with P = 1. A batch of S samples is solved at
once as an (N, S) state with the diagonal coupling c[k, s, s] = ξ_{s,k}
(:meth:`~sssph.operator.coupling.ModeCoupling.batch`), so the fused operator makes one
pass over the pairs for the whole batch and the pair data are built once;
:func:`solve_batch` reduces a batch to the sufficient statistics of
:mod:`sssph.uq.statistics`.
"""

from __future__ import annotations

import dataclasses
import math
import time as _time
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np
from numpy.typing import NDArray

from sssph.operator.coupling import ModeCoupling
from sssph.operator.galerkin import GalerkinOperator
from sssph.solvers.timestepping import get_integrator, step_counts
from sssph.uq.statistics import BatchStats, batch_statistics
from sssph.operator.stochastic import StochasticModel

__all__ = ["SampleBatch", "batch_operator", "field_operator", "sample_fields",
           "sample_operator", "sample_dt",
           "solve_samples",
           "sample_conductivity_range", "SamplingSetup", "solve_batch", "default_batch_size",
           "sampling_dt"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class SampleBatch:
    """Deterministic solutions of a batch of samples.

    xi : (S, M) sample points; values : (n_out, N, S) temperatures [°C];
    iterations : Krylov iterations per implicit step (empty for explicit schemes).
    """

    xi: FloatArray
    values: FloatArray
    iterations: NDArray[np.int64]


def batch_operator(op: GalerkinOperator, xi: FloatArray,
                   modes: FloatArray | None = None) -> GalerkinOperator:
    """The operator of S deterministic runs at the KL germs ``xi`` (S, M), sharing
    the pair data of ``op`` (whose conductivity terms are (N, M+1)), with the random
    source inputs' values ``modes`` (R, S) (:meth:`StochasticModel.sample_source_modes`;
    None: at their means)."""
    xi = np.atleast_2d(np.asarray(xi, np.float64))
    if xi.shape[1] != op.kappa.shape[1] - 1:
        raise ValueError(f"samples have {xi.shape[1]} variables, the conductivity has "
                         f"{op.kappa.shape[1] - 1} KL terms")
    return op.with_coupling(ModeCoupling.batch(xi).with_inputs(modes))


def sample_fields(log_kappa: FloatArray, xi: FloatArray) -> FloatArray:
    r"""(N, S) lognormal conductivities :math:`k_s = \exp(\mu_g + \sum_m a_m \xi_{s,m})`
    at the particles, from ``log_kappa`` (N, M+1) = [μ_g, a_1, …, a_M] of ln k and the
    KL germs ``xi`` (S, M)."""
    xi = np.atleast_2d(np.asarray(xi, np.float64))
    full = np.column_stack([np.ones(xi.shape[0]), xi])
    return np.exp(np.asarray(log_kappa, np.float64) @ full.T)


def field_operator(op: GalerkinOperator, fields: FloatArray,
                   modes: FloatArray | None = None) -> GalerkinOperator:
    """The operator of S deterministic runs with the conductivity fields ``fields``
    (N, S) (e.g. :func:`sample_fields`), on the pair pattern and sources of ``op``: a
    sample batch (:meth:`ModeCoupling.batch` of the identity) over the terms [0, k_1, …,
    k_S], so its bounds and step limits are the batch's own."""
    S = fields.shape[1]
    kappa = np.column_stack([np.zeros(fields.shape[0]), fields])
    return op.with_conductivity(kappa, ModeCoupling.batch(np.eye(S)).with_inputs(modes))


def sample_operator(op: GalerkinOperator, xi: FloatArray, modes: FloatArray | None = None,
                    log_kappa: FloatArray | None = None) -> GalerkinOperator:
    """The operator of the samples at the KL germs ``xi`` (S, M): the linear law
    (:func:`batch_operator`), or with ``log_kappa`` the lognormal one
    (:func:`field_operator` of :func:`sample_fields`)."""
    if log_kappa is None:
        return batch_operator(op, xi, modes)
    return field_operator(op, sample_fields(log_kappa, xi), modes)


def _lognormal_range(log_kappa: FloatArray, xi: FloatArray, chunk: int = 256
                     ) -> tuple[float, float, int]:
    """Smallest and largest particle conductivity over the samples, and the sample of
    the largest (a pair's, the mean of two particles' or its neighbour's, lies within)."""
    lo, hi, worst = np.inf, -np.inf, 0
    for s in range(0, xi.shape[0], chunk):
        k = sample_fields(log_kappa, xi[s:s + chunk])
        lo = min(lo, float(k.min()))
        if float(k.max()) > hi:
            hi, worst = float(k.max()), s + int(np.argmax(k.max(axis=0)))
    return lo, hi, worst


def sample_dt(op: GalerkinOperator, xi: FloatArray, h: float, courant: float,
              chunk: int = 256) -> float:
    """Explicit step C ρc h² / k_max for the largest sampled pair conductivity."""
    kmax = 0.0
    kp = op.pair_conductivities()
    for s in range(0, xi.shape[0], chunk):
        full = np.column_stack([np.ones(min(chunk, xi.shape[0] - s)), xi[s:s + chunk]])
        kmax = max(kmax, float((kp @ full.T).max()))
    return courant * float(op.rho_c.min()) * h * h / kmax


def solve_samples(op: GalerkinOperator, xi: FloatArray, times: FloatArray, dt: float,
                  initial: float, integrator: str = "predictor-corrector",
                  tolerance: float = 1e-10, startup_steps: int = 4,
                  progress: Callable[[int], None] | None = None,
                  guard: Any = None, model: StochasticModel | None = None,
                  log_kappa: FloatArray | None = None) -> SampleBatch:
    """Integrate the deterministic runs at ``xi`` (S, M + R) together: the first M
    columns the KL germs, then those of the ``model``'s random scalars (their values at
    the samples: :meth:`StochasticModel.sample_source_modes` and the others). With
    ``log_kappa`` (N, M+1), the conductivity is lognormal, exp of that Gaussian field
    (:func:`sample_fields`).

    Raises ValueError if a sample's conductivity is not positive at every pair, and
    (with a :class:`~sssph.driver.guard.TemperatureGuard`) RunError if a sample's
    temperature at an output time is not finite or breaks the maximum principle.
    """
    xi = np.atleast_2d(np.asarray(xi, np.float64))
    model = model or StochasticModel(n_kl=xi.shape[1])
    M = model.n_kl
    scalar_xi = xi[:, M:]
    modes, t_init = model.sample_source_modes(scalar_xi), model.sample_initial(scalar_xi)
    bop = sample_operator(op, xi[:, :M], modes, log_kappa)
    couplings = model.sample_couplings(scalar_xi)
    if couplings is not None:
        bop = bop.with_coupling(bop.coupling.with_inputs(modes, couplings))
    ratio = model.sample_heat_capacity(scalar_xi)
    q = None
    if ratio is not None:
        # each sample's own ρc through the change of variables T = U Qᵀ, Q = diag(q):
        # Qᵀ diag(ρc_s) Q = ρc̄ (:meth:`sssph.operator.stochastic.StochasticModel.heat_capacity_transform`)
        q = 1.0 / np.sqrt(ratio)
        bop = bop.with_coupling(bop.coupling.transformed(np.diag(q)))
    wp = bop.well_posedness()
    if wp.minimum <= 0.0:
        raise ValueError(f"a sample has a non-positive conductivity ({wp.minimum:.4g} W/(m K) "
                         f"at particle {wp.argmin}); the Gaussian field is too wide for this "
                         f"sample")
    T0 = np.full((bop.n, bop.P), float(initial))
    if t_init is not None:
        T0[:] = t_init[None, :]
    if q is not None:
        T0 /= q[None, :]
    out = get_integrator(integrator).integrate(bop, T0, times, dt, tolerance=tolerance,
                                               startup_steps=startup_steps, progress=progress)
    if q is not None:
        out = dataclasses.replace(out, snapshots=out.snapshots * q)
    if guard is not None:
        g = guard.with_conductivity(wp.minimum)
        for t, values in zip(out.times, out.snapshots):
            g.check_samples(float(t), values)
    return SampleBatch(np.atleast_2d(xi), out.snapshots, out.iterations)


def sample_conductivity_range(op: GalerkinOperator, xi: FloatArray,
                              chunk: int = 256, log_kappa: FloatArray | None = None
                              ) -> tuple[float, float]:
    """Smallest and largest pair conductivity [W/(m K)] over the samples ``xi`` (S, M)
    (of a lognormal field with ``log_kappa``: the particles' extremes, which bound the
    pairs')."""
    if log_kappa is not None:
        lo_, hi_, _ = _lognormal_range(log_kappa, xi, chunk)
        return lo_, hi_
    lo, hi = np.inf, -np.inf
    kp = op.pair_conductivities()
    for s in range(0, xi.shape[0], chunk):
        part = xi[s:s + chunk]
        k = kp @ np.column_stack([np.ones(part.shape[0]), part]).T
        lo, hi = min(lo, float(k.min())), max(hi, float(k.max()))
    return lo, hi


# ----------------------------------------------------------------------------- statistics
@dataclass(frozen=True)
class SamplingSetup:
    """What every batch needs, built once and shared with the workers.

    operator : GalerkinOperator with the deterministic coupling (pair data,
    conductivity terms κ (N, M+1)); basis : ChaosBasis of the projection (P terms);
    times : (n_out,) output times [s]; dt : time step [s]; initial : [°C];
    integrator, tolerance, startup_steps : as ``time.*``; kind : ``monte-carlo``
    (equal weights, moment sums) or ``collocation`` (quadrature weights);
    threshold : [°C] or None, for exceedance counts (Monte Carlo); guard : the
    temperature guard; model : the germs and random inputs (the random scalars' germs
    after the M KL ones); log_kappa : (N, M+1) [μ_g, a_m] of ln k for a lognormal
    conductivity, else None.
    """

    operator: GalerkinOperator
    basis: Any
    times: FloatArray
    dt: float
    initial: float
    integrator: str
    tolerance: float
    startup_steps: int
    kind: str
    threshold: float | None = None
    guard: Any = None
    model: StochasticModel | None = None
    log_kappa: FloatArray | None = None


def solve_batch(setup: SamplingSetup, xi: FloatArray,
                weights: FloatArray | None = None) -> BatchStats:
    """Solve the deterministic runs at ``xi`` (S, M) as one (N, S) state
    (:func:`solve_samples`) and reduce them to :class:`BatchStats`."""
    t0 = _time.perf_counter()
    batch = solve_samples(setup.operator, xi, setup.times, setup.dt, setup.initial,
                          integrator=setup.integrator, tolerance=setup.tolerance,
                          startup_steps=setup.startup_steps, guard=setup.guard,
                          model=setup.model, log_kappa=setup.log_kappa)
    seconds = _time.perf_counter() - t0
    stats = batch_statistics(batch.values, batch.xi, weights, setup.basis, setup.kind,
                             shift=setup.initial, threshold=setup.threshold)
    counts, _ = step_counts(setup.times, setup.dt)
    return dataclasses.replace(stats, iterations=int(batch.iterations.sum()),
                               steps=int(counts.sum()), seconds=seconds)


# ----------------------------------------------------------------------------- runs
def default_batch_size(n: int, workers: int) -> int:
    """Samples per task: about three batches per worker, at most 64 (an (N, 64) state
    keeps the pass over the pairs memory-efficient) and at least 1."""
    return int(max(1, min(64, math.ceil(n / (3 * max(1, workers))))))


def sampling_dt(problem: Any, op: GalerkinOperator, xi: FloatArray,
                log_kappa: FloatArray | None = None, rho_c_min: float | None = None) -> float:
    r"""The time step [s] of a sampling run, one for all samples (so that it does not
    depend on the batches): ``time.dt`` if given (refused for an explicit scheme above
    the stability limit 2/ρ of the stiffest sample); else for explicit schemes
    :math:`C \rho c h^2 / k_{max}` with k_max the largest sampled pair conductivity
    (plus the artificial diffusion's equivalent), for implicit ones
    output_interval / 30 (as :func:`sssph.driver.schedule.time_step`)."""
    from sssph.errors import CaseError

    case = problem.case
    if not get_integrator(case.time.integrator).explicit:
        return float(case.time.dt or case.time.output_interval / 30.0)
    if log_kappa is not None:
        _, kmax, worst = _lognormal_range(log_kappa, xi)
    else:
        full = np.column_stack([np.ones(xi.shape[0]), xi])
        kmax_s = np.concatenate([(op.pair_conductivities() @ full[s:s + 256].T).max(axis=0)
                                 for s in range(0, xi.shape[0], 256)])
        worst = int(np.argmax(kmax_s))
        kmax = float(kmax_s[worst])
    extra = op.max_conductivity() - op.well_posedness().maximum     # artificial diffusion
    rho_c = float(op.rho_c.min()) if rho_c_min is None else float(rho_c_min)
    h = problem.particles.h
    default = case.time.courant * rho_c * h * h / (kmax + extra)
    if case.time.dt is None:
        return float(default)
    stiffest = sample_operator(op, xi[worst:worst + 1], log_kappa=log_kappa)
    limit = 2.0 / stiffest.spectral_radius()
    if case.time.dt > limit:
        raise CaseError("time.dt", f"{case.time.dt:g} s is above the stability limit "
                        f"{limit:.4g} s of the explicit '{case.time.integrator}' scheme for "
                        f"the stiffest sample; use time.dt <= {limit:.3g} or "
                        f"time.integrator = \"crank-nicolson\"")
    return float(case.time.dt)
