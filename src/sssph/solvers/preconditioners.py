r"""The mean-block preconditioner of the implicit solves.

:class:`MeanBlockPreconditioner` solves :math:`E[\Psi_\beta^2]\,(V\rho c - \theta\,V
L_0)\,z_\beta = r_\beta` for all chaos coefficients at once: the N x N mean block is
factorised once, as a sparse LU or as a smoothed-aggregation multigrid hierarchy
(pyamg) applied as one symmetric V-cycle (:class:`AMGCycle`), whose finest level can run
on the Galerkin operator's tiles.
"""

from __future__ import annotations

from typing import Any

import numba
import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numpy.typing import NDArray

from sssph._kernels.blas import dot, mode_scale, ordered_sum, scale_rows
from sssph._kernels.rows import gather4
from sssph._kernels.simd import (FASTMATH, LANES, U, vadd, vfma, vfmav, vload, vmul, vscale,
                                 vstore, vsum, vzero)
from sssph.operator.galerkin import GalerkinOperator, MeanBlock

__all__ = ["MeanBlockPreconditioner", "AMGCycle", "PRECONDITIONERS", "AMG_THRESHOLD",
           "csr_block", "tile_spmm"]

FloatArray = NDArray[np.float64]

#: Mean-block preconditioner methods (``MeanBlockPreconditioner(method=...)``).
PRECONDITIONERS = ("auto", "lu", "amg")
#: Above this many particles ``auto`` uses the AMG cycle instead of sparse LU: the
#: V-cycle (a dense inverse below 400 particles) is faster per PCG solve at every N
#: measured, as SuperLU's triangular solves for P right-hand sides cost more than the
#: cycle (benchmarks/README.md, "Preconditioner: LU vs AMG"); so LU is only a fallback
#: (pyamg missing) or an explicit choice.
AMG_THRESHOLD = 0


@numba.njit(parallel=True, cache=True, boundscheck=False, fastmath=FASTMATH)
def csr_block(indptr, indices, data, X, Y, mode, B, dw, Xo, Pp_):  # pragma: no cover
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
    """Output of one 8-lane chunk of :func:`tile_spmm`; returns the updated B·Y lanes."""
    bv = vload(B, o + off)
    if mode == 1:
        vstore(Y, o + off, vfma(bv, -1.0, v))
        return dv
    y = vmul(vfma(vload(Xl, own + off), dwi, vfma(bv, -1.0, v)), vload(scale, c + off))
    vstore(Y, o + off, y)
    return vfmav(dv, bv, y)


@numba.njit(parallel=True, cache=True, boundscheck=False, fastmath=FASTMATH)
def tile_spmm(size, indptr, lcol, a, halo_ptr, halo, diag, mode, B, dw, X, Y, scale, Xs,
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
    part = np.zeros(nblk)       # each block's Σ B ⊙ Y, added in block order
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
        part[blk_] = vsum(dv)
    return ordered_sum(part)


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


class AMGCycle:
    """One symmetric V-cycle of a smoothed-aggregation hierarchy (built by pyamg) for a
    block of right-hand sides: one weighted-Jacobi sweep before and after the coarse
    correction, dense Cholesky on the coarsest level, all levels applied to the Pp
    columns at once. The finest level can run on the Galerkin operator's tiles
    (``fine``: the operator's :class:`~sssph.operator.galerkin.MeanBlock`),
    where its neighbours are read from a cache-resident buffer."""

    def __init__(self, A: sp.csr_matrix, Pp: int, scale: FloatArray,
                 fine: MeanBlock | None = None, **options: Any) -> None:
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
            size, hp = fine.tiles.size, fine.tiles.halo_ptr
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
            mode_scale(z, self.scale, self.Pp, self.Pp)
            return float(dot(b, z))
        fb = self.fine
        t = fb.tiles
        size, ip, lcol, a, hp, halo, diag = (t.size, t.indptr, t.lcol, fb.values, t.halo_ptr,
                                             t.halo, fb.diagonal)
        e, w, Pp = self.levels[0], self.work[0], self.Pp
        x, y = w["x"], w["y"]
        tile_spmm(size, ip, lcol, a, hp, halo, diag, 1, b, e["dw"], x, y, self.scale,
                   self._xs, Pp)                            # x = ω D⁻¹ b; y = b − A x
        nxt = self.work[1]
        Ri, Rj, Rd = e["R"]
        csr_block(Ri, Rj, Rd, y, nxt["b"], 0, y, e["dw"], y, Pp)        # b_c = R y
        self.cycle(nxt["b"], nxt["x"], 1)
        Pi, Pj, Pd = e["P"]
        csr_block(Pi, Pj, Pd, nxt["x"], x, 3, x, e["dw"], x, Pp)        # x += P x_c
        return float(tile_spmm(size, ip, lcol, a, hp, halo, diag, 2, b, e["dw"], x, z,
                                self.scale, self._xs, Pp))               # post-smooth, scale

    def cycle(self, b: FloatArray, x: FloatArray, level: int = 0) -> None:
        """x = V-cycle(b) from ``level`` down (flat (n_l Pp) arrays; x is overwritten)."""
        e, w, Pp = self.levels[level], self.work[level], self.Pp
        if level == len(self.levels) - 1:
            np.matmul(self.coarse_inv, b.reshape(-1, Pp), out=x.reshape(-1, Pp))
            return
        Ai, Aj, Ad = e["A"]
        scale_rows(e["dw"], b, x, Pp)                                  # x = ω D⁻¹ b
        y = w["y"]
        csr_block(Ai, Aj, Ad, x, y, 1, b, e["dw"], y, Pp)               # y = b − A x
        nxt = self.work[level + 1]
        Ri, Rj, Rd = e["R"]
        csr_block(Ri, Rj, Rd, y, nxt["b"], 0, y, e["dw"], y, Pp)        # b_c = R y
        self.cycle(nxt["b"], nxt["x"], level + 1)
        Pi, Pj, Pd = e["P"]
        csr_block(Pi, Pj, Pd, nxt["x"], x, 3, x, e["dw"], x, Pp)        # x += P x_c
        csr_block(Ai, Aj, Ad, x, y, 2, b, e["dw"], y, Pp)               # post-smooth
        x[:] = y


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
            self._amg = AMGCycle(K0, self.Pp, scale, op.mean_block(theta))
        else:
            self._lu = spla.splu(K0.tocsc(), permc_spec="MMD_AT_PLUS_A")

    @property
    def nbytes(self) -> int:
        """Memory of the factorisation: the LU factors (12 bytes per entry) or the AMG
        hierarchy and its work arrays."""
        if self.method == "amg":
            return int(self._amg.nbytes)
        return int(12 * (self._lu.L.nnz + self._lu.U.nnz))

    @property
    def levels(self) -> int:
        """Levels of the hierarchy (1 for LU)."""
        return len(self._amg.levels) if self.method == "amg" else 1

    def apply(self, r: FloatArray, z: FloatArray) -> float:
        """z = block solve of r for (N, Pp) padded arrays (lanes ≥ P zero); returns r·z."""
        if self.method == "amg":
            return self._amg.top(r.reshape(-1), z.reshape(-1))
        z[:, :self.P] = self._lu.solve(np.ascontiguousarray(r[:, :self.P]))
        mode_scale(z.reshape(-1), self.inv_norms, self.P, self.Pp)
        return float(dot(r.reshape(-1), z.reshape(-1)))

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
