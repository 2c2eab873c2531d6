r"""Time integrators for :math:`M \dot T = G T + s`, chosen by name (``time.integrator``).

Here :math:`M = \rho c\,E[\Psi_\beta^2]` (diagonal), G the Galerkin operator and s the
boundary sources (:class:`~sssph.galerkin.GalerkinOperator`).

- ``predictor-corrector`` (the paper's scheme, explicit, second order):
  :math:`T^{n+1/2} = T^n + \tfrac{\Delta t}{2} f(T^n)`,
  :math:`T^{n+1} = T^n + \Delta t\, f(T^{n+1/2})`; stable for
  :math:`\Delta t\,\rho(M^{-1}G) \le 2`.
- ``crank-nicolson`` (A-stable, second order):
  :math:`(M - \tfrac{\Delta t}{2}G)T^{n+1} = (M + \tfrac{\Delta t}{2}G)T^n + \Delta t\,s`,
  solved by preconditioned conjugate gradients in the V-weighted (symmetric) form,
  with the mean block :math:`E[\Psi_\beta^2]\,V(\rho c - \tfrac{\Delta t}{2}L_0)`
  factorised once and reused for every chaos coefficient; started with
  ``startup_steps`` implicit-Euler half steps (Rannacher), whose matrix is the same,
  so that the jump between a hot edge and a cold plate at t = 0 does not ring.
- ``backward-euler`` (L-stable, first order), same solver.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Protocol

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numpy.typing import NDArray

from .galerkin import GalerkinOperator

__all__ = ["Integration", "Integrator", "INTEGRATORS", "get_integrator", "step_counts",
           "MeanBlockPreconditioner"]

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


class Integrator(Protocol):
    """A time stepper: ``integrate(op, T0, times, dt, ...) -> Integration``."""

    name: str
    explicit: bool

    def integrate(self, op: GalerkinOperator, T0: FloatArray, times: FloatArray, dt: float,
                  *, tolerance: float = 1e-10, startup_steps: int = 4,
                  progress: Progress | None = None) -> Integration: ...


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


class PredictorCorrector:
    """The paper's explicit predictor-corrector (explicit midpoint) scheme."""

    name = "predictor-corrector"
    explicit = True

    def integrate(self, op: GalerkinOperator, T0: FloatArray, times: FloatArray, dt: float,
                  *, tolerance: float = 1e-10, startup_steps: int = 4,
                  progress: Progress | None = None) -> Integration:
        counts, h = step_counts(times, dt)
        T = np.array(T0, dtype=np.float64, copy=True)
        half = np.empty_like(T)
        f = np.empty_like(T)
        snaps = [T.copy()]
        for n_sub in counts:
            for _ in range(int(n_sub)):
                op.time_derivative(T, f)
                np.multiply(f, 0.5 * h, out=half)
                half += T
                op.time_derivative(half, f)
                T += h * f
            snaps.append(T.copy())
            if progress is not None:
                progress(int(n_sub))
        return Integration(np.stack(snaps), np.asarray(times, float), h, int(counts.sum()))


class MeanBlockPreconditioner:
    r"""Solve :math:`E[\Psi_\beta^2]\,(V\rho c - \theta\,V L_0)\,z_\beta = r_\beta` for all β.

    The N x N mean block is factorised once (sparse LU, or an algebraic-multigrid cycle
    when ``pyamg`` is installed and N is large) and applied to all P columns at once.
    """

    def __init__(self, op: GalerkinOperator, theta: float, method: str = "auto") -> None:
        V = op.volumes
        K0 = (sp.diags(V * op.rho_c) - theta * sp.diags(V) @ op.mean_matrix()).tocsc()
        K0 = (0.5 * (K0 + K0.T)).tocsc()
        self.norms = op.norms
        self.n, self.P = op.n, op.P
        if method == "auto":
            method = "lu" if op.n <= 400_000 else "amg"
        self.method = method
        if method == "amg":
            try:
                import pyamg  # type: ignore[import-not-found]
            except ImportError:
                method = self.method = "lu"
            else:
                self._amg = pyamg.smoothed_aggregation_solver(K0.tocsr(), symmetry="symmetric")
        if method == "lu":
            self._lu = spla.splu(K0, permc_spec="MMD_AT_PLUS_A")

    def solve(self, r: FloatArray) -> FloatArray:
        """z = block solve of r, both (N, P)."""
        if self.method == "lu":
            z = self._lu.solve(np.asarray(r, np.float64))
        else:
            z = np.column_stack([self._amg.solve(r[:, b], maxiter=1, cycle="V", tol=1e-30)
                                 for b in range(r.shape[1])])
        return z / self.norms[None, :]


class _Implicit:
    """theta-scheme machinery shared by Crank-Nicolson and backward Euler."""

    name = "implicit"
    explicit = False

    def _solver(self, op: GalerkinOperator, h: float, tolerance: float):  # type: ignore[no-untyped-def]
        n, P = op.n, op.P
        V = op.volumes[:, None]
        M = op.rho_c[:, None] * op.norms[None, :]
        theta = 0.5 * h
        pre = MeanBlockPreconditioner(op, theta)
        buf = np.empty((n, P))

        def matvec(x: FloatArray) -> FloatArray:
            X = x.reshape(n, P)
            op.apply(X, buf)
            return (V * (M * X - theta * buf)).ravel()

        A = spla.LinearOperator((n * P, n * P), matvec=matvec, dtype=np.float64)
        Mi = spla.LinearOperator((n * P, n * P), dtype=np.float64,
                                 matvec=lambda r: pre.solve(r.reshape(n, P)).ravel())
        krylov = spla.cg if op.symmetric else spla.gmres
        iters: list[int] = []

        def solve(b: FloatArray, x0: FloatArray) -> FloatArray:
            count = [0]

            def cb(_: object) -> None:
                count[0] += 1

            kw = {"restart": 50} if krylov is spla.gmres else {}
            x, info = krylov(A, b.ravel(), x0=x0.ravel(), rtol=tolerance, atol=0.0, M=Mi,
                             maxiter=2000, callback=cb, **kw)
            if info != 0:
                raise RuntimeError(f"the implicit solve did not converge in {count[0]} "
                                   f"iterations (tolerance {tolerance:g})")
            iters.append(count[0])
            return x.reshape(n, P)

        return solve, V, M, theta, iters

    def _startup(self) -> bool:
        return False

    def integrate(self, op: GalerkinOperator, T0: FloatArray, times: FloatArray, dt: float,
                  *, tolerance: float = 1e-10, startup_steps: int = 4,
                  progress: Progress | None = None) -> Integration:
        counts, h = step_counts(times, dt)
        solve, V, M, theta, iters = self._solver(op, h, tolerance)
        T = np.array(T0, dtype=np.float64, copy=True)
        prev = T.copy()
        g = np.empty_like(T)
        snaps = [T.copy()]
        n_half = 0
        if self._startup() and counts.size:
            n_half = 2 * min(int(startup_steps) // 2, int(counts[0]))
        done = 0
        for n_sub in counts:
            for _ in range(int(n_sub)):
                if done < n_half // 2 or not self._startup():
                    # implicit Euler with step theta (two per full step when starting up)
                    reps = 2 if self._startup() else 1
                    for _ in range(reps):
                        b = V * (M * T + theta * op.source)
                        guess = T
                        T, prev = solve(b, guess), T
                else:
                    op.apply(T, g)
                    b = V * (M * T + theta * g + 2.0 * theta * op.source)
                    guess = 2.0 * T - prev
                    T, prev = solve(b, guess), T
                done += 1
            snaps.append(T.copy())
            if progress is not None:
                progress(int(n_sub))
        return Integration(np.stack(snaps), np.asarray(times, float), h, int(counts.sum()),
                           np.asarray(iters, np.int64))


class CrankNicolson(_Implicit):
    """Crank-Nicolson with implicit-Euler (Rannacher) start-up, PCG with the mean block."""

    name = "crank-nicolson"

    def _startup(self) -> bool:
        return True


class BackwardEuler(_Implicit):
    """Implicit Euler (first order, L-stable): (M - dt G) T^{n+1} = M T^n + dt s."""

    name = "backward-euler"

    def _solver(self, op: GalerkinOperator, h: float, tolerance: float):  # type: ignore[no-untyped-def]
        # theta = h for backward Euler: reuse the machinery with a doubled step.
        return super()._solver(op, 2.0 * h, tolerance)


#: Integrators by name (``time.integrator``).
INTEGRATORS: dict[str, type] = {
    c.name: c for c in (PredictorCorrector, CrankNicolson, BackwardEuler)
}


def get_integrator(name: str) -> Integrator:
    """A new integrator registered as ``name``; an unknown name lists the valid ones."""
    try:
        return INTEGRATORS[name]()  # type: ignore[no-any-return]
    except KeyError:
        raise ValueError(f"unknown integrator {name!r}; allowed: "
                         f"{', '.join(sorted(INTEGRATORS))}") from None
