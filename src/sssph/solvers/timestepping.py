r"""Time integrators for :math:`M \dot T = G T + s`, chosen by name (``time.integrator``).

Here :math:`M = \rho c\,E[\Psi_\beta^2]` (diagonal), G the Galerkin operator and s the
boundary sources (:class:`~sssph.operator.galerkin.GalerkinOperator`).

- ``predictor-corrector`` (the paper's scheme, explicit, second order):
  :math:`T^{n+1/2} = T^n + \tfrac{\Delta t}{2} f(T^n)`,
  :math:`T^{n+1} = T^n + \Delta t\, f(T^{n+1/2})`; stable for
  :math:`\Delta t\,\rho(M^{-1}G) \le 2`. Each stage is one fused pass of the operator
  (:meth:`~sssph.operator.galerkin.GalerkinOperator.fused`: source, mass and update included).
- ``crank-nicolson`` (A-stable, second order):
  :math:`(M - \tfrac{\Delta t}{2}G)T^{n+1} = (M + \tfrac{\Delta t}{2}G)T^n + \Delta t\,s`,
  solved by preconditioned conjugate gradients in the V-weighted (symmetric) form,
  with the mean block :math:`E[\Psi_\beta^2]\,V(\rho c - \tfrac{\Delta t}{2}L_0)`
  factorised once (sparse LU for small N, an algebraic-multigrid V-cycle for large N)
  and applied to all chaos coefficients at once; started with ``startup_steps``
  implicit-Euler half steps (Rannacher), whose matrix is the same, so that the jump
  between a hot edge and a cold plate at t = 0 does not ring.
- ``backward-euler`` (L-stable, first order), same solver.

The conjugate gradients run over (N, P) blocks in compiled loops (:class:`BlockPCG`):
one fused operator pass per iteration (which also returns p·Ap), the preconditioner on
all columns at once, and the vector updates fused in pairs.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from typing import Callable, Protocol

import numpy as np
import scipy.sparse.linalg as spla
from numpy.typing import NDArray

from sssph.operator.galerkin import GalerkinOperator
from sssph.solvers.krylov import BlockPCG, extrapolate
from sssph.solvers.preconditioners import MeanBlockPreconditioner

__all__ = ["Integration", "Integrator", "IntegratorState", "StepControl", "INTEGRATORS",
           "get_integrator", "step_counts"]

FloatArray = NDArray[np.float64]
Progress = Callable[[int], None]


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

    name: str
    explicit: bool

    def integrate(self, op: GalerkinOperator, T0: FloatArray, times: FloatArray, dt: float,
                  *, tolerance: float = 1e-10, startup_steps: int = 4,
                  progress: Progress | None = None, control: StepControl | None = None,
                  start: IntegratorState | None = None) -> Integration: ...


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


class PredictorCorrector:
    """The paper's explicit predictor-corrector (explicit midpoint) scheme."""

    name = "predictor-corrector"
    explicit = True

    def integrate(self, op: GalerkinOperator, T0: FloatArray, times: FloatArray, dt: float,
                  *, tolerance: float = 1e-10, startup_steps: int = 4,
                  progress: Progress | None = None, control: StepControl | None = None,
                  start: IntegratorState | None = None) -> Integration:
        counts, h = step_counts(times, dt)
        n_sub = int(counts[0]) if counts.size else 1
        total = int(counts.sum())
        T0 = np.asarray(T0, dtype=np.float64)
        _check_start(start, self.name, T0.shape, total)
        T = np.array(T0 if start is None else start.T, dtype=np.float64, copy=True, order="C")
        half = np.empty_like(T)
        inv_rc, inv_norm = op.inverse_mass
        g_half = 0.5 * h * inv_rc
        g_full = h * inv_rc
        snaps = _snapshots(T0, counts.size + 1, start)
        first = 0 if start is None else start.step
        start = None          # copied: let the caller's checkpoint arrays go

        def state(k: int) -> IntegratorState:
            # views, not copies (a checkpoint at 10^6 particles would double the memory):
            # valid until the next step
            return IntegratorState(k, k * h, T, (), snaps[: k // n_sub + 1],
                                   np.zeros(0, np.int64), self.name)

        for k in range(first, total):
            # T^{n+1/2} = T + h/2 M⁻¹(G T + s);  T^{n+1} = T + h M⁻¹(G T^{n+1/2} + s)
            op.fused(T, half, cx=1.0, X=T, cs=1.0, gs=g_half, gp=inv_norm)
            op.fused(half, T, cx=1.0, X=T, cs=1.0, gs=g_full, gp=inv_norm)
            done = k + 1
            if done % n_sub == 0:
                snaps[done // n_sub] = T
            if progress is not None:
                progress(1)
            if control is not None:
                control.after_step(done, done * h, T, functools.partial(state, done))
        return Integration(snaps, np.asarray(times, float), h, total)



class _Implicit:
    """theta-scheme machinery shared by Crank-Nicolson and backward Euler."""

    name = "implicit"
    explicit = False
    #: mean-block preconditioner method (:data:`PRECONDITIONERS`)
    preconditioner = "auto"
    #: the initial guess of each solve extrapolates this many past states in time
    #: (1: the current state; 2: linear; 3: quadratic)
    extrapolation = 4

    def _theta(self, h: float) -> float:
        return 0.5 * h

    def _gmres_solver(self, op: GalerkinOperator, theta: float, tolerance: float
                      ) -> tuple[Callable[[FloatArray, FloatArray], FloatArray], list[int]]:
        """GMRES with the mean-block preconditioner (the paper's non-symmetric k_j form)."""
        n, P = op.n, op.P
        V = op.volumes[:, None]
        M = op.rho_c[:, None] * op.norms[None, :]
        pre = MeanBlockPreconditioner(op, theta, self.preconditioner)
        buf = np.empty((n, P))

        def matvec(x: FloatArray) -> FloatArray:
            X = x.reshape(n, P)
            op.apply(X, buf)
            return (V * (M * X - theta * buf)).ravel()

        A = spla.LinearOperator((n * P, n * P), matvec=matvec, dtype=np.float64)
        Mi = spla.LinearOperator((n * P, n * P), dtype=np.float64,
                                 matvec=lambda r: pre.solve(r.reshape(n, P)).ravel())
        iters: list[int] = []

        def solve(b: FloatArray, x0: FloatArray) -> FloatArray:
            count = [0]

            def cb(_: object) -> None:
                count[0] += 1

            x, info = spla.gmres(A, b[:, :P].ravel(), x0=x0[:, :P].ravel(), rtol=tolerance,
                                 atol=0.0, M=Mi, maxiter=2000, callback=cb, restart=50)
            if info != 0:
                raise RuntimeError(f"the implicit solve did not converge in {count[0]} "
                                   f"iterations (tolerance {tolerance:g})")
            iters.append(count[0])
            x0[:, :P] = x.reshape(n, P)
            return x0

        return solve, iters

    def _startup(self) -> bool:
        return False

    def integrate(self, op: GalerkinOperator, T0: FloatArray, times: FloatArray, dt: float,
                  *, tolerance: float = 1e-10, startup_steps: int = 4,
                  progress: Progress | None = None, control: StepControl | None = None,
                  start: IntegratorState | None = None) -> Integration:
        counts, h = step_counts(times, dt)
        n_sub = int(counts[0]) if counts.size else 1
        total = int(counts.sum())
        theta = self._theta(h)
        n, P = op.n, op.P
        T0 = np.asarray(T0, dtype=np.float64)
        _check_start(start, self.name, T0.shape, total)
        solve: Callable[[FloatArray, FloatArray], FloatArray]
        if op.symmetric:
            pcg = BlockPCG(op, theta, tolerance, self.preconditioner)
            solve, iters, Pp = pcg.solve, pcg.iterations, pcg.Pp
        else:
            solve, iters = self._gmres_solver(op, theta, tolerance)
            Pp = P
        vrc = op.volumes * op.rho_c
        tv = theta * op.volumes
        src = op.source
        # states padded to Pp lanes (padding stays 0): the current one, the history used
        # for the initial guess (Lagrange extrapolation in time), and the new one
        T = np.zeros((n, Pp))
        hist: list[tuple[float, FloatArray]] = []
        spare = [np.zeros((n, Pp)) for _ in range(self.extrapolation + 1)]
        t = 0.0
        if start is None:
            T[:, :P] = T0
        else:
            T[:, :P] = start.T
            for th, Th in start.history:
                buf = spare.pop()
                buf[:, :P] = Th
                hist.append((float(th), buf))
            iters.extend(int(i) for i in start.iterations)
            t = float(start.time)
        b = np.zeros((n, Pp))
        snaps = _snapshots(T0, counts.size + 1, start)
        n_half = 0
        if self._startup() and counts.size:
            n_half = 2 * min(int(startup_steps) // 2, n_sub)
        first = 0 if start is None else start.step
        start = None          # copied: let the caller's checkpoint arrays go

        def advance(dt_: float) -> None:
            nonlocal T, t
            new = spare.pop()
            extrapolate(new, T, t, hist, t + dt_)
            solve(b, new)
            hist.append((t, T))
            if len(hist) > self.extrapolation - 1:
                spare.append(hist.pop(0)[1])
            T, t = new, t + dt_

        def state(k: int) -> IntegratorState:
            # views (valid until the next step), see PredictorCorrector
            return IntegratorState(k, t, T[:, :P], tuple((th, Th[:, :P]) for th, Th in hist),
                                   snaps[: k // n_sub + 1], np.asarray(iters, np.int64),
                                   self.name)

        for k in range(first, total):
            if k < n_half // 2 or not self._startup():
                # implicit Euler with step theta (two per full step when starting up)
                reps = 2 if self._startup() else 1
                for _ in range(reps):
                    b[:, :P] = vrc[:, None] * op.norms[None, :] * T[:, :P] \
                        + tv[:, None] * src
                    advance(h / reps)
            else:
                # b = V (M T + θ G T + 2θ s)
                op.fused(T, b, cx=1.0, X=T, xs=vrc, xp=op.norms, gs=tv, cs=2.0)
                advance(h)
            done = k + 1
            if done % n_sub == 0:
                snaps[done // n_sub] = T[:, :P]
            if progress is not None:
                progress(1)
            if control is not None:
                control.after_step(done, t, T, functools.partial(state, done))
        return Integration(snaps, np.asarray(times, float), h, total,
                           np.asarray(iters, np.int64))


class CrankNicolson(_Implicit):
    """Crank-Nicolson with implicit-Euler (Rannacher) start-up, PCG with the mean block."""

    name = "crank-nicolson"

    def _startup(self) -> bool:
        return True


class BackwardEuler(_Implicit):
    """Implicit Euler (first order, L-stable): (M - dt G) T^{n+1} = M T^n + dt s."""

    name = "backward-euler"

    def _theta(self, h: float) -> float:
        return h


#: Integrators by name (``time.integrator``).
INTEGRATORS: dict[str, type] = {
    c.name: c for c in (PredictorCorrector, CrankNicolson, BackwardEuler)
}


def get_integrator(name: str) -> Integrator:
    """A new integrator registered as ``name``; an unknown name lists the valid ones."""
    try:
        return INTEGRATORS[name]()
    except KeyError:
        raise ValueError(f"unknown integrator {name!r}; allowed: "
                         f"{', '.join(sorted(INTEGRATORS))}") from None
