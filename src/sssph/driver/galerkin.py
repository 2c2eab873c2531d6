"""From a case to a result: particles, operators, KL, chaos, time stepping, moments.

:func:`build_problem` assembles everything that does not change in time (it is reused
by the non-intrusive methods, for which a sample is a P = 1 run); :func:`run` steps it
and post-processes the coefficients into an :class:`~sssph.output.dataset.Result`.

Examples
--------
>>> res = run("paper-dirichlet", overrides=["domain.resolution=12", "chaos.order=0",
...                                          "time.end=15"], progress=False)
>>> res.dataset["mean"].sizes["time"], bool(res.dataset["mean"].max() <= 100.0)
(2, True)
"""

from __future__ import annotations

import copy
import math
import sys
import time as _time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np
from numpy.typing import NDArray

from sssph._version import __version__
from sssph.config.case import SIDES, Case, load_case
from sssph.sph.conduction import (ConductionPattern, artificial_diffusion, build_pattern,
                                  neumann_source)
from sssph.errors import CaseError, IllPosedError, RunError, RunInterrupted
from sssph.operator.galerkin import GalerkinOperator, ModeCoupling, WellPosedness, deterministic_coupling
from sssph.solvers.timestepping import IntegratorState, get_integrator, step_counts
from sssph.sph.smoothing import get_kernel
from sssph.driver.memory import check_memory
from sssph.sph.particles import GhostLayer, Particles, lattice, mirror_ghosts
from sssph.output.dataset import Result, build_dataset, exceedance_variables
from sssph.uq.statistics import exceedance_probability

__all__ = ["Problem", "build_problem", "run", "time_step", "output_times", "check_well_posed",
           "TemperatureGuard"]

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


def build_problem(case: Case | str, overrides: Sequence[str] = ()) -> Problem:
    """Assemble particles, ghosts, pair weights, KL terms, chaos tensors and operator."""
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
    flux = neumann_source(pattern)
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
                          diffusion=_diffusion(case, particles.h), backend=case.sph.operator,
                          positions=particles.positions, spacing=particles.spacing)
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
        f"{0.999 * std_max:.4g}{hint_order} (now chaos.order = {case.chaos.order}) "
        f"(a lognormal conductivity would always be positive)")


def output_times(case: Case) -> FloatArray:
    """0, interval, 2 interval, ..., end [s]."""
    n = int(round(case.time.end / case.time.output_interval))
    return np.linspace(0.0, case.time.end, n + 1)


#: Courant factors up to this are below the explicit stability limit for the kernels and
#: cases measured (the limit is at 0.347 for the cubic spline, benchmarks/README.md);
#: above it :func:`time_step` checks the actual limit by power iteration.
_SAFE_COURANT = 0.25


class TemperatureGuard:
    r"""Stops a run whose mean temperature becomes non-finite or leaves the range that
    the maximum principle allows.

    Without heat sources the temperature stays within
    :math:`[\min(T_0, T_D), \max(T_0, T_D)]` (initial and Dirichlet temperatures). Edge
    fluxes add at most (i) the heat they bring in, spread over the plate,
    :math:`t \sum_s q_s^+ l_s / (\rho c\, L_x L_y)` (what an insulated plate keeps), plus
    (ii) the surface rise of a half-space, :math:`2 q \sqrt{t / (\pi k \rho c)}`, for the
    (at most two) heated edges that meet at a point, with a factor 1.5 on (ii); k is the
    smallest Galerkin conductivity; likewise for cooling fluxes on the lower bound. The
    check allows a slack of 5 % of the range (SPH is not exactly monotone) and one
    step's worth of flux into a row of particles, so it fires on an instability, a
    diverged solve or a ringing start, not on a physical solution.

    Parameters
    ----------
    case : Case
    problem : Problem
    dt : float
        Time step [s].
    """

    def __init__(self, case: Case, problem: Problem, dt: float) -> None:
        self._setup(case, problem.particles.positions, problem.particles.h,
                    problem.operator.well_posedness().minimum, dt)

    @classmethod
    def from_parts(cls, case: Case, positions: FloatArray, h: float, k_min: float,
                   dt: float) -> "TemperatureGuard":
        """The guard for particles at ``positions`` with smoothing length h and
        smallest conductivity k_min [W/(m K)] (e.g. a batch of samples)."""
        guard = cls.__new__(cls)
        guard._setup(case, positions, h, k_min, dt)
        return guard

    def with_conductivity(self, k_min: float) -> "TemperatureGuard":
        """A copy whose flux bound uses the smallest conductivity k_min."""
        guard = copy.copy(self)
        guard._rise = self._half_space_rise(k_min)
        return guard

    def _half_space_rise(self, k_min: float) -> float:
        return 2.0 / math.sqrt(math.pi * max(k_min, 1e-12) * self._rho_c)

    def _setup(self, case: Case, positions: FloatArray, h: float, k_min: float,
               dt: float) -> None:
        self.positions = positions
        self.explicit = get_integrator(case.time.integrator).explicit
        self._rho_c = rho_c = case.material.density * case.material.specific_heat
        lx, ly = case.domain.size
        length = {"left": ly, "right": ly, "bottom": lx, "top": lx}
        temps = [case.initial.temperature]
        heating: list[float] = []     # edge fluxes into the plate [W/m^2]
        cooling: list[float] = []     # edge fluxes out of it
        power_in = power_out = 0.0    # [W/m]
        for side in SIDES:
            b = case.boundary.side(side)
            if b.type == "dirichlet":
                temps.append(float(b.temperature))  # type: ignore[arg-type]
            elif b.heat_flux and b.heat_flux > 0:
                heating.append(b.heat_flux)
                power_in += b.heat_flux * length[side]
            elif b.heat_flux:
                cooling.append(-b.heat_flux)
                power_out -= b.heat_flux * length[side]
        # at most two edges meet at a point
        self.q_in = sum(sorted(heating, reverse=True)[:2])
        self.q_out = sum(sorted(cooling, reverse=True)[:2])
        # mean rise of an insulated plate per second [K/s]
        self._gain_in = power_in / (rho_c * lx * ly)
        self._gain_out = power_out / (rho_c * lx * ly)
        self._rise = self._half_space_rise(k_min)
        self.lo0, self.hi0 = float(min(temps)), float(max(temps))
        slack = 0.05 * (self.hi0 - self.lo0) + 1e-6 * max(1.0, abs(self.hi0), abs(self.lo0))
        jump = dt / (rho_c * h)
        self._lo_base = self.lo0 - slack - 2.0 * self.q_out * jump
        self._hi_base = self.hi0 + slack + 2.0 * self.q_in * jump

    def bounds(self, t: float) -> tuple[float, float]:
        """Allowed range of the mean temperature at time t [°C]."""
        t = max(t, 0.0)
        r = self._rise * math.sqrt(t)
        return (self._lo_base - 1.5 * self.q_out * r - self._gain_out * t,
                self._hi_base + 1.5 * self.q_in * r + self._gain_in * t)

    def check(self, step: int, t: float, T: FloatArray, full: bool = False) -> None:
        """Raise :class:`~sssph.errors.RunError` if the mean (column 0 of T, or every
        column with ``full``) is not finite or is out of bounds."""
        mean = T[:, 0]
        lo, hi = self.bounds(t)
        if not (float(mean.min()) >= lo and float(mean.max()) <= hi):
            i = self._worst(mean, lo, hi)
            self._fail(f"the mean temperature left the physical range at step {step}",
                       t, i, float(mean[i]), lo, hi)
        if full:
            bad = ~np.isfinite(T).all(axis=1)
            if bad.any():
                self._fail(f"a chaos coefficient left the physical range at step {step}",
                           t, int(np.argmax(bad)), float("nan"), lo, hi)

    def check_samples(self, t: float, values: FloatArray) -> None:
        """Raise :class:`~sssph.errors.RunError` if any sample (column of the (N, S)
        temperatures at time t) is non-finite or out of bounds."""
        lo, hi = self.bounds(t)
        if float(values.min()) >= lo and float(values.max()) <= hi:
            return
        i, j = np.unravel_index(self._worst(values, lo, hi), values.shape)
        self._fail(f"sample {j} of the batch left the physical range", t, int(i),
                   float(values[i, j]), lo, hi)

    @staticmethod
    def _worst(values: FloatArray, lo: float, hi: float) -> int:
        """Flat index of the value furthest outside [lo, hi] (a non-finite one first)."""
        off = np.where(np.isfinite(values), np.maximum(values - hi, lo - values), np.inf)
        return int(np.argmax(off))

    def _fail(self, what: str, t: float, i: int, value: float, lo: float, hi: float) -> None:
        x, y = self.positions[i]
        if self.explicit:
            hint = ("most likely the explicit step is unstable: lower time.courant or "
                    "time.dt, or use time.integrator = \"crank-nicolson\"")
        else:
            hint = ("most likely the implicit solution rings after a jump (raise "
                    "time.startup_steps or lower time.dt) or the solve diverged; "
                    "time.integrator = \"backward-euler\" does not ring")
        raise RunError(f"{what} (t = {t:.6g} s): particle {i} (x = {x:.4g} m, "
                       f"y = {y:.4g} m) has {value:.6g} °C, outside [{lo:.6g}, {hi:.6g}] °C "
                       f"(maximum principle); {hint}")


class _RunControl:
    """Per-step hook: the temperature guard, periodic checkpoints and interrupts."""

    def __init__(self, guard: TemperatureGuard | None, n_sub: int, *,
                 save: Callable[[IntegratorState], Path] | None = None,
                 checkpoint_every: int = 0, interrupt: Any = None) -> None:
        self.guard = guard
        self.n_sub = max(n_sub, 1)
        self.save = save
        self.every = checkpoint_every
        self.interrupt = interrupt
        self.saved: Path | None = None

    def after_step(self, step: int, time: float, T: FloatArray,
                   state: Callable[[], IntegratorState]) -> None:
        if self.guard is not None:
            self.guard.check(step, time, T, full=step % self.n_sub == 0)
        if self.interrupt is not None and self.interrupt.set:
            where = ""
            if self.save is not None:
                self.saved = self.save(state())
                where = (f"; checkpoint written to {self.saved}, continue with "
                         f"'sssph run --resume {self.saved.parent}'")
            raise RunInterrupted(f"interrupted by {self.interrupt.name} at step {step} "
                                 f"(t = {time:.6g} s){where}",
                                 str(self.saved) if self.saved else None)
        if self.save is not None and self.every and step % self.every == 0:
            self.saved = self.save(state())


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


def run(case: Case | str | Path | Mapping[str, Any] = "paper-dirichlet",
        overrides: Sequence[str] = (), *,
        progress: bool | str | Callable[[int, int], None] = True,
        checkpoint: str | Path | None = None, resume: bool = False,
        catch_signals: bool | None = None) -> Result:
    """Run a case and return its :class:`~sssph.output.dataset.Result` (nothing is written
    except checkpoints, when asked for).

    Parameters
    ----------
    case : Case, str, Path or mapping
        A case, the name of a built-in case, a TOML file or a nested dict.
    overrides : sequence of str
        ``KEY=VALUE`` overrides.
    progress : bool, str or callable
        True or ``"auto"``: a progress bar on a terminal, else log lines on stderr;
        ``"bar"``, ``"log"``, False; or a callable ``progress(done, total)``.
    checkpoint : path, optional
        Checkpoint file (:mod:`sssph.driver.checkpoint`), written every
        ``output.checkpoint_interval`` of simulated time and when the run is
        interrupted (SIGINT/SIGTERM; then :class:`~sssph.errors.RunInterrupted` is
        raised after writing it).
    resume : bool
        Continue from ``checkpoint`` (which must exist and belong to this case).
    catch_signals : bool, optional
        Turn SIGINT/SIGTERM into a clean stop after the current step (default: when
        ``checkpoint`` is given).

    Raises
    ------
    CaseError, IllPosedError
        Bad input (before any work).
    RunError
        The temperatures became non-finite or left the range of the maximum principle
        (with the step, time and particle).
    RunInterrupted
        After a signal (with the checkpoint written, if any).
    """
    case = load_case(case, overrides)  # type: ignore[arg-type]
    check_memory(case)
    if case.method.name != "galerkin":
        from sssph.driver.sampling import run_sampling
        return run_sampling(case, progress=progress)  # type: ignore[arg-type]
    wall0 = _time.perf_counter()
    from sssph.driver.memory import estimate_memory
    memory_estimate = estimate_memory(case).total
    start: IntegratorState | None = None
    ck_dt = 0.0
    if resume:
        if checkpoint is None:
            raise ValueError("resume=True needs the checkpoint path")
        from sssph.driver.checkpoint import CheckpointError, read_checkpoint
        ck = read_checkpoint(checkpoint)
        if ck.case != case:
            raise CheckpointError(f"the checkpoint {ck.path} belongs to another case "
                                  f"({ck.case.name!r} with other keys); resume it with "
                                  f"'sssph run --resume {ck.path.parent}'")
        start, ck_dt, ck_path_read = ck.state, float(ck.dt or 0.0), ck.path
        del ck                # the integrator copies the state; keep one reference only
    problem = build_problem(case)
    check_well_posed(problem)
    dt = time_step(problem)
    times = output_times(case)
    op = problem.operator
    T0 = np.zeros((op.n, op.P))
    T0[:, 0] = case.initial.temperature
    integ = get_integrator(case.time.integrator)
    counts, h = step_counts(times, dt)
    n_sub = int(counts[0]) if counts.size else 1
    n_total = int(counts.sum())
    if start is not None:
        from sssph.driver.checkpoint import CheckpointError
        if start.T.shape != T0.shape or abs(h - ck_dt) > 1e-12 * h:
            raise CheckpointError(f"the checkpoint {ck_path_read} does not fit the rebuilt "
                                  f"problem (state {start.T.shape} vs {T0.shape}, step "
                                  f"{ck_dt:g} s vs {h:g} s)")

    save: Callable[[IntegratorState], Path] | None = None
    if checkpoint is not None:
        from functools import partial

        from sssph.driver.checkpoint import write_checkpoint
        save = partial(write_checkpoint, Path(checkpoint), case, dt=h)

    every = 0
    if checkpoint is not None and case.output.checkpoint_interval:
        every = max(1, int(round(case.output.checkpoint_interval / h)))
    from sssph.driver.runtime import catch_interrupts, progress_reporter
    if op.needs_compile():
        if progress is not False and progress is not None and not callable(progress):
            print(f"{case.name}: compiling the operator kernel for this chaos order "
                  f"(once per installation, about 20 s)", file=sys.stderr, flush=True)
        op.warm_up()
    callback, close = progress_reporter(progress, n_total, case.name, step_time=h,
                                        end_time=case.time.end,
                                        initial=start.step if start else 0)
    resumed_at = start.step if start is not None else -1
    handover = [start]        # the only reference the integrator receives
    del start
    catch = checkpoint is not None if catch_signals is None else catch_signals
    t0 = _time.perf_counter()
    try:
        with catch_interrupts(catch) as flag:
            control = _RunControl(TemperatureGuard(case, problem, h), n_sub, save=save,
                                  checkpoint_every=every, interrupt=flag)
            out = integ.integrate(op, T0, times, dt, tolerance=case.time.tolerance,
                                  startup_steps=case.time.startup_steps, progress=callback,
                                  control=control, start=handover.pop())
    except RuntimeError as exc:
        raise RunError(str(exc)) from None
    finally:
        close()
    timings = dict(problem.timings)
    timings["integrate"] = _time.perf_counter() - t0
    # a signal during the post-processing is held until the result is complete
    with catch_interrupts(catch, after="the results are completed first"):
        return _galerkin_result(case, problem, out, timings, wall0, memory_estimate,
                                resumed_at)


def _galerkin_result(case: Case, problem: Problem, out: Any, timings: dict[str, float],
                     wall0: float, memory_estimate: int, resumed_at: int) -> Result:
    """Moments, exceedance and the labelled dataset of a finished Galerkin run."""
    from sssph.driver.memory import peak_rss

    op = problem.operator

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
        "resumed_at_step": resumed_at,
    }
    wp = op.well_posedness()
    attrs["galerkin_conductivity_min"] = wp.minimum
    attrs["galerkin_conductivity_max"] = wp.maximum
    if problem.kl is not None:
        attrs["kl_captured_fraction"] = float(problem.kl.captured_fraction)
        attrs["kl_method"] = case.conductivity.kl_method
        attrs["kl_truncation"] = problem.kl.truncation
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
        extra.update(exceedance_variables(
            p, err, threshold=case.output.threshold, samples=case.output.exceedance_samples,
            seed=case.output.seed, method="sampling of the chaos surrogate",
            exact=problem.basis is None))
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
