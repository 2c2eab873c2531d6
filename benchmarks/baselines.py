"""Baseline kernels kept only to be measured against (``bench_operator.py``)."""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["apply_two_pass"]


@numba.njit(parallel=True, cache=True, fastmath=False, boundscheck=False)
def apply_two_pass(indptr, col, ws, kappa, dcoef, ck, ca, cb, cv, a_half, b_half,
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
