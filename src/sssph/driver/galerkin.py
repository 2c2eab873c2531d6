"""The intrusive Galerkin driver: one coupled run of the chaos coefficients, then the
moments, Sobol indices and exceedance of the result.

:func:`run_galerkin` steps the problem of :func:`~sssph.driver.problem.build_problem`
with the case's integrator (checkpoints, interrupts and the temperature guard on every
step) and post-processes the coefficients into an
:class:`~sssph.output.dataset.Result`; :func:`sssph.run` dispatches to it.
"""

from __future__ import annotations

import dataclasses
import sys
import time as _time
import warnings
from pathlib import Path
from functools import partial
from typing import TYPE_CHECKING, Any, Callable, TypeVar

import numpy as np
import xarray as xr
from numpy.typing import NDArray

from sssph._version import __version__
from sssph.config import Case
from sssph.driver.guard import TemperatureGuard
from sssph.driver.power import wall_power_variables
from sssph.driver.schedule import choose_integrator, explicit_note, output_times, time_step
from sssph.driver.checks import check_well_posed, warn_negative_conductivity
from sssph.driver.problem import Problem, build_problem, geometry_variables
from sssph.errors import RunError, RunInterrupted
from sssph.output.dataset import Result, build_dataset, exceedance_variables
from sssph.solvers.timestepping import IntegratorState, get_integrator, step_counts
from sssph.uq.statistics import exceedance_probability, surrogate_quantiles

if TYPE_CHECKING:
    from sssph.driver.probes import ProbeRecorder
    from sssph.driver.runtime import InterruptFlag

R = TypeVar("R")

__all__ = ["run_galerkin", "run_adaptive"]

FloatArray = NDArray[np.float64]


class _RunControl:
    """Per-step hook: the temperature guard, the probes, periodic checkpoints and
    interrupts."""

    def __init__(self, guard: TemperatureGuard | None, n_sub: int, *,
                 save: Callable[[IntegratorState], Path] | None = None,
                 checkpoint_every: int = 0, interrupt: Any = None,
                 probes: ProbeRecorder | None = None,
                 estimate: _TruncationRecords | None = None) -> None:
        self.guard = guard
        self.probes = probes
        self.estimate = estimate
        self.n_sub = max(n_sub, 1)
        self.save = save
        self.every = checkpoint_every
        self.interrupt = interrupt
        self.saved: Path | None = None

    def after_step(self, step: int, time: float, T: FloatArray,
                   state: Callable[[], IntegratorState]) -> None:
        if self.guard is not None:
            self.guard.check(step, time, T, full=step % self.n_sub == 0)
        if self.probes is not None:
            self.probes.record(step, T)
        if self.estimate is not None:
            self.estimate.after_step(step, T)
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


#: Implicit-Euler steps of the truncation estimate per output interval (at most).
ESTIMATE_STEPS = 4
#: Relative residual of its CG solves: the estimate needs a few digits, not ten.
ESTIMATE_TOLERANCE = 1e-4


class _TruncationRecords:
    """Drives a :class:`~sssph.solvers.truncation.TruncationEstimator` from the run's
    steps: an estimator step every ``every`` run steps and at each output time, and the
    std error estimate recorded at the output times."""

    def __init__(self, problem: Problem, n_sub: int, h: float, n_out: int,
                 T0: FloatArray) -> None:
        from sssph.driver.estimate import next_order
        from sssph.solvers.truncation import TruncationEstimator

        self.n_sub, self.h = max(n_sub, 1), h
        self.every = max(1, -(-self.n_sub // ESTIMATE_STEPS))
        system = next_order(problem)
        self.margin = system.margin
        self.estimator = TruncationEstimator(system, tolerance=ESTIMATE_TOLERANCE)
        self.records = np.zeros((n_out, problem.operator.n))
        #: Σ_i V_i E[Ψ_β²] C_iβ² of each margin index β at the output times [K² m²]
        self.energy = np.zeros((n_out, self.margin.shape[0]))
        self._volumes = problem.particles.volumes
        self.last: int = 0          # the run step of the estimator's latest advance
        self.record(0, T0)          # t = 0: the margin part of the initial state

    def record(self, k: int, T: FloatArray) -> None:
        """The estimate and the margin energy at output time k for the run's state T."""
        self.records[k] = self.estimator.std_error(T)
        self.energy[k] = self.estimator.margin_energy(self._volumes)

    def steps(self) -> tuple[float, ...]:
        """The step lengths [s] the estimator takes."""
        rest = self.n_sub % self.every
        return tuple({self.every * self.h, *((rest * self.h,) if rest else ())})

    def last_advance(self, step: int) -> int:
        """The latest run step <= ``step`` at which the estimator advanced."""
        base = (step // self.n_sub) * self.n_sub
        return base + ((step - base) // self.every) * self.every

    def after_step(self, step: int, T: FloatArray) -> None:
        within = step % self.n_sub
        if within % self.every == 0:
            self.estimator.advance(T, (step - self.last) * self.h)
            self.last = step
        if within == 0:
            self.record(step // self.n_sub, T)


#: Dörfler marking of the adaptive order: the margin terms carrying this share of the
#: estimated error energy are added at each enrichment.
MARKING = 0.5


def run_adaptive(case: Case, progress: bool | str | Callable[[int, int], None] = True, *,
                 catch_signals: bool | None = None) -> Result:
    r"""An adaptive-order Galerkin run (``chaos.adaptive``).

    From total degree ``chaos.order``, each run estimates its truncation error
    (:mod:`sssph.solvers.truncation`) and the error energy
    :math:`E_\beta = \max_t \sum_i V_i E[\Psi_\beta^2] c_{i\beta}^2` of every term β
    of the reduced margin; while the largest ``chaos_error_estimate`` exceeds
    ``chaos.tolerance``, the fewest margin terms that carry :data:`MARKING` of
    :math:`\sum_\beta E_\beta` are added (the set stays downward closed) and the run
    is repeated. So the degree grows in the variables that matter (anisotropic sets).
    The result is the last run's, with ``adaptive_terms`` and ``adaptive_estimate``
    (per enrichment) and the attribute ``chaos_index_set = "adaptive"``.
    """
    import dataclasses

    from sssph.uq.chaos.basis import graded

    ch = case.chaos
    assert ch.tolerance is not None
    run_case = dataclasses.replace(case, chaos=dataclasses.replace(ch, error_estimate=True))
    talk = progress is not False and progress is not None and not callable(progress)
    mi = None
    terms: list[int] = []
    estimates: list[float] = []
    reached = False
    while True:
        res = run_galerkin(run_case, progress, catch_signals=catch_signals, multi_indices=mi)
        ds = res.dataset
        est = float(ds["chaos_error_estimate_max"].max())
        current = np.asarray(ds["multi_index"].values, np.int64)
        terms.append(current.shape[0])
        estimates.append(est)
        reached = est <= ch.tolerance
        energy = np.asarray(ds["margin_energy"].values).max(axis=0)
        margin = np.asarray(ds["margin_index"].values, np.int64)
        order = np.argsort(-energy, kind="stable")
        share = np.cumsum(energy[order]) / max(float(energy.sum()), 1e-300)
        take = order[: int(np.searchsorted(share, MARKING)) + 1]
        new = graded(np.concatenate([current, margin[take]]))
        if talk:
            degrees = ", ".join(f"xi_{m + 1} {int(current[:, m].max())}"
                                for m in range(current.shape[1]))
            what = ("reached" if reached else
                    f"above; adding {take.size} term(s)" if new.shape[0] <= ch.max_terms
                    else "above; chaos.max_terms reached")
            print(f"{case.name}: adaptive chaos: {current.shape[0]} terms (largest degree "
                  f"per variable: {degrees}), estimated std error {est:.3g} °C, tolerance "
                  f"{ch.tolerance:g} °C: {what}", file=sys.stderr, flush=True)
        if reached or new.shape[0] > ch.max_terms:
            break
        mi = new
    ds.attrs["chaos_index_set"] = "adaptive"
    ds.attrs["chaos_tolerance"] = float(ch.tolerance)
    ds.attrs["chaos_tolerance_reached"] = int(reached)
    ds["adaptive_terms"] = ("enrichment", np.array(terms, np.int64),
                            {"long_name": "chaos terms of each adaptive run"})
    ds["adaptive_estimate"] = ("enrichment", np.array(estimates), {
        "units": "degC", "long_name": "largest chaos_error_estimate of each adaptive run"})
    if not reached:
        import warnings

        from sssph.errors import SssphWarning

        warnings.warn(f"chaos.adaptive stopped at {terms[-1]} terms (chaos.max_terms = "
                      f"{ch.max_terms}) with an estimated std error of {estimates[-1]:.3g} "
                      f"°C, above chaos.tolerance = {ch.tolerance:g} °C", SssphWarning,
                      stacklevel=2)
    return res


def run_galerkin(case: Case, progress: bool | str | Callable[[int, int], None] = True, *,
                 checkpoint: str | Path | None = None, resume: bool = False,
                 catch_signals: bool | None = None, multi_indices: Any = None) -> Result:
    """Run a validated Galerkin case (:func:`sssph.run` has the parameters and errors);
    ``multi_indices``: a chaos index set instead of total degree ``chaos.order``."""
    wall0 = _time.perf_counter()
    from sssph.driver.memory import estimate_memory
    memory_estimate = estimate_memory(case).total
    start: IntegratorState | None = None
    ck_case: Case | None = None
    ck_dt = 0.0
    ck_probes: FloatArray | None = None
    ck_extra: dict[str, FloatArray] = {}
    if resume:
        if checkpoint is None:
            raise ValueError("resume=True needs the checkpoint path")
        from sssph.driver.checkpoint import CheckpointError, read_checkpoint
        ck = read_checkpoint(checkpoint)
        ck_case = ck.case
        start, ck_dt, ck_path_read = ck.state, float(ck.dt or 0.0), ck.path
        ck_extra = ck.extra
        ck_probes = ck_extra.get("probe_coefficients")
        del ck                # the integrator copies the state; keep one reference only
    problem = build_problem(case, multi_indices=multi_indices)
    check_well_posed(problem)
    warn_negative_conductivity(problem)
    given = case
    choice = choose_integrator(
        case, lambda c: time_step(dataclasses.replace(problem, case=c)),
        lambda: 2.0 / problem.operator.spectral_radius())
    if choice.case is not case:         # time.integrator = "auto", resolved
        case = choice.case
        problem = dataclasses.replace(problem, case=case)
    if ck_case is not None and ck_case != case and ck_case != given:
        from sssph.driver.checkpoint import CheckpointError
        raise CheckpointError(f"the checkpoint {ck_path_read} belongs to another case "
                              f"({ck_case.name!r} with other keys); resume it with "
                              f"'sssph run --resume {ck_path_read.parent}'")
    dt = time_step(problem)
    times = output_times(case)
    op = problem.operator
    T0 = problem.to_state(problem.initial_state())
    integ = get_integrator(case.time.integrator)
    counts, h = step_counts(times, dt)
    n_sub = int(counts[0]) if counts.size else 1
    n_total = int(counts.sum())
    talk = progress is not False and progress is not None and not callable(progress)
    note = explicit_note(case, n_total, h)
    if note is not None:
        from sssph.errors import SssphWarning

        warnings.warn(note, SssphWarning, stacklevel=2)
    if talk:
        why = f"; {choice.reason}" if choice.reason else ""
        import numba

        threads = numba.get_num_threads()
        print(f"{case.name}: {n_total} steps of {h:.4g} s to t = {case.time.end:g} s, "
              f"{case.time.integrator}{why}; {threads} thread{'s' if threads > 1 else ''}",
              file=sys.stderr, flush=True)
    if start is not None:
        from sssph.driver.checkpoint import CheckpointError
        if start.T.shape != T0.shape or abs(h - ck_dt) > 1e-12 * h:
            raise CheckpointError(f"the checkpoint {ck_path_read} does not fit the rebuilt "
                                  f"problem (state {start.T.shape} vs {T0.shape}, step "
                                  f"{ck_dt:g} s vs {h:g} s)")

    probes = None
    if case.output.probes:
        from sssph.driver.probes import ProbeRecorder
        probes = ProbeRecorder(case, problem, h, n_total)
        if start is None:
            probes.record(0, T0)
        elif ck_probes is not None and ck_probes.shape == probes.coefficients.shape:
            probes.coefficients[...] = ck_probes      # the records before the checkpoint
        else:
            probes.record(start.step, start.T)

    estimate = None
    if case.chaos.error_estimate and problem.basis is not None and problem.n_variables > 0:
        estimate = _TruncationRecords(problem, n_sub, h, counts.size + 1, T0)
        if start is not None:
            ck_c, ck_r = ck_extra.get("chaos_correction"), ck_extra.get("chaos_error_records")
            if (ck_c is None or ck_r is None or ck_c.shape != estimate.estimator.c.shape
                    or ck_r.shape != estimate.records.shape):
                from sssph.driver.checkpoint import CheckpointError
                raise CheckpointError(f"the checkpoint {ck_path_read} holds no truncation "
                                      f"estimate state for chaos.error_estimate")
            estimate.estimator.c[...] = ck_c
            estimate.records[...] = ck_r
            estimate.last = estimate.last_advance(start.step)

    save: Callable[[IntegratorState], Path] | None = None
    if checkpoint is not None:
        from sssph.driver.checkpoint import write_checkpoint
        kept: dict[str, FloatArray] = {}
        if probes is not None:
            kept["probe_coefficients"] = probes.coefficients
        if estimate is not None:
            kept["chaos_correction"] = estimate.estimator.c
            kept["chaos_error_records"] = estimate.records
        save = partial(write_checkpoint, Path(checkpoint), case, dt=h, extra=kept)

    every = 0
    if checkpoint is not None and case.output.checkpoint_interval:
        every = max(1, int(round(case.output.checkpoint_interval / h)))
    from sssph.driver.runtime import DeferredProgress, catch_interrupts, run_in_thread
    if op.needs_compile():
        if talk:
            print(f"{case.name}: compiling the operator kernel for this chaos order "
                  f"(once per installation, about 20 s)", file=sys.stderr, flush=True)
        run_in_thread(op.warm_up)
    # every kernel of the steps compiles (first run after installing) or loads from
    # numba's cache before the first step, not silently inside it; a Ctrl-C then acts
    # at once (there is no step to finish)
    compiling = (f"{case.name}: compiling the numerical kernels (the first run after "
                 f"installing; they are cached afterwards)" if talk else None)
    # the bar and its clock begin after the set-up (see _prepare)
    reporter = DeferredProgress(progress, n_total, case.name, step_time=h,
                                end_time=case.time.end, initial=start.step if start else 0)
    resumed_at = start.step if start is not None else -1
    handover = [start]        # the only reference the integrator receives
    del start
    catch = checkpoint is not None if catch_signals is None else catch_signals
    t0 = _time.perf_counter()
    try:
        with catch_interrupts(catch) as flag:
            guard = TemperatureGuard(case, problem, h)
            if problem.transform is not None:
                guard.mean_weights = problem.transform[0]      # E[T] = U Q[0]
            control = _RunControl(guard, n_sub, save=save,
                                  checkpoint_every=every, interrupt=flag, probes=probes,
                                  estimate=estimate)
            out = integ.integrate(op, T0, times, dt, tolerance=case.time.tolerance,
                                  startup_steps=case.time.startup_steps,
                                  progress=reporter.update, control=control,
                                  start=handover.pop(),
                                  prepare=partial(_prepare, flag, compiling, reporter.start,
                                                  _estimate_setup(estimate)))
    except RuntimeError as exc:
        raise RunError(str(exc)) from None
    finally:
        reporter.close()
    timings = dict(problem.timings)
    timings["integrate"] = _time.perf_counter() - t0
    # a signal during the post-processing is held until the result is complete
    with catch_interrupts(catch, after="the results are completed first") as flag:
        result = _galerkin_result(case, problem, out, timings, wall0, memory_estimate,
                                  resumed_at, probes, estimate, choice.reason)
    result.interrupted = flag.name
    return result


def _normal_evaluate(basis: Any) -> Callable[[FloatArray], FloatArray]:
    """Ψ at the germs of standard normal draws z (:meth:`ChaosBasis.from_normal`)."""
    return lambda z: basis.evaluate(basis.from_normal(z))


def _kl_truncation_variables(case: Case, problem: Problem, snapshots: FloatArray,
                             norms: FloatArray) -> dict[str, Any]:
    """``kl_variance_fraction`` (particle) and ``kl_std_lost_estimate`` (time, particle)."""
    from sssph.uq.statistics import kl_dropped_std

    assert problem.kl is not None and problem.basis is not None
    # the Gaussian field's variance (ln k's for a lognormal field)
    sigma2 = problem.field_std ** 2
    captured = np.sum(problem.kl_terms ** 2, axis=1) / sigma2 if sigma2 > 0 else \
        np.ones(problem.operator.n)
    lost = kl_dropped_std(snapshots, norms, problem.basis.first_order_modes()[:problem.n_kl],
                          problem.kl.eigenvalues, sigma2 * float(problem.particles.volumes.sum()),
                          case.conductivity.kl_cluster_tolerance)
    return {
        "kl_variance_fraction": ("particle", captured, {
            "long_name": "fraction of the conductivity variance the KL terms capture"}),
        "kl_std_lost_estimate": (("time", "particle"), lost, {
            "units": "degC", "long_name": "rough estimate of the std of T the dropped KL "
            "terms would add (as much per unit variance as the last kept cluster)"}),
    }


def _estimate_setup(estimate: _TruncationRecords | None) -> Callable[[], None]:
    """The truncation estimate's set-up (solvers, kernels), for :func:`_prepare`."""
    if estimate is None:
        return lambda: None
    return lambda: estimate.estimator.prime(*estimate.steps())


def _prepare(flag: InterruptFlag, message: str | None, then: Callable[[], None],
             before: Callable[[], None], setup: Callable[[], R]) -> R:
    """The set-up before the first step, in a worker thread: ``before()`` (the run's
    own, e.g. the truncation estimate's solvers), then the integrator's ``setup()``. A
    signal acts at once (there is no step to finish), and ``message`` is printed if it
    takes over a second (a first run's compilation); ``then()`` follows (the progress
    display)."""
    from sssph.driver.runtime import run_in_thread, say_if_slow

    def both() -> R:
        before()
        return setup()

    with flag.immediately(), say_if_slow(message):
        result = run_in_thread(both)
    then()
    return result


def _galerkin_result(case: Case, problem: Problem, out: Any, timings: dict[str, float],
                     wall0: float, memory_estimate: int, resumed_at: int,
                     probes: ProbeRecorder | None = None,
                     estimate: _TruncationRecords | None = None,
                     integrator_choice: str = "") -> Result:
    """Moments, exceedance and the labelled dataset of a finished Galerkin run
    (``integrator_choice``: why ``auto`` chose the scheme, empty when the case named it)."""
    from sssph.driver.memory import peak_rss

    op = problem.operator
    if problem.transform is not None:       # a random heat capacity: T = U Qᵀ
        import dataclasses

        out = dataclasses.replace(out, snapshots=problem.from_state(out.snapshots))
        if probes is not None:
            probes.coefficients[...] = problem.from_state(probes.coefficients)

    t0 = _time.perf_counter()
    extra: dict[str, Any] = {}
    attrs: dict[str, Any] = {
        "sssph_version": __version__,
        "method": "galerkin",
        "integrator": case.time.integrator,
        "integrator_choice": integrator_choice or "given by time.integrator",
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
    o = case.output
    levels = np.asarray(o.quantiles, np.float64)
    p: FloatArray | None = None
    if o.quantile_map:
        # the quantiles (and the exceedance) from one seeded set of surrogate samples
        if problem.basis is None:
            qmap = np.repeat(out.snapshots[..., :1], levels.size, axis=-1)
            if o.threshold is not None:
                p = (out.snapshots[..., 0] > o.threshold).astype(float)
        else:
            z = np.random.default_rng(o.seed).standard_normal((o.exceedance_samples,
                                                               problem.n_variables))
            qmap, p = surrogate_quantiles(out.snapshots,
                                          problem.basis.evaluate(problem.basis.from_normal(z)),
                                          levels, o.threshold)
        extra["quantile"] = xr.DataArray(
            qmap, dims=("time", "particle", "q"), coords={"q": levels},
            attrs={"units": "degC", "samples": o.exceedance_samples, "seed": o.seed,
                   "long_name": "quantiles of temperature (sampled chaos surrogate)"})
    if estimate is not None:
        rec = estimate.records
        extra["chaos_error_estimate"] = (
            ("time", "particle"), rec,
            {"units": "degC", "long_name": "estimated chaos truncation error of the std "
             "(the change one more chaos order brings)", "method": "order p+1 correction "
             "forced by the Galerkin residual, implicit Euler, "
             f"{estimate.every} run steps per estimator step"})
        extra["chaos_error_estimate_max"] = (
            "time", rec.max(axis=1),
            {"units": "degC", "long_name": "largest chaos_error_estimate over the particles"})
        extra["margin_index"] = (("margin", "variable"), estimate.margin, {
            "long_name": "the reduced margin of the chaos index set (the terms one "
            "enrichment may add)"})
        extra["margin_energy"] = (("time", "margin"), estimate.energy, {
            "units": "degC2 m2", "long_name": "sum_i V_i E[Psi^2] c_i^2 of each margin "
            "term in the truncation estimate's correction"})
    if problem.kl is not None and problem.basis is not None and problem.basis.order >= 1:
        extra.update(_kl_truncation_variables(case, problem, out.snapshots, op.norms))
    if probes is not None:
        evaluate = _normal_evaluate(problem.basis) if problem.basis is not None else None
        extra.update(probes.variables(evaluate, problem.n_variables, op.norms, levels,
                                      o.exceedance_samples, o.seed))
    if o.threshold is not None:
        if p is None and problem.basis is None:
            p = (out.snapshots[..., 0] > o.threshold).astype(float)
        elif p is None:
            p, _ = exceedance_probability(out.snapshots, _normal_evaluate(problem.basis),
                                          problem.n_variables, o.threshold,
                                          o.exceedance_samples, o.seed)
        # the binomial standard error (0 for a deterministic run: p is exact)
        err = (np.zeros_like(p) if problem.basis is None
               else np.sqrt(p * (1.0 - p) / o.exceedance_samples))
        extra.update(exceedance_variables(
            p, err, threshold=o.threshold, samples=case.output.exceedance_samples,
            seed=case.output.seed, method="sampling of the chaos surrogate",
            exact=problem.basis is None))
    kl_eig = problem.kl.eigenvalues if problem.kl is not None else np.zeros(0)
    kl_terms = problem.kl_terms
    k_mean, k_std = problem.conductivity_moments()
    timings["postprocess"] = _time.perf_counter() - t0
    timings["total"] = _time.perf_counter() - wall0
    attrs["wall_time_s"] = timings["total"]
    attrs["memory_estimate_bytes"] = memory_estimate
    attrs["peak_rss_bytes"] = peak_rss()
    extra = {**(extra or {}), **geometry_variables(problem),
             **wall_power_variables(problem, out.snapshots)}
    ds = build_dataset(case=case, positions=problem.particles.positions,
                       volumes=problem.particles.volumes, times=out.times,
                       coefficients=out.snapshots, multi_index=problem.multi_index,
                       norms=op.norms, kl_eigenvalues=kl_eig, kl_terms=kl_terms,
                       conductivity_mean=k_mean, attrs=attrs, extra=extra,
                       variables=problem.variables or None, conductivity_std=k_std)
    if problem.lognormal:
        ds.attrs["conductivity_distribution"] = "lognormal"
        ds["kl_terms"].attrs.update(units="1", long_name="sqrt(lambda_m) phi_m of ln k at "
                                    "particles")
        ds["kl_eigenvalues"].attrs.update(units="m2", long_name="KL eigenvalues lambda_m of "
                                          "ln k")
    return Result(ds, case, timings)
