r"""The stochastic Galerkin conduction operator on fixed particles.

With the conductivity :math:`k(x,\xi) = \sum_{k=0}^{M} \kappa_k(x)\,\xi_k` (ξ_0 = 1,
κ_0 the mean, κ_m = √λ_m φ_m the KL terms) and the temperature
:math:`T = \sum_\alpha T_\alpha \Psi_\alpha(\xi)`, projecting the SPH conduction
equation onto Ψ_β gives (DESIGN.md, "The problem in one line")

.. math::

    \rho c\, E[\Psi_\beta^2]\, \frac{dT_{i\beta}}{dt}
    = \sum_{k=0}^{M} \sum_\alpha c_{k\alpha\beta} (L_k T_\alpha)_i + s_{i\beta},
    \qquad c_{k\alpha\beta} = E[\xi_k \Psi_\alpha \Psi_\beta],

with :math:`(L_k T)_i = \sum_p w_p \kappa_{k,p} (s_p T_{j_p} - T_i)` over the pairs of
a :class:`~sssph.conduction.ConductionPattern`. The operator is applied to an (N, P)
state in one pass over the pairs, for all modes at once (DESIGN.md, "Performance
shape"): with the per-particle Galerkin conductivity :math:`K_i = \sum_k \kappa_{k,i} C_k`,
:math:`Y_j = K_j T_j`, and, for the arithmetic pair mean
:math:`\kappa_{k,p} = (\kappa_{k,i} + \kappa_{k,j})/2`,

.. math::

    (\mathcal{G}T)_i = \tfrac12 K_i \sum_p w_p s_p T_{j_p}
                     + \tfrac12 \sum_p w_p s_p Y_{j_p} - D_i T_i,
    \qquad D_i = \sum_k \Big(\sum_p w_p \kappa_{k,p}\Big) C_k,

so a pair costs 2P multiply-adds instead of (M+1)P. For the paper's neighbour form
(κ_{k,p} = κ_{k,j}) the first term drops and the second has weight 1. A plain scipy
path (:math:`\sum_k (L_k T) C_k`) is kept as the reference.

Boundary sources: ghost offsets a_p enter as :math:`s_{i\beta} = \sum_k c_{k0\beta}
\sum_p w_p \kappa_{k,p} a_p` (a deterministic wall temperature times a random
conductivity feeds the mean and the first-order modes) and edge fluxes enter the
mean mode only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable

import numba
import numpy as np
import scipy.sparse as sp
from llvmlite import ir
from numba.core import cgutils
from numba.extending import intrinsic, models, register_model
from numpy.typing import NDArray

from .conduction import ConductionPattern, laplacian_matrix

__all__ = [
    "ModeCoupling",
    "GalerkinOperator",
    "WellPosedness",
    "OPERATOR_BACKENDS",
    "deterministic_coupling",
]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class ModeCoupling:
    r"""Sparse Galerkin tensor c[k, α, β] = E[ξ_k Ψ_α Ψ_β] in coordinate form.

    Attributes
    ----------
    k, alpha, beta : (nnz,) int64
        Indices (k = 0 is the mean, ξ_0 = 1).
    value : (nnz,) float64
        Entries.
    norms : (P,) float64
        E[Ψ_β^2].
    n_terms : int
        K = M + 1 conductivity terms.
    radius : float
        r_{p+1}, the spectral radius of the normalised first-order coupling per unit
        ‖a‖ (largest root of He_{p+1}; 0 for a deterministic run).
    unit : (P,) float64 or None
        Coefficients of the constant function 1 (default e_0): deterministic boundary
        data enter through it.
    samples : (S, M) float64 or None
        For a batch of deterministic samples (:meth:`batch`), their ξ.
    """

    k: NDArray[np.int64]
    alpha: NDArray[np.int64]
    beta: NDArray[np.int64]
    value: FloatArray
    norms: FloatArray
    n_terms: int
    radius: float
    unit: FloatArray | None = None
    samples: FloatArray | None = None

    @property
    def constant(self) -> FloatArray:
        """(P,) coefficients of the constant 1."""
        if self.unit is not None:
            return self.unit
        u = np.zeros(self.size)
        u[0] = 1.0
        return u

    @classmethod
    def batch(cls, xi: FloatArray) -> "ModeCoupling":
        r"""S independent deterministic samples as "modes": c[k, s, s] = ξ_{s,k}
        (ξ_{s,0} = 1), norms 1, so column s of the state is the run with the
        conductivity :math:`\sum_k \kappa_k \xi_{s,k}` (Monte Carlo, collocation)."""
        xi = np.atleast_2d(np.asarray(xi, np.float64))
        S, M = xi.shape
        full = np.column_stack([np.ones(S), xi])                 # (S, K)
        kk, ss = np.meshgrid(np.arange(M + 1), np.arange(S), indexing="ij")
        keep = full.T != 0.0
        return cls(kk[keep].astype(np.int64), ss[keep].astype(np.int64),
                   ss[keep].astype(np.int64), full.T[keep], np.ones(S), M + 1, 0.0,
                   unit=np.ones(S), samples=xi)

    @property
    def size(self) -> int:
        """Number of chaos terms P."""
        return int(self.norms.size)

    @classmethod
    def from_tensor(cls, tensor: Any, norms: FloatArray, radius: float) -> "ModeCoupling":
        """From a :class:`sssph.chaos.tensors.SparseTensor3` (fields k, alpha, beta,
        value, shape)."""
        return cls(np.asarray(tensor.k, np.int64), np.asarray(tensor.alpha, np.int64),
                   np.asarray(tensor.beta, np.int64), np.asarray(tensor.value, np.float64),
                   np.asarray(norms, np.float64), int(tensor.shape[0]), float(radius))

    def dense(self) -> FloatArray:
        """(K, P, P) dense tensor."""
        out = np.zeros((self.n_terms, self.size, self.size))
        np.add.at(out, (self.k, self.alpha, self.beta), self.value)
        return out


def deterministic_coupling() -> ModeCoupling:
    """The P = 1, K = 1 coupling of a deterministic run (c[0,0,0] = 1)."""
    z = np.zeros(1, np.int64)
    return ModeCoupling(z, z, z, np.ones(1), np.ones(1), 1, 0.0)


@dataclass(frozen=True)
class WellPosedness:
    """Range of the Galerkin pair conductivity k_p ∓ r_{p+1} ‖κ_{1:M,p}‖.

    minimum, maximum [W/(m K)]; argmin : particle (row) of the worst pair;
    radius : r_{p+1}; std_limit_factor : by how much the conductivity std can be
    scaled before the minimum reaches 0 (> 1 when well posed).
    """

    minimum: float
    maximum: float
    argmin: int
    radius: float
    std_limit_factor: float

    @property
    def ok(self) -> bool:
        """True when every pair's Galerkin conductivity is positive definite."""
        return self.minimum > 0.0


# ----------------------------------------------------------------------------- kernels
# Index arithmetic in the compiled kernels is unsigned (np.uint64): numba then omits the
# negative-index wrap-around test on every array access, which otherwise blocks
# vectorisation.  Never mix signed and unsigned integers there (numba promotes the pair
# to float64).
_U = np.uint64
_FASTMATH = {"contract"}          # fused multiply-adds only; results equal to round-off
_LANES = 8


class _Vec8Type(numba.types.Type):
    """Eight float64 lanes held in registers (LLVM ``<8 x double>``)."""

    def __init__(self) -> None:
        super().__init__(name="sssph.Vec8")


_vec8 = _Vec8Type()
_VT = ir.VectorType(ir.DoubleType(), _LANES)


@register_model(_Vec8Type)
class _Vec8Model(models.PrimitiveModel):
    def __init__(self, dmm: Any, fe_type: Any) -> None:
        super().__init__(dmm, fe_type, _VT)


def _vec_ptr(context: Any, builder: Any, arrty: Any, arr: Any, off: Any) -> Any:
    data = context.make_array(arrty)(context, builder, arr).data
    return builder.bitcast(builder.gep(data, [off]), _VT.as_pointer())


def _flat_f64(arr: Any) -> bool:
    return (isinstance(arr, numba.types.Array) and arr.dtype == numba.types.float64
            and arr.ndim == 1 and arr.layout == "C")


def _splat(builder: Any, s: Any) -> Any:
    i32 = ir.IntType(32)
    sv = builder.insert_element(ir.Constant(_VT, ir.Undefined), s, ir.Constant(i32, 0))
    return builder.shuffle_vector(sv, sv, ir.Constant(ir.VectorType(i32, _LANES), [0] * _LANES))


def _fma_decl(builder: Any) -> Any:
    return cgutils.get_or_insert_function(builder.module, ir.FunctionType(_VT, [_VT] * 3),
                                          "llvm.fma.v8f64")


@intrinsic
def _vzero(typingctx):  # type: ignore[no-untyped-def]
    """Eight zeros."""
    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
        return ir.Constant(_VT, [0.0] * _LANES)
    return _vec8(), codegen


@intrinsic
def _vload(typingctx, arr, off):  # type: ignore[no-untyped-def]
    """arr[off:off+8] of a flat float64 array (unaligned load, no bounds check)."""
    if not (_flat_f64(arr) and isinstance(off, numba.types.Integer)):
        return None

    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
        return builder.load(_vec_ptr(context, builder, signature.args[0], *args), align=8)
    return _vec8(arr, off), codegen


@intrinsic
def _vstore(typingctx, arr, off, v):  # type: ignore[no-untyped-def]
    """arr[off:off+8] = v."""
    if not (_flat_f64(arr) and isinstance(off, numba.types.Integer) and v == _vec8):
        return None

    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
        builder.store(args[2], _vec_ptr(context, builder, signature.args[0], args[0], args[1]),
                      align=8)
        return context.get_dummy_value()
    return numba.types.void(arr, off, v), codegen


@intrinsic
def _vfma(typingctx, acc, w, v):  # type: ignore[no-untyped-def]
    """acc + w * v (w a float64 scalar), one fused multiply-add per lane."""
    if not (acc == _vec8 and v == _vec8 and isinstance(w, numba.types.Float)):
        return None

    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
        a, s, x = args
        return builder.call(_fma_decl(builder), [_splat(builder, s), x, a])
    return _vec8(acc, w, v), codegen


@intrinsic
def _vscale(typingctx, w, v):  # type: ignore[no-untyped-def]
    """w * v (w a float64 scalar)."""
    if not (v == _vec8 and isinstance(w, numba.types.Float)):
        return None

    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
        return builder.fmul(_splat(builder, args[0]), args[1])
    return _vec8(w, v), codegen


@intrinsic
def _vadd(typingctx, x, y):  # type: ignore[no-untyped-def]
    """x + y, lane by lane."""
    if not (x == _vec8 and y == _vec8):
        return None

    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
        return builder.fadd(args[0], args[1])
    return _vec8(x, y), codegen


@intrinsic
def _vmul(typingctx, x, y):  # type: ignore[no-untyped-def]
    """x * y, lane by lane."""
    if not (x == _vec8 and y == _vec8):
        return None

    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
        return builder.fmul(args[0], args[1])
    return _vec8(x, y), codegen


@intrinsic
def _vsum(typingctx, x):  # type: ignore[no-untyped-def]
    """Sum of the eight lanes."""
    if x != _vec8:
        return None

    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
        i32 = ir.IntType(32)
        acc = builder.extract_element(args[0], ir.Constant(i32, 0))
        for k in range(1, _LANES):
            acc = builder.fadd(acc, builder.extract_element(args[0], ir.Constant(i32, k)))
        return acc
    return numba.types.float64(x), codegen


@intrinsic
def _vfmav(typingctx, acc, x, y):  # type: ignore[no-untyped-def]
    """acc + x * y, lane by lane."""
    if not (acc == _vec8 and x == _vec8 and y == _vec8):
        return None

    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
        a, u, v = args
        return builder.call(_fma_decl(builder), [u, v, a])
    return _vec8(acc, x, y), codegen


@numba.njit(cache=True)
def _build_tiles(indptr, col, size):  # pragma: no cover - compiled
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


@numba.njit(inline="always", boundscheck=False, fastmath=_FASTMATH)
def _offdiag4(zk, z0, z1, z2, z3, R, r0, r1, r2, r3, oi, ob, ov):  # pragma: no cover
    """R[r_q + β] += Σ_e v_e zk[z_q + i_e] for four rows q, over the off-diagonal
    coupling entries (sorted by output β)."""
    if ov.size == 0:
        return
    y0 = 0.0; y1 = 0.0; y2 = 0.0; y3 = 0.0                     # noqa: E702
    prev = _U(ob[0])
    for e in range(_U(0), _U(ov.size)):
        b = _U(ob[e])
        if b != prev:
            R[r0 + prev] += y0; R[r1 + prev] += y1; R[r2 + prev] += y2; R[r3 + prev] += y3  # noqa: E702,E501
            y0 = 0.0; y1 = 0.0; y2 = 0.0; y3 = 0.0             # noqa: E702
            prev = b
        v = ov[e]
        q = _U(oi[e])
        y0 += v * zk[z0 + q]
        y1 += v * zk[z1 + q]
        y2 += v * zk[z2 + q]
        y3 += v * zk[z3 + q]
    R[r0 + prev] += y0; R[r1 + prev] += y1; R[r2 + prev] += y2; R[r3 + prev] += y3  # noqa: E702


@numba.njit(inline="always", boundscheck=False, fastmath=_FASTMATH)
def _offdiag1(zk, z0, R, r0, oi, ob, ov):  # pragma: no cover - compiled
    """:func:`_offdiag4` for one row."""
    if ov.size == 0:
        return
    y0 = 0.0
    prev = _U(ob[0])
    for e in range(_U(0), _U(ov.size)):
        b = _U(ob[e])
        if b != prev:
            R[r0 + prev] += y0
            y0 = 0.0
            prev = b
        y0 += ov[e] * zk[z0 + _U(oi[e])]
    R[r0 + prev] += y0


@numba.njit(inline="always", boundscheck=False, fastmath=_FASTMATH)
def _ky_row(kg, Zf, zrow, zk, zo, R, ro, dg, dks, K, Pp):  # pragma: no cover - compiled
    """For one particle with T in Zf[zrow:]: zk[zo + k Pp + a] = κ_k T_a and the diagonal
    part of Y = K T, R[ro + β] = Σ_k κ_k c_kββ T_β (8 lanes at a time)."""
    for c in range(_U(0), Pp, _U(_LANES)):
        t = _vload(Zf, zrow + c)
        acc = _vzero()
        for k in range(_U(0), K):
            _vstore(zk, zo + k * Pp + c, _vscale(kg[k], t))
        for q in range(_U(0), _U(dks.size)):
            k = _U(dks[q])
            acc = _vfmav(acc, _vscale(kg[k], _vload(dg, k * Pp + c)), t)
        _vstore(R, ro + c, acc)


@numba.njit(inline="always", boundscheck=False, fastmath=_FASTMATH)
def _kz_row(ki, a_half, dkk, Af, arow, Zf, zrow, P, b_half, zk, zo, R, ro, dg, dks, K,
            Pp):  # pragma: no cover - compiled
    """Epilogue of one row: zk[zo + k Pp + a] = ½κ_k A_a − d_k T_a and the diagonal part
    R[ro + β] = b_half B_β + Σ_k c_kββ zk_kβ (A in Af[arow:], B in Af[arow + P:])."""
    for c in range(_U(0), Pp, _U(_LANES)):
        a = _vload(Af, arow + c)
        t = _vload(Zf, zrow + c)
        acc = _vscale(b_half, _vload(Af, arow + P + c))
        for k in range(_U(0), K):
            _vstore(zk, zo + k * Pp + c, _vfma(_vscale(a_half * ki[k], a), -dkk[k], t))
        for q in range(_U(0), _U(dks.size)):
            k = _U(dks[q])
            acc = _vfmav(acc, _vload(dg, k * Pp + c), _vload(zk, zo + k * Pp + c))
        _vstore(R, ro + c, acc)


@numba.njit(parallel=True, cache=True, boundscheck=False, fastmath=_FASTMATH)
def _apply_tiles(size, indptr, lcol, ws, halo_ptr, halo, kappa, dcoef, dg, dks, oi, ob, ov,
                 a_half, b_half, P_, W_, T, out, cx, X, xs, xp, gs, gp, cs, srow, sval,
                 Zs, As, Ks, Rs):  # pragma: no cover - compiled
    r"""The fused Galerkin operator, tile by tile (module docstring), with an epilogue:

    out = cx·xs_i·xp_β·X_iβ + gs_i·gp_β·((G T)_iβ + cs·S_iβ); returns Σ X ⊙ out.

    Per tile of ``size`` consecutive particles: (1) copy T and compute Y = K T for the
    tile and its halo into a local buffer Z (rows of W lanes: T in 0..P-1, Y in
    P..2P-1); (2) for every row accumulate Σ_p w_p s_p Z_{j_p} over its pairs with
    8-lane fused multiply-adds; (3) form ½ K_i A_i + ½ B_i − D_i T_i and the epilogue.
    The chaos contractions K v = Σ_k κ_k C_kᵀ v are split into the diagonal entries
    (``dg`` (K, Pp) flat; ``dks`` the terms that have any), done 8 lanes at a time, and
    the off-diagonal entries (``oi`` = k Pp + α, ``ob`` = β sorted, ``ov``), done four
    particles at a time.
    """
    n = _U(T.shape[0])
    P = _U(P_)
    W = _U(W_)
    K = _U(kappa.shape[1])
    Pp = _U(_LANES) * ((P + _U(_LANES - 1)) // _U(_LANES))
    KP = K * Pp
    bs = _U(size)
    nblk = halo_ptr.size - 1
    four = _U(4)
    dot = 0.0
    for blk_ in numba.prange(nblk):
        blk = _U(blk_)
        tid = numba.get_thread_id()
        Zf = Zs[tid]
        Af = As[tid]
        zk = Ks[tid]
        R = Rs[tid]
        b0 = blk * bs
        b1 = min(n, b0 + bs)
        nb = b1 - b0
        h0 = _U(halo_ptr[blk])
        nloc = nb + _U(halo_ptr[blk + _U(1)]) - h0
        # (1) T and Y = K T of the tile and its halo in Z
        l = _U(0)
        while l < nloc:
            m = min(four, nloc - l)
            for r in range(_U(0), m):
                g = b0 + l + r if l + r < nb else _U(halo[h0 + l + r - nb])
                t = T[g]
                zrow = (l + r) * W
                for a in range(_U(0), P):
                    Zf[zrow + a] = t[a]
                _ky_row(kappa[g], Zf, zrow, zk, r * KP, R, r * Pp, dg, dks, K, Pp)
            if m == four:
                _offdiag4(zk, _U(0), KP, _U(2) * KP, _U(3) * KP, R, _U(0), Pp, _U(2) * Pp,
                          _U(3) * Pp, oi, ob, ov)
            else:
                for r in range(_U(0), m):
                    _offdiag1(zk, r * KP, R, r * Pp, oi, ob, ov)
            for r in range(_U(0), m):
                zrow = (l + r) * W + P
                ro = r * Pp
                for b in range(_U(0), P):
                    Zf[zrow + b] = R[ro + b]
            l += m
        # (2) pair sums A (lanes 0..P-1) and B (lanes P..2P-1), 8 lanes at a time
        for li in range(_U(0), nb):
            i = b0 + li
            p0 = _U(indptr[i])
            p1 = _U(indptr[i + _U(1)])
            for c in range(_U(0), W, _U(4 * _LANES)):
                nch = min(four, (W - c) // _U(_LANES))
                v0 = _vzero()
                v1 = _vzero()
                v2 = _vzero()
                v3 = _vzero()
                for p in range(p0, p1):
                    w = ws[p]
                    base = _U(lcol[p]) * W + c
                    v0 = _vfma(v0, w, _vload(Zf, base))
                    if nch > _U(1):
                        v1 = _vfma(v1, w, _vload(Zf, base + _U(8)))
                    if nch > _U(2):
                        v2 = _vfma(v2, w, _vload(Zf, base + _U(16)))
                    if nch > _U(3):
                        v3 = _vfma(v3, w, _vload(Zf, base + _U(24)))
                ob_ = li * W + c
                _vstore(Af, ob_, v0)
                if nch > _U(1):
                    _vstore(Af, ob_ + _U(8), v1)
                if nch > _U(2):
                    _vstore(Af, ob_ + _U(16), v2)
                if nch > _U(3):
                    _vstore(Af, ob_ + _U(24), v3)
        # (3) out_i = ½ K_i A_i + ½ B_i − D_i T_i (neighbour form: B_i − D_i T_i), epilogue
        local = 0.0
        li = _U(0)
        while li < nb:
            m = min(four, nb - li)
            for r in range(_U(0), m):
                i = b0 + li + r
                _kz_row(kappa[i], a_half, dcoef[i], Af, (li + r) * W, Zf, (li + r) * W, P,
                        b_half, zk, r * KP, R, r * Pp, dg, dks, K, Pp)
            if m == four:
                _offdiag4(zk, _U(0), KP, _U(2) * KP, _U(3) * KP, R, _U(0), Pp, _U(2) * Pp,
                          _U(3) * Pp, oi, ob, ov)
            else:
                for r in range(_U(0), m):
                    _offdiag1(zk, r * KP, R, r * Pp, oi, ob, ov)
            for r in range(_U(0), m):
                i = b0 + li + r
                ro = r * Pp
                o = out[i]
                x = X[i]
                s = sval[srow[i]]
                ax = cx * xs[i]
                ag = gs[i]
                for b in range(_U(0), P):
                    res = ax * xp[b] * x[b] + ag * gp[b] * (R[ro + b] + cs * s[b])
                    o[b] = res
                    local += x[b] * res
            li += m
        dot += local
    return dot


@numba.njit(parallel=True, cache=True, fastmath=False, boundscheck=False)
def _apply_two_pass(indptr, col, ws, kappa, dcoef, ck, ca, cb, cv, a_half, b_half,
                    T, Y, out):  # pragma: no cover - compiled
    """The first fused kernel (Y = K T in a first pass, then one pass over the rows with
    2P multiply-adds per pair); kept as the baseline of ``benchmarks/bench_operator.py``."""
    n, P = T.shape
    nnzc = ck.size
    for i in numba.prange(n):
        for b in range(P):
            Y[i, b] = 0.0
        for e in range(nnzc):
            Y[i, cb[e]] += kappa[i, ck[e]] * cv[e] * T[i, ca[e]]
    nblk = (n + 255) // 256
    for blk in numba.prange(nblk):
        A = np.empty(P)
        B = np.empty(P)
        stop = min(n, (blk + 1) * 256)
        for i in range(blk * 256, stop):
            for a in range(P):
                A[a] = 0.0
                B[a] = 0.0
            for p in range(indptr[i], indptr[i + 1]):
                j = col[p]
                w = ws[p]
                for a in range(P):
                    A[a] += w * T[j, a]
                    B[a] += w * Y[j, a]
            for b in range(P):
                out[i, b] = b_half * B[b]
            for e in range(nnzc):
                k = ck[e]
                out[i, cb[e]] += cv[e] * (a_half * kappa[i, k] * A[ca[e]]
                                          - dcoef[i, k] * T[i, ca[e]])


@numba.njit(parallel=True, cache=True, boundscheck=False)
def _spmm_add(indptr, col, val, diag, norms, T, out):  # pragma: no cover - compiled
    """out += norms * (A T) for a CSR matrix with separate diagonal."""
    n, P = T.shape
    for i in numba.prange(n):
        for a in range(P):
            acc = diag[i] * T[i, a]
            for p in range(indptr[i], indptr[i + 1]):
                acc += val[p] * T[col[p], a]
            out[i, a] += norms[a] * acc


@numba.njit(parallel=True, cache=True, boundscheck=False)
def _pair_sums(indptr, col, weight, offset, kappa, arithmetic, dcoef, bk):  # pragma: no cover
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
def _pair_range(indptr, col, kappa, arithmetic, radius):  # pragma: no cover - compiled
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
def _pair_range_samples(indptr, col, kappa, arithmetic, full):  # pragma: no cover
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


def _tile_size(width: int) -> int:
    """Particles per tile: the tile's buffer (about 1.35 x size rows of ``width`` lanes
    with the halo) should stay well inside a 1 MiB L2 cache."""
    size = 1 << int(math.log2(max(1, 393_216 // (8 * width))))
    return int(min(4096, max(128, size)))


def _coupling_entries(coupling: ModeCoupling) -> tuple[NDArray[Any], ...]:
    """The coupling for the tiled kernel: duplicates merged, diagonal entries c_kββ as a
    (K, Pp) table (flat; Pp = P rounded up to 8 lanes) with the list of terms k that
    have any, and the off-diagonal entries as (k Pp + α, β, value) sorted by β."""
    P, K = coupling.size, coupling.n_terms
    Pp = _LANES * (-(-P // _LANES))
    key = (coupling.beta * K + coupling.k) * P + coupling.alpha
    uk, inv = np.unique(key, return_inverse=True)
    val = np.bincount(inv.ravel(), weights=coupling.value, minlength=uk.size)
    b, rest = np.divmod(uk, K * P)
    k, a = np.divmod(rest, P)
    diag = (a == b) & (val != 0.0)
    dg = np.zeros((K, Pp))
    dg[k[diag], b[diag]] = val[diag]
    dks = np.flatnonzero(np.any(dg != 0.0, axis=1)).astype(np.uint32)
    off = (a != b) & (val != 0.0)
    return (dg.ravel(), dks, (k[off] * Pp + a[off]).astype(np.uint32),
            b[off].astype(np.uint32), np.ascontiguousarray(val[off], np.float64))


def _precompute(pattern: ConductionPattern, kappa: FloatArray, form: str,
                diffusion: float) -> dict[str, Any]:
    """Coupling-independent pair data: diagonal coefficients d_{k,i} = Σ_p w_p κ_{k,p},
    boundary sums b_{k,i} = Σ_p w_p κ_{k,p} a_p (both without storing the (nnz, K)
    pair conductivities), and the artificial-diffusion matrix."""
    if form not in ("arithmetic", "neighbour"):
        raise ValueError(f"unknown conductivity form {form!r}; allowed: arithmetic, neighbour")
    n, K = kappa.shape
    dcoef = np.empty((n, K))
    bk = np.empty((n, K))
    _pair_sums(pattern.indptr, pattern.col, pattern.weight, pattern.offset, kappa,
               form == "arithmetic", dcoef, bk)
    art = None
    if diffusion > 0.0:
        La, ba = laplacian_matrix(pattern, np.full(pattern.nnz, diffusion),
                                  weight=pattern.diffusion_weight)
        d = La.diagonal().copy()
        off = La.copy()
        off.setdiag(0.0)
        off.eliminate_zeros()
        art = (off.indptr.astype(np.int64), off.indices.astype(np.int64), off.data.copy(), d,
               La.tocsr(), ba)
    return {"pair_k": None, "dcoef": dcoef, "bk": bk, "art": art, "matrices": None,
            "mean": None, "tiles": {}}


class GalerkinOperator:
    r"""Apply the stochastic Galerkin conduction operator to (N, P) states.

    Parameters
    ----------
    pattern : ConductionPattern
        Pair pattern with geometric weights.
    kappa : (N, K) array
        Per-particle conductivity terms [W/(m K)]: column 0 the mean k̄(x_i), columns
        1..M the KL terms √λ_m φ_m(x_i).
    coupling : ModeCoupling
        c[k, α, β] = E[ξ_k Ψ_α Ψ_β] and the norms E[Ψ_β²].
    rho_c : float or (N,) array
        Volumetric heat capacity ρc [J/(m^3 K)].
    volumes : (N,) array
        Particle volumes [m^d].
    flux_source : (N,) array, optional
        Deterministic volumetric source [W/m^3] (Neumann fluxes), mean mode only.
    form : {"arithmetic", "neighbour"}
        Pair conductivity (k_i + k_j)/2 or the paper's k_j.
    diffusion : float
        Artificial-diffusion coefficient ρc α_u v_sig [W/(m^2 K)] of eq. (18) (0 = off):
        adds :math:`\sum_j V_j |W'_{ij}|\, \rho c\,\alpha_u v_{sig} (T_j - T_i)` to every
        chaos mode.
    backend : {"compiled", "scipy"}
        numba kernel or the scipy reference.

    Examples
    --------
    >>> from sssph.case import load_case
    >>> from sssph.simulation import build_problem
    >>> prob = build_problem(load_case("paper-dirichlet", ["domain.resolution=12"]))
    >>> T = np.full((prob.operator.n, prob.operator.P), 0.0); T[:, 0] = 20.0
    >>> r = prob.operator.rhs(T)[:, 0]
    >>> bool(np.all(r >= -1e-12 * np.abs(r).max()))   # the hot edge only heats
    True
    """

    def __init__(self, pattern: ConductionPattern, kappa: FloatArray, coupling: ModeCoupling,
                 rho_c: float | FloatArray, volumes: FloatArray,
                 flux_source: FloatArray | None = None, form: str = "arithmetic",
                 diffusion: float = 0.0, backend: str = "compiled") -> None:
        kappa = np.ascontiguousarray(np.atleast_2d(np.asarray(kappa, np.float64).T).T)
        if kappa.shape != (pattern.n, coupling.n_terms):
            raise ValueError(f"kappa has shape {kappa.shape}, expected "
                             f"({pattern.n}, {coupling.n_terms})")
        if backend not in OPERATOR_BACKENDS:
            raise ValueError(f"unknown operator backend {backend!r}; allowed: "
                             f"{', '.join(sorted(OPERATOR_BACKENDS))}")
        self.pattern = pattern
        self.kappa = kappa
        self.form = form
        self.backend = backend
        self.n = pattern.n
        self.volumes = np.asarray(volumes, np.float64)
        self.rho_c = np.broadcast_to(np.asarray(rho_c, np.float64), (self.n,)).copy()
        self.diffusion = float(diffusion)

        self.flux_source = None if flux_source is None else np.asarray(flux_source, np.float64)
        self._shared = _precompute(pattern, kappa, form, self.diffusion)
        self._dcoef = self._shared["dcoef"]
        self._art = self._shared["art"]
        self._ws = np.ascontiguousarray(pattern.weight * pattern.sign)
        self._half = (0.5, 0.5) if form == "arithmetic" else (0.0, 1.0)
        self._ones_n = np.ones(self.n)
        self._setup_coupling(coupling)

    @property
    def _pair_k(self) -> FloatArray:
        """(nnz, K) pair conductivities κ_{k,p}, built on first use (not needed by the
        compiled operator; 40 bytes per pair at K = 5)."""
        if self._shared["pair_k"] is None:
            self._shared["pair_k"] = self.pattern.pair_conductivity(self.kappa, self.form)
        return self._shared["pair_k"]  # type: ignore[no-any-return]

    def _setup_coupling(self, coupling: ModeCoupling) -> None:
        self.coupling = coupling
        self.P = coupling.size
        self.norms = coupling.norms
        bk = self._shared["bk"]                                   # (N, K)
        u = coupling.constant
        source = np.zeros((self.n, self.P))
        m = u[coupling.alpha] != 0.0
        np.add.at(source.T, coupling.beta[m],
                  (coupling.value[m] * u[coupling.alpha[m]])[:, None] * bk[:, coupling.k[m]].T)
        un = u * coupling.norms
        if self.flux_source is not None:
            source += self.flux_source[:, None] * un[None, :]
        if self._art is not None:
            source += self._art[5][:, None] * un[None, :]
        # boundary sources live near the walls: keep only the rows that have one
        rows = np.flatnonzero(np.any(source != 0.0, axis=1))
        self._srow = np.full(self.n, rows.size, np.int64)
        self._srow[rows] = np.arange(rows.size)
        self._sval = np.ascontiguousarray(np.vstack([source[rows], np.zeros((1, self.P))]))
        self._source_rows = rows
        self._source_cache: FloatArray | None = None
        self._entries = _coupling_entries(coupling)
        self._ones_p = np.ones(self.P)
        self._inv_m: FloatArray | None = None
        self._width = _LANES * (-(-2 * self.P // _LANES))
        self._scratch: tuple[FloatArray, ...] | None = None
        self._Cdense_cache: FloatArray | None = None

    @property
    def source(self) -> FloatArray:
        """(N, P) boundary and flux sources s [W/m^3] (dense view, built on first use)."""
        if self._source_cache is None:
            src = np.zeros((self.n, self.P))
            src[self._source_rows] = self._sval[:-1]
            self._source_cache = src
        return self._source_cache

    @property
    def _Cdense(self) -> FloatArray:
        if self._Cdense_cache is None:
            self._Cdense_cache = self.coupling.dense()
        return self._Cdense_cache

    def with_coupling(self, coupling: ModeCoupling) -> "GalerkinOperator":
        """The same particles and conductivity terms with another coupling (e.g. a batch
        of deterministic samples, :meth:`ModeCoupling.batch`); pair data are shared,
        not rebuilt."""
        new = object.__new__(GalerkinOperator)
        new.__dict__.update({k: v for k, v in self.__dict__.items()
                             if k not in ("_scratch", "_Cdense_cache", "_source_cache",
                                          "_sval", "_srow")})
        new._setup_coupling(coupling)
        return new

    # ------------------------------------------------------------------ application
    def tiles(self, size: int | None = None) -> tuple[int, NDArray[np.int64], NDArray[np.int64],
                                                      NDArray[np.uint32]]:
        """(size, halo_ptr, halo, local columns) of the tiled kernel: rows cut into tiles
        of ``size`` consecutive particles (default for this P), each with its halo of
        outside columns (shared between couplings of the same size)."""
        size = _tile_size(self._width) if size is None else int(size)
        cache = self._shared["tiles"]
        if size not in cache:
            cache[size] = _build_tiles(self.pattern.indptr, self.pattern.col, size)
        return (size, *cache[size])

    def _buffers(self) -> tuple[Any, ...]:
        if self._scratch is None:
            size, hp, _, _ = self.tiles()
            counts = np.minimum(size, self.n - size * np.arange(hp.size - 1)) + np.diff(hp)
            maxloc = int(counts.max()) if counts.size else 1
            nth = numba.config.NUMBA_NUM_THREADS
            W = self._width
            K, Pp = self.kappa.shape[1], _LANES * (-(-self.P // _LANES))
            slack = 2 * _LANES
            self._scratch = (np.zeros((nth, maxloc * W + slack)),
                             np.zeros((nth, size * W + slack)),
                             np.zeros((nth, 4 * K * Pp + slack)), np.zeros((nth, 4 * Pp + slack)))
        return self._scratch

    def fused(self, T: FloatArray, out: FloatArray, *, cx: float = 0.0,
              X: FloatArray | None = None, xs: FloatArray | None = None,
              xp: FloatArray | None = None, gs: FloatArray | None = None,
              gp: FloatArray | None = None, cs: float = 0.0) -> float:
        r"""One pass of the operator with an epilogue, for the integrators:

        .. math:: out_{iβ} = c_x\, x_i\, x_β\, X_{iβ} + g_i\, g_β\,((G T)_{iβ} + c_s s_{iβ}),

        and returns :math:`\sum_{iβ} X_{iβ}\, out_{iβ}` (X defaults to T; the scalings
        xs, gs (N,) and xp, gp (P,) default to 1). T, X and out are (N, ≥P) C arrays
        (rows may be padded; only the first P columns are read and written).
        Examples: ``rhs`` is cs = 1; ``time_derivative`` is cs = 1, g = 1/(ρc E[Ψ²]);
        an explicit stage T + h f(U) is fused(U, out, cx=1, X=T, cs=1, gs=h/ρc, gp=1/E[Ψ²]).
        """
        n, P = self.n, self.P
        X = T if X is None else X
        xs = self._ones_n if xs is None else xs
        gs = self._ones_n if gs is None else gs
        xp = self._ones_p if xp is None else xp
        gp = self._ones_p if gp is None else gp
        for name, arr in (("T", T), ("out", out), ("X", X)):
            if arr.ndim != 2 or arr.shape[0] != n or arr.shape[1] < P \
                    or not arr.flags.c_contiguous or arr.dtype != np.float64:
                raise ValueError(f"{name} must be a C-contiguous float64 array of shape "
                                 f"({n}, >= {P}), got {arr.shape}")
        if self.backend == "scipy" or self._art is not None:
            Tv = T[:, :P]
            if self.backend == "scipy":
                g = self._apply_reference(np.ascontiguousarray(Tv))
            else:
                g = np.empty((n, P))
                self._fused_compiled(T, g, 0.0, g, self._ones_n, self._ones_p, self._ones_n,
                                     self._ones_p, 0.0)
                ip, ix, val, d = self._art[:4]  # type: ignore[index]
                _spmm_add(ip, ix, val, d, self.norms, np.ascontiguousarray(Tv), g)
            if cs != 0.0:
                g += cs * self.source
            g *= gs[:, None] * gp[None, :]
            if cx != 0.0:
                g += cx * xs[:, None] * xp[None, :] * X[:, :P]
            out[:, :P] = g
            return float(np.sum(X[:, :P] * g))
        return self._fused_compiled(T, out, cx, X, xs, xp, gs, gp, cs)

    def _fused_compiled(self, T: FloatArray, out: FloatArray, cx: float, X: FloatArray,
                        xs: FloatArray, xp: FloatArray, gs: FloatArray, gp: FloatArray,
                        cs: float) -> float:
        size, hp, halo, lcol = self.tiles()
        Zs, As, Ks, Rs = self._buffers()
        dg, dks, oi, ob, ov = self._entries
        with numba.parallel_chunksize(1):
            return float(_apply_tiles(size, self.pattern.indptr, lcol, self._ws, hp, halo,
                                      self.kappa, self._dcoef, dg, dks, oi, ob, ov,
                                      self._half[0], self._half[1], self.P, self._width, T, out,
                                      float(cx), X, xs, xp, gs, gp, float(cs), self._srow,
                                      self._sval, Zs, As, Ks, Rs))

    def _check_state(self, T: FloatArray, out: FloatArray | None) -> tuple[FloatArray, FloatArray]:
        T = np.ascontiguousarray(T, dtype=np.float64)
        if T.shape != (self.n, self.P):
            raise ValueError(f"state has shape {T.shape}, expected ({self.n}, {self.P})")
        if out is None:
            out = np.empty_like(T)
        return T, out

    def apply(self, T: FloatArray, out: FloatArray | None = None) -> FloatArray:
        """Galerkin operator without sources, (GT)_{iβ} [W/m^3], for T of shape (N, P)."""
        T, out = self._check_state(T, out)
        if self.backend == "scipy":
            out[...] = self._apply_reference(T)
            return out
        self.fused(T, out)
        return out

    def _apply_reference(self, T: FloatArray) -> FloatArray:
        out = np.zeros_like(T)
        for k, L in enumerate(self.matrices()):
            out += (L @ T) @ self._Cdense[k]
        if self._art is not None:
            out += (self._art[4] @ T) * self.norms
        return out

    def rhs(self, T: FloatArray, out: FloatArray | None = None) -> FloatArray:
        """Right-hand side G T + s [W/m^3]."""
        T, out = self._check_state(T, out)
        self.fused(T, out, cs=1.0)
        return out

    @property
    def inverse_mass(self) -> tuple[FloatArray, FloatArray]:
        """(1/ρc (N,), 1/E[Ψ²] (P,)): the factors of M⁻¹ = 1/(ρc E[Ψ²])."""
        if self._inv_m is None:
            self._inv_m = 1.0 / self.rho_c
        return self._inv_m, 1.0 / self.norms

    def time_derivative(self, T: FloatArray, out: FloatArray | None = None) -> FloatArray:
        """dT/dt = (G T + s) / (ρc E[Ψ²]) [K/s]."""
        T, out = self._check_state(T, out)
        gs, gp = self.inverse_mass
        self.fused(T, out, cs=1.0, gs=gs, gp=gp)
        return out

    # ------------------------------------------------------------------ matrices
    def matrices(self) -> list[sp.csr_matrix]:
        """The N x N SPH conduction matrices L_k, k = 0..M (built on first use)."""
        if self._shared["matrices"] is None:
            self._shared["matrices"] = [laplacian_matrix(self.pattern, self._pair_k[:, k])[0]
                                        for k in range(self.kappa.shape[1])]
        return self._shared["matrices"]  # type: ignore[no-any-return]

    def mean_matrix(self) -> sp.csr_matrix:
        """The deterministic part acting on each mode (per unit E[Ψ²]): L_0 plus the
        artificial diffusion, (N, N) [W/(m^3 K)] (built on first use, without the other
        L_k)."""
        if self._shared["mean"] is None:
            if self._shared["matrices"] is not None:
                L0 = self._shared["matrices"][0]
            else:
                L0 = laplacian_matrix(self.pattern, self.pattern.pair_conductivity(
                    self.kappa[:, 0], self.form))[0]
            if self._art is not None:
                L0 = (L0 + self._art[4]).tocsr()
            self._shared["mean"] = L0
        return self._shared["mean"]  # type: ignore[no-any-return]

    def assembled(self) -> sp.csr_matrix:
        r"""The full (NP, NP) matrix of G in row-major order (index i P + β):
        :math:`\sum_k L_k \otimes C_k^T` (plus the artificial diffusion). For small N."""
        A = sum(sp.kron(L, sp.csr_matrix(self._Cdense[k].T))
                for k, L in enumerate(self.matrices()))
        if self._art is not None:
            A = A + sp.kron(self._art[4], sp.diags(self.norms))
        return sp.csr_matrix(A)

    def steady_state(self) -> FloatArray:
        """Solve G T + s = 0 for the steady chaos coefficients (N, P) (direct solve)."""
        import scipy.sparse.linalg as spla

        x = spla.spsolve(self.assembled().tocsc(), -self.source.ravel())
        return np.asarray(x).reshape(self.n, self.P)

    @property
    def symmetric(self) -> bool:
        """True when V·G is symmetric (arithmetic form), so CG applies."""
        return self.form == "arithmetic"

    # ------------------------------------------------------------------ bounds
    def well_posedness(self) -> WellPosedness:
        r"""Range of the pair Galerkin conductivities
        :math:`\kappa_{0,p} \mp r_{p+1} \|\kappa_{1:M,p}\|_2` (ERRATA.md)."""
        r = self.coupling.radius
        pat = self.pattern
        arith = self.form == "arithmetic"
        if self.coupling.samples is not None:
            # a batch of deterministic samples: the extreme sampled pair conductivities
            xi = self.coupling.samples
            full = np.ascontiguousarray(np.column_stack([np.ones(xi.shape[0]), xi]))
            lo, hi = _pair_range_samples(pat.indptr, pat.col, self.kappa, arith, full)
            p = int(np.argmin(lo))
            return WellPosedness(float(lo[p]), float(hi.max()), p, 0.0, float(np.inf))
        lo, hi, fac = _pair_range(pat.indptr, pat.col, self.kappa, arith, float(r))
        p = int(np.argmin(lo))
        return WellPosedness(float(lo[p]), float(hi.max()), p, r, float(fac.min()))

    def max_conductivity(self) -> float:
        """Largest Galerkin pair conductivity plus the artificial diffusion's equivalent
        [W/(m K)] (for the explicit time-step bound)."""
        k = self.well_posedness().maximum
        if self._art is not None:
            # V_j |W'| rho c alpha v  vs  2 V_j |F| k: equivalent k ~ (r^2+eta^2)/(2 r) * D
            pw = self.pattern.weight
            ratio = np.where(pw > 0, self.pattern.diffusion_weight / np.maximum(pw, 1e-300), 0)
            k += float(np.max(ratio)) * self.diffusion
        return k

    def spectral_radius(self, iterations: int = 60, seed: int = 0) -> float:
        """Estimate of the largest |eigenvalue| of dT/dt = G T / (ρc E[Ψ²]) [1/s]
        by power iteration (a Rayleigh quotient in the V ρc E[Ψ²] inner product)."""
        rng = np.random.default_rng(seed)
        x = rng.standard_normal((self.n, self.P))
        m = self.rho_c[:, None] * self.norms[None, :] * self.volumes[:, None]
        lam = 0.0
        y = np.empty_like(x)
        for _ in range(iterations):
            self.apply(x, y)
            y /= self.rho_c[:, None] * self.norms[None, :]
            lam = abs(float(np.sum(m * x * y)) / float(np.sum(m * x * x)))
            nrm = math.sqrt(float(np.sum(y * y)))
            if nrm == 0.0:
                return 0.0
            x = y / nrm
        return lam * 1.02

    def flops_per_apply(self) -> int:
        """Multiply-adds of one compiled application (pairs and per-particle terms)."""
        nnzc = self.coupling.k.size
        return int(2 * self.P * self.pattern.nnz + 3 * nnzc * self.n)


#: Operator implementations by name (``sph.operator``).
OPERATOR_BACKENDS: dict[str, Callable[..., GalerkinOperator]] = {
    "compiled": lambda *a, **kw: GalerkinOperator(*a, backend="compiled", **kw),
    "scipy": lambda *a, **kw: GalerkinOperator(*a, backend="scipy", **kw),
}
