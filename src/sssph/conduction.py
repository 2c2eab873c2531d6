r"""SPH heat conduction: geometric pair weights, Laplacian correction, boundary terms.

The conduction operator on fixed particles is (Cleary & Monaghan 1999, with the
arithmetic mean of the conductivities, see ``ERRATA.md``)

.. math::

    \rho c \frac{dT_i}{dt} = \sum_j V_j (k_i + k_j)\, \tilde F_{ij}\, (T_i - T_j),
    \qquad F_{ij} = \frac{x_{ij}\cdot\nabla_i W_{ij}}{r_{ij}^2 + \eta^2}
    = \frac{W'(r_{ij})\, r_{ij}}{r_{ij}^2 + \eta^2} \le 0,\quad \eta = 0.1 h,

which moves heat from hot to cold. The Laplacian correction multiplies F_ij by
(c_i + c_j)/2 with :math:`c_i = -d / \sum_j V_j F_{ij} r_{ij}^2`, which makes the
operator exact for quadratic fields on a complete lattice (second order) while keeping
it symmetric, hence conservative.

Everything here is geometric and deterministic; it is assembled once into a
:class:`ConductionPattern` whose columns are interior particles only: a pair with a
ghost g is stored as a pair with g's source particle, with the ghost's sign and offset
(:class:`sssph.particles.GhostLayer`), so that

.. math::

    (L T)_i = \sum_{p \in \mathrm{row}\ i} w_p\, k_p\, (s_p T_{j_p} + a_p - T_i),
    \qquad w_p = 2 V_j |\tilde F_{ij}|.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from .case import SIDES, BoundarySet
from .kernels import Kernel, cubic_spline
from .neighbors import NeighborList, find_neighbors
from .particles import GhostLayer, Particles

__all__ = [
    "ConductionPattern",
    "pair_geometry",
    "correction_factors",
    "build_pattern",
    "neumann_source",
    "laplacian_matrix",
]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class ConductionPattern:
    r"""Pair list of the conduction operator with ghosts folded onto their sources.

    Attributes
    ----------
    indptr : (N+1,) int64
        Start of row i's pairs.
    col : (nnz,) int64
        Interior column j_p (a ghost's source particle for ghost pairs).
    weight : (nnz,) float64
        w_p = 2 V_j |F~_ij| >= 0 [1/m^2]; (L T)_i = sum_p w_p k_p (s_p T_j + a_p - T_i).
    sign : (nnz,) float64
        s_p (+1 for real pairs).
    offset : (nnz,) float64
        a_p [°C] (0 for real pairs).
    diffusion_weight : (nnz,) float64
        Pair weights V_j |W'(r_ij)| [1/m^3] of the artificial-diffusion term (eq. 18).
    """

    indptr: NDArray[np.int64]
    col: NDArray[np.int64]
    weight: FloatArray
    sign: FloatArray
    offset: FloatArray
    diffusion_weight: FloatArray

    @property
    def n(self) -> int:
        """Number of interior particles N."""
        return int(self.indptr.size - 1)

    @property
    def nnz(self) -> int:
        """Number of pairs."""
        return int(self.col.size)

    def rows(self) -> NDArray[np.int64]:
        """Row index of every pair."""
        return np.repeat(np.arange(self.n, dtype=np.int64), np.diff(self.indptr))

    def pair_conductivity(self, kappa: FloatArray, form: str = "arithmetic") -> FloatArray:
        """Pair conductivities k_p from per-particle values (N,) or (N, K).

        ``arithmetic``: (k_i + k_j)/2 (symmetric, conservative); ``neighbour``: k_j
        (the paper's eq. 17).
        """
        kappa = np.asarray(kappa, dtype=np.float64)
        if form == "arithmetic":
            return 0.5 * (kappa[self.rows()] + kappa[self.col])
        if form == "neighbour":
            return kappa[self.col]
        raise ValueError(f"unknown conductivity form {form!r}; allowed: arithmetic, neighbour")


def pair_geometry(nbrs: NeighborList, kernel: Kernel, h: float, dim: int,
                  eta_ratio: float = 0.1) -> FloatArray:
    r"""Brookshaw pair factors :math:`F_{ij} = W'(r_{ij}) r_{ij} / (r_{ij}^2 + \eta^2)`,
    :math:`\eta = \eta_r h`; (nnz,) [1/m^(d+2)], all <= 0."""
    r = nbrs.r
    return kernel.dwdr(r, h, dim) * r / (r**2 + (eta_ratio * h) ** 2)


def correction_factors(nbrs: NeighborList, F: FloatArray, volumes_all: FloatArray,
                       dim: int) -> FloatArray:
    r"""Per-particle Laplacian correction :math:`c_i = -d / \sum_j V_j F_{ij} r_{ij}^2`.

    On a complete lattice the corrected operator is exact for quadratic fields.
    """
    s = np.bincount(nbrs.rows(), weights=volumes_all[nbrs.indices] * F * nbrs.r**2,
                    minlength=nbrs.n)
    empty = np.diff(nbrs.indptr) == 0
    s[empty] = -float(dim)
    return -float(dim) / s


def build_pattern(particles: Particles, ghosts: GhostLayer, kernel: Kernel = cubic_spline,
                  *, correction: bool = True, eta_ratio: float = 0.1) -> ConductionPattern:
    """Assemble the conduction pair pattern of interior particles and their ghosts.

    Parameters
    ----------
    particles : Particles
        Interior particles.
    ghosts : GhostLayer
        Mirrored ghosts (at least one kernel support deep).
    kernel : Kernel
        Smoothing kernel.
    correction : bool
        Apply the symmetric Laplacian correction (default on).
    eta_ratio : float
        eta / h in F_ij.
    """
    n, dim, h = particles.n, particles.dim, particles.h
    pos_all = np.vstack([particles.positions, ghosts.positions])
    vol_all = np.concatenate([particles.volumes, ghosts.volumes])
    nbrs = find_neighbors(particles.positions, pos_all, kernel.support * h)
    F = pair_geometry(nbrs, kernel, h, dim, eta_ratio)
    j = nbrs.indices
    is_ghost = j >= n
    gidx = j[is_ghost] - n
    col = j.copy()
    col[is_ghost] = ghosts.source[gidx]
    if correction:
        c = correction_factors(nbrs, F, vol_all, dim)
        F = F * 0.5 * (c[nbrs.rows()] + c[col])
    vj = vol_all[j]
    weight = 2.0 * vj * np.abs(F)
    sign = np.ones(j.size)
    sign[is_ghost] = ghosts.sign[gidx]
    offset = np.zeros(j.size)
    offset[is_ghost] = ghosts.offset[gidx]
    dweight = vj * np.abs(kernel.dwdr(nbrs.r, h, dim))
    return ConductionPattern(nbrs.indptr, col.astype(np.int64), weight, sign, offset, dweight)


def laplacian_matrix(pattern: ConductionPattern, pair_k: FloatArray,
                     weight: FloatArray | None = None) -> tuple[sp.csr_matrix, FloatArray]:
    r"""Sparse matrix L and source b of :math:`(LT)_i + b_i = \sum_p w_p k_p (s_p T_j + a_p - T_i)`.

    Parameters
    ----------
    pattern : ConductionPattern
    pair_k : (nnz,) array
        Pair conductivities k_p (or 1 for the artificial-diffusion term).
    weight : (nnz,) array, optional
        Pair weights (default ``pattern.weight``).

    Returns
    -------
    L : (N, N) csr_matrix
    b : (N,) array
        Boundary source sum_p w_p k_p a_p.
    """
    w = (pattern.weight if weight is None else weight) * pair_k
    n = pattern.n
    rows = pattern.rows()
    off = sp.csr_matrix((w * pattern.sign, (rows, pattern.col)), shape=(n, n))
    diag = np.bincount(rows, weights=w, minlength=n)
    L = (off - sp.diags(diag)).tocsr()
    L.sum_duplicates()
    b = np.bincount(rows, weights=w * pattern.offset, minlength=n).astype(np.float64)
    return L, b


def neumann_source(particles: Particles, size: tuple[float, float],
                   boundary: BoundarySet) -> FloatArray:
    r"""Volumetric heat source [W/m^3] that carries the prescribed edge fluxes.

    A flux q into the plate through an edge of length l equals, for the even
    (insulating) mirror, a line source of strength 2q on the wall; it is spread over
    the particles with the 1-D cubic spline of their distance d_i to the wall,

    .. math:: s_i = q\, l\, \frac{W_1(d_i, h)}{\sum_j V_j W_1(d_j, h)},

    so the power entering is exactly :math:`\sum_i V_i s_i = q l` (per unit depth),
    and the smoothing is symmetric about the wall (second-order consistent).
    """
    pos, h = particles.positions, particles.h
    half = np.array([size[0] / 2.0, size[1] / 2.0])
    axes = {"left": (0, -1.0), "right": (0, 1.0), "bottom": (1, -1.0), "top": (1, 1.0)}
    out = np.zeros(particles.n)
    for side in SIDES:
        b = boundary.side(side)
        if b.type != "neumann" or not b.heat_flux:
            continue
        axis, direction = axes[side]
        d = half[axis] - direction * pos[:, axis]
        u = cubic_spline.w(d, h, dim=1)
        total = float(np.sum(particles.volumes * u))
        length = 2.0 * half[1 - axis]
        out += b.heat_flux * length * u / total
    return out
