r"""The time-stepping choice of ``time.integrator = "auto"``, and what a run announces
before its first step.

The rule (docs/cli.md, "What a run says before it starts"):

* the explicit ``predictor-corrector`` scheme when its stable step
  :math:`C \rho c h^2 / k_{max}` (:func:`time_step`) reaches
  ``time.end`` in at most :data:`AUTO_EXPLICIT_STEPS` steps;
* otherwise ``crank-nicolson`` with the step ``output_interval / 30`` (or ``time.dt``):
  the outputs' spacing sets the time resolution. Measured against explicit runs of the
  same cases (tests/validation/test_auto_integrator.py: the paper's two problems and a
  60 × 5 mm fin): the mean within 9.6e-5 of the temperature rise and the std within
  4.9e-4 of its largest value, at every particle and output time (the error falls as
  dt², about 10× for 3× more steps). A run whose outputs are far apart resolves early
  transients less well; shorten ``time.output_interval`` or give ``time.dt``.

With ``time.dt`` given, ``auto`` takes the explicit scheme only if that step is stable
for it and reaches the end in at most :data:`AUTO_EXPLICIT_STEPS` steps.
"""

from __future__ import annotations

import dataclasses
from typing import Callable

import numpy as np
from numpy.typing import NDArray

from sssph.config import Case
from sssph.driver.problem import Problem
from sssph.errors import CaseError
from sssph.solvers.timestepping import get_integrator, step_counts

FloatArray = NDArray[np.float64]

__all__ = ["AUTO_EXPLICIT_STEPS", "IntegratorChoice", "choose_integrator", "explicit_steps",
           "explicit_note", "with_integrator", "output_times", "time_step"]

#: The most steps ``auto`` takes with the explicit scheme.
AUTO_EXPLICIT_STEPS = 10_000


@dataclasses.dataclass(frozen=True)
class IntegratorChoice:
    """The resolved case (a concrete ``time.integrator``) and why: ``reason`` a short
    sentence (empty when the case named its scheme); ``explicit_steps`` the steps the
    explicit scheme needs at its stable step (0 when not computed)."""

    case: Case
    reason: str
    explicit_steps: int = 0


def explicit_steps(case: Case, dt: float) -> int:
    """Steps [1] to reach ``time.end`` with steps of at most ``dt`` [s]."""
    return int(step_counts(output_times(case), dt)[0].sum())


def with_integrator(case: Case, integrator: str) -> Case:
    """``case`` with ``time.integrator = integrator``."""
    return case.replace(time=dataclasses.replace(case.time, integrator=integrator))


def choose_integrator(case: Case, explicit_dt: Callable[[Case], float],
                      stability_limit: Callable[[], float]) -> IntegratorChoice:
    """Resolve ``time.integrator = "auto"`` (module docstring); another name is kept.

    Parameters
    ----------
    case : Case
    explicit_dt : callable
        ``explicit_dt(case)``: the default explicit step [s] of ``case`` (its
        ``time.integrator`` the explicit scheme, no ``time.dt``): the Galerkin bound,
        or the stiffest sample's.
    stability_limit : callable
        The explicit scheme's stability limit [s] (asked only with ``time.dt`` given).
    """
    if case.time.integrator != "auto":
        return IntegratorChoice(case, "")
    explicit = with_integrator(case, "predictor-corrector")
    dt_e = explicit_dt(dataclasses.replace(
        explicit, time=dataclasses.replace(explicit.time, dt=None)))
    n_e = explicit_steps(case, dt_e)
    given = case.time.dt
    if given is not None:
        n_g = explicit_steps(case, given)
        limit = stability_limit() if n_g <= AUTO_EXPLICIT_STEPS else 0.0
        if given <= limit and n_g <= AUTO_EXPLICIT_STEPS:
            return IntegratorChoice(explicit, f"auto: explicit, time.dt = {given:g} s is "
                                    f"stable and takes {n_g} steps (at most "
                                    f"{AUTO_EXPLICIT_STEPS})", n_e)
        why = (f"time.dt = {given:g} s takes {n_g} steps" if n_g > AUTO_EXPLICIT_STEPS
               else f"time.dt = {given:g} s is above the explicit stability limit "
                    f"{limit:.3g} s")
        return IntegratorChoice(with_integrator(case, "crank-nicolson"),
                                f"auto: crank-nicolson, {why}", n_e)
    if n_e <= AUTO_EXPLICIT_STEPS:
        return IntegratorChoice(explicit, f"auto: explicit, its stable step {dt_e:.3g} s "
                                f"reaches the end in {n_e} steps (at most "
                                f"{AUTO_EXPLICIT_STEPS})", n_e)
    dt = case.time.output_interval / 30.0
    return IntegratorChoice(with_integrator(case, "crank-nicolson"),
                            f"auto: crank-nicolson with dt = output_interval / 30 = "
                            f"{dt:.3g} s, since the explicit "
                            f"scheme would need {n_e} steps of {dt_e:.3g} s (more than "
                            f"{AUTO_EXPLICIT_STEPS})", n_e)


def explicit_note(case: Case, steps: int, dt: float) -> str | None:
    """One line for an explicit scheme asked for by name that takes more than
    :data:`AUTO_EXPLICIT_STEPS` steps, with the implicit alternative (None otherwise)."""
    if not get_integrator(case.time.integrator).explicit or steps <= AUTO_EXPLICIT_STEPS:
        return None
    n_i = explicit_steps(case, case.time.output_interval / 30.0)
    return (f"the explicit {case.time.integrator!r} scheme takes {steps} steps of "
            f"{dt:.3g} s (more than {AUTO_EXPLICIT_STEPS}); time.integrator = "
            f"\"crank-nicolson\" (or \"auto\") would take {n_i} steps of "
            f"output_interval / 30 = {case.time.output_interval / 30.0:.3g} s")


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
    rho_c = case.material.rho_c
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
