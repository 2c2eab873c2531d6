"""From a case to a result: particles, operators, KL, chaos, time stepping, moments.

:func:`build_problem` assembles everything that does not change in time (it is reused
by the non-intrusive methods, for which a sample is a P = 1 run); :func:`run` steps it
and post-processes the coefficients into an :class:`~sssph.result.Result`.

Examples
--------
>>> res = run("paper-dirichlet", overrides=["domain.resolution=12", "chaos.order=0",
...                                          "time.end=15"], progress=False)
>>> res.dataset["mean"].sizes["time"], bool(res.dataset["mean"].max() <= 100.0)
(2, True)
"""

from __future__ import annotations

import math
import time as _time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np
from numpy.typing import NDArray

from ._version import __version__
from .case import Case, load_case
from .conduction import ConductionPattern, build_pattern, neumann_source
from .errors import CaseError, IllPosedError
from .galerkin import GalerkinOperator, ModeCoupling, WellPosedness, deterministic_coupling
from .integrators import get_integrator
from .kernels import get_kernel
from .memory import check_memory
from .particles import GhostLayer, Particles, lattice, mirror_ghosts
from .result import Result, build_dataset, exceedance_probability

__all__ = ["Problem", "build_problem", "run", "time_step", "output_times", "check_well_posed"]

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
                                backend=backend or case.sph.operator)


def _diffusion(case: Case, h: float) -> float:
    """ρc α_u v_sig of the artificial diffusion (eq. 18).

    The default signal velocity is the diffusion velocity a / L of the plate (a = k̄/ρc,
    L the shorter side), independent of h, so the added diffusivity ~ α_u v_sig h is
    O(h): the term is a first-order error that vanishes under refinement.
    """
    alpha = case.sph.artificial_diffusion
    if alpha <= 0.0:
        return 0.0
    rho_c = case.material.density * case.material.specific_heat
    v = case.sph.signal_velocity or case.material.conductivity / (rho_c * min(case.domain.size))
    return rho_c * alpha * v


def build_problem(case: Case | str, overrides: Sequence[str] = ()) -> Problem:
    """Assemble particles, ghosts, pair weights, KL terms, chaos tensors and operator."""
    if not isinstance(case, Case) or overrides:
        case = load_case(case, overrides)
    timings: dict[str, float] = {}
    t0 = _time.perf_counter()
    d = case.domain
    kernel = get_kernel(d.kernel)
    particles = lattice(d.size, d.resolution, d.smoothing_ratio)
    ghosts = mirror_ghosts(particles, d.size, case.boundary,
                           depth=kernel.support * particles.h * (1 + 1e-9))
    pattern = build_pattern(particles, ghosts, kernel, correction=case.sph.laplacian_correction)
    flux = neumann_source(particles, d.size, case.boundary)
    timings["neighbours"] = _time.perf_counter() - t0

    t0 = _time.perf_counter()
    kbar = np.full(particles.n, case.material.conductivity)
    kl = basis = None
    if case.stochastic:
        from .chaos.basis import ChaosBasis
        from .chaos.bounds import galerkin_radius
        from .chaos.tensors import linear_tensor
        from .randomfield.kl import compute_kl

        try:
            kl = compute_kl(case.conductivity, particles.positions, particles.volumes, d.size)
        except ValueError as err:
            raise CaseError("conductivity", str(err)) from None
        timings["kl"] = _time.perf_counter() - t0
        t0 = _time.perf_counter()
        basis = ChaosBasis.create(kl.n_terms, case.chaos.order)
        coupling = ModeCoupling.from_tensor(linear_tensor(basis), basis.norms,
                                            galerkin_radius(case.chaos.order))
        kappa = np.column_stack([kbar, kl.terms])
        timings["tensors"] = _time.perf_counter() - t0
    else:
        coupling = deterministic_coupling()
        kappa = kbar[:, None]
    t0 = _time.perf_counter()
    rho_c = case.material.density * case.material.specific_heat
    op = GalerkinOperator(pattern, kappa, coupling, rho_c, particles.volumes, flux,
                          form=case.sph.conductivity_mean,
                          diffusion=_diffusion(case, particles.h), backend=case.sph.operator)
    timings["operator"] = _time.perf_counter() - t0
    return Problem(case, particles, ghosts, pattern, kl, basis, coupling, kappa, flux, op,
                   timings)


def check_well_posed(problem: Problem) -> WellPosedness:
    """Refuse a Galerkin system whose conductivity is not definite (ERRATA.md).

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
    from .chaos.bounds import galerkin_radius

    # order p' is well posed when r_{p'+1} < min_p k0/(r sigma) * r
    lower = [p for p in range(case.chaos.order - 1, 0, -1)
             if galerkin_radius(p) < wp.std_limit_factor * wp.radius]
    hint_order = f", or lower chaos.order to {lower[0]}" if lower else ""
    raise IllPosedError(
        f"ill-posed stochastic Galerkin system: the smallest Galerkin conductivity is "
        f"{wp.minimum:.4g} W/(m K) (k - r_{case.chaos.order + 1}*sigma with r = {wp.radius:.4g}) "
        f"at particle {wp.argmin} (x = {x:.4g} m, y = {y:.4g} m); it must be > 0. "
        f"Reduce conductivity.std below {0.999 * std_max:.4g}{hint_order} "
        f"(a lognormal conductivity would always be positive)")


def output_times(case: Case) -> FloatArray:
    """0, interval, 2 interval, ..., end [s]."""
    n = int(round(case.time.end / case.time.output_interval))
    return np.linspace(0.0, case.time.end, n + 1)


def time_step(problem: Problem) -> float:
    r"""The time step [s]: ``time.dt`` if given, else for explicit schemes
    :math:`C \rho c h^2 / k_{max}` with k_max the largest Galerkin pair conductivity
    (k̄ + r_{p+1} σ_M, ERRATA.md) and C = ``time.courant``; for implicit schemes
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
        return dt_default
    limit = 2.0 / op.spectral_radius()
    if case.time.dt > limit:
        raise CaseError("time.dt", f"{case.time.dt:g} s is above the stability limit "
                        f"{limit:.4g} s of the explicit '{case.time.integrator}' scheme; use "
                        f"time.dt <= {limit:.3g} or time.integrator = \"crank-nicolson\"")
    return case.time.dt


def run(case: Case | str | Path | Mapping[str, Any] = "paper-dirichlet",
        overrides: Sequence[str] = (), *, progress: bool | Callable[[int, int], None] = True
        ) -> Result:
    """Run a case and return its :class:`~sssph.result.Result` (nothing is written).

    Parameters
    ----------
    case : Case, str, Path or mapping
        A case, the name of a built-in case, a TOML file or a nested dict.
    overrides : sequence of str
        ``KEY=VALUE`` overrides.
    progress : bool or callable
        Show a progress bar (tqdm, on stderr), or call ``progress(done, total)``.
    """
    case = load_case(case, overrides)  # type: ignore[arg-type]
    check_memory(case)
    if case.method.name != "galerkin":
        from .sampling import run_sampling
        return run_sampling(case, progress=progress)
    wall0 = _time.perf_counter()
    from .memory import estimate_memory, peak_rss
    memory_estimate = estimate_memory(case).total
    problem = build_problem(case)
    check_well_posed(problem)
    dt = time_step(problem)
    times = output_times(case)
    op = problem.operator
    T0 = np.zeros((op.n, op.P))
    T0[:, 0] = case.initial.temperature
    integ = get_integrator(case.time.integrator)

    n_total = int(round(case.time.end / dt + 0.5))
    callback, close = _progress(progress, n_total, f"{case.name}")
    t0 = _time.perf_counter()
    try:
        out = integ.integrate(op, T0, times, dt, tolerance=case.time.tolerance,
                              startup_steps=case.time.startup_steps, progress=callback)
    finally:
        close()
    timings = dict(problem.timings)
    timings["integrate"] = _time.perf_counter() - t0

    t0 = _time.perf_counter()
    extra: dict[str, Any] = {}
    attrs: dict[str, Any] = {
        "sssph_version": __version__,
        "method": "galerkin",
        "integrator": case.time.integrator,
        "dt": out.dt,
        "n_steps": out.n_steps,
        "n_particles": op.n,
        "n_modes": op.P,
        "smoothing_length": problem.particles.h,
        "conductivity_form": case.sph.conductivity_mean,
    }
    wp = op.well_posedness()
    attrs["galerkin_conductivity_min"] = wp.minimum
    attrs["galerkin_conductivity_max"] = wp.maximum
    if problem.kl is not None:
        attrs["kl_captured_fraction"] = float(problem.kl.captured_fraction)
        attrs["kl_method"] = case.conductivity.kl_method
    if out.iterations.size:
        extra["cg_iterations"] = ("step", out.iterations,
                                  {"long_name": "Krylov iterations per implicit step"})
    if case.output.threshold is not None:
        if problem.basis is None:
            p = (out.snapshots[..., 0] > case.output.threshold).astype(float)
            err = np.zeros_like(p)
        else:
            p, err = exceedance_probability(out.snapshots, problem.basis.evaluate,
                                            problem.n_kl, case.output.threshold,
                                            case.output.exceedance_samples, case.output.seed)
        extra["exceedance"] = (("time", "particle"), p, {
            "long_name": f"P(T > {case.output.threshold:g} degC)",
            "threshold": case.output.threshold, "samples": case.output.exceedance_samples,
            "seed": case.output.seed, "standard_error_max": float(err.max()),
            "method": "sampling of the chaos surrogate"})
        extra["exceedance_stderr"] = (("time", "particle"), err,
                                      {"long_name": "binomial standard error of exceedance"})
    kl_eig = problem.kl.eigenvalues if problem.kl is not None else np.zeros(0)
    kl_terms = problem.kappa[:, 1:]
    timings["postprocess"] = _time.perf_counter() - t0
    timings["total"] = _time.perf_counter() - wall0
    attrs["wall_time_s"] = timings["total"]
    attrs["memory_estimate_bytes"] = memory_estimate
    attrs["peak_rss_bytes"] = peak_rss()
    ds = build_dataset(case=case, positions=problem.particles.positions,
                       volumes=problem.particles.volumes, times=out.times,
                       coefficients=out.snapshots, multi_index=problem.multi_index,
                       norms=op.norms, kl_eigenvalues=kl_eig, kl_terms=kl_terms,
                       conductivity_mean=problem.kappa[:, 0], attrs=attrs, extra=extra)
    return Result(ds, case, timings)


def _progress(progress: bool | Callable[[int, int], None] | None, total: int, label: str,
              unit: str = "step") -> tuple[Callable[[int], None] | None, Callable[[], None]]:
    """(update, close) for a tqdm bar on stderr, a ``progress(done, total)`` callback, or
    nothing (``progress`` False or None: update is None)."""
    if progress is False or progress is None:
        return None, lambda: None
    if callable(progress):
        done = [0]
        fn = progress

        def cb(n: int) -> None:
            done[0] += n
            fn(done[0], total)

        return cb, lambda: None
    from tqdm.auto import tqdm

    bar = tqdm(total=total, desc=label, unit=unit, leave=False, dynamic_ncols=True,
               mininterval=0.5)
    return bar.update, bar.close
