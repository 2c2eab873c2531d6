r"""The time-stepping choice of ``time.integrator = "auto"``, and what a run announces
before its first step.

The rule (docs/cli.md, "What a run says before it starts"):

* the explicit ``predictor-corrector`` scheme when its stable step
  :math:`C \rho c h^2 / k_{max}` (:func:`~sssph.driver.problem.time_step`) reaches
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

from sssph.config import Case
from sssph.solvers.timestepping import get_integrator, step_counts

__all__ = ["AUTO_EXPLICIT_STEPS", "IntegratorChoice", "choose_integrator", "explicit_steps",
           "explicit_note", "with_integrator"]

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
    from sssph.driver.problem import output_times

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
