r"""The AMG V-cycle's block kernels as plain loops (issue 13, item 6).

:func:`csr_block` and :func:`tile_spmm` compute what
:func:`sssph.solvers.preconditioners.csr_block` and
:func:`sssph.solvers.preconditioners.tile_spmm` compute, with the same arguments, to
round-off, but **without** the 8-lane vector type and its intrinsics: scalar float64
loops with unsigned indices, ``boundscheck=False`` and ``fastmath={"contract"}``, whose
inner loops over a row's Pp lanes LLVM vectorises by itself. A sparse row times the
block (:func:`plain_csr.row_sum`) is accumulated in the output
row, up to eight pairs per pass over its lanes, then transformed in place (residual,
Jacobi update, mode scaling): the output row stays in L1, but the accumulators are
not held in registers across the pairs as the intrinsic kernels' are (see
:mod:`plain_csr`). Timing: ``benchmarks/bench_plain.py``.
"""

from __future__ import annotations

import numba
import numpy as np

from plain_csr import row_sum

__all__ = ["csr_block", "tile_spmm"]

U = np.uint64
FASTMATH = {"contract"}


@numba.njit(parallel=True, cache=True, boundscheck=False, fastmath=FASTMATH)
def csr_block(indptr, indices, data, X, Y, mode, B, dw, Xo, Pp_):  # pragma: no cover
    """Row-parallel sparse times block (rows of Pp lanes, flat arrays). mode 0:
    Y = A X; 1: Y = B − A X; 2: Xo = X + dw_i (B − A X) (a weighted Jacobi sweep);
    3: Y += A X. The output (Y, or Xo for mode 2) must not overlap X."""
    n = indptr.size - 1
    Pp = U(Pp_)
    for i_ in numba.prange(n):
        i = U(i_)
        p0 = U(indptr[i])
        p1 = U(indptr[i + U(1)])
        o = i * Pp
        if mode == 0:
            row_sum(p0, p1, data, indices, X, Pp, U(0), Pp, Y, o, 1.0, 0.0, Y, o, 0.0, Y, o)
        elif mode == 1:
            row_sum(p0, p1, data, indices, X, Pp, U(0), Pp, Y, o, -1.0, 1.0, B, o, 0.0, B, o)
        elif mode == 2:
            d = dw[i]
            row_sum(p0, p1, data, indices, X, Pp, U(0), Pp, Xo, o, -d, 1.0, X, o, d, B, o)
        else:
            row_sum(p0, p1, data, indices, X, Pp, U(0), Pp, Y, o, 1.0, 1.0, Y, o, 0.0, Y, o)


@numba.njit(parallel=True, cache=True, boundscheck=False, fastmath=FASTMATH)
def tile_spmm(size, indptr, lcol, a, halo_ptr, halo, diag, mode, B, dw, X, Y, scale, Xs,
              Pp_):  # pragma: no cover - compiled
    """The finest level of the V-cycle on the operator's tiles (halo rows copied into a
    local buffer first), for K = diag + Σ_p a_p e_i e_{j_p}ᵀ and rows of Pp lanes (flat):

    mode 1: X_i = dw_i B_i (tile rows) and Y = B − K X (first smoothing sweep from 0 and
    the residual); mode 2: Y = (X + dw (B − K X)) ⊙ scale (last sweep, then the mode
    scaling 1/E[Ψ²]), returns Σ B ⊙ Y. Y must not overlap B or X."""
    n = U(indptr.size - 1)
    Pp = U(Pp_)
    bs = U(size)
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
            go = g * Pp
            lo = l * Pp
            if mode == 1:
                s = dw[g]
                for c in range(U(0), Pp):
                    Xl[lo + c] = s * B[go + c]
                if l < nb:
                    for c in range(U(0), Pp):
                        X[go + c] = Xl[lo + c]
            else:
                for c in range(U(0), Pp):
                    Xl[lo + c] = X[go + c]
        local = 0.0
        for li in range(U(0), nb):
            i = b0 + li
            o = i * Pp
            own = li * Pp
            di = diag[i]
            d = dw[i]
            p0 = U(indptr[i])
            p1 = U(indptr[i + U(1)])
            if mode == 1:
                row_sum(p0, p1, a, lcol, Xl, Pp, U(0), Pp, Y, o, -1.0, 1.0, B, o, -di, Xl, own)
            else:
                row_sum(p0, p1, a, lcol, Xl, Pp, U(0), Pp, Y, o, -d, 1.0 - d * di, Xl, own, d,
                        B, o)
                for c in range(U(0), Pp):
                    y = Y[o + c] * scale[c]
                    Y[o + c] = y
                    local += B[o + c] * y
        dot += local
    return dot
