r"""Row helpers of the compiled operator kernels (inlined into them): gathers of
sparse rows, row copies and the fused epilogue."""

from __future__ import annotations

import numba

from sssph._kernels.simd import (FASTMATH, LANES, U, vfma, vfmav, vload, vmul, vscale, vstore,
                                 vsum, vzero)

__all__ = ["gather4", "copy_row", "epilogue_row"]


@numba.njit(inline="always", boundscheck=False, fastmath=FASTMATH)
def gather4(p0, p1, w, cols, X, stride, c, nch, v0, v1, v2, v3):  # pragma: no cover
    """v_q += Σ_{p0 ≤ p < p1} w_p X[cols_p·stride + c + 8q : +8] for the first `nch` of
    four 8-lane chunks (one sparse row times up to 32 columns); returns (v0..v3)."""
    for p in range(p0, p1):
        wp = w[p]
        base = U(cols[p]) * stride + c
        v0 = vfma(v0, wp, vload(X, base))
        if nch > U(1):
            v1 = vfma(v1, wp, vload(X, base + U(8)))
        if nch > U(2):
            v2 = vfma(v2, wp, vload(X, base + U(16)))
        if nch > U(3):
            v3 = vfma(v3, wp, vload(X, base + U(24)))
    return v0, v1, v2, v3


@numba.njit(inline="always", boundscheck=False, fastmath=FASTMATH)
def copy_row(Tf, src, Z, so, P, Pp):  # pragma: no cover - compiled
    """Z[so:so+Pp] = the row of T at Tf[src:], eight lanes at a time; the array's last
    row (whose Pp lanes would run past its end) lane by lane, zeros after lane P."""
    if src + Pp <= U(Tf.size):
        for c in range(U(0), Pp, U(LANES)):
            vstore(Z, so + c, vload(Tf, src + c))
    else:
        for a in range(U(0), Pp):
            Z[so + a] = Tf[src + a] if a < P else 0.0


@numba.njit(inline="always", boundscheck=False, fastmath=FASTMATH)
def epilogue_row(i, ro, P, Pp, cx, xs, xp, gs, gp, cs, srow, svf, Af, Xf, ldx, outf, ldo,
                  R):  # pragma: no cover - compiled
    """out_i = cx xs_i xp X_i + gs_i gp (O_i + cs S_i) for one row (O in Af[ro:]), eight
    lanes at a time where the row's X is readable (the tail of a row that ends before Pp
    is stored lane by lane); returns X_i · out_i (0 when cx = 0: X is not read)."""
    ax = cx * xs[i]
    ag = gs[i]
    so = U(srow[i]) * Pp
    xo = i * ldx
    oo = i * ldo
    if xo + Pp > U(Xf.size):
        local = 0.0
        for b in range(U(0), P):
            res1 = ag * gp[b] * (Af[ro + b] + cs * svf[so + b])
            if cx != 0.0:                 # X is not read when cx = 0 (it may be garbage)
                x1 = Xf[xo + b]
                res1 = ax * xp[b] * x1 + res1
                local += x1 * res1
            outf[oo + b] = res1
        return local
    dv = vzero()
    if cx == 0.0:
        # no X term (and no X · out): the output only
        for c in range(U(0), Pp, U(LANES)):
            val = vload(Af, ro + c)
            if cs != 0.0:
                val = vfma(val, cs, vload(svf, so + c))
            res = vmul(vscale(ag, vload(gp, c)), val)
            if c + U(LANES) <= ldo:
                vstore(outf, oo + c, res)
            else:
                vstore(R, U(0), res)
                for q in range(U(0), P - c):
                    outf[oo + c + q] = R[q]
        return 0.0
    for c in range(U(0), Pp, U(LANES)):
        x = vload(Xf, xo + c)
        val = vfma(vload(Af, ro + c), cs, vload(svf, so + c))
        res = vfmav(vmul(vscale(ax, vload(xp, c)), x), vscale(ag, vload(gp, c)), val)
        dv = vfmav(dv, x, res)
        if c + U(LANES) <= ldo:
            vstore(outf, oo + c, res)
        else:
            vstore(R, U(0), res)
            for q in range(U(0), P - c):
                outf[oo + c + q] = R[q]
    return vsum(dv)
