r"""The physical checks of a built problem: a Galerkin system that is not definite is
refused, a Gaussian conductivity that is often negative is warned about.

Examples
--------
>>> from sssph.driver.problem import build_problem
>>> wp = check_well_posed(build_problem("paper-dirichlet", ["domain.resolution=12"]))
>>> wp.ok
True
"""

from __future__ import annotations

from typing import Any

import numpy as np

from sssph.driver.problem import Problem
from sssph.errors import IllPosedError
from sssph.operator.galerkin import WellPosedness

__all__ = ["NEGATIVE_PROBABILITY_WARNING", "check_well_posed", "point_text",
           "warn_negative_conductivity"]


#: A Gaussian conductivity negative with a larger probability than this at some particle
#: gets a warning.
NEGATIVE_PROBABILITY_WARNING = 1e-6


def point_text(point: Any) -> str:
    """A particle's position as ``x = … m, y = … m`` (and ``z = … m`` in 3-D), for
    messages."""
    return ", ".join(f"{axis} = {float(v):.4g} m" for axis, v in zip("xyz", point))


def warn_negative_conductivity(problem: Problem) -> float:
    """Warn (:class:`~sssph.errors.SssphWarning`) when the truncated Gaussian conductivity
    is negative with a probability above :data:`NEGATIVE_PROBABILITY_WARNING` at some
    particle; returns the largest probability (0 for a deterministic problem)."""
    import warnings

    from sssph.errors import SssphWarning

    if problem.kl is None or problem.lognormal:
        return 0.0
    case, positions = problem.case, problem.particles.positions
    kbar, terms = problem.kappa[:, 0], problem.kappa[:, 1:]
    from sssph.uq.statistics import negative_conductivity_probability

    p = negative_conductivity_probability(kbar, terms)
    i = int(np.argmax(p))
    if p[i] <= NEGATIVE_PROBABILITY_WARNING:
        return float(p[i])
    warnings.warn(
        f"the Gaussian conductivity is negative with probability up to {p[i]:.3g} "
        f"({100 * p[i]:.2g} %) at a particle (particle {i}, {point_text(positions[i])}): "
        f"so many of its realisations are not physical; lower conductivity.std (now "
        f"{case.conductivity.std:g}) for a physically meaningful spread",
        SssphWarning, stacklevel=3)
    return float(p[i])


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
    where = point_text(problem.particles.positions[wp.argmin])
    std_max = case.conductivity.std * wp.std_limit_factor
    from sssph.uq.chaos.bounds import galerkin_radius

    # order p' is well posed when r_{p'+1} < min_p k0/(r sigma) * r
    lower = [p for p in range(case.chaos.order - 1, 0, -1)
             if galerkin_radius(p) < wp.std_limit_factor * wp.radius]
    hint_order = f", or lower chaos.order to {lower[0]}" if lower else ""
    raise IllPosedError(
        f"ill-posed stochastic Galerkin system: the smallest Galerkin conductivity is "
        f"{wp.minimum:.4g} W/(m K) (k - r_{case.chaos.order + 1}*sigma with r = {wp.radius:.4g}) "
        f"at particle {wp.argmin} ({where}); it must be > 0. "
        f"Reduce conductivity.std (now {case.conductivity.std:g}) below "
        f"{0.999 * std_max:.4g}{hint_order} (now chaos.order = {case.chaos.order})")
