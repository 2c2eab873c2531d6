r"""The non-intrusive driver: Monte Carlo and collocation on the same particles and
operators as the Galerkin run.

:func:`run_sampling` runs a whole case this way — Monte Carlo (random, Latin hypercube
or Sobol points, :mod:`sssph.uq.quadrature`) or collocation (tensor or Smolyak grids) —
batch by batch (:mod:`sssph.driver.batches`), serially or on Dask
(:mod:`sssph.driver.distributed`), and returns a Result with the layout of a Galerkin
run, with the pseudo-spectral projection onto the chaos basis

.. math:: T_\alpha \approx \frac{1}{E[\Psi_\alpha^2]} \sum_q w_q\, T(\xi_q)\,
          \Psi_\alpha(\xi_q).
"""

from __future__ import annotations

import dataclasses

import os
import time as _time
from typing import Any, Callable

import numpy as np
from numpy.typing import NDArray

from sssph.driver.batches import SamplingSetup, default_batch_size, \
    sample_conductivity_range, sampling_dt
from sssph.uq.quadrature import collocation_rule, sample_points
from sssph.uq.statistics import monte_carlo_moments, projection_coefficients

__all__ = ["run_sampling"]

FloatArray = NDArray[np.float64]


def _points(case: Any, basis: Any) -> tuple[FloatArray, FloatArray | None]:
    """Sample points of the germs (normal for Hermite variables, uniform on [−1, 1] for
    Legendre ones) and the collocation weights (None for Monte Carlo)."""
    m = case.method
    if m.name == "monte-carlo":
        z = sample_points(m.samples, basis.dim, m.sampling, m.seed)
        return basis.from_normal(z), None
    return collocation_rule(basis.dim, m.level, m.grid, basis.families)


def run_sampling(case: Any, progress: bool | Callable[[int, int], None] = True, *,
                 client: Any = None, cache_dir: Any = None, keep_cache: bool = False,
                 hook: Callable[[int], None] | None = None) -> Any:
    r"""Run a case by Monte Carlo or collocation (``method.name``) and return a
    :class:`~sssph.output.dataset.Result` with the layout of a Galerkin run.

    Each sample ξ is a deterministic run with the conductivity
    :math:`\kappa_0 + \sum_m \kappa_m \xi_m` on the particles, KL terms and pair
    weights of :func:`~sssph.driver.problem.build_problem` (built once, shared with the
    workers). Samples are grouped in batches of ``method.batch_size``
    (default :func:`default_batch_size`), each solved as one (N, S) state.

    Execution (:mod:`sssph.driver.distributed`): in-process and serial when ``method.workers``
    is 1 (or the run is one batch) and no scheduler is given; else on the Dask cluster
    at ``method.scheduler`` or on a local cluster of ``method.workers`` single-threaded
    processes (default: the machine's cores). Failed tasks are retried twice. Finished
    batches are checkpointed (one ``.npz`` of :class:`BatchStats` each) in
    ``cache_dir`` (default ``$SSSPH_CACHE_DIR``, else ``~/.cache/sssph``; ``False`` or
    ``SSSPH_CACHE_DIR=off`` turns it off), keyed by a hash of the resolved case
    (output and execution keys left out), the time step and the batch's points, so an
    interrupted run resumes without re-solving them. They are removed when the run
    completes unless ``keep_cache``.

    Results: Monte Carlo — ``mean``/``std`` are the sample moments, with
    ``mean_stderr``/``std_stderr`` (:func:`monte_carlo_moments`), and
    ``coefficients`` are the least-squares projection of the samples on the chaos basis
    of ``chaos.order`` (:func:`projection_coefficients`), which the Sobol indices use.
    Collocation — ``coefficients`` by pseudo-spectral projection, ``mean``/``std``
    from them as for Galerkin, and ``quadrature_mean``/``quadrature_std`` by direct
    quadrature of the samples (no truncation of the expansion).

    Parameters
    ----------
    case : Case
        A resolved case with ``method.name`` ``monte-carlo`` or ``collocation``.
    progress : bool or callable
        tqdm bar of samples done, or ``progress(done, total)``; False for none.
    client : distributed.Client, optional
        Use this client (overrides ``method.scheduler`` and ``method.workers``).
    cache_dir : str, Path or False, optional
        Checkpoint directory.
    keep_cache : bool
        Keep the checkpoints after a successful run.
    hook : callable, optional
        ``hook(batch_index)`` called before each batch is solved, where it runs (tests
        use it to inject failures).
    """
    from sssph.driver import distributed as dist
    from sssph._version import __version__
    from sssph.config import ChaosSpec, load_case
    from sssph.config.schema import mean_of
    from sssph.uq.chaos.basis import ChaosBasis
    from sssph.errors import CaseError, IllPosedError
    from sssph.operator.coupling import deterministic_coupling
    from sssph.output.dataset import Result, build_dataset, exceedance_variables
    from sssph.uq.statistics import exceedance_probability
    from sssph.driver.checks import warn_negative_conductivity
    from sssph.driver.problem import build_problem, geometry_variables
    from sssph.driver.schedule import output_times

    case = load_case(case)
    kind = case.method.name
    if kind not in ("monte-carlo", "collocation"):
        raise CaseError("method.name", f"run_sampling runs 'monte-carlo' or 'collocation', "
                        f"not {kind!r}")
    if case.conductivity.std <= 0.0 and not case.random_inputs():
        raise CaseError("conductivity.std", f"method '{kind}' needs a random input "
                        f"(conductivity.std > 0 or a random scalar)")
    wall0 = _time.perf_counter()
    timings: dict[str, float] = {}
    build = case if case.chaos.order >= 1 else case.replace(chaos=ChaosSpec(1))
    problem = build_problem(build)
    M = problem.n_kl
    basis = ChaosBasis.create(problem.n_variables, case.chaos.order, problem.basis.families)
    op = problem.operator.with_coupling(deterministic_coupling())
    xi, weights = _points(case, basis)
    log_kappa = problem.log_kappa
    lo, hi = sample_conductivity_range(op, xi[:, :M], log_kappa=log_kappa)
    if lo <= 0.0:
        other = (f", or lower method.level (now {case.method.level})"
                 if kind == "collocation" else
                 f", or change method.seed (now {case.method.seed}) to draw other samples")
        raise IllPosedError(
            f"a {kind} sample has a non-positive conductivity ({lo:.4g} W/(m K)); a Gaussian "
            f"field of std {case.conductivity.std:g} is too wide for these points: reduce "
            f"conductivity.std{other}")
    warn_negative_conductivity(problem)
    ratio = problem.model.sample_heat_capacity(xi[:, M:])
    rho_min = None if ratio is None else case.material.rho_c * float(ratio.min())

    def sample_dt(c: Any) -> float:
        return sampling_dt(dataclasses.replace(problem, case=c), op, xi[:, :M], log_kappa,
                           rho_min)

    def stable() -> float:
        """time.dt when it is stable for the explicit scheme on every sample, else 0."""
        from sssph.driver.schedule import with_integrator

        try:
            return sample_dt(with_integrator(case, "predictor-corrector"))
        except CaseError:
            return 0.0

    from sssph.driver.schedule import choose_integrator

    choice = choose_integrator(case, sample_dt, stable)
    if choice.case is not case:         # time.integrator = "auto", resolved
        case = choice.case
        problem = dataclasses.replace(problem, case=case)
    dt = sample_dt(case)
    times = output_times(case)
    from sssph.driver.guard import TemperatureGuard

    # the flux bound's conductivity is set per batch (solve_samples: its smallest one)
    guard = TemperatureGuard.from_parts(case, problem.particles.positions, problem.particles.h,
                                        case.material.conductivity, dt)
    setup = SamplingSetup(op, basis, times, dt, float(mean_of(case.initial.temperature) or 0.0),
                          case.time.integrator, case.time.tolerance, case.time.startup_steps,
                          kind, case.output.threshold if kind == "monte-carlo" else None,
                          guard, problem.model, log_kappa)
    n = xi.shape[0]
    workers = case.method.workers or (os.cpu_count() or 1)
    bs = case.method.batch_size or default_batch_size(n, workers)
    bounds = [(s, min(n, s + bs)) for s in range(0, n, bs)]
    batches = [(xi[a:b], None if weights is None else weights[a:b]) for a, b in bounds]
    if cache_dir is None and case.method.cache_dir is not None:
        cache_dir = False if case.method.cache_dir in ("off", "") else case.method.cache_dir
    cache = dist.BatchCache.open(cache_dir, dist.case_key(case, dt))
    timings["setup"] = _time.perf_counter() - wall0

    t0 = _time.perf_counter()
    report = dist.run_batches(setup, batches, client=client, scheduler=case.method.scheduler,
                              workers=workers, cache=cache, progress=progress,
                              label=f"{case.name} ({kind})", hook=hook)
    timings["solve"] = _time.perf_counter() - t0
    stats = report.stats

    t0 = _time.perf_counter()
    coef, how = projection_coefficients(stats, basis, kind)
    m = case.method
    attrs: dict[str, Any] = {
        "sssph_version": __version__, "method": kind, "n_samples": int(n),
        "integrator": case.time.integrator, "dt": dt,
        "integrator_choice": choice.reason or "given by time.integrator",
        "n_steps": int(stats.steps // max(1, len(batches))),
        "n_particles": op.n, "n_modes": basis.size,
        "smoothing_length": problem.particles.h,
        "conductivity_form": case.sph.conductivity_mean,
        "sample_conductivity_min": lo, "sample_conductivity_max": hi,
        "batch_size": int(bs), "n_batches": len(batches),
        "cached_batches": int(report.cached), "workers": int(report.workers),
        "scheduler": report.scheduler, "solve_time_s": float(stats.seconds),
        "coefficients_method": how,
    }
    if problem.kl is not None:
        attrs.update(kl_captured_fraction=float(problem.kl.captured_fraction),
                     kl_method=case.conductivity.kl_method,
                     kl_truncation=problem.kl.truncation)
    if kind == "monte-carlo":
        attrs.update(sampling=m.sampling, seed=int(m.seed))
    else:
        attrs.update(grid=m.grid, level=int(m.level))
    if stats.iterations:
        attrs["cg_iterations_mean"] = stats.iterations / max(1, stats.steps)
    extra: dict[str, Any] = {}
    moments = None
    if kind == "monte-carlo":
        moments = monte_carlo_moments(stats)
        extra["mean_stderr"] = (("time", "particle"), moments.mean_stderr, {
            "units": "degC", "long_name": "standard error of the sample mean",
            "formula": "s / sqrt(n)"})
        extra["std_stderr"] = (("time", "particle"), moments.std_stderr, {
            "units": "degC", "long_name": "standard error of the sample standard deviation",
            "formula": "sqrt((m4 - (n-3)/(n-1) s^4) / n) / (2 s) (delta method)"})
    else:
        W = stats.weight
        qmean = stats.shift + stats.wsum / W                  # type: ignore[operator]
        qvar = stats.wsq / W - (stats.wsum / W) ** 2          # type: ignore[operator]
        extra["quadrature_mean"] = (("time", "particle"), qmean, {
            "units": "degC", "long_name": "mean temperature by direct quadrature"})
        extra["quadrature_std"] = (("time", "particle"), np.sqrt(np.maximum(qvar, 0.0)), {
            "units": "degC", "long_name": "standard deviation by direct quadrature"})
    thr = case.output.threshold
    if thr is not None:
        if kind == "monte-carlo":
            assert stats.exceed is not None
            p = stats.exceed / n
            err = np.sqrt(p * (1.0 - p) / n)
            how_p = "fraction of the Monte Carlo samples"
            samples = n
        else:
            p, err = exceedance_probability(coef, lambda z: basis.evaluate(basis.from_normal(z)),
                                            basis.dim, thr, case.output.exceedance_samples,
                                            case.output.seed)
            how_p = "sampling of the chaos surrogate"
            samples = case.output.exceedance_samples
        extra.update(exceedance_variables(p, err, threshold=thr, samples=samples,
                                          method=how_p))
    extra = {**(extra or {}), **geometry_variables(problem)}
    # the walls' powers from the projected coefficients; chaos.order = 0 projects on the
    # mean alone, the first mode of the problem's order-1 basis (the others zero)
    from sssph.driver.power import wall_power_variables

    full = np.zeros(coef.shape[:-1] + (problem.operator.P,))
    full[..., :coef.shape[-1]] = coef
    extra.update(wall_power_variables(problem, full))
    ds = build_dataset(case=case, positions=problem.particles.positions,
                       volumes=problem.particles.volumes, times=times, coefficients=coef,
                       multi_index=np.asarray(basis.multi_indices, np.int64),
                       norms=np.asarray(basis.norms, np.float64),
                       kl_eigenvalues=(problem.kl.eigenvalues if problem.kl is not None
                                       else np.zeros(0)), kl_terms=problem.kl_terms,
                       conductivity_mean=problem.conductivity_moments()[0], attrs=attrs,
                       extra=extra, variables=problem.variables,
                       conductivity_std=problem.conductivity_moments()[1])
    ds["coefficients"].attrs["projection"] = how
    if moments is not None:
        ds["mean"] = (("time", "particle"), moments.mean, {
            "units": "degC", "long_name": "mean temperature (sample mean)"})
        ds["std"] = (("time", "particle"), moments.std, {
            "units": "degC", "long_name": "standard deviation of temperature "
            "(sample standard deviation, n - 1)"})
    timings["postprocess"] = _time.perf_counter() - t0
    timings["total"] = _time.perf_counter() - wall0
    ds.attrs["wall_time_s"] = timings["total"]
    cache.finish(report.keys, keep=keep_cache)
    return Result(ds, case, timings)
