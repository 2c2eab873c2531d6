r"""Fused BLAS-1 loops of the Krylov solvers on flat float64 arrays (parallel, compiled):
vector updates that also return the dot products the next step needs."""

from __future__ import annotations

import numba
import numpy as np

from sssph._kernels.simd import FASTMATH

__all__ = ["scale_rows", "update_xr", "update_p", "residual_start", "dot", "mode_scale",
           "combine", "ordered_sum", "BLOCK"]

#: Elements per block of the reductions: each block's partial sum is formed by one
#: thread, and the partials are added in block order (:func:`ordered_sum`), so a
#: reduction's value does not depend on the number of threads.
BLOCK = 4096


@numba.njit(cache=True, boundscheck=False)
def ordered_sum(partial):  # pragma: no cover - compiled
    """Σ partial[k] added in index order (the reductions' last step: the same for any
    number of threads)."""
    s = 0.0
    for k in range(partial.size):
        s += partial[k]
    return s


@numba.njit(parallel=True, cache=True, boundscheck=False, fastmath=FASTMATH)
def scale_rows(d, B, X, Pp):  # pragma: no cover - compiled
    """X = d_i B (flat rows of Pp lanes)."""
    n = d.size
    for i in numba.prange(n):
        s = d[i]
        for a in range(i * Pp, (i + 1) * Pp):
            X[a] = s * B[a]


@numba.njit(parallel=True, cache=True, boundscheck=False, fastmath=FASTMATH)
def update_xr(x, r, p, q, alpha):  # pragma: no cover - compiled
    """x += α p, r −= α q; returns r·r (in fixed blocks: independent of the threads)."""
    n = x.size
    nb = (n + BLOCK - 1) // BLOCK
    part = np.zeros(nb)
    for j in numba.prange(nb):
        rr = 0.0
        for a in range(j * BLOCK, min(n, (j + 1) * BLOCK)):
            x[a] += alpha * p[a]
            v = r[a] - alpha * q[a]
            r[a] = v
            rr += v * v
        part[j] = rr
    return ordered_sum(part)


@numba.njit(parallel=True, cache=True, boundscheck=False, fastmath=FASTMATH)
def update_p(p, z, beta):  # pragma: no cover - compiled
    """p = z + β p."""
    for a in numba.prange(p.size):
        p[a] = z[a] + beta * p[a]


@numba.njit(parallel=True, cache=True, boundscheck=False, fastmath=FASTMATH)
def residual_start(b, q, r):  # pragma: no cover - compiled
    """r = b + q (q = −A x0 from the fused pass); returns (r·r, b·b) (in fixed blocks)."""
    n = b.size
    nb = (n + BLOCK - 1) // BLOCK
    prr = np.zeros(nb)
    pbb = np.zeros(nb)
    for j in numba.prange(nb):
        rr = 0.0
        bb = 0.0
        for a in range(j * BLOCK, min(n, (j + 1) * BLOCK)):
            v = b[a] + q[a]
            r[a] = v
            rr += v * v
            bb += b[a] * b[a]
        prr[j] = rr
        pbb[j] = bb
    return ordered_sum(prr), ordered_sum(pbb)


@numba.njit(parallel=True, cache=True, boundscheck=False, fastmath=FASTMATH)
def dot(a, b):  # pragma: no cover - compiled
    """a·b (in fixed blocks: independent of the threads)."""
    n = a.size
    nb = (n + BLOCK - 1) // BLOCK
    part = np.zeros(nb)
    for j in numba.prange(nb):
        s = 0.0
        for k in range(j * BLOCK, min(n, (j + 1) * BLOCK)):
            s += a[k] * b[k]
        part[j] = s
    return ordered_sum(part)


@numba.njit(parallel=True, cache=True, boundscheck=False, fastmath=FASTMATH)
def mode_scale(z, inv_norm, P, Pp):  # pragma: no cover - compiled
    """z[:, β] /= E[Ψ_β²] (flat rows of Pp lanes, lanes ≥ P untouched); returns nothing."""
    n = z.size // Pp
    for i in numba.prange(n):
        for b in range(P):
            z[i * Pp + b] *= inv_norm[b]


@numba.njit(parallel=True, cache=True, boundscheck=False)
def combine(out, states, weights):  # pragma: no cover - compiled
    """out = Σ_j weights_j states_j (flat arrays; ``states`` a tuple)."""
    for a in numba.prange(out.size):
        acc = 0.0
        for j in numba.literal_unroll(range(len(states))):
            acc += weights[j] * states[j][a]
        out[a] = acc
