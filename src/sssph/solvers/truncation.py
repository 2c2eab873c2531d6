r"""A posteriori estimate of the chaos truncation error of an order-p Galerkin run.

Let :math:`T_p` be the order-p Galerkin solution (chaos coefficients, N × P),
:math:`\dot T_p B = G(T_p) + S` with the Galerkin mass :math:`B_{\alpha\beta} =
E[\rho c\, \Psi_\alpha \Psi_\beta]` (ρc̄ E[Ψ²] on the diagonal for a deterministic heat
capacity). In the order-(p+1) basis (the order-p modes first, then the *margin* modes
of the reduced margin, for total degree p every index of degree p + 1) the exact
order-(p+1) solution is :math:`T_{p+1} = (T_p, 0) + C`, and since the problem is linear
in T the correction C satisfies

.. math::

    \dot C B' = G'(C) + R(t), \qquad
    R = G'\bigl((T_p, 0)\bigr) + S' - (\dot T_p, 0)\, B', \qquad
    C(0) = T_{p+1}(0) - (T_p(0), 0):

R is the Galerkin residual of :math:`T_p` in the order-(p+1) space, and C(0) the
margin part of the initial state (a random initial temperature whose chaos reaches
degree p + 1, e.g. a lognormal one). The first P columns of R vanish (Galerkin
orthogonality: the leading P × P blocks of G', S' and B' are the order-p ones), so R is
one operator pass on the margin rows: the conductivity's coupling, the margin modes'
sources (a lognormal wall temperature, flux or heat source), a random film
coefficient's lever expansion, and, with a random heat capacity, the margin rows of B'.

With a random heat capacity the order-(p+1) system is solved in the variables U' of
:math:`T = U' Q'^T` (:math:`Q'^T B' Q' = \overline{\rho c}\, D'`, D' = diag E[Ψ²]; the
run's own state is U with :math:`T_p = U Q^T`): :math:`C = C_U Q'^T`,
:math:`\overline{\rho c}\, \dot C_U D' = G'_U(C_U) + R Q'`, and
:math:`\dot T_p = \dot U Q^T` with :math:`\dot U` from one pass of the run's operator.
The two transforms mix the modes (the order-p and order-(p+1) states U are not nested);
the correction and the estimate are formed from the chaos coefficients T.

:class:`TruncationEstimator` integrates C with implicit-Euler steps much longer than the
run's (a few per output interval, each one Krylov solve of the order-(p+1) system,
forced by the residual of the run's state at that step), and estimates the error of the
std as

.. math::

    \eta_i = \bigl|\sigma_i(T_p + C) - \sigma_i(T_p)\bigr|, \qquad
    \sigma_i(T)^2 = \sum_{\alpha \ne 0} E[\Psi_\alpha^2]\, T_{i\alpha}^2 ,

the std change that one more order brings. With spectral convergence this is the
leading part of the truncation error :math:`|\sigma(T) - \sigma(T_p)|` (tested against
order p + 2 runs and quadratures of plain deterministic runs:
tests/validation/test_error_estimate.py).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from sssph._kernels.simd import LANES
from sssph.operator.galerkin import GalerkinOperator
from sssph.solvers.timestepping import ImplicitSolver, implicit_solver

__all__ = ["NextOrderSystem", "TruncationEstimator"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class NextOrderSystem:
    r"""The order-(p+1) Galerkin system of an order-p run (module docstring).

    Attributes
    ----------
    operator : GalerkinOperator
        The order-(p+1) operator on the same particles: P1 modes, the run's P first (in
        the variables U' of :math:`T = U' Q'^T` with ``transform``).
    margin : (P1 - P, M) int64
        The multi-indices of its last P1 − P modes (the reduced margin of the run's set).
    start : (N, P1) float64
        :math:`C(0) = T_{p+1}(0) - (T_p(0), 0)` [K], in chaos coefficients T.
    run_operator : GalerkinOperator
        The run's order-p operator (its state U, :math:`T_p = U Q^T`).
    transform : (P1, P1) float64 or None
        Q' of a random heat capacity (None without one).
    run_transform : (P, P) float64 or None
        The run's Q (None without a random heat capacity).
    """

    operator: GalerkinOperator
    margin: NDArray[np.int64]
    start: FloatArray
    run_operator: GalerkinOperator
    transform: FloatArray | None = None
    run_transform: FloatArray | None = None


class TruncationEstimator:
    r"""The correction C of an order-p run towards order p + 1 (module docstring).

    Parameters
    ----------
    system : NextOrderSystem
        The order-(p+1) system, its initial correction and the run's operator.
    tolerance : float
        Relative residual of the Krylov solves.
    preconditioner : str
        Mean-block preconditioner method (:data:`~sssph.solvers.preconditioners.PRECONDITIONERS`).

    Examples
    --------
    A deterministic conductivity and a lognormal initial temperature 100 ± 80 °C: at
    t = 0 the correction is the order-2 mode of T(0), μ s²/2 He_2 (s² = ln 1.64), and
    the estimate is the std it adds to the order-1 one, √(μ²s² + μ²s⁴/2) − μ s:

    >>> from sssph.driver.estimate import next_order
    >>> from sssph.driver.problem import build_problem
    >>> prob = build_problem("paper-dirichlet", ["domain.resolution=8",
    ...     "conductivity.std=0", "chaos.order=1",
    ...     "initial.temperature={mean=100.0, std=80.0, distribution='lognormal'}"])
    >>> est = TruncationEstimator(next_order(prob))
    >>> s2 = np.log(1.64)
    >>> step = 100 * (np.sqrt(s2 + s2 ** 2 / 2) - np.sqrt(s2))
    >>> bool(np.allclose(est.std_error(prob.initial_state()), step, rtol=1e-12))
    True
    """

    def __init__(self, system: NextOrderSystem, tolerance: float = 1e-8,
                 preconditioner: str = "auto") -> None:
        op = system.operator
        self.system = system
        self.op, self.P, self.P1 = op, system.run_operator.P, op.P
        self.tolerance, self.preconditioner = tolerance, preconditioner
        self._solvers: dict[float, ImplicitSolver] = {}
        self.Pp = LANES * (-(-self.P1 // LANES))
        n = op.n
        Q = system.transform
        self._Q = Q
        self._Q_inv = None if Q is None else np.linalg.inv(Q)
        self._Q_run = system.run_transform
        #: the correction in the solver's variables (C, or C_U with a transform; the
        #: padding stays 0)
        self.c = np.zeros((n, self.Pp))
        start = np.asarray(system.start, np.float64)
        if start.shape != (n, self.P1):
            raise ValueError(f"start must be ({n}, {self.P1}), got {start.shape}")
        self.c[:, :self.P1] = start if self._Q_inv is None else start @ self._Q_inv.T
        self._b = np.zeros((n, self.Pp))
        self._u = np.zeros((n, self.P1))
        self._mass = op.rho_c[:, None] * op.norms[None, :]            # M' [J/(m^3 K)]
        self._vmass = op.volumes[:, None] * self._mass                # V M'

    def prime(self, *steps: float) -> None:
        """Set up the solvers of the step lengths ``steps`` and compile (or load from
        numba's cache) every kernel :meth:`advance` and :meth:`std_error` call."""
        for dt in steps:
            self._solver(dt).prime()
        self.op.prime()
        if self._Q is not None:
            self.system.run_operator.prime()

    def _solver(self, dt: float) -> ImplicitSolver:
        key = float(dt)
        if key not in self._solvers:
            self._solvers[key] = implicit_solver(self.op, key, self.tolerance,
                                                 self.preconditioner)
        return self._solvers[key]

    def run_coefficients(self, T: FloatArray) -> FloatArray:
        """The chaos coefficients :math:`T_p` (N, P) of the run's state T (N, ≥P): T
        itself, or :math:`U Q^T` with a random heat capacity."""
        U = T[:, :self.P]
        return U if self._Q_run is None else U @ self._Q_run.T

    def residual(self, T: FloatArray) -> FloatArray:
        r"""The forcing (N, P1) [W/m³] of the correction's equation for the run's state T
        (N, ≥P): R (no transform) or :math:`R Q'`, with its first P columns in T zero."""
        op, P = self.op, self.P
        u = self._u
        if self._Q is None:
            u[:, :P] = T[:, :P]
            u[:, P:] = 0.0
            r = op.rhs(u)
            r[:, :P] = 0.0               # Galerkin orthogonality: M dT_p/dt there
            return r
        assert self._Q_inv is not None and self._Q_run is not None
        run = self.system.run_operator
        U = np.ascontiguousarray(T[:, :P])
        dT = run.time_derivative(U) @ self._Q_run.T                       # dT_p/dt
        u[:, :P] = U @ self._Q_run.T                                      # T_p
        u[:, P:] = 0.0
        Uhat = np.ascontiguousarray(u @ self._Q_inv.T)                    # (T_p, 0) Q'^{-T}
        u[:, :P] = dT
        r = op.rhs(Uhat) - self._mass * (u @ self._Q_inv.T)               # R Q'
        rT = r @ self._Q_inv                                              # R
        rT[:, :P] = 0.0
        return rT @ self._Q

    def advance(self, T: FloatArray, dt: float) -> None:
        """One implicit-Euler step of length dt [s] of the correction, forced by the
        residual of the run's state T (N, ≥P) at the end of the step:
        :math:`V(M' - \\Delta t\\, G') c^{n+1} = V(M' c^n + \\Delta t\\, r(T))`."""
        op, P1 = self.op, self.P1
        r = self.residual(T)
        b = self._b
        b[:, :P1] = self._vmass * self.c[:, :P1]
        b[:, :P1] += (dt * op.volumes)[:, None] * r
        self._solver(dt).solve(b, self.c)

    @property
    def correction(self) -> FloatArray:
        """The correction C (N, P1) [K] in chaos coefficients T."""
        c = self.c[:, :self.P1]
        return c.copy() if self._Q is None else c @ self._Q.T

    def margin_energy(self, volumes: FloatArray) -> FloatArray:
        r""":math:`\sum_i V_i E[\Psi_\beta^2] C_{i\beta}^2` of each margin index β [K² m^d]."""
        m = self.correction[:, self.P:]
        return (volumes @ (m * m)) * self.op.norms[self.P:]

    def std_error(self, T: FloatArray) -> FloatArray:
        r""":math:`\eta_i = |\sigma_i(T_p + C) - \sigma_i(T_p)|` [K] for the run's state T."""
        P, P1 = self.P, self.P1
        w = self.op.norms
        u = self.run_coefficients(T)[:, 1:]
        sp = np.sqrt(np.einsum("ip,p->i", u * u, w[1:P]))
        C = self.correction
        v = u + C[:, 1:P]
        m = C[:, P:P1]
        sc = np.sqrt(np.einsum("ip,p->i", v * v, w[1:P]) + np.einsum("ip,p->i", m * m, w[P:P1]))
        return np.abs(sc - sp)
