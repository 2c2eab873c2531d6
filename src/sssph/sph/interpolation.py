r"""Values at arbitrary points from the particles: linearly corrected SPH interpolation.

The value at a point x is :math:`f(x) \approx \sum_j \phi_j(x) f_j` over the particles
within the kernel support, with the weights of a moving-least-squares fit of a linear
function under the kernel weight :math:`w_j = V_j W(|x - x_j|, h)`:

.. math::

    \phi_j(x) = w_j\, p_j^\top M^{-1} e_1, \qquad
    p_j = (1, x_j - x)^\top, \qquad M = \sum_j w_j\, p_j p_j^\top .

So :math:`\sum_j \phi_j = 1` and :math:`\sum_j \phi_j (x_j - x) = 0`: constants and
linear fields are reproduced exactly, next to a wall too (where the plain SPH sum
:math:`\sum_j w_j f_j` misses the part of the support outside the domain), and the
error of a smooth field is :math:`O(h^2)`. The weights are linear in the particle
values, so a chaos expansion is interpolated mode by mode (:math:`\Phi T` for (N, P)
coefficients T).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from sssph.sph.smoothing import get_kernel

__all__ = ["interpolation_matrix", "scattered_values"]


def interpolation_matrix(points: NDArray[np.float64], positions: NDArray[np.float64],
                         volumes: NDArray[np.float64], h: float,
                         kernel: str = "cubic_spline") -> sp.csr_matrix:
    r"""The (n_points, N) sparse matrix :math:`\Phi` of the linearly corrected
    interpolation at ``points`` (module docstring).

    Parameters
    ----------
    points : (n, d) array
        Where the values are wanted [m].
    positions : (N, d) array
        Particle positions [m].
    volumes : (N,) array
        Particle volumes [m^d].
    h : float
        Smoothing length [m].
    kernel : str
        Smoothing kernel name (:func:`sssph.sph.smoothing.get_kernel`).

    Raises
    ------
    ValueError
        If a point has fewer than d + 1 particles in general position within the
        support (it is then too far outside the particle set to interpolate).
    """
    from scipy.spatial import cKDTree

    pts = np.atleast_2d(np.asarray(points, np.float64))
    x = np.asarray(positions, np.float64)
    v = np.asarray(volumes, np.float64)
    k = get_kernel(kernel)
    d = x.shape[1]
    radius = k.support * h
    tree = cKDTree(x)
    rows, cols, vals = [], [], []
    for i, (p, near) in enumerate(zip(pts, tree.query_ball_point(pts, radius))):
        j = np.sort(np.asarray(near, np.int64))        # fixed order: no tie-breaks
        dx = x[j] - p
        w = v[j] * k.w(np.sqrt(np.sum(dx * dx, axis=1)), h, d)
        keep = w > 0
        j, dx, w = j[keep], dx[keep], w[keep]
        basis = np.column_stack([np.ones(j.size), dx / h])          # scaled: M ~ O(1)
        moment = (basis * w[:, None]).T @ basis
        if j.size < d + 1 or np.linalg.cond(moment) > 1e12:
            raise ValueError(f"point {i} at {tuple(float(c) for c in p)} has too few "
                             f"particles around it to interpolate ({j.size} within "
                             f"{radius:g} m)")
        a = np.linalg.solve(moment, np.eye(d + 1)[0])
        rows.append(np.full(j.size, i))
        cols.append(j)
        vals.append(w * (basis @ a))
    if not rows:
        return sp.csr_matrix((pts.shape[0], x.shape[0]))
    return sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                         shape=(pts.shape[0], x.shape[0]))


def scattered_values(points: NDArray[np.float64], values: NDArray[np.float64],
                     positions: NDArray[np.float64]) -> NDArray[np.float64]:
    r"""A field given at scattered ``points`` (n, d) with ``values`` (n,), at the particle
    ``positions`` (N, d): piecewise linear on the Delaunay triangulation of the points
    (:class:`scipy.interpolate.LinearNDInterpolator`), the value of the nearest point
    outside their convex hull, and exactly the given value at a particle that one of the
    points names (within 1e-9 of the points' extent).

    Examples
    --------
    >>> pts = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
    >>> scattered_values(pts, pts @ [2.0, 3.0] + 1.0, np.array([[0.5, 0.25], [2.0, 0.0]]))
    array([2.75, 3.  ])
    """
    from scipy.interpolate import LinearNDInterpolator
    from scipy.spatial import QhullError, cKDTree

    pts = np.atleast_2d(np.asarray(points, np.float64))
    vals = np.asarray(values, np.float64)
    x = np.atleast_2d(np.asarray(positions, np.float64))
    tree = cKDTree(pts)
    dist, near = tree.query(x)
    out = vals[near].copy()                      # outside the hull: the nearest point's
    exact = dist <= 1e-9 * max(float(np.ptp(pts, axis=0).max()), 1e-300)
    rest = np.flatnonzero(~exact)
    if rest.size and pts.shape[0] > pts.shape[1]:
        try:
            lin = LinearNDInterpolator(pts, vals)(x[rest])
        except QhullError:                       # the points span less than d dimensions
            lin = np.full(rest.size, np.nan)
        inside = np.isfinite(lin)
        out[rest[inside]] = lin[inside]
    return out
