r"""Definiteness bound of the stochastic Galerkin conductivity (docs/theory.md,
section 2, "Well-posedness").

For a conductivity linear in ξ, :math:`k(x, \xi) = \bar k(x) + \sum_m a_m(x)\, \xi_m`
with :math:`a_m = \sqrt{\lambda_m}\phi_m(x)`, the Galerkin projection onto the
total-degree space of order p is the matrix
:math:`N^{-1/2}(\bar k\, N + \sum_m a_m C_m) N^{-1/2}`, :math:`C_m = E[\xi_m \Psi\Psi^T]`.
That space is invariant under rotations of ξ, so :math:`\sum_m a_m C_m` has the spectrum
of :math:`\lVert a\rVert_2\, \xi_1` — the roots of :math:`He_j`, j <= p+1 — and the
Galerkin conductivity at x lies in

.. math:: [\bar k(x) - r_{p+1}\sigma_M(x),\; \bar k(x) + r_{p+1}\sigma_M(x)],
          \qquad \sigma_M(x)^2 = \sum_m a_m(x)^2,

with :math:`r_{p+1}` the largest root of :math:`He_{p+1}` (:math:`\sqrt3` for p = 2).
The Galerkin system is positive definite if the lower end is > 0 everywhere.

Examples
--------
>>> import numpy as np
>>> b = galerkin_conductivity_bounds(50.0, np.array([[3.0, 4.0], [0.0, 1.0]]), order=2)
>>> round(b.radius ** 2, 12), round(b.minimum, 6), b.argmin
(3.0, 41.339746, 0)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from sssph.uq.chaos.tensors import hermite_max_root

__all__ = ["ConductivityBounds", "galerkin_radius", "galerkin_conductivity_bounds",
           "expansion_bounds"]


def galerkin_radius(order: int) -> float:
    r""":math:`r_{p+1}`, the largest root of :math:`He_{p+1}` (0 for p = 0, √3 for p = 2).

    Examples
    --------
    >>> galerkin_radius(0), round(galerkin_radius(1), 15)
    (0.0, 1.0)
    """
    if order < 0:
        raise ValueError(f"order must be >= 0, got {order}")
    return hermite_max_root(int(order) + 1)


@dataclass(frozen=True)
class ConductivityBounds:
    r"""Extremes of the Galerkin conductivity over a set of points (or pairs).

    Attributes
    ----------
    minimum : float
        :math:`\min_i \bar k_i - r_{p+1}\sigma_{M,i}` [W/(m K)].
    argmin : int
        The point where it is attained.
    maximum : float
        :math:`\max_i \bar k_i + r_{p+1}\sigma_{M,i}` [W/(m K)] (for time-step bounds).
    argmax : int
        The point where it is attained.
    radius : float
        :math:`r_{p+1}`.
    """

    minimum: float
    argmin: int
    maximum: float
    argmax: int
    radius: float

    @property
    def definite(self) -> bool:
        """True when the minimum is > 0 (the Galerkin conductivity is positive definite)."""
        return self.minimum > 0


def galerkin_conductivity_bounds(mean: float | ArrayLike, terms: ArrayLike,
                                 order: int) -> ConductivityBounds:
    r"""Bounds :math:`\bar k_i \mp r_{p+1}\sigma_{M,i}` of the Galerkin conductivity.

    Parameters
    ----------
    mean : float or (N,) array
        :math:`\bar k` at each point [W/(m K)].
    terms : (N, M) array
        KL terms :math:`\sqrt{\lambda_m}\phi_m(x_i)` (or a pair's averaged
        coefficients) [W/(m K)]; M may be 0.
    order : int
        Chaos order p.

    Returns
    -------
    ConductivityBounds
        The first point attains ties.
    """
    t = np.asarray(terms, dtype=np.float64)
    if t.ndim != 2 or t.shape[0] == 0:
        raise ValueError(f"terms must have shape (N, M) with N >= 1, got {t.shape}")
    kbar = np.broadcast_to(np.asarray(mean, dtype=np.float64), (t.shape[0],))
    r = galerkin_radius(order)
    sigma = np.sqrt(np.einsum("im,im->i", t, t))
    low, high = kbar - r * sigma, kbar + r * sigma
    i, j = int(np.argmin(low)), int(np.argmax(high))
    return ConductivityBounds(float(low[i]), i, float(high[j]), j, r)


def expansion_bounds(kappa: ArrayLike, tensor: ArrayLike, norms: ArrayLike,
                     chunk: int = 4096) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    r"""Smallest and largest eigenvalue at each point of the Galerkin conductivity of an
    input expanded in chaos, :math:`D^{-1/2} \big(\sum_k \kappa_{k,i} C_k\big) D^{-1/2}`
    (C_k = E[Ψ_k Ψ_α Ψ_β], D = diag E[Ψ²]): exact bounds, e.g. for a lognormal field
    whose expansion to order 2p makes it E[k Ψ Ψ] (positive definite). A pair's Galerkin
    conductivity, the mean of its two points' (or its neighbour's), lies within their
    bounds (Weyl).

    Parameters
    ----------
    kappa : (N, K) array
        The input's chaos coefficients at the points.
    tensor : (K, P, P) array
        C_k, dense.
    norms : (P,) array
        E[Ψ_β²].
    chunk : int
        Points per batched eigenvalue solve.

    Returns
    -------
    lo, hi : (N,) arrays
    """
    k = np.asarray(kappa, np.float64)
    c = np.asarray(tensor, np.float64)
    d = 1.0 / np.sqrt(np.asarray(norms, np.float64))
    c = c * d[None, :, None] * d[None, None, :]
    lo, hi = np.empty(k.shape[0]), np.empty(k.shape[0])
    for a in range(0, k.shape[0], chunk):
        ev = np.linalg.eigvalsh(np.einsum("ik,kab->iab", k[a:a + chunk], c))
        lo[a:a + chunk], hi[a:a + chunk] = ev[:, 0], ev[:, -1]
    return lo, hi
