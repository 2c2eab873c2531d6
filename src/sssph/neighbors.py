"""Neighbour search with :class:`scipy.spatial.cKDTree` into a CSR neighbour list.

Examples
--------
>>> import numpy as np
>>> x = np.array([[0.0, 0.0], [1.0, 0.0], [3.0, 0.0]])
>>> nl = find_neighbors(x, x, radius=1.5)
>>> nl.indptr.tolist(), nl.indices.tolist()
([0, 1, 2, 2], [1, 0])
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

__all__ = ["NeighborList", "find_neighbors"]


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
                   radius: float) -> NeighborList:
    """All source points strictly within ``radius`` of each target, excluding
    coincident points (r = 0, i.e. a particle and itself).

    Parameters
    ----------
    targets : (N, d) array
    sources : (S, d) array
    radius : float
        Search radius [m] (the kernel support).
    """
    targets = np.ascontiguousarray(targets, dtype=np.float64)
    sources = np.ascontiguousarray(sources, dtype=np.float64)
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
