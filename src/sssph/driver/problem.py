"""From a case to the discrete problem: particles, ghosts, pair pattern, KL terms, chaos
tensors and the Galerkin operator — the only place that turns a case into numerics.

:func:`build_problem` assembles everything that does not change in time; it is reused
by the non-intrusive methods, for which a sample is a P = 1 run. :func:`time_step` and
:func:`output_times` give the time grid, :func:`check_well_posed` refuses a Galerkin
system that is not definite.

Examples
--------
>>> prob = build_problem("paper-dirichlet", ["domain.resolution=12"])
>>> prob.operator.n, prob.operator.P
(144, 21)
"""

from __future__ import annotations

import time as _time
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np
from numpy.typing import NDArray

from sssph.config import Case, load_case
from sssph.errors import CaseError, IllPosedError
from sssph.operator.coupling import ModeCoupling, deterministic_coupling
from sssph.operator.galerkin import GalerkinOperator, WellPosedness
from sssph.solvers.timestepping import get_integrator, step_counts
from sssph.sph.conduction import ConductionPattern, artificial_diffusion, build_pattern, \
    neumann_source
from sssph.sph.particles import GhostLayer, Particles, lattice, mirror_ghosts
from sssph.sph.smoothing import get_kernel

__all__ = ["Problem", "build_problem", "check_well_posed", "output_times", "time_step",
           "warn_negative_conductivity",
           "NEGATIVE_PROBABILITY_WARNING"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Problem:
    """Everything of a case that is fixed in time.

    Attributes
    ----------
    case : Case
    particles : Particles
        Interior particles (N).
    ghosts : GhostLayer
        Mirrored ghost layers.
    pattern : ConductionPattern
        Pair pattern with geometric weights.
    kl : KLExpansion or None
        The conductivity's KL expansion (None for a deterministic run).
    basis : ChaosBasis or None
        Chaos basis (None for a deterministic run).
    coupling : ModeCoupling
        Galerkin tensor c[k, α, β] and norms.
    kappa : (N, M+1) array
        Per-particle conductivity terms [W/(m K)].
    flux_source : (N,) array
        Edge-flux source [W/m^3].
    operator : GalerkinOperator
    timings : dict
        Setup wall time per phase [s].
    """

    case: Case
    particles: Particles
    ghosts: GhostLayer
    pattern: ConductionPattern
    kl: Any
    basis: Any
    coupling: ModeCoupling
    kappa: FloatArray
    flux_source: FloatArray
    operator: GalerkinOperator
    timings: dict[str, float]

    @property
    def multi_index(self) -> NDArray[np.int64]:
        """(P, M) multi-indices (an (1, 0) array for a deterministic run)."""
        if self.basis is None:
            return np.zeros((1, 0), np.int64)
        return np.asarray(self.basis.multi_indices, np.int64)

    @property
    def n_kl(self) -> int:
        """Number of KL variables M."""
        return int(self.kappa.shape[1] - 1)

    def operator_for(self, kappa: FloatArray, coupling: ModeCoupling | None = None,
                     backend: str | None = None) -> GalerkinOperator:
        """A Galerkin operator on the same particles with other conductivity terms
        (a deterministic sample: kappa (N, 1), the default coupling)."""
        case = self.case
        rho_c = case.material.density * case.material.specific_heat
        return GalerkinOperator(self.pattern, kappa, coupling or deterministic_coupling(),
                                rho_c, self.particles.volumes, self.flux_source,
                                form=case.sph.conductivity_mean,
                                diffusion=_diffusion(case, self.particles.h),
                                backend=backend or case.sph.operator,
                                positions=self.particles.positions,
                                spacing=self.particles.spacing)


def _diffusion(case: Case, h: float) -> float:
    """ρc α_u v_sig of the case's artificial diffusion (:func:`sssph.sph.conduction.artificial_diffusion`)."""
    m = case.material
    return artificial_diffusion(case.sph.artificial_diffusion, m.density * m.specific_heat,
                                m.conductivity, case.domain.size, case.sph.signal_velocity)


#: A Gaussian conductivity negative with a larger probability than this at some particle
#: gets a warning.
NEGATIVE_PROBABILITY_WARNING = 1e-6


def warn_negative_conductivity(problem: Problem) -> float:
    """Warn (:class:`~sssph.errors.SssphWarning`) when the truncated Gaussian conductivity
    is negative with a probability above :data:`NEGATIVE_PROBABILITY_WARNING` at some
    particle; returns the largest probability (0 for a deterministic problem)."""
    import warnings

    from sssph.errors import SssphWarning

    if problem.kl is None:
        return 0.0
    case, positions = problem.case, problem.particles.positions
    kbar, terms = problem.kappa[:, 0], problem.kappa[:, 1:]
    from sssph.uq.statistics import negative_conductivity_probability

    p = negative_conductivity_probability(kbar, terms)
    i = int(np.argmax(p))
    if p[i] <= NEGATIVE_PROBABILITY_WARNING:
        return float(p[i])
    x, y = positions[i]
    warnings.warn(
        f"the Gaussian conductivity is negative with probability up to {p[i]:.3g} "
        f"({100 * p[i]:.2g} %) at a particle (particle {i}, x = {x:.4g} m, y = {y:.4g} m): "
        f"so many of its realisations are not physical; lower conductivity.std (now "
        f"{case.conductivity.std:g}) for a physically meaningful spread",
        SssphWarning, stacklevel=3)
    return float(p[i])


def build_problem(case: Case | str, overrides: Sequence[str] = (), *,
                  multi_indices: Any = None) -> Problem:
    """Assemble particles, ghosts, pair weights, KL terms, chaos tensors and operator.

    ``multi_indices``: a downward-closed chaos index set (P, M) to use instead of the
    total degree ``chaos.order`` (an adaptive run's anisotropic set)."""
    if not isinstance(case, Case) or overrides:
        case = load_case(case, overrides)
    timings: dict[str, float] = {}
    t0 = _time.perf_counter()
    d = case.domain
    kernel = get_kernel(d.kernel)
    particles = lattice(d.size, d.resolution, d.smoothing_ratio)
    ghosts = mirror_ghosts(particles, d.size, case.boundary.walls(),
                           depth=kernel.support * particles.h * (1 + 1e-9))
    pattern = build_pattern(particles, ghosts, kernel, correction=case.sph.laplacian_correction)
    # edge fluxes (levers) and the uniform volumetric source, both deterministic [W/m^3]
    flux = neumann_source(pattern) + case.source.power_density
    timings["neighbours"] = _time.perf_counter() - t0

    t0 = _time.perf_counter()
    kbar = np.full(particles.n, case.material.conductivity)
    kl = basis = None
    if case.stochastic:
        from sssph.uq.chaos.basis import ChaosBasis
        from sssph.uq.chaos.bounds import galerkin_radius
        from sssph.uq.chaos.tensors import linear_tensor
        from sssph.uq.randomfield.kl import compute_kl

        try:
            c = case.conductivity
            kl = compute_kl(c.kl_method, covariance=c.covariance, std=c.std,
                            correlation_length=c.correlation_length, nu=c.nu,
                            positions=particles.positions, volumes=particles.volumes,
                            size=d.size, n_terms=c.kl_terms, energy=c.kl_energy,
                            quadrature_size=c.kl_quadrature,
                            cluster_tolerance=c.kl_cluster_tolerance)
        except ValueError as err:     # KLTruncationError names its key (kl_terms, ...)
            raise CaseError(getattr(err, "key", "conductivity"), str(err)) from None
        timings["kl"] = _time.perf_counter() - t0
        t0 = _time.perf_counter()
        if multi_indices is None:
            basis = ChaosBasis.create(kl.n_terms, case.chaos.order)
        else:
            basis = ChaosBasis.from_indices(multi_indices)
            if basis.dim != kl.n_terms:
                raise ValueError(f"the index set has {basis.dim} variables, the KL "
                                 f"{kl.n_terms} terms")
        # a subset of the total-degree set of order p: the same (conservative) radius
        coupling = ModeCoupling.from_tensor(linear_tensor(basis), basis.norms,
                                            galerkin_radius(basis.order))
        kappa = np.column_stack([kbar, kl.terms])
        timings["tensors"] = _time.perf_counter() - t0
    else:
        coupling = deterministic_coupling()
        kappa = kbar[:, None]
    t0 = _time.perf_counter()
    rho_c = case.material.density * case.material.specific_heat
    op = GalerkinOperator(pattern, kappa, coupling, rho_c, particles.volumes, flux,
                          form=case.sph.conductivity_mean,
                          diffusion=_diffusion(case, particles.h), backend=case.sph.operator,
                          positions=particles.positions, spacing=particles.spacing)
    timings["operator"] = _time.perf_counter() - t0
    return Problem(case, particles, ghosts, pattern, kl, basis, coupling, kappa, flux, op,
                   timings)


def next_order_operator(problem: Problem) -> tuple[GalerkinOperator, NDArray[np.int64]]:
    """The Galerkin operator of the same particles and conductivity on the problem's
    chaos basis followed by its reduced margin (for total degree p: every index of degree
    p + 1), so that its first P modes are the problem's, and that margin (its last
    modes' multi-indices): for the truncation estimate (:mod:`sssph.solvers.truncation`).

    Raises
    ------
    CaseError
        On ``chaos.error_estimate`` when the order-(p+1) system is not well posed.
    """
    from sssph.uq.chaos.basis import ChaosBasis, reduced_margin
    from sssph.uq.chaos.bounds import galerkin_radius
    from sssph.uq.chaos.tensors import linear_tensor

    assert problem.basis is not None
    margin = reduced_margin(problem.basis.multi_indices)
    basis = ChaosBasis.of(np.concatenate([problem.basis.multi_indices, margin]))
    p = basis.order
    op = problem.operator.with_coupling(ModeCoupling.from_tensor(
        linear_tensor(basis), basis.norms, galerkin_radius(p)))
    wp = op.well_posedness()
    if not wp.ok:
        raise CaseError("chaos.error_estimate", f"the order {p} Galerkin system it solves "
                        f"is not well posed at this conductivity.std (smallest Galerkin "
                        f"conductivity {wp.minimum:.4g} W/(m K)); lower conductivity.std "
                        f"or set chaos.error_estimate = false")
    return op, margin


def check_well_posed(problem: Problem) -> WellPosedness:
    """Refuse a Galerkin system whose conductivity is not definite (docs/theory.md,
    section 2, "Well-posedness").

    Raises
    ------
    IllPosedError
        With the smallest Galerkin conductivity, where it occurs, and what to change.
    """
    wp = problem.operator.well_posedness()
    if wp.ok:
        return wp
    case = problem.case
    x, y = problem.particles.positions[wp.argmin]
    std_max = case.conductivity.std * wp.std_limit_factor
    from sssph.uq.chaos.bounds import galerkin_radius

    # order p' is well posed when r_{p'+1} < min_p k0/(r sigma) * r
    lower = [p for p in range(case.chaos.order - 1, 0, -1)
             if galerkin_radius(p) < wp.std_limit_factor * wp.radius]
    hint_order = f", or lower chaos.order to {lower[0]}" if lower else ""
    raise IllPosedError(
        f"ill-posed stochastic Galerkin system: the smallest Galerkin conductivity is "
        f"{wp.minimum:.4g} W/(m K) (k - r_{case.chaos.order + 1}*sigma with r = {wp.radius:.4g}) "
        f"at particle {wp.argmin} (x = {x:.4g} m, y = {y:.4g} m); it must be > 0. "
        f"Reduce conductivity.std (now {case.conductivity.std:g}) below "
        f"{0.999 * std_max:.4g}{hint_order} (now chaos.order = {case.chaos.order})")


def output_times(case: Case) -> FloatArray:
    """0, interval, 2 interval, ..., end [s]."""
    n = int(round(case.time.end / case.time.output_interval))
    return np.linspace(0.0, case.time.end, n + 1)


#: Courant factors up to this are below the explicit stability limit for the kernels and
#: cases measured (the limit is at 0.347 for the cubic spline, benchmarks/README.md);
#: above it :func:`time_step` checks the actual limit by power iteration.
_SAFE_COURANT = 0.25


def time_step(problem: Problem) -> float:
    r"""The time step [s]: ``time.dt`` if given, else for explicit schemes
    :math:`C \rho c h^2 / k_{max}` with k_max the largest Galerkin pair conductivity
    (k̄ + r_{p+1} σ_M, docs/theory.md section 2) and C = ``time.courant``; for implicit schemes
    output_interval / 30. An explicit dt beyond the stability limit 2/ρ(M⁻¹G) is refused.
    """
    case = problem.case
    op = problem.operator
    integ = get_integrator(case.time.integrator)
    rho_c = case.material.density * case.material.specific_heat
    if not integ.explicit:
        return case.time.dt or case.time.output_interval / 30.0
    h = problem.particles.h
    dt_default = case.time.courant * rho_c * h * h / op.max_conductivity()
    if case.time.dt is None:
        if case.time.courant > _SAFE_COURANT:
            # above the factor that is stable for every kernel and case we measured:
            # check against the scheme's actual limit
            limit = 2.0 / op.spectral_radius()
            if dt_default > limit:
                raise CaseError("time.courant", f"{case.time.courant:g} gives dt = "
                                f"{dt_default:.4g} s, above the stability limit {limit:.4g} s "
                                f"of the explicit '{case.time.integrator}' scheme; use "
                                f"time.courant <= {case.time.courant * limit / dt_default:.3g} "
                                f"or time.integrator = \"crank-nicolson\"")
        return dt_default
    limit = 2.0 / op.spectral_radius()
    # the step actually taken: each output interval split into equal steps <= dt
    used = step_counts(output_times(case), case.time.dt)[1]
    if used > limit:
        raise CaseError("time.dt", f"{case.time.dt:g} s is above the stability limit "
                        f"{limit:.4g} s of the explicit '{case.time.integrator}' scheme; use "
                        f"time.dt <= {limit:.3g} or time.integrator = \"crank-nicolson\"")
    return case.time.dt
