r"""The lattice kernel with the coupling compiled in, as plain loops: what a large run uses.

:func:`render_plain_lattice_kernel` writes a kernel module for the same computation as
the intrinsic lattice kernel (:mod:`sssph.operator.backends.lattice` for the method,
:mod:`sssph.operator.backends.generated` for the rendering and loading), with the same
entry point ``run_lattice(g, c, e, s)`` over the same :class:`LatticeArrays`,
:class:`KernelCoupling`, :class:`Epilogue` and :class:`LatticeScratch`, and the same
result to round-off, but **without** the 8-lane vector type and its intrinsics: scalar
float64 code with unsigned indices, ``boundscheck=False`` and ``fastmath={"contract"}``,
whose inner loops LLVM vectorises by itself.

What is compiled in (literals in the rendered source): the chaos coupling (P, Pp, K and
every entry c_{kαβ}), as in the specialised intrinsic kernel, and the **tile shape**
(tx, ty, hence the row length nxl, the plane stride, the sites per tile). With the
plane stride a literal, every plane of a buffer is at a constant distance from the
others, so LLVM's loop vectoriser needs one run-time overlap check per pair of buffers
instead of one per pair of planes (with the stride a run-time value, the Y contraction's
loop at P = 15, with 20 input and 15 output streams, needs more checks than LLVM allows
and stays scalar; at P = 5 it is vectorised either way); with the tile
height a literal, the stencil's column sweep is unrolled in the source, so that its
innermost loop runs along x with the 2H + 1 partial output rows as scalars (registers).

Per tile (the tiles are those of :class:`LatticeTiles`: planes of ``stride`` lanes per
mode, local site LOFF + wy nxl + wx of window row wy and column wx):

1. the tile's rows of T (its own and its halo, in memory order) are scattered into the
   planes T_α (one scalar store per mode), zeros at the empty local sites;
2. Y_β = Σ_e c_e κ_k T_α on every site: one loop over the sites, contiguous, all P
   outputs per site (the products κ_k T_α formed once per (k, α));
3. the stencil on each plane (A = ½ S T when the pair form has a ½ K A term, and
   O = ½ S Y, or S Y for the neighbour form): for each x of the tile (innermost loop),
   the sweep down the window's rows (unrolled) with the horizontal pair sums h_0, h_1,
   h_2 and the row sums u_0, u_1, u_2 of each input row added into the 2H + 1 output
   rows they reach;
4. the rows near walls: their CSR pairs (tile-local columns) over rows of T and of Y,
   which are gathered from the planes first for the 8-site chunks those pairs reach
   (``ych``), with 2P scalar accumulators per row (contiguous in the mode), written into
   the planes at the row's site;
5. O_β += Σ_e c_e (κ_k A_α − d_k T_α) on the interior rows (x innermost), the values
   κ_k A_α − d_k T_α formed once per (k, α);
6. the epilogue out = cx·xs_i·xp_β·X_iβ + gs_i·gp_β·(O_iβ + cs·S_iβ) for the tile's own
   particles in memory order, reading O from the planes (no transpose back), returning
   Σ X ⊙ out.

The four large loops (the sweep and the contractions) are separate compiled functions,
called once per plane or tile, not inlined into the parallel loop: that keeps the
compile time at about that of the specialised intrinsic kernel (inlining them tripled
it, with no difference in speed beyond the noise of a busy machine). The kernel checks
that it is called with the tile shape and the P and K it was rendered for, and reads
the same scratch as the intrinsic kernel (of Z and Zy only the rows of the chunks that
the wall rows reach; R not at all).

LLVM picks the vector width itself: 256 bits on Intel targets whose tuning prefers them
(``-prefer-256-bit``), 512 on AMD Zen 4; the intrinsic kernels always use 512. It
replaced the intrinsic template's specialised rendering
(:func:`~sssph.operator.backends.generated.render_lattice_kernel` with the coupling
given, still used for profiling) after timing both interleaved:
``benchmarks/bench_intrinsics.py``, numbers and the decision in benchmarks/README.md,
"Intrinsics or plain loops". :class:`~sssph.operator.galerkin.LatticeBackend` loads it
(:func:`load_plain_lattice_kernel`) for every specialised plan.

Examples
--------
>>> import numpy as np
>>> from sssph.operator.coupling import CouplingEntries
>>> u = np.zeros(1, np.uint32)
>>> src = render_plain_lattice_kernel(CouplingEntries(u, u, u, np.ones(1)), 1, 1)
>>> "def apply_lattice(" in src and "def run_lattice(" in src and "vload" not in src
True
"""

from __future__ import annotations

from string import Template
from typing import Any

from sssph.operator.backends.generated import HALO, LOFF, load_lattice_kernel
from sssph.operator.coupling import CouplingEntries

__all__ = ["render_plain_lattice_kernel", "load_plain_lattice_kernel", "plain_tile_layout",
           "sweep_source", "offset_source", "CHUNK"]

#: Sites per chunk of the rows near walls (the tiles' ``ych`` chunks).
CHUNK = 8


def plain_tile_layout(shape: tuple[int, int]) -> dict[str, int]:
    """The literals of a tile shape (tx, ty): as in
    :func:`~sssph.operator.backends.lattice.build_lattice_tiles`."""
    tx, ty = int(shape[0]), int(shape[1])
    if tx <= 0 or ty <= 0 or tx % 32:
        raise ValueError(f"tile width must be a positive multiple of 32, got {tx}")
    H = HALO
    nxl, nyl = tx + 8, ty + 2 * H
    nsites = LOFF + (nyl - 1) * nxl + tx + 2 * H
    n32 = 32 * (-(-nsites // 32))
    return {"tx": tx, "ty": ty, "nxl": nxl, "nyl": nyl, "nsites": nsites, "n32": n32,
            "stride": n32 + 8}


_MODULE = Template('''\
# Generated by sssph.operator.backends.plain.render_plain_lattice_kernel: the lattice
# kernel of the Galerkin operator as plain loops ($what). Do not edit: render it again.
"""The lattice kernel of the Galerkin operator as plain loops ($what): see
:mod:`sssph.operator.backends.plain`."""

import numba
import numpy as np

from sssph._kernels.blas import ordered_sum

__all__ = ["apply_lattice", "run_lattice"]

U = np.uint64
FASTMATH = {"contract"}
HALO = $halo
LOFF = $loff
P = $P
PP = $Pp
K = $K
TX = $tx
TY = $ty
NXL = $nxl
PS = $stride
N32 = $n32


@numba.njit(boundscheck=False, fastmath=FASTMATH)
def sweep(X, Y, xo, w):  # pragma: no cover - compiled
    """Y[interior rows] = S X on the plane at ``xo``: x innermost, the window's rows
    unrolled (u0/u1/u2_r: the row sums of input row r)."""
    w10 = w[1]
    w20 = w[2]
    w01 = w[3]
    w11 = w[4]
    w21 = w[5]
    w02 = w[6]
    w12 = w[7]
    w22 = w[8]
    for x in range(U(0), U(TX)):
        c = xo + U(LOFF + HALO) + x
$sweep

@numba.njit(boundscheck=False, fastmath=FASTMATH)
def contract_y(kt, Tt, Yt):  # pragma: no cover - compiled
    """Y_beta = sum_e c_e kappa_k T_alpha on the first N32 sites of the planes."""
    for l in range(U(0), U(N32)):
$contract_y

@numba.njit(boundscheck=False, fastmath=FASTMATH)
def contract_o(kt, At, Tt, Ot):  # pragma: no cover - compiled
    """O_beta += sum_e c_e (kappa_k A_alpha - d_k T_alpha) on the interior rows (kt holds
    -d)."""
    for ly in range(U(HALO), U(HALO + TY)):
        row = U(LOFF + HALO) + ly * U(NXL)
        for x in range(U(0), U(TX)):
            l = row + x
$contract_o

@numba.njit(boundscheck=False, fastmath=FASTMATH)
def contract_o_neighbour(kt, Tt, Ot):  # pragma: no cover - compiled
    """O_beta += sum_e c_e (-d_k T_alpha) on the interior rows: the neighbour form (no
    K A term)."""
    for ly in range(U(HALO), U(HALO + TY)):
        row = U(LOFF + HALO) + ly * U(NXL)
        for x in range(U(0), U(TX)):
            l = row + x
$contract_o_neighbour

@numba.njit(inline="always", boundscheck=False, fastmath=FASTMATH)
def scatter_rows(Tf, ldt, ag, al, q0, q1, Tt):  # pragma: no cover - compiled
    """The rows of T of sites q0..q1 into the planes."""
    for q in range(q0, q1):
        src = U(ag[q]) * ldt
        l = U(al[q])
$scatter

@numba.njit(inline="always", boundscheck=False, fastmath=FASTMATH)
def zero_sites(el, q0, q1, Tt):  # pragma: no cover - compiled
    """Zeros at the empty local sites q0..q1 of the planes."""
    for q in range(q0, q1):
        l = U(el[q])
$zero

@numba.njit(inline="always", boundscheck=False, fastmath=FASTMATH)
def gather_chunk(Tt, Yt, Z, Zy, cy):  # pragma: no cover - compiled
    """The rows of T and Y (PP lanes each) of the 8 sites from ``cy`` out of the
    planes."""
    for r in range(U(0), U($chunk)):
        s = cy + r
        zo = s * U(PP)
$gather

@numba.njit(inline="always", boundscheck=False, fastmath=FASTMATH)
def wall_row(Z, Zy, At, Ot, bcol, bw, p0, p1, lb, a_half, b_half):  # pragma: no cover
    """A and O at site ``lb`` of a row near a wall from its CSR pairs over the rows of T
    (Z) and of Y (Zy)."""
$wall_init
    for p in range(p0, p1):
        w = bw[p]
        zo = U(bcol[p]) * U(PP)
$wall_acc
$wall_store

@numba.njit(inline="always", boundscheck=False, fastmath=FASTMATH)
def epilogue_row(i, l, Ot, cx, Xf, ldx, xs, xp, gs, gp, cs, srow, svf, outf,
                 ldo):  # pragma: no cover - compiled
    """out_i = cx xs_i xp X_i + gs_i gp (O_i + cs S_i) for particle i at site l (O read
    from the planes); returns X_i . out_i (0 when cx = 0: X is not read)."""
    ax = cx * xs[i]
    ag = gs[i]
    so = U(srow[i]) * U(PP)
    oo = i * ldo
    if ldo >= U(PP):
$epi_pad
    if cx == 0.0:
$epi_0
        return 0.0
    xo = i * ldx
    xdot = 0.0
$epi_x
    return xdot


@numba.njit(parallel=True, cache=True, boundscheck=False, fastmath=FASTMATH)
def apply_lattice(kts, wtab, bptr, bsite, bpp, bcol, bw, yptr, ych, aptr, ag, al, optr, og,
                  ol, eptr, el, a_half, b_half, Tf, ldt_, outf, ldo_, cx, Xf, ldx_, xs, xp,
                  gs, gp, cs, srow, svf, Ts, Ys, As, Os, Zs, Zys):  # pragma: no cover
    """The fused Galerkin operator on lattice tiles, with the epilogue
    out = cx·xs_i·xp_β·X_iβ + gs_i·gp_β·((G T)_iβ + cs·S_iβ); returns Σ X ⊙ out.
    Called through :func:`run_lattice`."""
    ldt = U(ldt_)
    ldo = U(ldo_)
    ldx = U(ldx_)
    ntiles = aptr.size - 1
    wa = wtab * a_half
    wb = wtab * b_half
    part = np.zeros(ntiles)     # each tile's sum, added in tile order
    for t_ in numba.prange(ntiles):
        t = U(t_)
        tn = t + U(1)
        tid = numba.get_thread_id()
        Tt = Ts[tid]
        Yt = Ys[tid]
        At = As[tid]
        Ot = Os[tid]
        Z = Zs[tid]
        Zy = Zys[tid]
        kt = kts[t].reshape(-1)
        # (1) T into the planes
        scatter_rows(Tf, ldt, ag, al, U(aptr[t]), U(aptr[tn]), Tt)
        zero_sites(el, U(eptr[t]), U(eptr[tn]), Tt)
        # (2) Y = K T on every site
        contract_y(kt, Tt, Yt)
        # (3) the stencil on the interior rows: A = S T (planes j < P, when the pair
        # form has a K A term), O = S Y (planes j - P); one call site (one copy of
        # the unrolled sweep)
        for j in range(U(0) if a_half != 0.0 else U(P), U(2 * P)):
            first = j < U(P)
            sweep(Tt if first else Yt, At if first else Ot,
                  (j if first else j - U(P)) * U(PS), wa if first else wb)
        # (4) the rows near walls: rows of T and Y of the chunks their pairs reach,
        # then their pairs
        for q in range(U(yptr[t]), U(yptr[tn])):
            gather_chunk(Tt, Yt, Z, Zy, U(ych[q]))
        for q in range(U(bptr[t]), U(bptr[tn])):
            wall_row(Z, Zy, At, Ot, bcol, bw, U(bpp[q]), U(bpp[q + U(1)]), U(bsite[q]),
                     a_half, b_half)
        # (5) O += K A - D T on the interior rows
        if a_half != 0.0:
            contract_o(kt, At, Tt, Ot)
        else:
            contract_o_neighbour(kt, Tt, Ot)
        # (6) the epilogue, the tile's own rows in memory order
        local = 0.0
        for q in range(U(optr[t]), U(optr[tn])):
            local += epilogue_row(U(og[q]), U(ol[q]), Ot, cx, Xf, ldx, xs, xp, gs, gp, cs,
                                  srow, svf, outf, ldo)
        part[t_] = local
    return ordered_sum(part)


@numba.njit(cache=True)
def run_lattice(g, c, e, s):  # pragma: no cover - compiled
    """:func:`apply_lattice` with its arguments from the NamedTuples of
    :mod:`sssph.operator.backends.lattice` (LatticeArrays g, KernelCoupling c, Epilogue e,
    LatticeScratch s), after checking that they are those this kernel was rendered for."""
    if g.tx != TX or g.ty != TY or g.nxl != NXL or g.stride != PS:
        raise ValueError("plain lattice kernel: the tiles have another shape than the "
                         "rendered one")
    if c.P != P or c.Pp != PP or g.kts.shape[1] != 2 * K:
        raise ValueError("plain lattice kernel: another coupling than the rendered one")
    return apply_lattice(g.kts, g.wtab, g.bptr, g.bsite, g.bpp, g.bcol, g.bw, g.yptr, g.ych,
                         g.aptr, g.ag, g.al, g.optr, g.og, g.ol, g.eptr, g.el, c.a_half,
                         c.b_half, e.Tf, e.ldt, e.outf, e.ldo, e.cx, e.Xf, e.ldx, e.xs,
                         e.xp, e.gs, e.gp, e.cs, e.srow, e.svf, s.Ts, s.Ys, s.As, s.Os,
                         s.Zs, s.Zys)
''')


def _u(n: int) -> str:
    return f"U({n})"


def offset_source(base: str, n: int) -> str:
    """``base + U(n)`` (``base`` alone for n = 0); n may be negative only with a base
    that stays non-negative."""
    if n == 0:
        return base
    return f"{base} + U({n})" if n > 0 else f"{base} - U({-n})"


def _sum(terms: list[str]) -> str:
    return " + ".join(terms) if terms else "0.0"


def _scaled(v: float, x: str) -> str:
    """v * x, without the multiplication for v = 1."""
    if v == 1.0:
        return x
    if v == -1.0:
        return f"(-{x})"
    return f"{v!r} * {x}"


def sweep_source(lay: dict[str, int], pad: str) -> str:
    """The unrolled column sweep: for input row r, h0/h1/h2 and u0/u1/u2_r; output row
    r - 2 H once the rows up to r are in."""
    nxl, nyl = lay["nxl"], lay["nyl"]
    H = HALO
    L = []
    for r in range(nyl):
        o = r * nxl
        L.append(f"h0 = X[{offset_source('c', o)}]")
        L.append(f"h1 = X[{offset_source('c', o - 1)}] + X[{offset_source('c', o + 1)}]")
        L.append(f"h2 = X[{offset_source('c', o - 2)}] + X[{offset_source('c', o + 2)}]")
        L.append(f"u0_{r} = w10 * h1 + w20 * h2")
        L.append(f"u1_{r} = w01 * h0 + w11 * h1 + w21 * h2")
        L.append(f"u2_{r} = w02 * h0 + w12 * h1 + w22 * h2")
        y = r - H                       # the output row this input row completes
        if y >= H:
            L.append(f"Y[{offset_source('c', y * nxl)}] = (u2_{y - 2} + u1_{y - 1} + u0_{y} + u1_{y + 1}"
                     f" + u2_{y + 2})")
    return "\n".join(pad + s for s in L) + "\n"


def _groups(entries: CouplingEntries) -> tuple[list[tuple[int, int]],
                                               dict[int, list[tuple[int, int, float]]]]:
    """The distinct (k, α) of the entries, and per β its (k, α, value) (zeros dropped)."""
    pairs: list[tuple[int, int]] = []
    seen: set[tuple[int, int]] = set()
    per_b: dict[int, list[tuple[int, int, float]]] = {}
    for k, a, b, v in zip(*(x.tolist() for x in entries)):
        per_b.setdefault(int(b), [])
        if v == 0.0:
            continue
        if (k, a) not in seen:
            seen.add((k, a))
            pairs.append((int(k), int(a)))
        per_b[int(b)].append((int(k), int(a), float(v)))
    return pairs, per_b


def _contraction(entries: CouplingEntries, K: int, P: int, stride: int, pad: str,
                 kind: str) -> str:
    """The body of a contraction loop at site ``l``: ``y`` (Y = K T into Yt), ``o``
    (O += K A − D T), ``o_neighbour`` (O += −D T)."""
    pairs, per_b = _groups(entries)
    ks = sorted({k for k, _ in pairs})
    As = sorted({a for _, a in pairs})
    L = []
    if kind == "y":
        L += [f"k{k} = kt[{offset_source('l', k * stride)}]" for k in ks]
        L += [f"t{a} = Tt[{offset_source('l', a * stride)}]" for a in As]
        L += [f"p{k}_{a} = k{k} * t{a}" for k, a in pairs]
        for b in range(P):
            terms = [_scaled(v, f"p{k}_{a}") for k, a, v in per_b.get(b, [])]
            L.append(f"Yt[{offset_source('l', b * stride)}] = {_sum(terms)}")
    else:
        L += [f"d{k} = kt[{offset_source('l', (K + k) * stride)}]" for k in ks]
        L += [f"t{a} = Tt[{offset_source('l', a * stride)}]" for a in As]
        if kind == "o":
            L += [f"k{k} = kt[{offset_source('l', k * stride)}]" for k in ks]
            L += [f"a{a} = At[{offset_source('l', a * stride)}]" for a in As]
            L += [f"u{k}_{a} = k{k} * a{a} + d{k} * t{a}" for k, a in pairs]
        else:
            L += [f"u{k}_{a} = d{k} * t{a}" for k, a in pairs]
        for b in range(P):
            terms = [_scaled(v, f"u{k}_{a}") for k, a, v in per_b.get(b, [])]
            if terms:
                o = offset_source("l", b * stride)
                L.append(f"Ot[{o}] = Ot[{o}] + {_sum(terms)}")
    return "\n".join(pad + s for s in L) + "\n"


def render_plain_lattice_kernel(entries: CouplingEntries, K: int, P: int,
                                shape: tuple[int, int] | None = None) -> str:
    """Python source of the plain-loop lattice kernel module.

    Parameters
    ----------
    entries : CouplingEntries
        The coupling, compiled in, with its ``K`` conductivity terms and ``P`` modes.
    K, P : int
        Conductivity terms and chaos modes of ``entries``.
    shape : (tx, ty), optional
        The lattice tile the kernel is called with (compiled in; default
        :func:`~sssph.operator.backends.lattice.lattice_tile_shape`, what the operator
        uses).
    """
    K, P = int(K), int(P)
    if P < 1 or K < 1:
        raise ValueError(f"need P >= 1 and K >= 1, got P = {P}, K = {K}")
    if entries.value.size and (int(entries.k.max()) >= K or int(entries.alpha.max()) >= P
                               or int(entries.beta.max()) >= P):
        raise ValueError("coupling entries out of range of K and P")
    Pp = 8 * (-(-P // 8))
    if shape is None:
        from sssph.operator.backends.lattice import lattice_tile_shape
        shape = lattice_tile_shape(Pp)
    lay = plain_tile_layout(shape)
    S = lay["stride"]
    p4, p8, p12 = " " * 4, " " * 8, " " * 12
    scatter = "".join(f"{p8}Tt[{offset_source('l', a * S)}] = Tf[{offset_source('src', a)}]\n" for a in range(P))
    zero = "".join(f"{p8}Tt[{offset_source('l', a * S)}] = 0.0\n" for a in range(P))
    gather = "".join(f"{p8}Z[{offset_source('zo', a)}] = Tt[{offset_source('s', a * S)}]\n"
                     f"{p8}Zy[{offset_source('zo', a)}] = Yt[{offset_source('s', a * S)}]\n" for a in range(P))
    wall_init = "".join(f"    a{a} = 0.0\n    b{a} = 0.0\n" for a in range(P))
    wall_acc = "".join(f"{p8}a{a} += w * Z[{offset_source('zo', a)}]\n"
                       f"{p8}b{a} += w * Zy[{offset_source('zo', a)}]\n" for a in range(P))
    wall_store = "".join(f"    At[{offset_source('lb', a * S)}] = a_half * a{a}\n"
                         f"    Ot[{offset_source('lb', a * S)}] = b_half * b{a}\n" for a in range(P))
    epi_x = "".join(f"{p4}x = Xf[{offset_source('xo', b)}]\n"
                    f"{p4}res = ax * xp[{b}] * x + ag * gp[{b}] * (Ot[{offset_source('l', b * S)}]"
                    f" + cs * svf[{offset_source('so', b)}])\n"
                    f"{p4}outf[{offset_source('oo', b)}] = res\n"
                    f"{p4}xdot += x * res\n" for b in range(P))
    epi_0 = "".join(f"{p8}outf[{offset_source('oo', b)}] = ag * gp[{b}] * (Ot[{offset_source('l', b * S)}]"
                    f" + cs * svf[{offset_source('so', b)}])\n" for b in range(P))
    epi_pad = "".join(f"{p8}outf[{offset_source('oo', b)}] = 0.0\n" for b in range(P, Pp)) \
        or f"{p8}pass\n"
    what = (f"coupling compiled in: K = {K}, P = {P}, {entries.value.size} entries; "
            f"tile {lay['tx']} x {lay['ty']}")
    return _MODULE.substitute(
        what=what, halo=HALO, loff=LOFF, P=P, Pp=Pp, K=K, chunk=CHUNK, **lay,
        sweep=sweep_source(lay, p8),
        contract_y=_contraction(entries, K, P, S, p8, "y"),
        contract_o=_contraction(entries, K, P, S, p12, "o"),
        contract_o_neighbour=_contraction(entries, K, P, S, p12, "o_neighbour"),
        scatter=scatter, zero=zero, gather=gather, wall_init=wall_init.rstrip("\n"),
        wall_acc=wall_acc.rstrip("\n"), wall_store=wall_store.rstrip("\n"), epi_x=epi_x,
        epi_0=epi_0, epi_pad=epi_pad)


def load_plain_lattice_kernel(entries: CouplingEntries, K: int, P: int,
                              shape: tuple[int, int] | None = None) -> Any:
    """The ``run_lattice`` of :func:`render_plain_lattice_kernel`'s module, written into
    the kernel directory and imported (:func:`~sssph.operator.backends.generated.
    load_lattice_kernel`); None when that directory cannot be written."""
    return load_lattice_kernel(render_plain_lattice_kernel(entries, K, P, shape))
