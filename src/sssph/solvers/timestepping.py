r"""Time integrators for :math:`M \dot T = G T + s`, chosen by name (``time.integrator``).

Here :math:`M = \rho c\,E[\Psi_\beta^2]` (diagonal), G the Galerkin operator and s the
boundary sources (:class:`~sssph.operator.galerkin.GalerkinOperator`), and
:math:`f(T) = M^{-1}(G T + s)`.

A scheme is data (:class:`Scheme`: name, order, how one step is composed) and one loop,
:func:`integrate`, advances any of them: the step counting, the snapshots at the output
times, progress, :class:`StepControl` and the restart from an :class:`IntegratorState`
are written once. A step is composed in one of two ways:

- explicit stages :math:`c_1, \dots, c_s` (``Scheme.stages``, :math:`c_s = 1`):
  :math:`Y_0 = T^n`, :math:`Y_i = T^n + c_i\,\Delta t\, f(Y_{i-1})`,
  :math:`T^{n+1} = Y_s`. Each stage is one fused pass of the operator
  (:meth:`~sssph.operator.galerkin.GalerkinOperator.fused`: source, mass and update
  included);
- an implicit θ-step (``Scheme.theta``):
  :math:`(M - \theta\Delta t\,G)\,T^{n+1} = (M + (1-\theta)\Delta t\,G)\,T^n + \Delta t\,s`,
  one Krylov solve per step, optionally started (``Scheme.startup`` = m, with
  :math:`m\theta = 1`) by taking each of the first ``startup_steps // m`` steps as m
  implicit-Euler steps of :math:`\theta\Delta t` (Rannacher), whose matrix is the same.

The registered schemes (:data:`INTEGRATORS`):

- ``predictor-corrector`` (the paper's scheme, explicit midpoint, second order), stages
  (1/2, 1): :math:`T^{n+1/2} = T^n + \tfrac{\Delta t}{2} f(T^n)`,
  :math:`T^{n+1} = T^n + \Delta t\, f(T^{n+1/2})`; stable for
  :math:`\Delta t\,\rho(M^{-1}G) \le 2`.
- ``crank-nicolson`` (A-stable, second order), θ = 1/2:
  :math:`(M - \tfrac{\Delta t}{2}G)T^{n+1} = (M + \tfrac{\Delta t}{2}G)T^n + \Delta t\,s`,
  solved by preconditioned conjugate gradients in the V-weighted (symmetric) form
  (:class:`~sssph.solvers.krylov.BlockPCG`; first, with GMRES behind it, for an operator
  that is not symmetric only in its wall rows), or GMRES for the non-symmetric form,
  with the mean block :math:`E[\Psi_\beta^2]\,V(\rho c - \tfrac{\Delta t}{2}L_0)`
  factorised once (sparse LU for small N, an algebraic-multigrid V-cycle for large N)
  and applied to all chaos coefficients at once; started with ``startup_steps``
  implicit-Euler half steps (Rannacher, m = 2), so that the jump between a hot edge and
  a cold plate at t = 0 does not ring.
- ``backward-euler`` (L-stable, first order), θ = 1, same solver:
  :math:`(M - \Delta t\,G)\,T^{n+1} = M T^n + \Delta t\,s`.

The initial guess of every solve is the Lagrange extrapolation in time of the last
``Scheme.extrapolation`` states (:func:`~sssph.solvers.krylov.extrapolate`).

>>> s = get_integrator("crank-nicolson")
>>> s.explicit, s.order, s.theta, s.startup
(False, 2, 0.5, 2)
>>> get_integrator("predictor-corrector").stages
(0.5, 1.0)
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Callable, Protocol

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from sssph.operator.galerkin import GalerkinOperator

# The solvers (krylov, preconditioners: numba) and scipy are imported where a scheme
# first needs them, so that the case validation, which asks a scheme whether it is
# explicit, does not load them.

__all__ = ["Integration", "Integrator", "IntegratorState", "ImplicitSolver", "Scheme",
           "StepControl", "INTEGRATORS", "get_integrator", "implicit_solver", "integrate",
           "step_counts"]

FloatArray = NDArray[np.float64]
Progress = Callable[[int], None]
Solve = Callable[[FloatArray, FloatArray], FloatArray]
#: runs the set-up before the first step and returns its result (see :func:`integrate`)
Prepare = Callable[[Callable[[], Any]], Any]


@dataclass(frozen=True)
class Integration:
    """Result of a time integration.

    snapshots : (n_out, N, P) float64 — the state at each output time [°C];
    times : (n_out,) [s]; dt : the step used [s]; n_steps : steps taken;
    iterations : (n_implicit_steps,) int — Krylov iterations per implicit step
    (empty for explicit schemes).
    """

    snapshots: FloatArray
    times: FloatArray
    dt: float
    n_steps: int
    iterations: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, np.int64))


@dataclass(frozen=True)
class IntegratorState:
    """Everything an integrator needs to continue a run exactly where it stopped.

    step : steps completed; time : the simulated time reached [s]; T : (N, P) state;
    history : past (time, (N, P) state) pairs that the implicit schemes extrapolate
    for the initial guess of the next solve (empty for explicit schemes);
    snapshots : (n, N, P) states at the output times reached so far (n ≥ 1, the
    first is the initial state); iterations : Krylov iterations of the implicit steps
    so far; integrator : the scheme's name.

    Restarting from a state gives the same result as the uninterrupted run: the
    continuation performs the same floating-point operations in the same order.
    """

    step: int
    time: float
    T: FloatArray
    history: tuple[tuple[float, FloatArray], ...]
    snapshots: FloatArray
    iterations: NDArray[np.int64]
    integrator: str


class StepControl(Protocol):
    """Called by the integrators after every step.

    ``after_step(step, time, T, state)``: `step` steps are done, `T` is the current
    (N, P or padded) state, ``state()`` builds an :class:`IntegratorState` whose
    arrays are views of the integrator's (no copy: write or copy them before
    returning). It may raise to stop the run (an interrupt, or a health check that
    failed).
    """

    def after_step(self, step: int, time: float, T: FloatArray,
                   state: Callable[[], IntegratorState]) -> None: ...


class Integrator(Protocol):
    """A time stepper: ``integrate(op, T0, times, dt, ...) -> Integration``."""

    @property
    def name(self) -> str: ...

    @property
    def explicit(self) -> bool: ...

    def integrate(self, op: GalerkinOperator, T0: FloatArray, times: FloatArray, dt: float,
                  *, tolerance: float = 1e-10, startup_steps: int = 4,
                  progress: Progress | None = None, control: StepControl | None = None,
                  start: IntegratorState | None = None,
                  prepare: Prepare | None = None) -> Integration: ...


@dataclass(frozen=True)
class Scheme:
    """A time-stepping scheme as data (the module docstring gives the equations).

    name : the ``time.integrator`` name (also stored in :class:`IntegratorState`);
    order : order of accuracy in Δt;
    stages : explicit stage coefficients :math:`c_i` (empty for implicit schemes);
    theta : the implicit weight θ, 1/2 ≤ θ ≤ 1 (0 for explicit schemes);
    startup : m > 0: the first ``startup_steps // m`` steps are each m implicit-Euler
    steps of θΔt (Rannacher; needs mθ = 1), 0: none;
    preconditioner : the mean-block preconditioner method of the implicit solves
    (:data:`~sssph.solvers.preconditioners.PRECONDITIONERS`);
    extrapolation : the initial guess of each solve extrapolates this many past states
    in time (1: the current state; 2: linear; 3: quadratic; …).
    """

    name: str
    order: int
    stages: tuple[float, ...] = ()
    theta: float = 0.0
    startup: int = 0
    preconditioner: str = "auto"
    extrapolation: int = 4

    def __post_init__(self) -> None:
        if bool(self.stages) == bool(self.theta):
            raise ValueError(f"scheme {self.name!r}: give explicit stages or an implicit "
                             "theta, not both or neither")
        if self.stages and self.stages[-1] != 1.0:
            raise ValueError(f"scheme {self.name!r}: the last stage must be a full step")
        if self.theta and not 0.5 <= self.theta <= 1.0:
            raise ValueError(f"scheme {self.name!r}: theta {self.theta} is not in [1/2, 1]")
        if self.startup and (self.stages or self.startup * self.theta != 1.0):
            raise ValueError(f"scheme {self.name!r}: the start-up substeps must be "
                             "implicit-Euler steps of theta dt (startup * theta = 1)")
        if self.extrapolation < 1:
            raise ValueError(f"scheme {self.name!r}: extrapolation must be >= 1")

    @property
    def explicit(self) -> bool:
        """True for explicit stages (the step is then bounded by stability)."""
        return not self.theta

    def integrate(self, op: GalerkinOperator, T0: FloatArray, times: FloatArray, dt: float,
                  *, tolerance: float = 1e-10, startup_steps: int = 4,
                  progress: Progress | None = None, control: StepControl | None = None,
                  start: IntegratorState | None = None,
                  prepare: Prepare | None = None) -> Integration:
        """:func:`integrate` with this scheme."""
        return integrate(self, op, T0, times, dt, tolerance=tolerance,
                         startup_steps=startup_steps, progress=progress, control=control,
                         start=start, prepare=prepare)


def step_counts(times: FloatArray, dt: float) -> tuple[NDArray[np.int64], float]:
    """Steps per output interval and the step actually used.

    Every interval between consecutive output times is split into an integer number
    of equal steps no longer than ``dt`` (output times must be equally spaced).
    """
    gaps = np.diff(times)
    if gaps.size == 0:
        return np.zeros(0, np.int64), dt
    n = int(math.ceil(gaps[0] / dt * (1 - 1e-12)))
    n = max(n, 1)
    return np.full(gaps.size, n, np.int64), float(gaps[0] / n)


def _snapshots(T0: FloatArray, n_out: int, start: IntegratorState | None = None) -> FloatArray:
    snaps = np.empty((n_out,) + T0.shape)
    snaps[0] = T0
    if start is not None:
        done = start.snapshots
        if done.shape[1:] != T0.shape or done.shape[0] > n_out:
            raise ValueError(f"the restart state's snapshots {done.shape} do not fit a run "
                             f"with {n_out} output times of shape {T0.shape}")
        snaps[: done.shape[0]] = done
    return snaps


def _check_start(start: IntegratorState | None, name: str, shape: tuple[int, ...],
                 total: int) -> None:
    if start is None:
        return
    if start.integrator != name:
        raise ValueError(f"the restart state comes from the {start.integrator!r} "
                         f"integrator, not {name!r}")
    if start.T.shape != shape:
        raise ValueError(f"the restart state has shape {start.T.shape}, the run {shape}")
    if not 0 <= start.step <= total:
        raise ValueError(f"the restart state is at step {start.step} of a {total}-step run")


class _Stages:
    """The run-time side of explicit stages: one fused operator pass per stage, the
    stages alternating between T and at most two scratch states (no allocation)."""

    def __init__(self, scheme: Scheme, op: GalerkinOperator, h: float, T0: FloatArray,
                 start: IntegratorState | None) -> None:
        self.op, self.h = op, h
        self.T = np.array(T0 if start is None else start.T, dtype=np.float64, copy=True,
                          order="C")
        inv_rc, self.inv_norm = op.inverse_mass
        s = len(scheme.stages)
        scratch = [np.empty_like(self.T) for _ in range(min(s - 1, 2))]
        #: (input state, output state, c_i h / ρc) of each stage
        self.passes = [(self.T if i == 0 else scratch[(i - 1) % 2],
                        self.T if i == s - 1 else scratch[i % 2],
                        (c * h) * inv_rc) for i, c in enumerate(scheme.stages)]

    def step(self, k: int) -> None:
        # Y_i = T + c_i h M⁻¹(G Y_{i-1} + s)
        T, op, gp = self.T, self.op, self.inv_norm
        for U, out, g in self.passes:
            op.fused(U, out, cx=1.0, X=T, cs=1.0, gs=g, gp=gp)

    def prime(self) -> None:
        """Compile (or load from numba's cache) the kernel of :meth:`step`: one stage
        pass on zeros into a scratch state (the state is untouched)."""
        z = np.zeros_like(self.T)
        _, _, g = self.passes[0]
        self.op.fused(z, np.empty_like(z), cx=1.0, X=z, cs=1.0, gs=g, gp=self.inv_norm)

    def time(self, k: int) -> float:
        return k * self.h

    def history(self) -> tuple[tuple[float, FloatArray], ...]:
        return ()

    def iterations(self) -> NDArray[np.int64]:
        return np.zeros(0, np.int64)


def _gmres_solver(op: GalerkinOperator, theta: float, tolerance: float, method: str,
                  iters: list[int] | None = None
                  ) -> tuple[Solve, list[int], Callable[[], None]]:
    """GMRES with the mean-block preconditioner (the paper's non-symmetric k_j form):
    the solve, its iteration counts, and a function that compiles its kernels."""
    n, P = op.n, op.P
    V = op.volumes[:, None]
    M = op.rho_c[:, None] * op.norms[None, :]
    import scipy.sparse.linalg as spla

    from sssph.solvers.preconditioners import MeanBlockPreconditioner

    pre = MeanBlockPreconditioner(op, theta, method)
    buf = np.empty((n, P))

    def matvec(x: FloatArray) -> FloatArray:
        X = x.reshape(n, P)
        op.apply(X, buf)
        return (V * (M * X - theta * buf)).ravel()

    A = spla.LinearOperator((n * P, n * P), matvec=matvec, dtype=np.float64)
    Mi = spla.LinearOperator((n * P, n * P), dtype=np.float64,
                             matvec=lambda r: pre.solve(r.reshape(n, P)).ravel())
    iters = [] if iters is None else iters

    def solve(b: FloatArray, x0: FloatArray) -> FloatArray:
        count = [0]

        def cb(_: object) -> None:
            count[0] += 1

        x, info = spla.gmres(A, b[:, :P].ravel(), x0=x0[:, :P].ravel(), rtol=tolerance,
                             atol=0.0, M=Mi, maxiter=2000, callback=cb,
                             callback_type="legacy", restart=50)
        if info != 0:
            raise RuntimeError(f"the implicit solve did not converge in {count[0]} "
                               f"iterations (tolerance {tolerance:g})")
        iters.append(count[0])
        x0[:, :P] = x.reshape(n, P)
        return x0

    def prime() -> None:
        z = np.zeros(n * P)
        matvec(z)
        Mi.matvec(z)

    return solve, iters, prime


def _cg_then_gmres(op: GalerkinOperator, theta: float, tolerance: float, method: str
                   ) -> tuple[Solve, list[int], Callable[[], None], int]:
    """Conjugate gradients for an operator that is not symmetric only in its wall rows (a
    shape's interpolated ghosts, a jittered lattice), with GMRES from the first solve that
    CG does not finish in :data:`CG_FIRST_ITERATIONS` iterations on.

    CG's recursive residual is b − A x for any A, so a converged CG solve is a solved
    system; on these operators it converges in about as many iterations as on the
    rectangle, at the cost of CG iterations (measured: a 60 s Crank–Nicolson run of a
    disk of 49 080 particles, P = 15, integrates in 21 s against 47 s with GMRES alone,
    the states agreeing to 8e-8 K; benchmarks/README.md, "Shapes")."""
    from sssph.solvers.krylov import BlockPCG

    pcg = BlockPCG(op, theta, tolerance, method, maxiter=CG_FIRST_ITERATIONS)
    iters = pcg.iterations
    fallback: list[Solve] = []

    def solve(b: FloatArray, x: FloatArray) -> FloatArray:
        if not fallback:
            start = x.copy()
            try:
                return pcg.solve(b, x)
            except RuntimeError:
                x[...] = start
                fallback.append(_gmres_solver(op, theta, tolerance, method, iters)[0])
        return fallback[0](b, x)

    return solve, iters, pcg.prime, pcg.Pp


#: Iterations a CG solve gets on a nearly symmetric operator before GMRES takes over.
CG_FIRST_ITERATIONS = 400


@dataclass(frozen=True)
class ImplicitSolver:
    r"""The Krylov solve of :math:`V(M - \theta G)\,x = b` for one θ [s] (M = ρc E[Ψ²]).

    Attributes
    ----------
    solve : callable (b, x) -> x
        Solves in place on (N, ≥ Pp) blocks: x holds the initial guess on entry, the
        solution on exit (columns P… of the padding stay 0).
    iterations : list of int
        The iterations of each solve so far.
    prime : callable
        Compiles (or loads from numba's cache) every kernel of ``solve``.
    Pp : int
        The width of the blocks ``solve`` works on (P padded to whole SIMD lanes for
        CG, P for GMRES).
    """

    solve: Solve
    iterations: list[int]
    prime: Callable[[], None]
    Pp: int


def implicit_solver(op: GalerkinOperator, theta: float, tolerance: float,
                    method: str = "auto") -> ImplicitSolver:
    """The solver of the implicit steps with θ [s] on ``op``: preconditioned CG
    (:class:`~sssph.solvers.krylov.BlockPCG`) when V·G is symmetric, CG with GMRES
    behind it when it is nearly so (:func:`_cg_then_gmres`), else GMRES (the paper's
    k_j form, a convection wall); ``method`` is the mean-block preconditioner's
    (:data:`~sssph.solvers.preconditioners.PRECONDITIONERS`), ``tolerance`` the relative
    residual."""
    if op.symmetric:
        from sssph.solvers.krylov import BlockPCG

        pcg = BlockPCG(op, theta, tolerance, method)
        return ImplicitSolver(pcg.solve, pcg.iterations, pcg.prime, pcg.Pp)
    if op.nearly_symmetric:
        solve, iters, prime, Pp = _cg_then_gmres(op, theta, tolerance, method)
        return ImplicitSolver(solve, iters, prime, Pp)
    solve, iters, prime = _gmres_solver(op, theta, tolerance, method)
    return ImplicitSolver(solve, iters, prime, op.P)


class _Theta:
    """The run-time side of an implicit θ-step: the Krylov solver (factorised once), the
    right-hand side, and the states padded to Pp lanes (padding stays 0): the current
    one, the history used for the initial guess, and spares for the new ones."""

    def __init__(self, scheme: Scheme, op: GalerkinOperator, h: float, T0: FloatArray,
                 start: IntegratorState | None, tolerance: float, startup_steps: int,
                 n_sub: int) -> None:
        self.op, self.h, self.P = op, h, op.P
        self.keep = scheme.extrapolation - 1
        theta = scheme.theta * h              # θΔt [s]
        n, P = op.n, op.P
        from sssph.solvers.krylov import extrapolate

        self.extrapolate = extrapolate        # bound once: not an import per step
        solver = implicit_solver(op, theta, tolerance, scheme.preconditioner)
        self.solve, self.iters, self.prime_solver = solver.solve, solver.iterations, solver.prime
        Pp = solver.Pp
        self.depth = scheme.extrapolation
        self.vrc = op.volumes * op.rho_c
        self.tv = theta * op.volumes
        # the θ-step's right-hand side V(M T + (1-θ)Δt (G T + s Δt/((1-θ)Δt)))
        self.euler = scheme.theta == 1.0
        if not self.euler:
            explicit = h - theta
            self.gs, self.cs = explicit * op.volumes, h / explicit
        # start-up: the first n_start steps are m implicit-Euler steps of θΔt = Δt/m
        self.m = scheme.startup
        self.n_start = min(int(startup_steps) // self.m, n_sub) if self.m else 0
        self.T = np.zeros((n, Pp))
        self.hist: list[tuple[float, FloatArray]] = []
        self.spare = [np.zeros((n, Pp)) for _ in range(scheme.extrapolation + 1)]
        self.t = 0.0
        if start is None:
            self.T[:, :P] = T0
        else:
            self.T[:, :P] = start.T
            for th, Th in start.history:
                buf = self.spare.pop()
                buf[:, :P] = Th
                self.hist.append((float(th), buf))
            self.iters.extend(int(i) for i in start.iterations)
            self.t = float(start.time)
        self.b = np.zeros((n, Pp))

    def _euler_rhs(self) -> None:
        # b = V M T + θΔt V s, into b and the next spare (overwritten by the extrapolation)
        P, op = self.P, self.op
        b = self.b[:, :P]
        np.multiply(self.vrc[:, None], op.norms[None, :], out=b)
        b *= self.T[:, :P]
        tmp = self.spare[-1][:, :P]
        np.multiply(self.tv[:, None], op.source, out=tmp)
        b += tmp

    def _advance(self, dt: float) -> None:
        new = self.spare.pop()
        self.extrapolate(new, self.T, self.t, self.hist, self.t + dt)
        self.solve(self.b, new)
        self.hist.append((self.t, self.T))
        if len(self.hist) > self.keep:
            self.spare.append(self.hist.pop(0)[1])
        self.T, self.t = new, self.t + dt

    def step(self, k: int) -> None:
        if k < self.n_start:
            for _ in range(self.m):
                self._euler_rhs()
                self._advance(self.h / self.m)
        elif self.euler:
            self._euler_rhs()
            self._advance(self.h)
        else:
            # b = V (M T + (1-θ)Δt G T + Δt s)
            T, op = self.T, self.op
            op.fused(T, self.b, cx=1.0, X=T, xs=self.vrc, xp=op.norms, gs=self.gs,
                     cs=self.cs)
            self._advance(self.h)

    def prime(self) -> None:
        """Compile (or load from numba's cache) every kernel of :meth:`step` without
        changing the state: the solver's kernels on its own workspace, the
        extrapolation for each number of past states it will see, and the explicit
        half of a θ-step on zeros."""
        self.prime_solver()
        one = np.zeros(1)
        for m in range(1, self.depth + 1):
            self.extrapolate(one, one, 0.0, [(-float(j + 1), one) for j in range(m - 1)],
                             1.0)
        if not self.euler:
            z = np.zeros_like(self.T)
            self.op.fused(z, np.empty_like(z), cx=1.0, X=z, xs=self.vrc, xp=self.op.norms,
                          gs=self.gs, cs=self.cs)

    def time(self, k: int) -> float:
        return self.t

    def history(self) -> tuple[tuple[float, FloatArray], ...]:
        return tuple((th, Th[:, :self.P]) for th, Th in self.hist)

    def iterations(self) -> NDArray[np.int64]:
        return np.asarray(self.iters, np.int64)


def integrate(scheme: Scheme, op: GalerkinOperator, T0: FloatArray, times: FloatArray,
              dt: float, *, tolerance: float = 1e-10, startup_steps: int = 4,
              progress: Progress | None = None, control: StepControl | None = None,
              start: IntegratorState | None = None,
              prepare: Prepare | None = None) -> Integration:
    """Advance ``T0`` (N, P) over the output ``times`` with steps of at most ``dt``.

    tolerance : relative residual of the implicit solves; startup_steps : the start-up
    substeps (``Scheme.startup``); progress(1) is called after every step and
    ``control.after_step`` too (:class:`StepControl`); start : continue from this state
    (bit-identical to the uninterrupted run); prepare : called with the set-up before the
    first step (the stepper built, the implicit solver factorised, and every kernel the
    steps call compiled or loaded from numba's cache), it runs it and returns its result
    (e.g. in a thread, saying so if it takes long); by default the set-up is just called.
    """
    counts, h = step_counts(times, dt)
    n_sub = int(counts[0]) if counts.size else 1
    total = int(counts.sum())
    T0 = np.asarray(T0, dtype=np.float64)
    _check_start(start, scheme.name, T0.shape, total)

    def setup() -> _Stages | _Theta:
        stepper: _Stages | _Theta
        if scheme.explicit:
            stepper = _Stages(scheme, op, h, T0, start)
        else:
            stepper = _Theta(scheme, op, h, T0, start, tolerance, startup_steps, n_sub)
        if (0 if start is None else start.step) < total:
            stepper.prime()
        return stepper

    stepper: _Stages | _Theta = setup() if prepare is None else prepare(setup)
    P = op.P
    snaps = _snapshots(T0, counts.size + 1, start)
    first = 0 if start is None else start.step
    start = None          # copied: let the caller's checkpoint arrays go

    def state(k: int) -> IntegratorState:
        # views, not copies (a checkpoint at 10^6 particles would double the memory):
        # valid until the next step
        return IntegratorState(k, stepper.time(k), stepper.T[:, :P], stepper.history(),
                               snaps[: k // n_sub + 1], stepper.iterations(), scheme.name)

    for k in range(first, total):
        stepper.step(k)
        done = k + 1
        if done % n_sub == 0:
            snaps[done // n_sub] = stepper.T[:, :P]
        if progress is not None:
            progress(1)
        if control is not None:
            control.after_step(done, stepper.time(done), stepper.T,
                               functools.partial(state, done))
    return Integration(snaps, np.asarray(times, float), h, total, stepper.iterations())


#: Schemes by name (``time.integrator``).
INTEGRATORS: dict[str, Scheme] = {s.name: s for s in (
    Scheme("predictor-corrector", order=2, stages=(0.5, 1.0)),
    Scheme("crank-nicolson", order=2, theta=0.5, startup=2),
    Scheme("backward-euler", order=1, theta=1.0),
)}


def get_integrator(name: str) -> Scheme:
    """The scheme registered as ``name``; an unknown name lists the valid ones."""
    try:
        return INTEGRATORS[name]
    except KeyError:
        raise ValueError(f"unknown integrator {name!r}; allowed: "
                         f"{', '.join(sorted(INTEGRATORS))}") from None
