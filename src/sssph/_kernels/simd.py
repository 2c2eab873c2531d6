r"""An eight-lane float64 vector type for numba and the LLVM intrinsics that use it.

``Vec8`` is an LLVM ``<8 x double>`` held in registers; :func:`vload` / :func:`vstore`
move it to and from a flat float64 array (unaligned, no bounds check), :func:`vfma`,
:func:`vfmav`, :func:`vscale`, :func:`vadd`, :func:`vmul` and :func:`vsum` compute on it,
and :func:`transpose8` transposes an 8 x 8 block in registers. Index arithmetic in the
kernels is unsigned (:data:`U`): numba then omits the negative-index wrap-around test
on every array access, which otherwise blocks vectorisation. Never mix signed and
unsigned integers there (numba promotes the pair to float64).

This package is the only importer of llvmlite and ``numba.extending``; the measurement
that decided to keep the intrinsics is in ``benchmarks/README.md``.
"""

from __future__ import annotations

from typing import Any

import numba
import numpy as np
from llvmlite import ir
from numba.core import cgutils
from numba.extending import intrinsic, models, register_model

__all__ = ["U", "FASTMATH", "LANES", "Vec8Type", "vec8", "vzero", "vload", "vstore", "vfma",
           "vscale", "vadd", "vmul", "vsum", "vfmav", "transpose8"]

#: Unsigned index type of the kernels.
U = np.uint64
#: numba fastmath flags of the kernels: fused multiply-adds only (results equal to
#: round-off).
FASTMATH = {"contract"}
#: float64 lanes per vector.
LANES = 8

class Vec8Type(numba.types.Type):
    """Eight float64 lanes held in registers (LLVM ``<8 x double>``)."""

    def __init__(self) -> None:
        super().__init__(name="sssph.Vec8")


vec8 = Vec8Type()
_VT = ir.VectorType(ir.DoubleType(), LANES)


@register_model(Vec8Type)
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
    return builder.shuffle_vector(sv, sv, ir.Constant(ir.VectorType(i32, LANES), [0] * LANES))


def _fma_decl(builder: Any) -> Any:
    return cgutils.get_or_insert_function(builder.module, ir.FunctionType(_VT, [_VT] * 3),
                                          "llvm.fma.v8f64")


def _vzero_typer(typingctx: Any) -> Any:
    """Eight zeros."""
    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        return ir.Constant(_VT, [0.0] * LANES)
    return vec8(), codegen


vzero: Any = intrinsic(_vzero_typer)


def _vload_typer(typingctx: Any, arr: Any, off: Any) -> Any:
    """arr[off:off+8] of a flat float64 array (unaligned load, no bounds check)."""
    if not (_flat_f64(arr) and isinstance(off, numba.types.Integer)):
        return None

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        return builder.load(_vec_ptr(context, builder, signature.args[0], *args), align=8)
    return vec8(arr, off), codegen


vload: Any = intrinsic(_vload_typer)


def _vstore_typer(typingctx: Any, arr: Any, off: Any, v: Any) -> Any:
    """arr[off:off+8] = v."""
    if not (_flat_f64(arr) and isinstance(off, numba.types.Integer) and v == vec8):
        return None

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        builder.store(args[2], _vec_ptr(context, builder, signature.args[0], args[0], args[1]),
                      align=8)
        return context.get_dummy_value()
    return numba.types.void(arr, off, v), codegen


vstore: Any = intrinsic(_vstore_typer)


def _vfma_typer(typingctx: Any, acc: Any, w: Any, v: Any) -> Any:
    """acc + w * v (w a float64 scalar), one fused multiply-add per lane."""
    if not (acc == vec8 and v == vec8 and isinstance(w, numba.types.Float)):
        return None

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        a, s, x = args
        return builder.call(_fma_decl(builder), [_splat(builder, s), x, a])
    return vec8(acc, w, v), codegen


vfma: Any = intrinsic(_vfma_typer)


def _vscale_typer(typingctx: Any, w: Any, v: Any) -> Any:
    """w * v (w a float64 scalar)."""
    if not (v == vec8 and isinstance(w, numba.types.Float)):
        return None

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        return builder.fmul(_splat(builder, args[0]), args[1])
    return vec8(w, v), codegen


vscale: Any = intrinsic(_vscale_typer)


def _lanewise(op: str, doc: str) -> Any:
    """An intrinsic ``x <op> y`` on two 8-lane vectors (``op`` an llvmlite builder
    method: ``fadd``, ``fmul``)."""
    def typer(typingctx: Any, x: Any, y: Any) -> Any:
        if not (x == vec8 and y == vec8):
            return None

        def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
            return getattr(builder, op)(args[0], args[1])
        return vec8(x, y), codegen

    typer.__name__ = typer.__qualname__ = f"_v{op[1:]}_typer"
    typer.__doc__ = doc
    return intrinsic(typer)


vadd: Any = _lanewise("fadd", "x + y, lane by lane.")
vmul: Any = _lanewise("fmul", "x * y, lane by lane.")


def _vsum_typer(typingctx: Any, x: Any) -> Any:
    """Sum of the eight lanes."""
    if x != vec8:
        return None

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        i32 = ir.IntType(32)
        acc = builder.extract_element(args[0], ir.Constant(i32, 0))
        for k in range(1, LANES):
            acc = builder.fadd(acc, builder.extract_element(args[0], ir.Constant(i32, k)))
        return acc
    return numba.types.float64(x), codegen


vsum: Any = intrinsic(_vsum_typer)


def _vfmav_typer(typingctx: Any, acc: Any, x: Any, y: Any) -> Any:
    """acc + x * y, lane by lane."""
    if not (acc == vec8 and x == vec8 and y == vec8):
        return None

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        a, u, v = args
        return builder.call(_fma_decl(builder), [u, v, a])
    return vec8(acc, x, y), codegen


vfmav: Any = intrinsic(_vfmav_typer)


def _transpose8_typer(typingctx: Any, src: Any, soff: Any, sstride: Any, dst: Any,
                      doff: Any, dstride: Any) -> Any:
    """dst[doff + c dstride + r] = src[soff + r sstride + c] for r, c < 8: an 8 x 8 block
    transposed in registers (three rounds of shuffles)."""
    if not (_flat_f64(src) and _flat_f64(dst)):
        return None

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        s, so, ss, d, do, ds = args
        i64 = ir.IntType(64)
        so, ss, do, ds = (builder.zext(v, i64) if v.type.width < 64 else v
                          for v in (so, ss, do, ds))
        rows = [builder.load(_vec_ptr(context, builder, signature.args[0], s,
                                      builder.add(so, builder.mul(ss, ir.Constant(i64, r)))),
                             align=8) for r in range(LANES)]

        def shuf(x: Any, y: Any, mask: list[int]) -> Any:
            return builder.shuffle_vector(x, y, ir.Constant(ir.VectorType(ir.IntType(32), 8),
                                                            mask))
        lo1, hi1 = [0, 8, 2, 10, 4, 12, 6, 14], [1, 9, 3, 11, 5, 13, 7, 15]
        t = []
        for r in range(0, 8, 2):
            t += [shuf(rows[r], rows[r + 1], lo1), shuf(rows[r], rows[r + 1], hi1)]
        lo2, hi2 = [0, 1, 8, 9, 4, 5, 12, 13], [2, 3, 10, 11, 6, 7, 14, 15]
        u = [shuf(t[0], t[2], lo2), shuf(t[0], t[2], hi2), shuf(t[1], t[3], lo2),
             shuf(t[1], t[3], hi2), shuf(t[4], t[6], lo2), shuf(t[4], t[6], hi2),
             shuf(t[5], t[7], lo2), shuf(t[5], t[7], hi2)]
        lo3, hi3 = [0, 1, 2, 3, 8, 9, 10, 11], [4, 5, 6, 7, 12, 13, 14, 15]
        cols = [shuf(u[0], u[4], lo3), shuf(u[2], u[6], lo3), shuf(u[1], u[5], lo3),
                shuf(u[3], u[7], lo3), shuf(u[0], u[4], hi3), shuf(u[2], u[6], hi3),
                shuf(u[1], u[5], hi3), shuf(u[3], u[7], hi3)]
        for c in range(LANES):
            off = builder.add(do, builder.mul(ds, ir.Constant(i64, c)))
            builder.store(cols[c], _vec_ptr(context, builder, signature.args[3], d, off),
                          align=8)
        return context.get_dummy_value()
    return numba.types.void(src, soff, sstride, dst, doff, dstride), codegen


transpose8: Any = intrinsic(_transpose8_typer)
