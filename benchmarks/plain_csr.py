r"""The CSR-tile kernel of the Galerkin operator as plain loops (issue 13, item 6).

The same computation as :func:`sssph.operator.backends.csr.apply_tiles`, with the same
entry point ``run_tiles(t, c, e, s)`` over the same :class:`~sssph.operator.backends.
csr.TileArrays`, :class:`~sssph.operator.backends.arguments.KernelCoupling`,
:class:`~sssph.operator.backends.arguments.Epilogue` and :class:`~sssph.operator.
backends.csr.TileScratch` (from :func:`~sssph.operator.backends.csr.tile_buffers`), and
the same result to round-off, but **without** the 8-lane vector type and its
intrinsics: scalar float64 loops with unsigned indices, ``boundscheck=False`` and
``fastmath={"contract"}``, each with a contiguous inner loop that LLVM's loop
vectoriser turns into vector code by itself. P = 1 (:func:`run_scalar`) is the CSR
product of :func:`~sssph.operator.backends.csr.apply_scalar`, which never used the
intrinsics, without their module's constants.

Per tile of ``size`` consecutive particles with its halo (the tile's local rows: its
own, then the halo), in the scratch of the intrinsic kernel:

1. the rows of T into Z (rows of W = 2 Pp lanes: T in lanes 0..P-1, Y = K T in lanes
   Pp..Pp+P-1), and into planes T_α (particles innermost, stride L8), κ and d as planes
   (``Ks``: κ of every local row, d of the tile's own);
2. Y_β = Σ_e c_e κ_k T_α on the planes, one loop over the local rows per (pair of)
   coupling entries, then into the Y lanes of Z;
3. for every own row the pair sums A, B = Σ_p w_p s_p Z_{j_p} (the T and Y lanes
   together; the Y lanes only for the neighbour form, which has no K A term),
   accumulated in a row of ``As``, up to eight pairs per pass over the lanes, then into planes
   (``Ys``, stride S8);
4. O_β = b B_β + Σ_e c_e (a κ_k A_α − d_k T_α) on the planes (a, b = ½, ½ or 0, 1);
5. the epilogue out = cx·xs_i·xp_β·X_iβ + gs_i·gp_β·(O_iβ + cs·S_iβ) row by row, reading
   O from the planes, returning Σ X ⊙ out.

What limits it against the intrinsic kernel (numbers in ``benchmarks/README.md``): the
pair sums accumulate in memory, not in registers — numba gives LLVM no no-alias
information, so the loop vectoriser cannot keep a row's accumulators in registers
across the pair loop, and numba leaves LLVM's SLP vectoriser (which would vectorise
explicit per-lane accumulators) off — and the four layout changes between rows and
planes are scalar loops where the intrinsic kernel transposes 8 x 8 blocks in
registers. Timing: ``benchmarks/bench_plain.py``.
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["apply_tiles", "run_tiles", "apply_scalar", "run_scalar", "row_sum"]

U = np.uint64
FASTMATH = {"contract"}


@numba.njit(boundscheck=False, fastmath=FASTMATH)
def load_tile(Tf, ldt, kdt, b0, nb, halo, h0, nloc, P, W, K, L8, Z, Tt, Kt):  # pragma: no cover
    """The tile's local rows of T into Z (row l at l W) and into the planes Tt (plane a
    at a L8); κ of every local row and d of the own rows into the planes Kt."""
    for l in range(U(0), nloc):
        g = b0 + l if l < nb else U(halo[h0 + l - nb])
        src = g * ldt
        zo = l * W
        for a in range(U(0), P):
            Z[zo + a] = Tf[src + a]
    for l0 in range(U(0), nloc, U(8)):          # 8 rows at a time: they stay in L1
        for a in range(U(0), P):
            to = a * L8 + l0
            zo = l0 * W + a
            for r in range(U(0), U(8)):
                Tt[to + r] = Z[zo + r * W]
    for k in range(U(0), K + K):
        ko = k * L8
        for l in range(U(0), nb):
            Kt[ko + l] = kdt[k, b0 + l]
    for l in range(nb, nloc):
        g = U(halo[h0 + l - nb])
        for k in range(U(0), K):
            Kt[k * L8 + l] = kdt[k, g]


@numba.njit(boundscheck=False, fastmath=FASTMATH)
def contract_y(Kt, Tt, Yt, L8, n, es, ek, ea, ev, P):  # pragma: no cover - compiled
    """Y_β = Σ_e c_e κ_k T_α on the first n rows of the planes (stride L8): per β, the
    first entry assigns, then two entries per loop over the rows."""
    for b in range(U(0), P):
        e0 = U(es[b])
        e1 = U(es[b + U(1)])
        yo = b * L8
        if e1 == e0:
            for l in range(U(0), n):
                Yt[yo + l] = 0.0
            continue
        v = ev[e0]
        ko = U(ek[e0]) * L8
        ao = U(ea[e0]) * L8
        for l in range(U(0), n):
            Yt[yo + l] = v * (Kt[ko + l] * Tt[ao + l])
        e = e0 + U(1)
        while e + U(1) < e1:
            v = ev[e]
            ko = U(ek[e]) * L8
            ao = U(ea[e]) * L8
            v2 = ev[e + U(1)]
            k2 = U(ek[e + U(1)]) * L8
            a2 = U(ea[e + U(1)]) * L8
            for l in range(U(0), n):
                Yt[yo + l] += v * (Kt[ko + l] * Tt[ao + l]) + v2 * (Kt[k2 + l] * Tt[a2 + l])
            e += U(2)
        if e < e1:
            v = ev[e]
            ko = U(ek[e]) * L8
            ao = U(ea[e]) * L8
            for l in range(U(0), n):
                Yt[yo + l] += v * (Kt[ko + l] * Tt[ao + l])


@numba.njit(inline="always", boundscheck=False, fastmath=FASTMATH)
def row_sum(p, p1, val, cols, X, ld, c0, c1, Y, o, f, alpha, U1, o1, beta, U2,
            o2):  # pragma: no cover - compiled
    """Y[o + c] = alpha U1[o1 + c] + beta U2[o2 + c] + f Σ_{p ≤ q < p1} val_q
    X[cols_q ld + c] for c0 ≤ c < c1 (U1 is not read when alpha = 0, U2 not when
    beta = 0; U1 may be Y itself at o1 = o): one sparse row times a block of rows, with
    an affine start, accumulated in Y's row (which must not overlap X, nor U1 or U2
    elsewhere). The start and the first four pairs take one pass over the lanes, then
    eight (four, one) pairs per pass: every pass is a loop over the lanes that LLVM
    vectorises, with one run-time overlap check per X row it reads."""
    if p + U(4) <= p1:
        w0 = f * val[p]
        w1 = f * val[p + U(1)]
        w2 = f * val[p + U(2)]
        w3 = f * val[p + U(3)]
        j0 = U(cols[p]) * ld
        j1 = U(cols[p + U(1)]) * ld
        j2 = U(cols[p + U(2)]) * ld
        j3 = U(cols[p + U(3)]) * ld
        if beta != 0.0:
            for c in range(c0, c1):
                Y[o + c] = (alpha * U1[o1 + c] + beta * U2[o2 + c]) + (
                    (w0 * X[j0 + c] + w1 * X[j1 + c]) + (w2 * X[j2 + c] + w3 * X[j3 + c]))
        elif alpha != 0.0:
            for c in range(c0, c1):
                Y[o + c] = alpha * U1[o1 + c] + (
                    (w0 * X[j0 + c] + w1 * X[j1 + c]) + (w2 * X[j2 + c] + w3 * X[j3 + c]))
        else:
            for c in range(c0, c1):
                Y[o + c] = (w0 * X[j0 + c] + w1 * X[j1 + c]) + (w2 * X[j2 + c]
                                                                + w3 * X[j3 + c])
        p += U(4)
    elif beta != 0.0:
        for c in range(c0, c1):
            Y[o + c] = alpha * U1[o1 + c] + beta * U2[o2 + c]
    elif alpha != 0.0:
        for c in range(c0, c1):
            Y[o + c] = alpha * U1[o1 + c]
    else:
        for c in range(c0, c1):
            Y[o + c] = 0.0
    while p + U(8) <= p1:
        w0 = f * val[p]
        w1 = f * val[p + U(1)]
        w2 = f * val[p + U(2)]
        w3 = f * val[p + U(3)]
        w4 = f * val[p + U(4)]
        w5 = f * val[p + U(5)]
        w6 = f * val[p + U(6)]
        w7 = f * val[p + U(7)]
        j0 = U(cols[p]) * ld
        j1 = U(cols[p + U(1)]) * ld
        j2 = U(cols[p + U(2)]) * ld
        j3 = U(cols[p + U(3)]) * ld
        j4 = U(cols[p + U(4)]) * ld
        j5 = U(cols[p + U(5)]) * ld
        j6 = U(cols[p + U(6)]) * ld
        j7 = U(cols[p + U(7)]) * ld
        for c in range(c0, c1):
            Y[o + c] += (((w0 * X[j0 + c] + w1 * X[j1 + c])
                          + (w2 * X[j2 + c] + w3 * X[j3 + c]))
                         + ((w4 * X[j4 + c] + w5 * X[j5 + c])
                            + (w6 * X[j6 + c] + w7 * X[j7 + c])))
        p += U(8)
    while p + U(4) <= p1:
        w0 = f * val[p]
        w1 = f * val[p + U(1)]
        w2 = f * val[p + U(2)]
        w3 = f * val[p + U(3)]
        j0 = U(cols[p]) * ld
        j1 = U(cols[p + U(1)]) * ld
        j2 = U(cols[p + U(2)]) * ld
        j3 = U(cols[p + U(3)]) * ld
        for c in range(c0, c1):
            Y[o + c] += (w0 * X[j0 + c] + w1 * X[j1 + c]) + (w2 * X[j2 + c] + w3 * X[j3 + c])
        p += U(4)
    while p < p1:
        w0 = f * val[p]
        j0 = U(cols[p]) * ld
        for c in range(c0, c1):
            Y[o + c] += w0 * X[j0 + c]
        p += U(1)


@numba.njit(boundscheck=False, fastmath=FASTMATH)
def pair_rows(indptr, lcol, ws, b0, nb, Z, A, W, c0):  # pragma: no cover - compiled
    """A_li[c0:W] = Σ_p ws_p Z_{lcol_p}[c0:W] for the tile's own rows li < nb (rows of W
    lanes in Z and A)."""
    for li in range(U(0), nb):
        i = b0 + li
        row_sum(U(indptr[i]), U(indptr[i + U(1)]), ws, lcol, Z, W, c0, W, A, li * W, 1.0,
                0.0, A, U(0), 0.0, A, U(0))


@numba.njit(boundscheck=False, fastmath=FASTMATH)
def contract_o(Kt, Tt, ABt, Ot, L8, S8, K, nb, es, ek, ea, ev, a_half, b_half, P,
               Pp):  # pragma: no cover - compiled
    """O_β = b_half B_β + Σ_e c_e (a_half κ_k A_α − d_k T_α) on the tile's own rows (the
    planes of A and B in ABt at stride S8, of T, κ, d at L8); the neighbour form
    (a_half = 0) without the A planes."""
    for b in range(U(0), P):
        oo = b * S8
        bo = (Pp + b) * S8
        for l in range(U(0), nb):
            Ot[oo + l] = b_half * ABt[bo + l]
        for e in range(U(es[b]), U(es[b + U(1)])):
            v = ev[e]
            kk = U(ek[e])
            do_ = (K + kk) * L8
            ao = U(ea[e])
            to = ao * L8
            if a_half != 0.0:
                va = v * a_half
                ko = kk * L8
                ab = ao * S8
                for l in range(U(0), nb):
                    Ot[oo + l] += va * (Kt[ko + l] * ABt[ab + l]) - v * (Kt[do_ + l]
                                                                       * Tt[to + l])
            else:
                for l in range(U(0), nb):
                    Ot[oo + l] -= v * (Kt[do_ + l] * Tt[to + l])


@numba.njit(inline="always", boundscheck=False, fastmath=FASTMATH)
def epilogue_row(i, li, Ot, S8, P, Pp, cx, Xf, ldx, xs, xp, gs, gp, cs, srow, svf, outf,
                 ldo):  # pragma: no cover - compiled
    """out_i = cx xs_i xp X_i + gs_i gp (O_i + cs S_i) for particle i (O at ``li`` of the
    planes); returns X_i . out_i (0 when cx = 0: X is not read)."""
    ax = cx * xs[i]
    ag = gs[i]
    so = U(srow[i]) * Pp
    oo = i * ldo
    if ldo >= Pp:
        for b in range(P, Pp):
            outf[oo + b] = 0.0
    if cx == 0.0:
        for b in range(U(0), P):
            outf[oo + b] = ag * gp[b] * (Ot[b * S8 + li] + cs * svf[so + b])
        return 0.0
    xo = i * ldx
    xdot = 0.0
    for b in range(U(0), P):
        x = Xf[xo + b]
        res = ax * xp[b] * x + ag * gp[b] * (Ot[b * S8 + li] + cs * svf[so + b])
        outf[oo + b] = res
        xdot += x * res
    return xdot


@numba.njit(parallel=True, cache=True, boundscheck=False, fastmath=FASTMATH)
def apply_tiles(size, indptr, lcol, ws, halo_ptr, halo, kappa, kdt, ek, ea, eb, ev,
                a_half, b_half, P_, W_, Tf, ldt_, outf, ldo_, cx, Xf, ldx_, xs, xp, gs, gp,
                cs, srow, svf, Zs, As, Ts, Ks, Ys, Os, Rs):  # pragma: no cover - compiled
    r"""The fused Galerkin operator, tile by tile (module docstring), with an epilogue:

    out = cx·xs_i·xp_β·X_iβ + gs_i·gp_β·((G T)_iβ + cs·S_iβ); returns Σ X ⊙ out.

    Arguments as :func:`sssph.operator.backends.csr.apply_tiles` (``Rs`` is not used).
    """
    n = U(kdt.shape[1])
    P = U(P_)
    W = U(W_)
    Pp = W // U(2)
    K = U(kappa.shape[1])
    L8 = U(Ts.shape[1]) // Pp                   # column stride of the local-row tables
    S8 = U(Os.shape[1]) // Pp                   # column stride of the tile-row tables
    bs = U(size)
    ldt = U(ldt_)
    ldo = U(ldo_)
    ldx = U(ldx_)
    nblk = halo_ptr.size - 1
    es = np.searchsorted(eb, np.arange(P_ + 1).astype(eb.dtype))   # entries of each beta
    c0 = U(0) if a_half != 0.0 else Pp          # the neighbour form needs the Y lanes only
    dot = 0.0
    for blk_ in numba.prange(nblk):
        blk = U(blk_)
        tid = numba.get_thread_id()
        Z = Zs[tid]
        A = As[tid]
        Tt = Ts[tid]
        Kt = Ks[tid]
        Yt = Ys[tid]
        Ot = Os[tid]
        b0 = blk * bs
        b1 = min(n, b0 + bs)
        nb = b1 - b0
        h0 = U(halo_ptr[blk])
        nloc = nb + U(halo_ptr[blk + U(1)]) - h0
        # (1) T rows into Z and the planes; κ, d planes
        load_tile(Tf, ldt, kdt, b0, nb, halo, h0, nloc, P, W, K, L8, Z, Tt, Kt)
        # (2) Y = K T on the planes, then into the Y lanes of Z
        contract_y(Kt, Tt, Yt, L8, nloc, es, ek, ea, ev, P)
        for l in range(U(0), nloc):
            zo = l * W + Pp
            for b in range(U(0), P):
                Z[zo + b] = Yt[b * L8 + l]
        # (3) pair sums of the own rows, then into planes (Yt: A at a S8, B at (Pp+b) S8)
        pair_rows(indptr, lcol, ws, b0, nb, Z, A, W, c0)
        for l0 in range(U(0), nb, U(8)):
            for c in range(c0, W):
                co = c * S8 + l0
                ao = l0 * W + c
                for r in range(U(0), U(8)):
                    Yt[co + r] = A[ao + r * W]
        # (4) O = b_half B + K (a_half A) − D T on the planes
        contract_o(Kt, Tt, Yt, Ot, L8, S8, K, nb, es, ek, ea, ev, a_half, b_half, P, Pp)
        # (5) the epilogue, row by row
        local = 0.0
        for li in range(U(0), nb):
            local += epilogue_row(b0 + li, li, Ot, S8, P, Pp, cx, Xf, ldx, xs, xp, gs, gp,
                                  cs, srow, svf, outf, ldo)
        dot += local
    return dot


@numba.njit(parallel=True, cache=True, boundscheck=False, fastmath=FASTMATH)
def apply_scalar(indptr, col, a, diag, Tf, ldt, outf, ldo, cx, Xf, ldx, xs, xp0, gs, gp0, cs,
                 srow, svf, Pp):  # pragma: no cover - compiled
    """P = 1: (G T)_i = Σ_p a_p T_{j_p} + diag_i T_i with the pair coefficients formed
    once, and the epilogue; returns Σ X out when cx ≠ 0 (as
    :func:`sssph.operator.backends.csr.apply_scalar`)."""
    n = indptr.size - 1
    dot = 0.0
    for i_ in numba.prange(n):
        i = U(i_)
        acc = diag[i] * Tf[i * U(ldt)]
        for p in range(U(indptr[i]), U(indptr[i + U(1)])):
            acc += a[p] * Tf[U(col[p]) * U(ldt)]
        res = gs[i] * gp0 * (acc + cs * svf[U(srow[i]) * U(Pp)])
        if cx != 0.0:
            x = Xf[i * U(ldx)]
            res += cx * xs[i] * xp0 * x
            dot += x * res
        outf[i * U(ldo)] = res
    return dot


@numba.njit(cache=True)
def run_tiles(t, c, e, s):  # pragma: no cover - compiled
    """:func:`apply_tiles` with its arguments from the NamedTuples (TileArrays t,
    KernelCoupling c, Epilogue e, TileScratch s); as
    :func:`sssph.operator.backends.csr.run_tiles`."""
    return apply_tiles(t.size, t.indptr, t.lcol, t.ws, t.halo_ptr, t.halo, t.kappa, t.kdt,
                       c.ek, c.ea, c.eb, c.ev, c.a_half, c.b_half, c.P, 2 * c.Pp, e.Tf,
                       e.ldt, e.outf, e.ldo, e.cx, e.Xf, e.ldx, e.xs, e.xp, e.gs, e.gp, e.cs,
                       e.srow, e.svf, s.Zs, s.As, s.Ts, s.Ks, s.Ys, s.Os, s.Rs)


@numba.njit(cache=True)
def run_scalar(a, e):  # pragma: no cover - compiled
    """:func:`apply_scalar` with its arguments from ScalarPairs a and Epilogue e."""
    return apply_scalar(a.indptr, a.col, a.a, a.diag, e.Tf, e.ldt, e.outf, e.ldo, e.cx, e.Xf,
                        e.ldx, e.xs, e.xp[0], e.gs, e.gp[0], e.cs, e.srow, e.svf,
                        e.xp.size)
