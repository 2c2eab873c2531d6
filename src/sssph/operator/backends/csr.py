r"""The CSR-tile backend of the Galerkin operator (:mod:`sssph.operator.galerkin`).

The kernel works on tiles of consecutive particles (Morton order makes them compact):
each tile copies its rows and its halo (the outside columns its pairs reach) into a
buffer that stays in cache, so the 2P-lane gathers of every pair hit L1/L2, with the
pair list stored as tile-local uint32 columns and the signed weights w_p s_p. Its three
parts: Y = K T for the tile and halo, the pair sums A, B with 8-lane fused
multiply-adds, and ½ K_i A_i + ½ B_i − D_i T_i; the two chaos contractions run eight
particles per vector after 8 x 8 register transposes. An epilogue fuses sources, the
mass matrix and the integrators' updates. P = 1 is a plain CSR product with the pair
coefficients formed once. Also here: the pair sums d_k, b_k and the pair conductivity
ranges used by the operator's set-up and bounds. Measurements: ``benchmarks/README.md``.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np
from numpy.typing import NDArray

from sssph._kernels.blas import BLOCK, ordered_sum
from sssph._kernels.rows import copy_row, epilogue_row
from sssph._kernels.simd import (FASTMATH, LANES, U, transpose8, vadd, vfma, vfmav, vload,
                                 vscale, vstore, vzero)

__all__ = ["TileArrays", "TileScratch", "ScalarPairs", "build_tiles", "apply_tiles",
           "apply_scalar", "run_tiles", "run_scalar", "tile_buffers", "spmm_add",
           "pair_sums", "pair_range", "pair_range_samples", "tile_size"]

FloatArray = NDArray[np.float64]


class TileArrays(NamedTuple):
    """The pair pattern cut into tiles, as :func:`apply_tiles` reads it.

    size : particles per tile; indptr : (N+1,) int64 rows; lcol : (nnz,) uint32 tile-local
    columns (rows of the tile first, then its halo); ws : (nnz,) signed weights w_p s_p;
    halo_ptr, halo : CSR of each tile's halo particles; kappa : (N, K) conductivity
    terms; kdt : (2K, N) κᵀ over dᵀ.
    """

    size: int
    indptr: NDArray[np.int64]
    lcol: NDArray[np.uint32]
    ws: FloatArray
    halo_ptr: NDArray[np.int64]
    halo: NDArray[np.int64]
    kappa: FloatArray
    kdt: FloatArray


class TileScratch(NamedTuple):
    """Per-thread work space of :func:`apply_tiles`: the tile's rows Z, the pair sums A,
    the transposed tables of T, κ/d, Y and O, and an 8-lane row R."""

    Zs: FloatArray
    As: FloatArray
    Ts: FloatArray
    Ks: FloatArray
    Ys: FloatArray
    Os: FloatArray
    Rs: FloatArray


class ScalarPairs(NamedTuple):
    """P = 1: the CSR rows with the pair coefficients formed once.

    indptr : (N+1,) int64; col : (nnz,) uint32; a : (nnz,) w_p s_p Σ_k c_k κ_{k,p};
    diag : (N,) −Σ_k c_k d_{k,i}.
    """

    indptr: NDArray[np.int64]
    col: NDArray[np.uint32]
    a: FloatArray
    diag: FloatArray


@numba.njit(cache=True)
def build_tiles(indptr, col, size):  # pragma: no cover - compiled
    """Cut rows into tiles of ``size`` consecutive particles; for each tile list the
    columns outside it (its halo, ascending) and give every pair a local column:
    rows of the tile first (j - start), then the halo."""
    n = indptr.size - 1
    nblk = (n + size - 1) // size
    seen = np.full(n, -1, np.int64)
    loc = np.zeros(n, np.int64)
    halo_ptr = np.zeros(nblk + 1, np.int64)
    for blk in range(nblk):
        b0 = blk * size
        b1 = min(n, b0 + size)
        cnt = 0
        for p in range(indptr[b0], indptr[b1]):
            c = col[p]
            if (c < b0 or c >= b1) and seen[c] != blk:
                seen[c] = blk
                cnt += 1
        halo_ptr[blk + 1] = halo_ptr[blk] + cnt
    halo = np.empty(halo_ptr[-1], np.int64)
    lcol = np.empty(col.size, np.uint32)
    seen[:] = -1
    for blk in range(nblk):
        b0 = blk * size
        b1 = min(n, b0 + size)
        h = halo_ptr[blk]
        for p in range(indptr[b0], indptr[b1]):
            c = col[p]
            if (c < b0 or c >= b1) and seen[c] != blk:
                seen[c] = blk
                halo[h] = c
                h += 1
        hs = halo[halo_ptr[blk]:halo_ptr[blk + 1]]
        hs.sort()
        for q in range(hs.size):
            loc[hs[q]] = (b1 - b0) + q
        for p in range(indptr[b0], indptr[b1]):
            c = col[p]
            lcol[p] = c - b0 if (c >= b0 and c < b1) else loc[c]
    return halo_ptr, halo, lcol



@numba.njit(parallel=True, cache=True, boundscheck=False, fastmath=FASTMATH)
def apply_tiles(size, indptr, lcol, ws, halo_ptr, halo, kappa, kdt, ek, ea, eb, ev,
                 a_half, b_half, P_, W_, Tf, ldt, outf, ldo, cx, Xf, ldx, xs, xp, gs, gp, cs,
                 srow, svf, Zs, As, Ts, Ks, Ys, Os, Rs):  # pragma: no cover
    r"""The fused Galerkin operator, tile by tile (module docstring), with an epilogue:

    out = cx·xs_i·xp_β·X_iβ + gs_i·gp_β·((G T)_iβ + cs·S_iβ); returns Σ X ⊙ out.

    Per tile of ``size`` consecutive particles (rows), with its halo:
    (1) copy the T rows into a local buffer Z (rows of W = 2 Pp lanes, Pp = P rounded up
    to 8: T in lanes 0..P-1, Y = K T in lanes Pp..Pp+P-1) and κ, d into column tables;
    transpose T (8 x 8 blocks) so that the chaos contraction Y_β = Σ_e c_e κ_k T_α runs
    over eight particles per vector; transpose Y back into Z;
    (2) for every row, Σ_p w_p s_p Z_{j_p} with 8-lane fused multiply-adds (A, B);
    (3) transpose A, B and form ½ K_i A_i + ½ B_i − D_i T_i eight particles at a time,
    transpose back and write the epilogue row by row.
    Coupling entries (k, α, β, c) are sorted by β (``ek, ea, eb, ev``), every β < P
    present. T, out and X are flat C arrays with row strides ldt, ldo, ldx >= P; ``kdt``
    is (2K, N): κᵀ over dᵀ; xp, gp and the source rows ``svf`` are padded to Pp lanes
    with zeros.
    """
    n = U(kdt.shape[1])
    P = U(P_)
    W = U(W_)
    K = U(kappa.shape[1])
    Pp = W // U(2)
    L8 = U(Ts.shape[1]) // Pp                   # column stride of the local-row tables
    S8 = U(Os.shape[1]) // Pp                   # column stride of the tile-row tables
    eight = U(LANES)
    bs = U(size)
    nblk = halo_ptr.size - 1
    four = U(4)
    ne = U(ev.size)
    part = np.zeros(nblk)       # each tile's Σ X out, added in tile order
    for blk_ in numba.prange(nblk):
        blk = U(blk_)
        tid = numba.get_thread_id()
        Zf = Zs[tid]
        Af = As[tid]
        Tt = Ts[tid]
        Kt = Ks[tid]
        Yt = Ys[tid]
        Ot = Os[tid]
        b0 = blk * bs
        b1 = min(n, b0 + bs)
        nb = b1 - b0
        h0 = U(halo_ptr[blk])
        nloc = nb + U(halo_ptr[blk + U(1)]) - h0
        n8 = eight * ((nloc + eight - U(1)) // eight)
        nb8 = eight * ((nb + eight - U(1)) // eight)
        # (1) T rows into Z; κ (all local rows) and d (the tile's rows) as columns
        for l in range(U(0), nloc):
            g = b0 + l if l < nb else U(halo[h0 + l - nb])
            copy_row(Tf, g * U(ldt), Zf, l * W, P, Pp)
            if l >= nb:
                for k in range(U(0), K):
                    Kt[k * L8 + l] = kdt[k, g]
        for k in range(U(0), K + K):
            row = kdt[k]
            cc = U(0)
            while cc + eight <= nb:
                vstore(Kt, k * L8 + cc, vload(row, b0 + cc))
                cc += eight
            while cc < nb:
                Kt[k * L8 + cc] = row[b0 + cc]
                cc += U(1)
        for r0 in range(U(0), n8, eight):
            for c0 in range(U(0), Pp, eight):
                transpose8(Zf, r0 * W + c0, W, Tt, c0 * L8 + r0, L8)
        # Y_β = Σ_e c_e κ_k T_α, eight particles per vector
        for ch in range(U(0), n8, eight):
            acc = vzero()
            prev = U(eb[0])
            for e in range(U(0), ne):
                b = U(eb[e])
                if b != prev:
                    vstore(Yt, prev * L8 + ch, acc)
                    acc = vzero()
                    prev = b
                acc = vfmav(acc, vscale(ev[e], vload(Kt, U(ek[e]) * L8 + ch)),
                             vload(Tt, U(ea[e]) * L8 + ch))
            vstore(Yt, prev * L8 + ch, acc)
        for r0 in range(U(0), n8, eight):
            for c0 in range(U(0), Pp, eight):
                transpose8(Yt, c0 * L8 + r0, L8, Zf, r0 * W + Pp + c0, W)
        # (2) pair sums A (lanes 0..Pp-1) and B (lanes Pp..2Pp-1), 8 lanes at a time.
        # The inner loop is gather4 written out: calling the inlined helper here
        # measured 1.4x slower for the whole apply (10^5, P = 15), in the PCG kernels not.
        for li in range(U(0), nb):
            i = b0 + li
            p0 = U(indptr[i])
            p1 = U(indptr[i + U(1)])
            for c in range(U(0), W, U(4 * LANES)):
                nch = min(four, (W - c) // eight)
                v0 = vzero()
                v1 = vzero()
                v2 = vzero()
                v3 = vzero()
                for p in range(p0, p1):
                    w = ws[p]
                    base = U(lcol[p]) * W + c
                    v0 = vfma(v0, w, vload(Zf, base))
                    if nch > U(1):
                        v1 = vfma(v1, w, vload(Zf, base + U(8)))
                    if nch > U(2):
                        v2 = vfma(v2, w, vload(Zf, base + U(16)))
                    if nch > U(3):
                        v3 = vfma(v3, w, vload(Zf, base + U(24)))
                ob_ = li * W + c
                vstore(Af, ob_, v0)
                if nch > U(1):
                    vstore(Af, ob_ + U(8), v1)
                if nch > U(2):
                    vstore(Af, ob_ + U(16), v2)
                if nch > U(3):
                    vstore(Af, ob_ + U(24), v3)
        # (3) O = ½ K A + ½ B − D T (neighbour form: B − D T), eight particles per vector
        for r0 in range(U(0), nb8, eight):
            for c0 in range(U(0), W, eight):
                transpose8(Af, r0 * W + c0, W, Yt, c0 * S8 + r0, S8)     # Yt: A, B columns
        for ch in range(U(0), nb8, eight):
            prev = U(eb[0])
            acc = vscale(b_half, vload(Yt, (Pp + prev) * S8 + ch))
            acd = vzero()
            for e in range(U(0), ne):
                b = U(eb[e])
                if b != prev:
                    vstore(Ot, prev * S8 + ch, vadd(acc, acd))
                    prev = b
                    acc = vscale(b_half, vload(Yt, (Pp + b) * S8 + ch))
                    acd = vzero()
                v = ev[e]
                kk = U(ek[e])
                aa = U(ea[e])
                acc = vfmav(acc, vscale(v * a_half, vload(Kt, kk * L8 + ch)),
                             vload(Yt, aa * S8 + ch))
                acd = vfmav(acd, vscale(-v, vload(Kt, (K + kk) * L8 + ch)),
                             vload(Tt, aa * L8 + ch))
            vstore(Ot, prev * S8 + ch, vadd(acc, acd))
        for r0 in range(U(0), nb8, eight):
            for c0 in range(U(0), Pp, eight):
                transpose8(Ot, c0 * S8 + r0, S8, Af, r0 * W + c0, W)     # rows of O in Af
        local = 0.0
        R = Rs[tid]
        for li in range(U(0), nb):
            local += epilogue_row(b0 + li, li * W, P, Pp, cx, xs, xp, gs, gp, cs, srow, svf,
                                   Af, Xf, U(ldx), outf, U(ldo), R)
        part[blk_] = local
    return ordered_sum(part)


@numba.njit(parallel=True, cache=True, boundscheck=False, fastmath=FASTMATH)
def apply_scalar(indptr, col, a, diag, Tf, ldt, outf, ldo, cx, Xf, ldx, xs, xp0, gs, gp0, cs,
                  srow, svf):  # pragma: no cover - compiled
    """P = 1: (G T)_i = Σ_p a_p T_{j_p} + diag_i T_i with the pair coefficients
    a_p = w_p s_p Σ_k c_k κ_{k,p} formed once (a CSR product, 12 bytes per pair), and the
    epilogue of :func:`apply_tiles`; returns Σ X out when cx ≠ 0."""
    n = indptr.size - 1
    nb = (n + BLOCK - 1) // BLOCK
    part = np.zeros(nb)         # each block's Σ X out, added in block order
    for j in numba.prange(nb):
        dot = 0.0
        for i_ in range(j * BLOCK, min(n, (j + 1) * BLOCK)):
            i = U(i_)
            acc = diag[i] * Tf[i * U(ldt)]
            for p in range(U(indptr[i]), U(indptr[i + U(1)])):
                acc += a[p] * Tf[U(col[p]) * U(ldt)]
            res = gs[i] * gp0 * (acc + cs * svf[U(srow[i]) * U(LANES)])
            if cx != 0.0:
                x = Xf[i * U(ldx)]
                res += cx * xs[i] * xp0 * x
                dot += x * res
            outf[i * U(ldo)] = res
        part[j] = dot
    return ordered_sum(part)


@numba.njit(parallel=True, cache=True, boundscheck=False)
def spmm_add(indptr, col, val, diag, norms, T, out):  # pragma: no cover - compiled
    """out += norms * (A T) for a CSR matrix with separate diagonal."""
    n, P = T.shape
    for i in numba.prange(n):
        for a in range(P):
            acc = diag[i] * T[i, a]
            for p in range(indptr[i], indptr[i + 1]):
                acc += val[p] * T[col[p], a]
            out[i, a] += norms[a] * acc


@numba.njit(parallel=True, cache=True, boundscheck=False)
def pair_sums(indptr, col, weight, offset, kappa, arithmetic, dcoef, bk):  # pragma: no cover
    """d_{k,i} = Σ_p w_p κ_{k,p} and b_{k,i} = Σ_p w_p κ_{k,p} a_p without storing κ_{k,p}."""
    n, K = kappa.shape
    for i in numba.prange(n):
        for k in range(K):
            dcoef[i, k] = 0.0
            bk[i, k] = 0.0
        for p in range(indptr[i], indptr[i + 1]):
            j = col[p]
            w = weight[p]
            a = offset[p]
            for k in range(K):
                pk = 0.5 * (kappa[i, k] + kappa[j, k]) if arithmetic else kappa[j, k]
                dcoef[i, k] += w * pk
                bk[i, k] += w * pk * a


@numba.njit(parallel=True, cache=True, boundscheck=False)
def pair_range(indptr, col, kappa, arithmetic, radius):  # pragma: no cover - compiled
    """Per row: min and max of κ_{0,p} ∓ r ‖κ_{1:M,p}‖ over its pairs, and the smallest
    κ_{0,p} / (r ‖κ_{1:M,p}‖)."""
    n, K = kappa.shape
    lo = np.full(n, np.inf)
    hi = np.full(n, -np.inf)
    fac = np.full(n, np.inf)
    for i in numba.prange(n):
        for p in range(indptr[i], indptr[i + 1]):
            j = col[p]
            k0 = 0.5 * (kappa[i, 0] + kappa[j, 0]) if arithmetic else kappa[j, 0]
            s2 = 0.0
            for k in range(1, K):
                pk = 0.5 * (kappa[i, k] + kappa[j, k]) if arithmetic else kappa[j, k]
                s2 += pk * pk
            sig = math.sqrt(s2)
            lo[i] = min(lo[i], k0 - radius * sig)
            hi[i] = max(hi[i], k0 + radius * sig)
            if sig > 0.0:
                fac[i] = min(fac[i], k0 / (radius * sig + 1e-300))
    return lo, hi, fac


@numba.njit(parallel=True, cache=True, boundscheck=False)
def pair_range_samples(indptr, col, kappa, arithmetic, full):  # pragma: no cover
    """Per row: min and max over pairs and samples of Σ_k κ_{k,p} ξ_{s,k}."""
    n, K = kappa.shape
    S = full.shape[0]
    lo = np.full(n, np.inf)
    hi = np.full(n, -np.inf)
    for i in numba.prange(n):
        pk = np.empty(K)
        for p in range(indptr[i], indptr[i + 1]):
            j = col[p]
            for k in range(K):
                pk[k] = 0.5 * (kappa[i, k] + kappa[j, k]) if arithmetic else kappa[j, k]
            for s in range(S):
                v = 0.0
                for k in range(K):
                    v += pk[k] * full[s, k]
                lo[i] = min(lo[i], v)
                hi[i] = max(hi[i], v)
    return lo, hi


def tile_size(width: int) -> int:
    """Particles per tile: a power of two with the tile's buffer (about 1.2 x size rows of
    ``width`` lanes with the halo) near 1.5 MB. Measured (``bench_profile.py``): fewer
    halo rows to copy and contract outweigh the buffer outgrowing the 1 MiB L2."""
    size = 1 << int(math.log2(max(1, 1_500_000 // (8 * width))))
    return int(min(4096, max(256, size)))


@numba.njit(cache=True)
def run_tiles(t, c, e, s):  # pragma: no cover - compiled
    """:func:`apply_tiles` with its arguments from the NamedTuples (TileArrays t,
    KernelCoupling c, Epilogue e, TileScratch s). The parallel kernel takes them one by
    one: numba 0.68's parfors write to copies of arrays taken from tuples inside them."""
    return apply_tiles(t.size, t.indptr, t.lcol, t.ws, t.halo_ptr, t.halo, t.kappa, t.kdt,
                       c.ek, c.ea, c.eb, c.ev, c.a_half, c.b_half, c.P, 2 * c.Pp, e.Tf,
                       e.ldt, e.outf, e.ldo, e.cx, e.Xf, e.ldx, e.xs, e.xp, e.gs, e.gp, e.cs,
                       e.srow, e.svf, s.Zs, s.As, s.Ts, s.Ks, s.Ys, s.Os, s.Rs)


@numba.njit(cache=True)
def run_scalar(a, e):  # pragma: no cover - compiled
    """:func:`apply_scalar` with its arguments from ScalarPairs a and Epilogue e."""
    return apply_scalar(a.indptr, a.col, a.a, a.diag, e.Tf, e.ldt, e.outf, e.ldo, e.cx, e.Xf,
                        e.ldx, e.xs, e.xp[0], e.gs, e.gp[0], e.cs, e.srow, e.svf)


def tile_buffers(tiles: TileArrays, width: int, threads: int) -> TileScratch:
    """Work space of :func:`apply_tiles` for tiles of ``width`` = 2 Pp lanes (a few hundred
    KiB per thread). The transposed tables' strides are whole vectors plus one cache
    line, so that consecutive table rows do not fall into the same L1 set."""
    size, hp = tiles.size, tiles.halo_ptr
    n = tiles.indptr.size - 1
    counts = np.minimum(size, n - size * np.arange(hp.size - 1)) + np.diff(hp)
    L8 = LANES * (-(-int(counts.max() if counts.size else 1) // LANES)) + LANES
    S8 = LANES * (-(-size // LANES)) + LANES
    W = int(width)
    Pp, K = W // 2, tiles.kappa.shape[1]
    slack = 2 * LANES
    return TileScratch(np.zeros((threads, L8 * W + slack)), np.zeros((threads, S8 * W + slack)),
                       np.zeros((threads, Pp * L8)), np.zeros((threads, 2 * K * L8)),
                       np.zeros((threads, max(Pp * L8, W * S8))), np.zeros((threads, Pp * S8)),
                       np.zeros((threads, LANES)))
