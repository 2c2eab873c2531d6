r"""A posteriori estimate of the chaos truncation error of an order-p Galerkin run.

Let :math:`u_p` be the order-p Galerkin solution, :math:`M \dot u_p = G_p u_p + s`. In
the order-(p+1) basis (the order-p modes first, then the *margin* modes of degree
p + 1) the exact order-(p+1) solution is :math:`u_{p+1} = (u_p, 0) + c`, and since the
problem is linear in T the correction c satisfies

.. math::

    M' \dot c = G' c + r(t), \qquad
    r_\beta = \bigl(G' (u_p, 0)\bigr)_\beta + s'_\beta \ \text{for margin } \beta, \quad
    r_\alpha = 0 \ \text{for } |\alpha| \le p,

with c(0) = 0: r is the Galerkin residual of :math:`u_p` in the order-(p+1) space. Its
order-p part vanishes (Galerkin orthogonality); the margin part is one operator pass,
because the conductivity is linear in ξ, plus the margin modes' sources s' (a random
input whose chaos reaches degree p + 1, such as a lognormal wall temperature). :class:`TruncationEstimator` integrates this
correction with implicit-Euler steps much longer than the run's (a few per output
interval, each one preconditioned CG solve of the order-(p+1) system, forced by the
residual of the run's state at that step), and estimates the error of the std as

.. math::

    \eta_i = \bigl|\sigma_i(u_p + c) - \sigma_i(u_p)\bigr|, \qquad
    \sigma_i(v)^2 = \sum_{\alpha \ne 0} E[\Psi_\alpha^2]\, v_{i\alpha}^2 ,

the std change that one more order brings. With spectral convergence this is the
leading part of the truncation error :math:`|\sigma(u) - \sigma(u_p)|` (tested against
order p + 2 runs: tests/validation/test_error_estimate.py).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from sssph._kernels.simd import LANES
from sssph.operator.galerkin import GalerkinOperator
from sssph.solvers.krylov import BlockPCG

__all__ = ["TruncationEstimator"]

FloatArray = NDArray[np.float64]


class TruncationEstimator:
    r"""The correction c of an order-p run towards order p + 1 (module docstring).

    Parameters
    ----------
    op_next : GalerkinOperator
        The order-(p+1) operator on the same particles, whose first ``P`` modes are the
        run's basis (graded order).
    P : int
        The run's number of modes.
    tolerance : float
        Relative residual of the CG solves.
    preconditioner : str
        Mean-block preconditioner method (:data:`~sssph.solvers.preconditioners.PRECONDITIONERS`).
    """

    def __init__(self, op_next: GalerkinOperator, P: int, tolerance: float = 1e-8,
                 preconditioner: str = "auto") -> None:
        if not op_next.symmetric:
            raise ValueError("the truncation estimate needs the symmetric (arithmetic) form")
        self.op, self.P, self.P1 = op_next, int(P), op_next.P
        self.tolerance, self.preconditioner = tolerance, preconditioner
        self._solvers: dict[float, BlockPCG] = {}
        self.Pp = LANES * (-(-self.P1 // LANES))
        n = op_next.n
        self.c = np.zeros((n, self.Pp))            # the correction (padding stays 0)
        self._b = np.zeros((n, self.Pp))
        self._u = np.zeros((n, self.P1))
        self._mass = (op_next.volumes * op_next.rho_c)[:, None] * op_next.norms[None, :]
        #: the sources of the margin modes (random inputs whose chaos reaches degree
        #: p + 1, e.g. a lognormal wall; zero for a conductivity linear in ξ)
        margin = op_next.source[:, self.P:]
        self._margin_source = np.ascontiguousarray(margin) if np.any(margin) else None

    def prime(self, *steps: float) -> None:
        """Set up the solvers of the step lengths ``steps`` and compile (or load from
        numba's cache) every kernel :meth:`advance` and :meth:`std_error` call."""
        for dt in steps:
            self._solver(dt).prime()
        self.op.prime()

    def _solver(self, dt: float) -> BlockPCG:
        key = float(dt)
        if key not in self._solvers:
            self._solvers[key] = BlockPCG(self.op, key, self.tolerance, self.preconditioner)
        return self._solvers[key]

    def advance(self, T: FloatArray, dt: float) -> None:
        """One implicit-Euler step of length dt [s] of the correction, forced by the
        residual of the run's state T (N, ≥P) at the end of the step:
        :math:`V(M' - \\Delta t\\, G') c^{n+1} = V(M' c^n + \\Delta t\\, r(T))`."""
        op, P, P1 = self.op, self.P, self.P1
        self._u[:, :P] = T[:, :P]
        r = op.apply(self._u)
        r[:, :P] = 0.0
        if self._margin_source is not None:
            r[:, P:] += self._margin_source
        b = self._b
        b[:, :P1] = self._mass * self.c[:, :P1]
        b[:, :P1] += (dt * op.volumes)[:, None] * r
        self._solver(dt).solve(b, self.c)

    def std_error(self, T: FloatArray) -> FloatArray:
        r""":math:`\eta_i = |\sigma_i(u_p + c) - \sigma_i(u_p)|` [K] for the run's state T."""
        P, P1 = self.P, self.P1
        w = self.op.norms
        u = T[:, 1:P]
        sp = np.sqrt(np.einsum("ip,p->i", u * u, w[1:P]))
        v = u + self.c[:, 1:P]
        m = self.c[:, P:P1]
        sc = np.sqrt(np.einsum("ip,p->i", v * v, w[1:P]) + np.einsum("ip,p->i", m * m, w[P:P1]))
        return np.abs(sc - sp)
