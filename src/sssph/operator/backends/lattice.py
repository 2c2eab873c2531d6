r"""The Galerkin operator on a lattice: a register-blocked stencil for the interior rows.

On the cell-centred lattice of :func:`sssph.sph.particles.lattice`, every particle farther
than the kernel support from a wall has the same pair pattern: neighbours at the lattice
offsets (d_x, d_y) with weights w(|d_x|, |d_y|) that depend on the offset only (mirror
symmetric in x and y, no ghosts, no correction). For those rows the pair sums of the
factored operator (:mod:`sssph.operator.galerkin`)

.. math::

    A_{i\beta} = \sum_p w_p T_{j_p \beta}, \qquad B_{i\beta} = \sum_p w_p Y_{j_p \beta},
    \qquad Y_j = K_j T_j,

are a constant-coefficient 2-D stencil applied to each chaos mode:

.. math::

    (S X)_{x,y} = \sum_{d_y=-H}^{H} u_{|d_y|}(x, y + d_y), \qquad
    u_{e}(x, y) = \sum_{d_x=0}^{H} w(d_x, e)\, h_{d_x}(x, y),

with the horizontal pair sums :math:`h_0 = X_{x,y}`, :math:`h_d = X_{x-d,y} + X_{x+d,y}`
(H = 2). The kernel stores the modes as planes over a lattice tile (eight
consecutive sites per vector; each tile row starts on a whole vector) and sweeps each
column of vectors downwards: every input row is loaded once (five shifted vectors),
gives h_0, h_1, h_2 and u_0, u_1, u_2 (seven multiply-adds), and u_e is added into the
2H + 1 output rows it reaches, held in registers (six adds). Per output vector that is
13 vector operations and 5 loads, instead of the 20 gathers and 20 multiply-adds of the
CSR form. The rows near walls (ghosts, Laplacian correction) keep their CSR pairs, with
tile-local site indices, over rows of T and of Y (8 lanes per multiply-add). The chaos
contractions (Y = K T on every site of the tile, O = ½ K A + ½ B − D T on its interior)
run on the planes, mode by mode, four vectors at a time, so a tile needs one transpose
in (T) and one out (O) instead of five. A tile reads and writes its particles' rows in
memory order (Morton order: a few contiguous runs).

The plan (:func:`plan_lattice`) is pure index work on the pattern; the kernel
(:func:`apply_lattice`) returns the same result as the CSR kernels to round-off
(the stencil uses one weight per offset class, equal to the rows' own to ~1 ulp).
Measurements: ``benchmarks/README.md``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numba
import numpy as np
from numpy.typing import NDArray

from sssph.sph.conduction import ConductionPattern
from sssph._kernels.rows import copy_row, epilogue_row
from sssph._kernels.simd import (FASTMATH, LANES, U, transpose8, vadd, vfma, vfmav, vload, vmul,
                                 vscale, vstore, vzero)

__all__ = ["LatticePlan", "LatticeTiles", "plan_lattice", "build_lattice_tiles",
           "apply_lattice", "HALO"]

FloatArray = NDArray[np.float64]

#: lattice offsets reached by the stencil in each direction
HALO = 2
#: local site of window position (0, 0): window row wy, column wx (0 <= wx < tx + 2H)
#: is site _LOFF + wy nxl + wx, so the interior (wx >= H) starts on a whole vector
_LOFF = 8 - HALO


@dataclass(frozen=True)
class LatticePlan:
    """Where the particles sit on their lattice and which rows are stencil rows.

    Attributes
    ----------
    ix, iy : (N,) int64
        Lattice coordinates of each particle.
    nx, ny : int
        Lattice extent.
    weights : (H+1, H+1) float64
        w[|d_y|, |d_x|], the stencil's pair weight per offset class (0 where absent).
    is_stencil : (N,) bool
        Rows whose pairs are exactly the stencil (all others keep their CSR pairs).
    """

    ix: NDArray[np.int64]
    iy: NDArray[np.int64]
    nx: int
    ny: int
    weights: FloatArray
    is_stencil: NDArray[np.bool_]

    @property
    def stencil_fraction(self) -> float:
        """Share of rows handled by the stencil."""
        return float(np.mean(self.is_stencil)) if self.is_stencil.size else 0.0


def plan_lattice(pattern: ConductionPattern, ws: FloatArray, positions: FloatArray,
                 spacing: tuple[float, ...], rtol: float = 1e-12) -> LatticePlan | None:
    """Recognise a 2-D lattice and its interior stencil, or return None.

    The particles must sit on the lattice of ``spacing`` (to 1e-6 of a spacing), one per
    site; every pair must reach at most :data:`HALO` sites in each direction. The stencil
    is read from the row nearest the lattice's centre: its offsets and signed weights
    ``ws`` = w_p s_p, which must be mirror symmetric (to ``rtol``). A row is a stencil
    row when it has exactly these offsets, each once, with these weights (to ``rtol``
    of the largest).
    """
    pos = np.asarray(positions, np.float64)
    n = pattern.n
    if pos.ndim != 2 or pos.shape[1] != 2 or pos.shape[0] != n or n == 0 or len(spacing) != 2:
        return None
    dx, dy = (float(s) for s in spacing)
    if not (dx > 0.0 and dy > 0.0):
        return None
    lo = pos.min(axis=0)
    fx = (pos[:, 0] - lo[0]) / dx
    fy = (pos[:, 1] - lo[1]) / dy
    ix = np.rint(fx).astype(np.int64)
    iy = np.rint(fy).astype(np.int64)
    if max(np.abs(fx - ix).max(), np.abs(fy - iy).max()) > 1e-6:
        return None
    nx, ny = int(ix.max()) + 1, int(iy.max()) + 1
    if nx * ny > 4 * n:
        return None
    site = iy * nx + ix
    if np.unique(site).size != n:
        return None
    rows = pattern.rows()
    ox = ix[pattern.col] - ix[rows]
    oy = iy[pattern.col] - iy[rows]
    if pattern.nnz == 0 or max(np.abs(ox).max(), np.abs(oy).max()) > HALO:
        return None
    # the reference row: nearest the centre of the lattice
    c = int(np.argmin((ix - (nx - 1) / 2) ** 2 + (iy - (ny - 1) / 2) ** 2))
    s, e = pattern.indptr[c], pattern.indptr[c + 1]
    table = np.zeros((HALO + 1, HALO + 1))
    count = np.zeros((HALO + 1, HALO + 1), np.int64)
    np.add.at(table, (np.abs(oy[s:e]), np.abs(ox[s:e])), ws[s:e])
    np.add.at(count, (np.abs(oy[s:e]), np.abs(ox[s:e])), 1)
    mult = np.array([[(1 if a == 0 else 2) * (1 if b == 0 else 2) for b in range(HALO + 1)]
                     for a in range(HALO + 1)])
    present = count > 0
    if np.any(count[present] != mult[present]) or present[0, 0] or e == s:
        return None
    table[present] /= count[present]
    wmax = float(np.abs(table).max())
    if not wmax > 0.0:
        return None
    code = (oy + HALO) * (2 * HALO + 1) + (ox + HALO)
    # every pair against its class weight; the reference row must match (mirror symmetry)
    ok = present[np.abs(oy), np.abs(ox)] & (
        np.abs(ws - table[np.abs(oy), np.abs(ox)]) <= rtol * wmax)
    if not np.all(ok[s:e]):
        return None
    bits = np.left_shift(np.int64(1), code.astype(np.int64))
    counts = np.diff(pattern.indptr)
    nonempty = counts > 0
    starts = pattern.indptr[:-1][nonempty]
    mask = np.zeros(n, np.int64)
    mask[nonempty] = np.bitwise_or.reduceat(bits, starts)
    good = np.ones(n, bool)
    bad_pairs = np.flatnonzero(~ok)
    good[rows[bad_pairs]] = False
    is_stencil = good & (counts == (e - s)) & (mask == mask[c])
    return LatticePlan(ix, iy, nx, ny, table, is_stencil)


@dataclass(frozen=True)
class LatticeTiles:
    """Rectangular tiles of tx x ty sites with their halo, for :func:`apply_lattice`.

    Attributes
    ----------
    tx, ty, nxl : int
        Tile size and the local row length tx + 2 H.
    stride : int
        Lanes per plane (local sites rounded up to 8, plus one cache line).
    gmap : (ntiles, stride) int64
        Particle at each local site (-1: none).
    kts : (ntiles, 2K, stride) float64
        κ_k and d_k at each local site.
    bptr, bsite : CSR of each tile's non-stencil rows and their local sites.
    bpp, bcol, bw : their pairs: local site of the column and signed weight.
    yptr, ych : per tile, the 8-site chunks that those pairs reach (first site).
    aptr, ag, al : per tile, every particle it reads (its own and its halo) in memory
        order: particle and local site.
    optr, og, ol : the same for its own particles (the rows it writes).
    eptr, el : its local sites without a particle (zeroed).
    """

    tx: int
    ty: int
    nxl: int
    stride: int
    gmap: NDArray[np.int64]
    kts: FloatArray
    bptr: NDArray[np.int64]
    bsite: NDArray[np.int64]
    bpp: NDArray[np.int64]
    bcol: NDArray[np.uint32]
    bw: FloatArray
    yptr: NDArray[np.int64]
    ych: NDArray[np.int64]
    aptr: NDArray[np.int64]
    ag: NDArray[np.int64]
    al: NDArray[np.int64]
    optr: NDArray[np.int64]
    og: NDArray[np.int64]
    ol: NDArray[np.int64]
    eptr: NDArray[np.int64]
    el: NDArray[np.int64]

    @property
    def n_tiles(self) -> int:
        return int(self.gmap.shape[0])

    @property
    def sites(self) -> int:
        """Local sites per tile (with the halo)."""
        return int(_LOFF + (self.ty + 2 * HALO - 1) * self.nxl + self.tx + 2 * HALO)


def build_lattice_tiles(plan: LatticePlan, pattern: ConductionPattern, ws: FloatArray,
                        kdt: FloatArray, tx: int, ty: int) -> LatticeTiles:
    """Cut the lattice into tiles of ``tx`` (a multiple of 8) by ``ty`` sites."""
    if tx % (4 * LANES) or tx <= 0 or ty <= 0:
        raise ValueError(f"tile width must be a positive multiple of {4 * LANES}, got {tx}")
    H = HALO
    # window rows of tx + 2H sites at a stride of tx + 8, the interior of every row
    # starting on a whole vector (site LANES + wy nxl); see _LOFF
    nxl, nyl = tx + LANES, ty + 2 * H
    nsites = _LOFF + (nyl - 1) * nxl + tx + 2 * H
    stride = 4 * LANES * (-(-nsites // (4 * LANES))) + LANES
    ntx, nty = -(-plan.nx // tx), -(-plan.ny // ty)
    grid = np.full((nty * ty + 2 * H, ntx * tx + 2 * H), -1, np.int64)
    grid[plan.iy + H, plan.ix + H] = np.arange(plan.ix.size)
    tile_of = (plan.iy // ty) * ntx + plan.ix // tx
    used = np.unique(tile_of)
    compact = np.full(ntx * nty, -1, np.int64)
    compact[used] = np.arange(used.size)
    gmap = np.full((used.size, stride), -1, np.int64)
    for t, full in enumerate(used):
        y0, x0 = (int(full) // ntx) * ty, (int(full) % ntx) * tx
        for wy in range(nyl):
            s0 = _LOFF + wy * nxl
            gmap[t, s0:s0 + tx + 2 * H] = grid[y0 + wy, x0:x0 + tx + 2 * H]
    K2 = kdt.shape[0]
    kts = np.zeros((used.size, K2, stride))
    have = gmap >= 0
    for k in range(K2):
        # κ_k, then −d_k (the O contraction subtracts d_k T_α)
        kts[:, k, :][have] = kdt[k, gmap[have]] * (1.0 if k < K2 // 2 else -1.0)
    # the non-stencil rows, tile by tile, with their pairs in local site numbers
    rows = np.flatnonzero(~plan.is_stencil)
    rt = compact[tile_of[rows]]
    order = np.argsort(rt, kind="stable")
    rows, rt = rows[order], rt[order]
    y0 = (used[rt] // ntx) * ty
    x0 = (used[rt] % ntx) * tx
    bsite = _LOFF + (plan.iy[rows] - y0 + H) * nxl + (plan.ix[rows] - x0 + H)
    bptr = np.searchsorted(rt, np.arange(used.size + 1)).astype(np.int64)
    cnt = pattern.indptr[rows + 1] - pattern.indptr[rows]
    bpp = np.zeros(rows.size + 1, np.int64)
    np.cumsum(cnt, out=bpp[1:])
    pidx = np.repeat(pattern.indptr[rows] - bpp[:-1], cnt) + np.arange(bpp[-1])
    prow = np.repeat(np.arange(rows.size), cnt)
    j = pattern.col[pidx]
    bcol = (_LOFF + (plan.iy[j] - y0[prow] + H) * nxl
            + (plan.ix[j] - x0[prow] + H)).astype(np.uint32)
    # the chunks of 8 sites that the CSR rows of each tile reach
    key = np.unique(np.repeat(rt, cnt).astype(np.int64) * stride + (bcol // LANES) * LANES)
    yt = key // stride
    yptr = np.searchsorted(yt, np.arange(used.size + 1)).astype(np.int64)
    ych = key % stride
    # site lists in memory order: what a tile reads, writes, and zeroes
    tt, ll = np.nonzero(have)
    gg = gmap[tt, ll]
    o = np.lexsort((gg, tt))
    aptr = np.searchsorted(tt[o], np.arange(used.size + 1)).astype(np.int64)
    ag, al = gg[o], ll[o]
    lx, ly = (al - _LOFF) % nxl, (al - _LOFF) // nxl
    own = (lx >= H) & (lx < H + tx) & (ly >= H) & (ly < H + ty)
    at = tt[o]
    optr = np.searchsorted(at[own], np.arange(used.size + 1)).astype(np.int64)
    n32 = 4 * LANES * (-(-nsites // (4 * LANES)))
    te, le = np.nonzero(~have[:, :n32])
    eptr = np.searchsorted(te, np.arange(used.size + 1)).astype(np.int64)
    return LatticeTiles(tx, ty, nxl, stride, gmap, kts, bptr, bsite.astype(np.int64), bpp,
                        bcol, np.ascontiguousarray(ws[pidx]), yptr, ych, aptr, ag,
                        al.astype(np.int64),
                        optr, ag[own], al[own].astype(np.int64), eptr, le.astype(np.int64))


@numba.njit(inline="always", boundscheck=False, fastmath=FASTMATH)
def _stencil_plane(X, Y, xo, nxl, nyl, nvx, w):  # pragma: no cover - compiled
    """Y[interior rows] = S X on one plane starting at ``xo`` (module docstring): the
    columns of vectors are swept downwards with five output rows in registers."""
    w10 = w[1]
    w20 = w[2]
    w01 = w[3]
    w11 = w[4]
    w21 = w[5]
    w02 = w[6]
    w12 = w[7]
    w22 = w[8]
    two = U(2)
    for m in range(U(0), nvx):
        c = xo + U(LANES) + m * U(LANES)
        a0 = vzero()
        a1 = vzero()
        a2 = vzero()
        a3 = vzero()
        for ly in range(U(0), nyl):
            base = c + ly * nxl
            h0 = vload(X, base)
            h1 = vadd(vload(X, base - U(1)), vload(X, base + U(1)))
            h2 = vadd(vload(X, base - two), vload(X, base + two))
            u0 = vfma(vscale(w10, h1), w20, h2)
            u1 = vfma(vfma(vscale(w01, h0), w11, h1), w21, h2)
            u2 = vfma(vscale(w02, h0), w12, h1)
            if w22 != 0.0:
                u2 = vfma(u2, w22, h2)
            if ly >= U(4):
                vstore(Y, base - U(2) * nxl, vadd(a0, u2))
            a0 = vadd(a1, u1)
            a1 = vadd(a2, u0)
            a2 = vadd(a3, u1)
            a3 = u2


@numba.njit(inline="always", boundscheck=False, fastmath=FASTMATH)
def _contract_y(kt, Tt, Yt, PS, n32, es, ek, ea, ev, P):  # pragma: no cover - compiled
    """Y_β = Σ_e c_e κ_k T_α on the first n32 sites of a tile's planes: mode by mode,
    32 sites (four vectors) at a time, so that each pass streams a few planes (the
    generic loop over the coupling entries; :func:`sssph.operator.backends.specialise.specialized_kernel`
    unrolls it)."""
    for b in range(U(0), P):
        e0 = U(es[b])
        e1 = U(es[b + U(1)])
        yo = b * PS
        for ch in range(U(0), n32, U(4 * LANES)):
            y0 = vzero()
            y1 = vzero()
            y2 = vzero()
            y3 = vzero()
            for e in range(e0, e1):
                v = ev[e]
                ko = U(ek[e]) * PS + ch
                ao = U(ea[e]) * PS + ch
                y0 = vfma(y0, v, vmul(vload(kt, ko), vload(Tt, ao)))
                y1 = vfma(y1, v, vmul(vload(kt, ko + U(8)), vload(Tt, ao + U(8))))
                y2 = vfma(y2, v, vmul(vload(kt, ko + U(16)), vload(Tt, ao + U(16))))
                y3 = vfma(y3, v, vmul(vload(kt, ko + U(24)), vload(Tt, ao + U(24))))
            o = yo + ch
            vstore(Yt, o, y0)
            vstore(Yt, o + U(8), y1)
            vstore(Yt, o + U(16), y2)
            vstore(Yt, o + U(24), y3)


@numba.njit(inline="always", boundscheck=False, fastmath=FASTMATH)
def _contract_o(kt, At, Tt, Ot, PS, K, nxl, ty, nvx, es, ek, ea, ev, P):  # pragma: no cover
    """O_β += Σ_e c_e (κ_k A_α − d_k T_α) on the tile's interior rows (kts holds −d),
    mode by mode, four vectors at a time (generic; see :func:`_contract_y`)."""
    eight = U(LANES)
    H = U(HALO)
    for b in range(U(0), P):
        e0 = U(es[b])
        e1 = U(es[b + U(1)])
        for ly in range(H, H + ty):
            for m in range(U(0), nvx, U(4)):
                ch = ly * nxl + eight + m * eight
                o = b * PS + ch
                o0 = vload(Ot, o)
                o1 = vload(Ot, o + U(8))
                o2 = vload(Ot, o + U(16))
                o3 = vload(Ot, o + U(24))
                for e in range(e0, e1):
                    v = ev[e]
                    ko = U(ek[e]) * PS + ch
                    do_ = ko + K * PS
                    ao = U(ea[e]) * PS + ch
                    o0 = vfma(o0, v, vfmav(vmul(vload(kt, ko), vload(At, ao)),
                                             vload(kt, do_), vload(Tt, ao)))
                    o1 = vfma(o1, v, vfmav(vmul(vload(kt, ko + U(8)),
                                                   vload(At, ao + U(8))),
                                             vload(kt, do_ + U(8)), vload(Tt, ao + U(8))))
                    o2 = vfma(o2, v, vfmav(vmul(vload(kt, ko + U(16)),
                                                   vload(At, ao + U(16))),
                                             vload(kt, do_ + U(16)),
                                             vload(Tt, ao + U(16))))
                    o3 = vfma(o3, v, vfmav(vmul(vload(kt, ko + U(24)),
                                                   vload(At, ao + U(24))),
                                             vload(kt, do_ + U(24)),
                                             vload(Tt, ao + U(24))))
                vstore(Ot, o, o0)
                vstore(Ot, o + U(8), o1)
                vstore(Ot, o + U(16), o2)
                vstore(Ot, o + U(24), o3)


@numba.njit(parallel=True, cache=True, boundscheck=False, fastmath=FASTMATH)
def apply_lattice(tx_, ty_, nxl_, PS_, kts, wtab, bptr, bsite, bpp, bcol, bw, yptr, ych,
                  aptr, ag, al, optr, og, ol, eptr, el, ek, ea, eb, ev, a_half, b_half, P_, Pp_,
                  Tf, ldt, outf, ldo, cx, Xf, ldx, xs, xp, gs, gp, cs, srow, svf, Ts, Ys, As,
                  Os, Zs, Zys, Rs, phases=63):  # pragma: no cover
    r"""The fused Galerkin operator on lattice tiles, with the epilogue of
    :func:`sssph.operator.backends.csr.apply_tiles`:

    out = cx·xs_i·xp_β·X_iβ + gs_i·gp_β·((G T)_iβ + cs·S_iβ); returns Σ X ⊙ out.

    Per tile: (1) gather the T rows of its sites (halo included) and transpose them into
    planes T_α (eight sites per vector); (2) Y_β = Σ_e c_e κ_k T_α on all sites;
    (3) A = a·S T, O = b·S Y on the interior rows (a, b = ½, ½ or 0, 1), then the
    non-stencil rows from their CSR pairs; (4) O_β += Σ_e c_e (κ_k A_α − d_k T_α);
    (5) transpose O back and write the epilogue row by row. ``wtab`` is w[|d_y|, |d_x|]
    flattened (3 x 3). ``phases`` leaves parts out for profiling, as in
    :func:`sssph.operator.backends.csr.apply_tiles` (1 Y, 2 pair sums, 4 O, 8 transposes, 16 copies,
    32 epilogue).
    """
    do_y = (phases & 1) != 0
    do_pairs = (phases & 2) != 0
    do_o = (phases & 4) != 0
    do_tr = (phases & 8) != 0
    do_copy = (phases & 16) != 0
    do_epi = (phases & 32) != 0
    P = U(P_)
    Pp = U(Pp_)
    tx = U(tx_)
    ty = U(ty_)
    nxl = U(nxl_)
    H = U(2)
    nyl = ty + H + H
    PS = U(PS_)
    K = U(kts.shape[1]) // U(2)
    nsites = U(_LOFF) + (nyl - U(1)) * nxl + tx + H + H
    n32 = U(4 * LANES) * ((nsites + U(4 * LANES - 1)) // U(4 * LANES))
    nvx = tx // U(LANES)
    eight = U(LANES)
    ntiles = aptr.size - 1
    es = np.searchsorted(eb, np.arange(P_ + 1).astype(eb.dtype))   # entries of each β
    wa = wtab * a_half
    wb = wtab * b_half
    dot = 0.0
    for t_ in numba.prange(ntiles):
        t = U(t_)
        tid = numba.get_thread_id()
        Tt = Ts[tid]
        Yt = Ys[tid]
        At = As[tid]
        Ot = Os[tid]
        Z = Zs[tid]
        R = Rs[tid]
        kt = kts[t].reshape(-1)
        # (1) the rows of the tile's particles (in memory order) into Z at their local
        # sites, zeros at empty sites, then transposed into planes
        for q in range(U(aptr[t]) if do_copy else U(0), U(aptr[t + U(1)]) if do_copy
                       else U(0)):
            copy_row(Tf, U(ag[q]) * U(ldt), Z, U(al[q]) * Pp, P, Pp)
        for q in range(U(eptr[t]) if do_copy else U(0), U(eptr[t + U(1)]) if do_copy
                       else U(0)):
            so = U(el[q]) * Pp
            for c in range(U(0), Pp, eight):
                vstore(Z, so + c, vzero())
        for ch in range(U(0), n32 if do_tr else U(0), eight):
            for c0 in range(U(0), Pp, eight):
                transpose8(Z, ch * Pp + c0, Pp, Tt, c0 * PS + ch, PS)
        # (2) Y_β = Σ_e c_e κ_k T_α on every site
        if do_y:
            _contract_y(kt, Tt, Yt, PS, n32, es, ek, ea, ev, P)
        # (3) pair sums: the stencil on the interior rows, then the CSR rows
        if do_pairs:
            for b in range(U(0), P):
                if a_half != 0.0:
                    _stencil_plane(Tt, At, b * PS, nxl, nyl, nvx, wa)
                _stencil_plane(Yt, Ot, b * PS, nxl, nyl, nvx, wb)
            # the rows near walls: their CSR pairs over rows of T (still in Z) and of Y
            # (transposed back into Zy for the chunks those pairs reach), 8 lanes at a
            # time, then into the planes at the row's site
            Zy = Zys[tid]
            for q in range(U(yptr[t]), U(yptr[t + U(1)])):
                ch = U(ych[q])
                for c0 in range(U(0), Pp, eight):
                    transpose8(Yt, c0 * PS + ch, PS, Zy, ch * Pp + c0, Pp)
            for q in range(U(bptr[t]), U(bptr[t + U(1)])):
                lb = U(bsite[q])
                p0 = U(bpp[q])
                p1 = U(bpp[q + U(1)])
                for c in range(U(0), Pp, eight):
                    va = vzero()
                    vb = vzero()
                    for p in range(p0, p1):
                        w = bw[p]
                        l = U(bcol[p]) * Pp + c
                        va = vfma(va, w, vload(Z, l))
                        vb = vfma(vb, w, vload(Zy, l))
                    vstore(R, U(0), vscale(a_half, va))
                    for j in range(U(0), min(eight, P - c)):
                        At[(c + j) * PS + lb] = R[j]
                    vstore(R, U(0), vscale(b_half, vb))
                    for j in range(U(0), min(eight, P - c)):
                        Ot[(c + j) * PS + lb] = R[j]
        # (4) O_β += Σ_e c_e (κ_k A_α − d_k T_α) on the interior rows (kts holds −d)
        if do_o:
            _contract_o(kt, At, Tt, Ot, PS, K, nxl, ty, nvx, es, ek, ea, ev, P)
        # (5) O of the interior rows back into Z (rows at their local sites); the
        # epilogue then writes the tile's rows in memory order
        for ly in range(H, H + ty if do_tr else H):
            for m in range(U(0), nvx):
                ch = ly * nxl + eight + m * eight
                for c0 in range(U(0), Pp, eight):
                    transpose8(Ot, c0 * PS + ch, PS, Z, ch * Pp + c0, Pp)
        local = 0.0
        for q in range(U(optr[t]) if do_epi else U(0), U(optr[t + U(1)]) if do_epi
                       else U(0)):
            local += epilogue_row(U(og[q]), U(ol[q]) * Pp, P, Pp, cx, xs, xp, gs, gp, cs,
                                   srow, svf, Z, Xf, U(ldx), outf, U(ldo), R)
        dot += local
    return dot


def lattice_buffers(tiles: LatticeTiles, Pp: int, threads: int) -> tuple[FloatArray, ...]:
    """Per-thread planes (T, Y, A, O: Pp x stride each), the tile's rows of T and of Y
    (stride x Pp each) and an 8-lane scratch row."""
    plane = Pp * tiles.stride + 2 * LANES
    return tuple(np.zeros((threads, plane)) for _ in range(6)) + (np.zeros((threads, LANES)),)


def lattice_tile_shape(Pp: int) -> tuple[int, int]:
    """Default tile: 32 x 32 sites (the contractions work on four vectors of a row);
    shorter for more than 40 modes (sample batches), so that a tile's six plane sets
    (6 Pp x 1480 values at 32 x 32) stay near the 1 MiB L2 of a core. Measured at
    10^5 particles (``benchmarks/bench_operator.py --lattice-tiles``): 32 x 32 is within
    5 % of the best of 32/64 x 8...64 for P = 5, 15 and 35."""
    ty = 32 if Pp <= 40 else max(LANES, LANES * ((32 * 40 // Pp) // LANES))
    return 4 * LANES, ty


def _contraction_source(ek: NDArray[Any], ea: NDArray[Any], eb: NDArray[Any],
                        ev: FloatArray, K: int, P: int) -> str:
    """Python source of the two contractions with the coupling compiled in: for eight
    sites, the P inputs and outputs are vectors held in registers (``_y8``, ``_o8``)."""
    L = ["@numba.njit(inline=\"always\", boundscheck=False, fastmath=FASTMATH)",
         "def _y8(kt, Tt, Yt, PS, ch):  # pragma: no cover"]
    L += [f"    k{k} = vload(kt, U({k}) * PS + ch)" for k in range(K)]
    L += [f"    t{a} = vload(Tt, U({a}) * PS + ch)" for a in range(P)]
    seen: set[int] = set()
    for k, a, b, v in zip(ek.tolist(), ea.tolist(), eb.tolist(), ev.tolist()):
        if b in seen:
            L.append(f"    y{b} = vfmav(y{b}, vscale({v!r}, k{k}), t{a})")
        else:
            L.append(f"    y{b} = vmul(vscale({v!r}, k{k}), t{a})")
            seen.add(b)
    L += [f"    vstore(Yt, U({b}) * PS + ch, y{b})" for b in range(P)]
    L += ["", "", "@numba.njit(inline=\"always\", boundscheck=False, fastmath=FASTMATH)",
          "def _o8(kt, At, Tt, Ot, PS, K, ch):  # pragma: no cover"]
    L += [f"    o{b} = vload(Ot, U({b}) * PS + ch)" for b in range(P)]
    groups: dict[int, dict[int, list[tuple[int, float]]]] = {}
    for k, a, b, v in zip(ek.tolist(), ea.tolist(), eb.tolist(), ev.tolist()):
        if v != 0.0:
            groups.setdefault(k, {}).setdefault(a, []).append((b, v))
    for k in sorted(groups):
        L.append(f"    kk = vload(kt, U({k}) * PS + ch)")
        L.append(f"    dd = vload(kt, (K + U({k})) * PS + ch)")
        for a, outs in groups[k].items():
            L.append(f"    u = vfmav(vmul(kk, vload(At, U({a}) * PS + ch)), dd, "
                     f"vload(Tt, U({a}) * PS + ch))")
            L += [f"    o{b} = vfma(o{b}, {v!r}, u)" for b, v in outs]
    L += [f"    vstore(Ot, U({b}) * PS + ch, o{b})" for b in range(P)]
    return "\n".join(L) + "\n"
