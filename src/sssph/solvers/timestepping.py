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
from typing import Any, Callable, Protocol

import numba
import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numpy.typing import NDArray

from sssph._kernels.rows import gather4
from sssph._kernels.simd import (FASTMATH, LANES, U, vadd, vfma, vfmav, vload, vmul, vscale,
                                 vstore, vsum, vzero)
from sssph.operator.galerkin import GalerkinOperator

__all__ = ["Integration", "Integrator", "IntegratorState", "StepControl", "INTEGRATORS",
           "get_integrator", "step_counts", "MeanBlockPreconditioner", "BlockPCG",
           "PRECONDITIONERS"]

FloatArray = NDArray[np.float64]
Progress = Callable[[int], None]

#: Mean-block preconditioner methods (``MeanBlockPreconditioner(method=...)``).
PRECONDITIONERS = ("auto", "lu", "amg")
#: Above this many particles ``auto`` uses the AMG cycle instead of sparse LU. Measured
#: (``benchmarks/bench_preconditioner.py``): the V-cycle (a dense inverse below 400
#: particles) is faster per PCG solve at every N from 400 up, as SuperLU's triangular
#: solves for P right-hand sides cost 3-15 times more than the cycle; so LU is only a
#: fallback (pyamg missing) or an explicit choice.
AMG_THRESHOLD = 0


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


# ----------------------------------------------------------------------------- kernels
@numba.njit(parallel=True, cache=True, boundscheck=False, fastmath=FASTMATH)
def _csr_block(indptr, indices, data, X, Y, mode, B, dw, Xo, Pp_):  # pragma: no cover
    """Row-parallel sparse times block (rows of Pp lanes, Pp a multiple of 8), flat
    arrays. mode 0: Y = A X; 1: Y = B − A X; 2: Xo = X + dw_i (B − A X) (a weighted
    Jacobi sweep); 3: Y += A X."""
    n = indptr.size - 1
    Pp = U(Pp_)
    four = U(4)
    for i_ in numba.prange(n):
        i = U(i_)
        p0 = U(indptr[i])
        p1 = U(indptr[i + U(1)])
        row = i * Pp
        for c in range(U(0), Pp, U(4 * LANES)):
            nch = min(four, (Pp - c) // U(LANES))
            v0, v1, v2, v3 = gather4(p0, p1, data, indices, X, Pp, c, nch, vzero(),
                                      vzero(), vzero(), vzero())
            for q in range(U(0), nch):
                v = v0 if q == U(0) else (v1 if q == U(1) else (v2 if q == U(2) else v3))
                o = row + c + q * U(LANES)
                if mode == 0:
                    vstore(Y, o, v)
                elif mode == 1:
                    vstore(Y, o, vfma(vload(B, o), -1.0, v))
                elif mode == 2:
                    vstore(Xo, o, vfma(vload(X, o), dw[i], vfma(vload(B, o), -1.0, v)))
                else:
                    vstore(Y, o, vadd(vload(Y, o), v))


@numba.njit(inline="always", boundscheck=False, fastmath=FASTMATH)
def _tile_out(mode, v, off, own, o, B, Y, Xl, dwi, scale, c, dv):  # pragma: no cover
    """Output of one 8-lane chunk of :func:`_tile_spmm`; returns the updated B·Y lanes."""
    bv = vload(B, o + off)
    if mode == 1:
        vstore(Y, o + off, vfma(bv, -1.0, v))
        return dv
    y = vmul(vfma(vload(Xl, own + off), dwi, vfma(bv, -1.0, v)), vload(scale, c + off))
    vstore(Y, o + off, y)
    return vfmav(dv, bv, y)


@numba.njit(parallel=True, cache=True, boundscheck=False, fastmath=FASTMATH)
def _tile_spmm(size, indptr, lcol, a, halo_ptr, halo, diag, mode, B, dw, X, Y, scale, Xs,
               Pp_):  # pragma: no cover - compiled
    """The finest level of the V-cycle on the operator's tiles (halo rows copied into a
    local buffer first), for K = diag + Σ_p a_p e_i e_{j_p}ᵀ and rows of Pp lanes (flat):

    mode 1: X_i = dw_i B_i (tile rows) and Y = B − K X (first smoothing sweep from 0 and
    the residual); mode 2: Y = (X + dw (B − K X)) ⊙ scale (last sweep, then the mode
    scaling 1/E[Ψ²]), returns Σ B ⊙ Y."""
    n = U(indptr.size - 1)
    Pp = U(Pp_)
    bs = U(size)
    four = U(4)
    nblk = halo_ptr.size - 1
    dot = 0.0
    for blk_ in numba.prange(nblk):
        blk = U(blk_)
        Xl = Xs[numba.get_thread_id()]
        b0 = blk * bs
        b1 = min(n, b0 + bs)
        nb = b1 - b0
        h0 = U(halo_ptr[blk])
        nloc = nb + U(halo_ptr[blk + U(1)]) - h0
        for l in range(U(0), nloc):
            g = b0 + l if l < nb else U(halo[h0 + l - nb])
            if mode == 1:
                s = dw[g]
                for c in range(U(0), Pp, U(LANES)):
                    v = vscale(s, vload(B, g * Pp + c))
                    vstore(Xl, l * Pp + c, v)
                    if l < nb:
                        vstore(X, g * Pp + c, v)
            else:
                for c in range(U(0), Pp, U(LANES)):
                    vstore(Xl, l * Pp + c, vload(X, g * Pp + c))
        dv = vzero()
        for li in range(U(0), nb):
            i = b0 + li
            p0 = U(indptr[i])
            p1 = U(indptr[i + U(1)])
            di = diag[i]
            for c in range(U(0), Pp, U(4 * LANES)):
                nch = min(four, (Pp - c) // U(LANES))
                own = li * Pp + c
                v0 = vscale(di, vload(Xl, own))
                v1 = vzero()
                v2 = vzero()
                v3 = vzero()
                if nch > U(1):
                    v1 = vscale(di, vload(Xl, own + U(8)))
                if nch > U(2):
                    v2 = vscale(di, vload(Xl, own + U(16)))
                if nch > U(3):
                    v3 = vscale(di, vload(Xl, own + U(24)))
                v0, v1, v2, v3 = gather4(p0, p1, a, lcol, Xl, Pp, c, nch, v0, v1, v2, v3)
                dv = _tile_out(mode, v0, U(0), own, i * Pp + c, B, Y, Xl, dw[i], scale, c, dv)
                if nch > U(1):
                    dv = _tile_out(mode, v1, U(8), own, i * Pp + c, B, Y, Xl, dw[i], scale, c, dv)
                if nch > U(2):
                    dv = _tile_out(mode, v2, U(16), own, i * Pp + c, B, Y, Xl, dw[i], scale, c,
                                   dv)
                if nch > U(3):
                    dv = _tile_out(mode, v3, U(24), own, i * Pp + c, B, Y, Xl, dw[i], scale, c,
                                   dv)
        dot += vsum(dv)
    return dot


@numba.njit(parallel=True, cache=True, boundscheck=False, fastmath=FASTMATH)
def _scale_rows(d, B, X, Pp):  # pragma: no cover - compiled
    """X = d_i B (flat rows of Pp lanes)."""
    n = d.size
    for i in numba.prange(n):
        s = d[i]
        for a in range(i * Pp, (i + 1) * Pp):
            X[a] = s * B[a]


@numba.njit(parallel=True, cache=True, boundscheck=False, fastmath=FASTMATH)
def _update_xr(x, r, p, q, alpha):  # pragma: no cover - compiled
    """x += α p, r −= α q; returns r·r."""
    rr = 0.0
    for a in numba.prange(x.size):
        x[a] += alpha * p[a]
        v = r[a] - alpha * q[a]
        r[a] = v
        rr += v * v
    return rr


@numba.njit(parallel=True, cache=True, boundscheck=False, fastmath=FASTMATH)
def _update_p(p, z, beta):  # pragma: no cover - compiled
    """p = z + β p."""
    for a in numba.prange(p.size):
        p[a] = z[a] + beta * p[a]


@numba.njit(parallel=True, cache=True, boundscheck=False, fastmath=FASTMATH)
def _residual_start(b, q, r):  # pragma: no cover - compiled
    """r = b + q (q = −A x0 from the fused pass); returns (r·r, b·b)."""
    rr = 0.0
    bb = 0.0
    for a in numba.prange(b.size):
        v = b[a] + q[a]
        r[a] = v
        rr += v * v
        bb += b[a] * b[a]
    return rr, bb


@numba.njit(parallel=True, cache=True, boundscheck=False, fastmath=FASTMATH)
def _dot(a, b):  # pragma: no cover - compiled
    s = 0.0
    for k in numba.prange(a.size):
        s += a[k] * b[k]
    return s


@numba.njit(parallel=True, cache=True, boundscheck=False, fastmath=FASTMATH)
def _mode_scale(z, inv_norm, P, Pp):  # pragma: no cover - compiled
    """z[:, β] /= E[Ψ_β²] (flat rows of Pp lanes, lanes ≥ P untouched); returns nothing."""
    n = z.size // Pp
    for i in numba.prange(n):
        for b in range(P):
            z[i * Pp + b] *= inv_norm[b]


# ----------------------------------------------------------------------------- preconditioner
def _spectral_radius_dinv(A: sp.csr_matrix, dinv: FloatArray, iterations: int = 10) -> float:
    """Estimate of ρ(D⁻¹A) for symmetric positive A: the larger of a few power-iteration
    Rayleigh quotients (D-inner product) and 1, times 1.05, capped by Gershgorin."""
    gersh = float(np.max(np.asarray(abs(A).sum(axis=1)).ravel() * np.abs(dinv)))
    x = np.random.default_rng(0).standard_normal(A.shape[0])
    lam = 1.0
    for _ in range(iterations):
        y = dinv * (A @ x)
        lam = max(lam, float(x @ (A @ x)) / max(float(x @ (x / dinv)), 1e-300))
        nrm = float(np.linalg.norm(y))
        if nrm == 0.0:
            break
        x = y / nrm
    return min(1.05 * lam, gersh) if gersh > 0 else 1.05 * lam


class _AMGCycle:
    """One symmetric V-cycle of a smoothed-aggregation hierarchy (built by pyamg) for a
    block of right-hand sides: one weighted-Jacobi sweep before and after the coarse
    correction, dense Cholesky on the coarsest level, all levels applied to the Pp
    columns at once. The finest level can run on the Galerkin operator's tiles
    (``fine``: (size, indptr, local columns, pair values, halo_ptr, halo, diagonal)),
    where its neighbours are read from a cache-resident buffer."""

    def __init__(self, A: sp.csr_matrix, Pp: int, scale: FloatArray,
                 fine: tuple[Any, ...] | None = None, **options: Any) -> None:
        import pyamg

        # 'local' (Gershgorin) weights for the prolongation smoother: no eigenvalue
        # estimate of the 10^6 x 10^6 fine matrix (which would dominate the setup)
        kw = {"symmetry": "symmetric", "max_coarse": 400, "keep": False,
              "smooth": ("jacobi", {"omega": 4.0 / 3.0, "weighting": "local"})}
        kw.update(options)
        ml = pyamg.smoothed_aggregation_solver(A, **kw)
        self.levels = []
        for lev in ml.levels:
            Al = sp.csr_matrix(lev.A)
            Al.sort_indices()
            dinv = 1.0 / Al.diagonal()
            rho = _spectral_radius_dinv(Al, dinv)
            entry: dict[str, Any] = {"A": self._arrays(Al), "dw": 4.0 / (3.0 * rho) * dinv,
                                     "n": Al.shape[0]}
            if hasattr(lev, "P"):
                P = sp.csr_matrix(lev.P)
                P.sort_indices()
                R = sp.csr_matrix(P.T)
                R.sort_indices()
                entry["P"] = self._arrays(P)
                entry["R"] = self._arrays(R)
            self.levels.append(entry)
        coarse = ml.levels[-1].A.toarray()
        # coarsest level: the inverse itself (at most a few hundred rows), one GEMM per use
        self.coarse_inv = sla.cho_solve(sla.cho_factor(0.5 * (coarse + coarse.T)),
                                        np.eye(coarse.shape[0]))
        self.Pp = Pp
        self.scale = np.ascontiguousarray(scale, np.float64)
        self.fine = fine
        if fine is not None:
            size, hp = fine[0], fine[4]
            counts = np.minimum(size, A.shape[0] - size * np.arange(hp.size - 1)) + np.diff(hp)
            self._xs = np.zeros((int(getattr(numba.config, "NUMBA_NUM_THREADS")),
                                 int(counts.max() if counts.size else 1) * Pp))
        self.work = [{"x": np.zeros(e["n"] * Pp), "y": np.zeros(e["n"] * Pp),
                      "b": np.zeros(e["n"] * Pp)} for e in self.levels]
        self.operator_complexity = sum(e["A"][2].size for e in self.levels) / \
            max(self.levels[0]["A"][2].size, 1)
        self.nbytes = sum(a.nbytes for e in self.levels for k in ("A", "P", "R") if k in e
                          for a in e[k]) + sum(w.nbytes for e in self.work for w in e.values())
        if len(self.levels) == 1:
            self.fine = None

    @staticmethod
    def _arrays(M: sp.csr_matrix) -> tuple[NDArray[Any], NDArray[Any], FloatArray]:
        return (M.indptr.astype(np.int64), M.indices.astype(np.uint32),
                np.ascontiguousarray(M.data, np.float64))

    def top(self, b: FloatArray, z: FloatArray) -> float:
        """z = V-cycle(b) scaled lane by lane by ``scale``; returns b·z (flat arrays)."""
        if self.fine is None:
            self.cycle(b, z, 0)
            _mode_scale(z, self.scale, self.Pp, self.Pp)
            return float(_dot(b, z))
        size, ip, lcol, a, hp, halo, diag = self.fine
        e, w, Pp = self.levels[0], self.work[0], self.Pp
        x, y = w["x"], w["y"]
        _tile_spmm(size, ip, lcol, a, hp, halo, diag, 1, b, e["dw"], x, y, self.scale,
                   self._xs, Pp)                            # x = ω D⁻¹ b; y = b − A x
        nxt = self.work[1]
        Ri, Rj, Rd = e["R"]
        _csr_block(Ri, Rj, Rd, y, nxt["b"], 0, y, e["dw"], y, Pp)        # b_c = R y
        self.cycle(nxt["b"], nxt["x"], 1)
        Pi, Pj, Pd = e["P"]
        _csr_block(Pi, Pj, Pd, nxt["x"], x, 3, x, e["dw"], x, Pp)        # x += P x_c
        return float(_tile_spmm(size, ip, lcol, a, hp, halo, diag, 2, b, e["dw"], x, z,
                                self.scale, self._xs, Pp))               # post-smooth, scale

    def cycle(self, b: FloatArray, x: FloatArray, level: int = 0) -> None:
        """x = V-cycle(b) from ``level`` down (flat (n_l Pp) arrays; x is overwritten)."""
        e, w, Pp = self.levels[level], self.work[level], self.Pp
        if level == len(self.levels) - 1:
            np.matmul(self.coarse_inv, b.reshape(-1, Pp), out=x.reshape(-1, Pp))
            return
        Ai, Aj, Ad = e["A"]
        _scale_rows(e["dw"], b, x, Pp)                                  # x = ω D⁻¹ b
        y = w["y"]
        _csr_block(Ai, Aj, Ad, x, y, 1, b, e["dw"], y, Pp)               # y = b − A x
        nxt = self.work[level + 1]
        Ri, Rj, Rd = e["R"]
        _csr_block(Ri, Rj, Rd, y, nxt["b"], 0, y, e["dw"], y, Pp)        # b_c = R y
        self.cycle(nxt["b"], nxt["x"], level + 1)
        Pi, Pj, Pd = e["P"]
        _csr_block(Pi, Pj, Pd, nxt["x"], x, 3, x, e["dw"], x, Pp)        # x += P x_c
        _csr_block(Ai, Aj, Ad, x, y, 2, b, e["dw"], y, Pp)               # post-smooth
        x[:] = y


def _fine_level(op: GalerkinOperator, theta: float) -> tuple[Any, ...] | None:
    """The mean block V(ρc − θ L_0) on the operator's tiles: diagonal V_i(ρc + θ d_{0,i})
    and pair values −θ V_i w_p s_p κ_{0,p} (None with artificial diffusion, whose extra
    matrix is not in the pattern)."""
    if op._art is not None:
        return None
    pat = op.pattern
    size, hp, halo, lcol = op.tiles()
    vrow = np.repeat(op.volumes, np.diff(pat.indptr))
    a = -theta * vrow * op._ws * pat.pair_conductivity(op.kappa[:, 0], op.form)
    diag = op.volumes * (op.rho_c + theta * op._dcoef[:, 0])
    return (size, pat.indptr, lcol, np.ascontiguousarray(a), hp, halo, diag)


class MeanBlockPreconditioner:
    r"""Solve :math:`E[\Psi_\beta^2]\,(V\rho c - \theta\,V L_0)\,z_\beta = r_\beta` for all β.

    The N x N mean block is factorised once — sparse LU (``method="lu"``) or a
    smoothed-aggregation multigrid hierarchy applied as one symmetric V-cycle
    (``"amg"``, needs pyamg) — and applied to all P columns at once. ``"auto"`` takes
    AMG above :data:`AMG_THRESHOLD` particles when pyamg is installed, else LU.
    """

    def __init__(self, op: GalerkinOperator, theta: float, method: str = "auto") -> None:
        if method not in PRECONDITIONERS:
            raise ValueError(f"unknown preconditioner {method!r}; allowed: "
                             f"{', '.join(PRECONDITIONERS)}")
        V = op.volumes
        K0 = (sp.diags(V * op.rho_c) - theta * sp.diags(V) @ op.mean_matrix()).tocsr()
        K0 = (0.5 * (K0 + K0.T)).tocsr()
        self.norms = op.norms
        self.inv_norms = 1.0 / op.norms
        self.n, self.P = op.n, op.P
        self.Pp = LANES * (-(-self.P // LANES))
        if method == "auto":
            method = "lu" if op.n <= AMG_THRESHOLD else "amg"
        if method == "amg":
            try:
                import pyamg  # noqa: F401
            except ImportError:
                method = "lu"
        self.method = method
        if method == "amg":
            scale = np.zeros(self.Pp)
            scale[:self.P] = self.inv_norms
            self._amg = _AMGCycle(K0, self.Pp, scale, _fine_level(op, theta))
        else:
            self._lu = spla.splu(K0.tocsc(), permc_spec="MMD_AT_PLUS_A")

    def apply(self, r: FloatArray, z: FloatArray) -> float:
        """z = block solve of r for (N, Pp) padded arrays (lanes ≥ P zero); returns r·z."""
        if self.method == "amg":
            return self._amg.top(r.reshape(-1), z.reshape(-1))
        z[:, :self.P] = self._lu.solve(np.ascontiguousarray(r[:, :self.P]))
        _mode_scale(z.reshape(-1), self.inv_norms, self.P, self.Pp)
        return float(_dot(r.reshape(-1), z.reshape(-1)))

    def solve(self, r: FloatArray) -> FloatArray:
        """z = block solve of r, both (N, P)."""
        r = np.asarray(r, np.float64)
        if self.method == "lu":
            return self._lu.solve(np.ascontiguousarray(r)) / self.norms[None, :]
        rp = np.zeros((self.n, self.Pp))
        rp[:, :self.P] = r
        zp = np.zeros_like(rp)
        self.apply(rp, zp)
        return zp[:, :self.P].copy()


class BlockPCG:
    r"""Preconditioned conjugate gradients for :math:`V(M - \theta G)\,x = b` on (N, Pp)
    blocks (P chaos coefficients padded to whole 8-lane vectors; the padding stays 0).

    One iteration is one fused operator pass (which returns p·Ap), one preconditioner
    application to all columns (which returns r·z) and two fused vector updates.
    Converged when ‖r‖ ≤ tolerance ‖b‖ (as ``scipy.sparse.linalg.cg`` with ``rtol``).
    """

    def __init__(self, op: GalerkinOperator, theta: float, tolerance: float,
                 method: str = "auto", maxiter: int = 2000) -> None:
        self.op, self.theta, self.tolerance, self.maxiter = op, theta, tolerance, maxiter
        self.pre = MeanBlockPreconditioner(op, theta, method)
        n, Pp = op.n, self.pre.Pp
        self.Pp = Pp
        self.r, self.z, self.p, self.q = (np.zeros((n, Pp)) for _ in range(4))
        self.vrc = op.volumes * op.rho_c
        self.mtheta_v = -theta * op.volumes
        self.iterations: list[int] = []

    def solve(self, b: FloatArray, x: FloatArray) -> FloatArray:
        """Solve in place: x (N, Pp) holds the initial guess on entry, the solution on exit."""
        op, r, z, p, q = self.op, self.r, self.z, self.p, self.q
        # q = −V M x + θ V G x = −A x;  r = b − A x
        op.fused(x, q, cx=-1.0, X=x, xs=self.vrc, xp=op.norms, gs=-self.mtheta_v)
        rr, bb = _residual_start(b.reshape(-1), q.reshape(-1), r.reshape(-1))
        stop = (self.tolerance ** 2) * bb
        its = 0
        if rr > stop:
            rz = self.pre.apply(r, z)
            p[...] = z
            while True:
                pq = op.fused(p, q, cx=1.0, X=p, xs=self.vrc, xp=op.norms, gs=self.mtheta_v)
                its += 1
                alpha = rz / pq
                rr = _update_xr(x.reshape(-1), r.reshape(-1), p.reshape(-1), q.reshape(-1),
                                alpha)
                if rr <= stop:
                    break
                if its >= self.maxiter or not math.isfinite(rr):
                    raise RuntimeError(f"the implicit solve did not converge in {its} "
                                       f"iterations (tolerance {self.tolerance:g})")
                rz_new = self.pre.apply(r, z)
                _update_p(p.reshape(-1), z.reshape(-1), rz_new / rz)
                rz = rz_new
        self.iterations.append(its)
        return x


@numba.njit(parallel=True, cache=True, boundscheck=False)
def _combine(out, states, weights):  # pragma: no cover - compiled
    """out = Σ_j weights_j states_j (flat arrays; ``states`` a tuple)."""
    for a in numba.prange(out.size):
        acc = 0.0
        for j in numba.literal_unroll(range(len(states))):
            acc += weights[j] * states[j][a]
        out[a] = acc


def _extrapolate(out: FloatArray, T: FloatArray, t: float,
                 hist: list[tuple[float, FloatArray]], t_new: float) -> None:
    """out = Lagrange extrapolation to t_new of the states (hist..., (t, T))."""
    pts = hist + [(t, T)]
    ts = [p[0] for p in pts]
    weights = np.ones(len(pts))
    for j, tj in enumerate(ts):
        for m, tm in enumerate(ts):
            if m != j:
                weights[j] *= (t_new - tm) / (tj - tm)
    _combine(out.reshape(-1), tuple(p[1].reshape(-1) for p in pts), weights)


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
            _extrapolate(new, T, t, hist, t + dt_)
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
