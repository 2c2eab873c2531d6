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
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from sssph._kernels.simd import LANES
from sssph.operator.backends.generated import HALO, LOFF
from sssph.sph.conduction import ConductionPattern

__all__ = ["LatticePlan", "LatticeTiles", "LatticeArrays", "LatticeScratch", "plan_lattice",
           "build_lattice_tiles", "lattice_arrays", "lattice_buffers", "lattice_tile_shape",
           "HALO"]

FloatArray = NDArray[np.float64]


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
    far : (nnz,) bool or None
        Pairs that reach beyond the tiles' halo (more than :data:`HALO` sites: a shape's
        interpolated ghosts, :func:`sssph.sph.particles.shape_ghosts`); the kernel leaves
        them out and the operator adds them itself
        (:meth:`sssph.operator.data.OperatorData.far_pairs`). None: there are none.
    """

    ix: NDArray[np.int64]
    iy: NDArray[np.int64]
    nx: int
    ny: int
    weights: FloatArray
    is_stencil: NDArray[np.bool_]
    far: NDArray[np.bool_] | None = None

    @property
    def stencil_fraction(self) -> float:
        """Share of rows handled by the stencil."""
        return float(np.mean(self.is_stencil)) if self.is_stencil.size else 0.0


def plan_lattice(pattern: ConductionPattern, ws: FloatArray, positions: FloatArray,
                 spacing: tuple[float, ...], rtol: float = 1e-12) -> LatticePlan | None:
    """Recognise a 2-D lattice and its interior stencil, or return None.

    The particles must sit on the lattice of ``spacing`` (to 1e-6 of a spacing), one per
    site (a shape's lattice cells: the lattice may have empty sites, at most three per
    particle). Pairs that reach more than :data:`HALO` sites in a direction are *far*
    pairs (``LatticePlan.far``), which the kernel's tiles do not hold. The stencil is read
    from a row of the commonest set of offsets among the rows without far pairs (nearest
    the lattice's centre): its offsets and signed weights ``ws`` = w_p s_p, which must be
    mirror symmetric (to ``rtol``). A row is a stencil row when it has exactly these
    offsets, each once, with these weights (to ``rtol`` of the largest).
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
    if pattern.nnz == 0:
        return None
    ox = ix[pattern.col] - ix[rows]
    oy = iy[pattern.col] - iy[rows]
    far = (np.abs(ox) > HALO) | (np.abs(oy) > HALO)
    has_far = np.zeros(n, bool)
    has_far[rows[far]] = True
    code = np.where(far, 0, (oy + HALO) * (2 * HALO + 1) + (ox + HALO))
    bits = np.where(far, 0, np.left_shift(np.int64(1), code.astype(np.int64)))
    counts = np.diff(pattern.indptr)
    nonempty = counts > 0
    starts = pattern.indptr[:-1][nonempty]
    mask = np.zeros(n, np.int64)
    mask[nonempty] = np.bitwise_or.reduceat(bits, starts)
    # the reference row: of the commonest offsets (without far pairs), nearest the centre
    clean = nonempty & ~has_far
    if not np.any(clean):
        return None
    values, freq = np.unique(mask[clean], return_counts=True)
    common = values[np.argmax(freq)]
    cand = np.flatnonzero(clean & (mask == common))
    c = int(cand[np.argmin((ix[cand] - (nx - 1) / 2) ** 2 + (iy[cand] - (ny - 1) / 2) ** 2)])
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
    # every pair against its class weight; the reference row must match (mirror symmetry)
    ay, ax = np.minimum(np.abs(oy), HALO), np.minimum(np.abs(ox), HALO)
    ok = ~far & present[ay, ax] & (np.abs(ws - table[ay, ax]) <= rtol * wmax)
    if not np.all(ok[s:e]):
        return None
    good = np.ones(n, bool)
    bad_pairs = np.flatnonzero(~ok)
    good[rows[bad_pairs]] = False
    is_stencil = good & (counts == (e - s)) & (mask == mask[c])
    return LatticePlan(ix, iy, nx, ny, table, is_stencil, far if np.any(far) else None)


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
        return int(LOFF + (self.ty + 2 * HALO - 1) * self.nxl + self.tx + 2 * HALO)


def build_lattice_tiles(plan: LatticePlan, pattern: ConductionPattern, ws: FloatArray,
                        kdt: FloatArray, tx: int, ty: int) -> LatticeTiles:
    """Cut the lattice into tiles of ``tx`` (a multiple of 8) by ``ty`` sites."""
    if tx % (4 * LANES) or tx <= 0 or ty <= 0:
        raise ValueError(f"tile width must be a positive multiple of {4 * LANES}, got {tx}")
    H = HALO
    # window rows of tx + 2H sites at a stride of tx + 8, the interior of every row
    # starting on a whole vector (site LANES + wy nxl); see LOFF
    nxl, nyl = tx + LANES, ty + 2 * H
    nsites = LOFF + (nyl - 1) * nxl + tx + 2 * H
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
            s0 = LOFF + wy * nxl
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
    bsite = LOFF + (plan.iy[rows] - y0 + H) * nxl + (plan.ix[rows] - x0 + H)
    bptr = np.searchsorted(rt, np.arange(used.size + 1)).astype(np.int64)
    cnt = pattern.indptr[rows + 1] - pattern.indptr[rows]
    start = np.zeros(rows.size + 1, np.int64)
    np.cumsum(cnt, out=start[1:])
    pidx = np.repeat(pattern.indptr[rows] - start[:-1], cnt) + np.arange(start[-1])
    prow = np.repeat(np.arange(rows.size), cnt)
    if plan.far is not None:                 # the far pairs are the operator's to add
        near = ~plan.far[pidx]
        pidx, prow = pidx[near], prow[near]
        cnt = np.bincount(prow, minlength=rows.size)
    bpp = np.zeros(rows.size + 1, np.int64)
    np.cumsum(cnt, out=bpp[1:])
    j = pattern.col[pidx]
    bcol = (LOFF + (plan.iy[j] - y0[prow] + H) * nxl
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
    lx, ly = (al - LOFF) % nxl, (al - LOFF) // nxl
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


class LatticeArrays(NamedTuple):
    """A :class:`LatticeTiles` as the lattice kernel reads it, with the stencil weights
    ``wtab`` = w[|d_y|, |d_x|] flattened (3 x 3); fields as in LatticeTiles."""

    tx: int
    ty: int
    nxl: int
    stride: int
    kts: FloatArray
    wtab: FloatArray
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


class LatticeScratch(NamedTuple):
    """Per-thread work space of the lattice kernel: planes T, Y, A, O (Pp x stride lanes
    each), the tile's rows of T and of Y (Z, Zy: stride x Pp each), an 8-lane row R."""

    Ts: FloatArray
    Ys: FloatArray
    As: FloatArray
    Os: FloatArray
    Zs: FloatArray
    Zys: FloatArray
    Rs: FloatArray


def lattice_arrays(tiles: LatticeTiles, plan: LatticePlan) -> LatticeArrays:
    """The kernel's arguments of a tiling of ``plan``'s lattice."""
    t = tiles
    return LatticeArrays(t.tx, t.ty, t.nxl, t.stride, t.kts, np.ascontiguousarray(
        plan.weights.ravel()), t.bptr, t.bsite, t.bpp, t.bcol, t.bw, t.yptr, t.ych, t.aptr,
        t.ag, t.al, t.optr, t.og, t.ol, t.eptr, t.el)


def lattice_buffers(tiles: LatticeTiles, Pp: int, threads: int) -> LatticeScratch:
    """Work space of the lattice kernel for ``threads`` threads."""
    plane = Pp * tiles.stride + 2 * LANES
    def planes() -> FloatArray:
        return np.zeros((threads, plane))
    return LatticeScratch(planes(), planes(), planes(), planes(), planes(), planes(),
                          np.zeros((threads, LANES)))


def lattice_tile_shape(Pp: int) -> tuple[int, int]:
    """Default tile: 32 x 32 sites (the contractions work on four vectors of a row);
    shorter for more than 40 modes (sample batches), so that a tile's six plane sets
    (6 Pp x 1480 values at 32 x 32) stay near the 1 MiB L2 of a core; the measurement
    behind the default is in benchmarks/README.md, "Stencil tile shape"."""
    ty = 32 if Pp <= 40 else max(LANES, LANES * ((32 * 40 // Pp) // LANES))
    return 4 * LANES, ty
