"""The truncation estimate's order-(p+1) system of a built problem
(:mod:`sssph.solvers.truncation`)."""

from __future__ import annotations

import numpy as np

from sssph.driver.problem import Problem
from sssph.errors import CaseError
from sssph.inputs import InputKind
from sssph.solvers.truncation import NextOrderSystem

__all__ = ["next_order"]


def next_order(problem: Problem) -> NextOrderSystem:
    """The truncation estimate's order-(p+1) system (:mod:`sssph.solvers.truncation`):
    the Galerkin operator of the same particles and inputs on the problem's chaos basis
    followed by its reduced margin (for total degree p: every index of degree p + 1), so
    that its first P modes are the problem's, with every input projected on that basis
    (:meth:`StochasticModel.coupling`: the conductivity's coupling, the random scalars' modes
    and a film coefficient's lever coupling, a random heat capacity's transform Q'), and
    the margin part of the initial state, C(0) = T_{p+1}(0) − (T_p(0), 0).

    Raises
    ------
    CaseError
        On ``chaos.error_estimate`` (``chaos.adaptive``) when the order-(p+1) system is
        not well posed or its heat capacity is not positive definite.
    """
    from sssph.uq.chaos.basis import ChaosBasis, reduced_margin
    from sssph.uq.variables import FILM_TERMS

    assert problem.basis is not None
    case = problem.case
    key = "chaos.adaptive" if case.chaos.adaptive else "chaos.error_estimate"
    margin = reduced_margin(problem.basis.multi_indices)
    basis = ChaosBasis.of(np.concatenate([problem.basis.multi_indices, margin]),
                          problem.basis.families)
    p = basis.order
    run = problem.operator
    for s in problem.model.inputs:
        degree = int(basis.multi_indices[:, s.germ].max())
        if s.kind is InputKind.FILM_COEFFICIENT and 2 * degree > FILM_TERMS - 1:
            # the margin rows need E[ψ_n Ψ_α Ψ_β] up to n = 2 × that degree
            raise CaseError(key, f"needs {s.key}'s lever expansion to degree "
                            f"{2 * degree} for its order {degree} margin, beyond the "
                            f"{FILM_TERMS - 1} it has; lower chaos.order (or "
                            f"chaos.max_terms) or set {key} = false")
    try:
        # column 0 of the run's terms is k̄ for a Gaussian or deterministic field (a
        # lognormal one's terms are rebuilt from its KL)
        coupling, kappa = problem.model.coupling(
            basis, problem.kl.terms if problem.kl is not None else None, problem.kappa[:, 0])
    except CaseError as err:       # the heat capacity transform: the mass is not definite
        raise CaseError(key, f"needs the order {p} Galerkin system, whose heat capacity is "
                        f"not positive definite at this {err.key} std; lower it, use "
                        f"distribution = \"lognormal\" for it, or set {key} = false") from None
    op = (run.with_coupling(coupling) if kappa.shape == run.kappa.shape
          else run.with_conductivity(kappa, coupling))
    wp = op.well_posedness()
    if not wp.ok:
        raise CaseError(key, f"the order {p} Galerkin system it solves is not well posed at "
                        f"this conductivity.std (smallest Galerkin conductivity "
                        f"{wp.minimum:.4g} W/(m K)); lower conductivity.std or set {key} = "
                        f"false")
    start = problem.initial_state(basis)
    start[:, :run.P] -= problem.initial_state()
    return NextOrderSystem(op, margin, start, run, coupling.transform, problem.transform)
