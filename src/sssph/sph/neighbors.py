"""Neighbour search into a CSR neighbour list: compiled cell lists (default, 1-3 D) or
:class:`scipy.spatial.cKDTree` (any dimension; the reference).

The cell-list search bins the sources into cubic cells of edge >= radius (counting
sort), then, in parallel over targets, scans the 3^d cells around each target twice:
once to count, once to fill its sorted row. It allocates only the output (no pair list
of the whole set, no sort of all pairs), so 10^6 particles take about a second.

Examples
--------
>>> import numpy as np
>>> x = np.array([[0.0, 0.0], [1.0, 0.0], [3.0, 0.0]])
>>> nl = find_neighbors(x, x, radius=1.5)
>>> nl.indptr.tolist(), nl.indices.tolist()
([0, 1, 2, 2], [1, 0])
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import sssph._kernels  # noqa: F401  (sets the OpenMP spin count before numba loads it)
import numba
import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

__all__ = ["NeighborList", "find_neighbors", "NEIGHBOR_METHODS"]

#: Neighbour-search methods (``find_neighbors(method=...)``).
NEIGHBOR_METHODS = ("auto", "cells", "kdtree")


@dataclass(frozen=True)
class NeighborList:
    """Pairs (i, j) with 0 < |x_i - x_j| < radius, in CSR order (row i, column j).

    Attributes
    ----------
    indptr : (N+1,) int64
        Start of row i's pairs.
    indices : (nnz,) int64
        Column j (an index into the *source* set) of each pair, ascending per row.
    r : (nnz,) float64
        Distance |x_i - x_j| [m], > 0.
    xij : (nnz, d) float64
        Separation x_i - x_j [m].
    """

    indptr: NDArray[np.int64]
    indices: NDArray[np.int64]
    r: NDArray[np.float64]
    xij: NDArray[np.float64]

    @property
    def n(self) -> int:
        """Number of rows (target particles)."""
        return int(self.indptr.size - 1)

    @property
    def nnz(self) -> int:
        """Number of pairs."""
        return int(self.indices.size)

    def rows(self) -> NDArray[np.int64]:
        """Row index i of every pair, (nnz,)."""
        return np.repeat(np.arange(self.n, dtype=np.int64), np.diff(self.indptr))


def find_neighbors(targets: NDArray[np.float64], sources: NDArray[np.float64],
                   radius: float, method: str = "auto") -> NeighborList:
    """All source points strictly within ``radius`` of each target, excluding
    coincident points (r = 0, i.e. a particle and itself).

    Parameters
    ----------
    targets : (N, d) array
    sources : (S, d) array
    radius : float
        Search radius [m] (the kernel support).
    method : {"auto", "cells", "kdtree"}
        Compiled cell lists (``auto`` for d <= 3) or scipy's cKDTree; both give the
        same list.
    """
    targets = np.ascontiguousarray(targets, dtype=np.float64)
    sources = np.ascontiguousarray(sources, dtype=np.float64)
    if method not in NEIGHBOR_METHODS:
        raise ValueError(f"unknown neighbour method {method!r}; allowed: "
                         f"{', '.join(NEIGHBOR_METHODS)}")
    d = targets.shape[1]
    if method == "auto":
        method = "cells" if 1 <= d <= 3 and sources.shape[0] > 0 else "kdtree"
    if method == "cells":
        return _cell_neighbors(targets, sources, float(radius))
    return _kdtree_neighbors(targets, sources, float(radius))


def _kdtree_neighbors(targets: NDArray[np.float64], sources: NDArray[np.float64],
                      radius: float) -> NeighborList:
    t_tree, s_tree = cKDTree(targets), cKDTree(sources)
    pairs = t_tree.sparse_distance_matrix(s_tree, radius, output_type="ndarray")
    i = pairs["i"].astype(np.int64)
    j = pairs["j"].astype(np.int64)
    r = pairs["v"].astype(np.float64)
    keep = (r > 1e-12 * radius) & (r < radius)
    i, j = i[keep], j[keep]
    order = np.lexsort((j, i))
    i, j = i[order], j[order]
    indptr = np.zeros(targets.shape[0] + 1, dtype=np.int64)
    np.cumsum(np.bincount(i, minlength=targets.shape[0]), out=indptr[1:])
    xij = targets[i] - sources[j]
    return NeighborList(indptr, j, np.sqrt(np.einsum("ij,ij->i", xij, xij)), xij)


@numba.njit(cache=True)
def _bin_sources(cell, ncell):  # pragma: no cover - compiled
    """Counting sort of source indices by cell: (start (ncell+1,), items)."""
    start = np.zeros(ncell + 1, np.int64)
    for s in range(cell.size):
        start[cell[s] + 1] += 1
    for c in range(ncell):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    items = np.empty(cell.size, np.int64)
    for s in range(cell.size):
        c = cell[s]
        items[fill[c]] = s
        fill[c] += 1
    return start, items


@numba.njit(parallel=True, cache=True)
def _cell_scan(targets, sources, lo, inv, dims, start, items, radius, indptr, out_j,
               out_x, fill):  # pragma: no cover - compiled
    """Count (fill=False) or write the sorted rows (fill=True) of every target."""
    n, d = targets.shape
    r2max = radius * radius
    rmin = 1e-12 * radius
    for t in numba.prange(n):
        c0 = np.zeros(3, np.int64)
        cnt = np.ones(3, np.int64)
        for a in range(d):
            c = int(math.floor((targets[t, a] - lo[a]) * inv[a]))
            c0[a] = min(max(c, 0), dims[a] - 1)
        for a in range(d):
            cnt[a] = 3
        k = indptr[t] if fill else 0
        for o0 in range(cnt[0]):
            x0 = c0[0] + o0 - 1 if d > 0 else 0
            if x0 < 0 or x0 >= dims[0]:
                continue
            for o1 in range(cnt[1]):
                x1 = c0[1] + o1 - 1 if d > 1 else 0
                if x1 < 0 or x1 >= dims[1]:
                    continue
                for o2 in range(cnt[2]):
                    x2 = c0[2] + o2 - 1 if d > 2 else 0
                    if x2 < 0 or x2 >= dims[2]:
                        continue
                    cell = (x0 * dims[1] + x1) * dims[2] + x2
                    for q in range(start[cell], start[cell + 1]):
                        s = items[q]
                        r2 = 0.0
                        for a in range(d):
                            dx = targets[t, a] - sources[s, a]
                            r2 += dx * dx
                        if r2 >= r2max:
                            continue
                        r = math.sqrt(r2)
                        if r <= rmin or r >= radius:
                            continue
                        if fill:
                            out_j[k] = s
                        k += 1
        if not fill:
            indptr[t + 1] = k
        else:
            # sort the row by source index, then distances and separations
            a0 = indptr[t]
            for u in range(a0 + 1, k):
                v = out_j[u]
                w = u - 1
                while w >= a0 and out_j[w] > v:
                    out_j[w + 1] = out_j[w]
                    w -= 1
                out_j[w + 1] = v
            for u in range(a0, k):
                s = out_j[u]
                for a in range(d):
                    out_x[u, a] = targets[t, a] - sources[s, a]


def _cell_neighbors(targets: NDArray[np.float64], sources: NDArray[np.float64],
                    radius: float) -> NeighborList:
    n, d = targets.shape
    if radius <= 0.0 or sources.shape[0] == 0:
        return NeighborList(np.zeros(n + 1, np.int64), np.zeros(0, np.int64), np.zeros(0),
                            np.zeros((0, d)))
    lo = sources.min(axis=0)
    span = sources.max(axis=0) - lo
    # cells of edge >= radius, at most a few per source (sparse or spread-out sets)
    edge = radius
    while np.prod(np.floor(span / edge) + 1) > max(64, 4 * sources.shape[0]):
        edge *= 2.0
    dims3 = np.ones(3, np.int64)
    dims3[:d] = (np.floor(span / edge) + 1).astype(np.int64)
    inv = np.full(3, 1.0 / edge)
    lo3 = np.zeros(3)
    lo3[:d] = lo
    idx = np.clip(np.floor((sources - lo) / edge).astype(np.int64), 0, dims3[:d] - 1)
    cell = np.zeros(sources.shape[0], np.int64)
    for a in range(3):
        cell = cell * dims3[a] + (idx[:, a] if a < d else 0)
    start, items = _bin_sources(cell, int(np.prod(dims3)))
    indptr = np.zeros(n + 1, np.int64)
    dummy_j = np.zeros(0, np.int64)
    _cell_scan(targets, sources, lo3, inv, dims3, start, items, radius, indptr, dummy_j,
               np.zeros((0, d)), False)
    np.cumsum(indptr, out=indptr)
    nnz = int(indptr[-1])
    j = np.empty(nnz, np.int64)
    xij = np.empty((nnz, d))
    _cell_scan(targets, sources, lo3, inv, dims3, start, items, radius, indptr, j, xij, True)
    return NeighborList(indptr, j, np.sqrt(np.einsum("ij,ij->i", xij, xij)), xij)
