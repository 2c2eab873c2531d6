r"""SPH heat conduction: geometric pair weights, Laplacian correction, boundary terms.

The conduction operator on fixed particles is (Cleary & Monaghan 1999, with the
arithmetic mean of the conductivities, docs/theory.md section 3)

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
(:class:`sssph.sph.particles.GhostLayer`), so that

.. math::

    (L T)_i = \sum_{p \in \mathrm{row}\ i} w_p\, k_p\, (s_p T_{j_p} + a_p - T_i)
              + \sum_{p \in \mathrm{row}\ i} w_p f_p,
    \qquad w_p = 2 V_j |\tilde F_{ij}|,

where the flux levers :math:`f_p = 2 d q` of ghosts beyond a wall with heat flux q
carry the prescribed flux (:func:`neumann_source`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from sssph.sph.smoothing import Kernel, cubic_spline
from sssph.sph.neighbors import NeighborList, find_neighbors
from sssph.sph.particles import GhostLayer, Particles

__all__ = [
    "ConductionPattern",
    "pair_flux_source",
    "robin_matrix",
    "pair_geometry",
    "correction_tensors",
    "lattice_conduction_rates",
    "corrected_factors",
    "build_pattern",
    "neumann_source",
    "artificial_diffusion",
    "laplacian_matrix",
    "consistent_weights",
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
    flux : (nnz,) float64
        Flux lever f_p = k_p (T_g - a_p - s_p T_j) = 2 d q [W/m] of a pair with a ghost
        beyond a wall with heat flux q (0 elsewhere); the source of row i is
        sum_p w_p f_p (:func:`neumann_source`).
    ghost : (nnz,) int64 or None
        The ghost of each pair (its index in the :class:`~sssph.sph.particles.GhostLayer`),
        -1 for a real pair; None when not recorded.
    robin, robin_offset : (nnz,) float64 or None
        Convection coefficient c_p [W/(m K)] and c_p T∞ [W/m] of a pair with a ghost
        beyond a convection wall (:func:`robin_matrix`); None: no convection wall.
    symmetric : bool
        True when the folded pairs are symmetric, V_i w_p s_p the same from i to j as from j
        to i (the rectangle's mirror ghosts); False for a shape's interpolated ghosts
        (:func:`sssph.sph.particles.shape_ghosts`), whose operator is not self-adjoint.
    """

    indptr: NDArray[np.int64]
    col: NDArray[np.int64]
    weight: FloatArray
    sign: FloatArray
    offset: FloatArray
    diffusion_weight: FloatArray
    flux: FloatArray = None  # type: ignore[assignment]  # None: no flux walls
    ghost: NDArray[np.int64] | None = None
    robin: FloatArray | None = None
    robin_offset: FloatArray | None = None
    symmetric: bool = True

    def __post_init__(self) -> None:
        if self.flux is None:
            object.__setattr__(self, "flux", np.zeros(self.col.shape[0]))

    def ghost_pair_values(self, values: FloatArray) -> FloatArray:
        """(nnz,) per-pair copy of a per-ghost array (G,) (0 on real pairs): e.g. the
        offsets or flux levers of other wall values on the same ghosts (walls of the
        same kinds give the same ghosts, and offsets and levers are linear in the
        values)."""
        if self.ghost is None:
            raise ValueError("the pattern holds no ghost index (build it with build_pattern)")
        out = np.zeros(self.ghost.size)
        on = self.ghost >= 0
        out[on] = np.asarray(values, np.float64)[self.ghost[on]]
        return out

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


def lattice_conduction_rates(kernel: Kernel, h: float, spacing: tuple[float, ...],
                             eta_ratio: float = 0.1) -> FloatArray:
    r"""Conduction rate of the *uncorrected* SPH Laplacian on a complete lattice, per axis.

    .. math:: \rho_a = -\sum_j V_j F_{0j}\, x_{0j,a}^2 ,\qquad a = 1..d,

    the factor by which :math:`2\sum_j V_j F_{0j}(T_0 - T_j)` misses
    :math:`\partial_a^2 T` (1 for an exact operator). The Laplacian correction makes it
    exactly 1; without it the error does not shrink with refinement (a fixed relative
    bias: 1.6e-4 at h/dx = 1.3, but 0.35 at h/dx = 0.6, where only the four nearest
    neighbours lie inside the support).

    Returns
    -------
    (d,) float64, dimensionless.

    Examples
    --------
    >>> from sssph.sph.smoothing import cubic_spline
    >>> r = lattice_conduction_rates(cubic_spline, 1.3, (1.0, 1.0))
    >>> bool(abs(r[0] - 1.0) < 1e-3 and abs(r[0] - r[1]) < 1e-14)
    True
    """
    sp_ = np.asarray(spacing, dtype=np.float64)
    dim = sp_.size
    reach = np.ceil(kernel.support * h / sp_).astype(int)
    axes = [np.arange(-n, n + 1) * d for n, d in zip(reach, sp_)]
    x = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, dim)
    r = np.sqrt(np.sum(x * x, axis=1))
    keep = (r > 0) & (r < kernel.support * h)
    x, r = x[keep], r[keep]
    F = kernel.dwdr(r, h, dim) * r / (r**2 + (eta_ratio * h) ** 2)
    return -np.prod(sp_) * (F[:, None] * x * x).sum(axis=0)


def _pairs_of_axes(dim: int) -> list[tuple[int, int]]:
    """The d(d+1)/2 index pairs (a, b), a <= b, of a symmetric d x d tensor."""
    return [(a, b) for a in range(dim) for b in range(a, dim)]


def correction_tensors(nbrs: NeighborList, F: FloatArray, volumes_all: FloatArray,
                       dim: int) -> FloatArray:
    r"""Per-particle Laplacian correction tensors :math:`C_i` (symmetric d x d).

    :math:`C_i` solves the d(d+1)/2 moment conditions

    .. math:: \sum_j V_j F_{ij}\, \frac{x_{ij}^T C_i\, x_{ij}}{r_{ij}^2}\,
              x_{ij} x_{ij}^T = -I ,

    so that with the corrected factors :math:`\tilde F_{ij} = F_{ij}\,
    x_{ij}^T \bar C_{ij} x_{ij} / r_{ij}^2` (:func:`corrected_factors`) the operator
    :math:`2\sum_j V_j \tilde F_{ij}(T_i - T_j)` is exact for every quadratic
    (:math:`L(x^2) = L(y^2) = 2`, :math:`L(xy) = 0`) on a complete lattice, also when
    dx != dy. On a lattice with the symmetry of the square the solution is
    :math:`C_i = c_i I` with the scalar correction
    :math:`c_i = -d / \sum_j V_j F_{ij} r_{ij}^2`. The minimum-norm solution is taken (with
    only the axis neighbours inside the support, h/dx < 1/√2, the off-diagonal entry is
    free and set to 0). Where it does not satisfy the conditions or is not positive
    definite (a one-sided neighbourhood, such as a corner of a particle set without
    ghosts; the corrected weights would change sign), the row keeps the scalar
    correction :math:`c_i I`, which is exact for :math:`x^2 + y^2`; a
    row without neighbours gets :math:`C_i = I`.

    Returns
    -------
    (N, d, d) float64, dimensionless (V F r^2 is).
    """
    idx = _pairs_of_axes(dim)
    n, k = nbrs.n, len(idx)
    rows = nbrs.rows()
    x = nbrs.xij
    g = volumes_all[nbrs.indices] * F / nbrs.r**2
    # A[i, (a,b), (c,d)] = sum_j g x_a x_b x_c x_d (times 2 for c != d: C is symmetric),
    # from the distinct fourth moments only (5 in 2-D, 15 in 3-D)
    second = {ab: g * x[:, ab[0]] * x[:, ab[1]] for ab in idx}
    moments: dict[tuple[int, ...], FloatArray] = {}
    A = np.empty((n, k, k))
    for u, (a, b) in enumerate(idx):
        for v, (c, d) in enumerate(idx):
            key = tuple(sorted((a, b, c, d)))
            if key not in moments:
                moments[key] = np.bincount(rows, weights=second[(a, b)] * x[:, c] * x[:, d],
                                           minlength=n).astype(np.float64)
            A[:, u, v] = moments[key] * (1.0 if c == d else 2.0)
    rhs = np.array([-1.0 if a == b else 0.0 for a, b in idx])
    empty = np.diff(nbrs.indptr) == 0
    # the scalar correction c_i = -d / sum_j V_j F_ij r_ij^2 (1 for an empty row)
    s2 = np.bincount(rows, weights=g * nbrs.r**4, minlength=n)
    scalar = np.where(s2 < 0.0, -float(dim) / np.where(s2 < 0.0, s2, -1.0), 1.0)
    C = scalar[:, None, None] * np.eye(dim)[None, :, :]
    # minimum-norm solution (an axis-only neighbourhood leaves C_xy free: it is set to 0),
    # kept where it satisfies the conditions and is positive definite
    sol = np.zeros((n, k))
    scale = np.max(np.abs(A), axis=(1, 2))
    regular = np.abs(np.linalg.det(A)) > 1e-8 * np.where(scale > 0, scale, 1.0) ** k
    if np.any(regular):
        sol[regular] = np.linalg.solve(
            A[regular], np.broadcast_to(rhs, (int(regular.sum()), k))[..., None])[..., 0]
    if not np.all(regular):
        sol[~regular] = (np.linalg.pinv(A[~regular], rcond=1e-10) @ rhs[:, None])[..., 0]
    resid = np.abs((A @ sol[..., None])[..., 0] - rhs).max(axis=1)
    T = np.empty((n, dim, dim))
    for u, (a, b) in enumerate(idx):
        T[:, a, b] = T[:, b, a] = sol[:, u]
    # positive definite: every leading principal minor > 0 (Sylvester)
    definite = np.all([np.linalg.det(T[:, :m, :m]) > 0 for m in range(1, dim + 1)], axis=0)
    good = (resid < 1e-9) & definite & ~empty
    C[good] = T[good]
    return C


def corrected_factors(nbrs: NeighborList, F: FloatArray, C: FloatArray,
                      col: NDArray[np.int64]) -> FloatArray:
    r"""Corrected pair factors :math:`\tilde F_{ij} = F_{ij}\, x_{ij}^T \tfrac12(C_i +
    C_{j}) x_{ij} / r_{ij}^2` (symmetric in i and j, hence conservative).

    ``col`` gives the particle whose tensor stands for column j (a ghost's source).
    """
    rows = nbrs.rows()
    x = nbrs.xij
    quad = np.zeros(F.shape[0])
    for a, b in _pairs_of_axes(C.shape[1]):
        cab = (1.0 if a == b else 2.0) * C[:, a, b]
        pair = cab[rows]
        pair += cab[col]
        pair *= x[:, a]
        pair *= x[:, b]
        quad += pair
    return F * (0.5 * quad) / nbrs.r**2


def build_pattern(particles: Particles, ghosts: GhostLayer, kernel: Kernel = cubic_spline,
                  *, correction: bool = True, eta_ratio: float = 0.1,
                  consistent: bool = False) -> ConductionPattern:
    """Assemble the conduction pair pattern of interior particles and their ghosts.

    Parameters
    ----------
    particles : Particles
        Interior particles.
    ghosts : GhostLayer
        Ghosts at least one kernel support deep: the rectangle's mirror images, or a
        shape's interpolated sub-ghosts (:func:`sssph.sph.particles.shape_ghosts`).
    kernel : Kernel
        Smoothing kernel.
    correction : bool
        Apply the symmetric Laplacian correction (default on).
    eta_ratio : float
        eta / h in F_ij.
    consistent : bool
        Make every row exact for quadratics on disordered particles
        (:func:`consistent_weights`); the pattern is then not symmetric.
    """
    n, dim, h = particles.n, particles.dim, particles.h
    pos_all = np.vstack([particles.positions, ghosts.positions])
    vol_all = np.concatenate([particles.kernel_volumes, ghosts.volumes])
    nbrs = find_neighbors(particles.positions, pos_all, kernel.support * h)
    F = pair_geometry(nbrs, kernel, h, dim, eta_ratio)
    j = nbrs.indices
    is_ghost = j >= n
    gidx = j[is_ghost] - n
    col = j.copy()
    col[is_ghost] = ghosts.source[gidx]
    if correction:
        # a shape's sub-ghosts (one ghost split over its interpolation particles) take the
        # row's own tensor, so that they keep the ghost's split: Σ_q w θ_q (s T_q + a − T_i)
        # is w (T_g − T_i) only if every sub-ghost of g has the same factor
        tcol = col if ghosts.parent is None else np.where(is_ghost, nbrs.rows(), col)
        F = corrected_factors(nbrs, F, correction_tensors(nbrs, F, vol_all, dim), tcol)
    vj = vol_all[j]
    weight = 2.0 * vj * np.abs(F)
    if consistent:
        # the particles' pairs take the change; the ghosts' (interpolated, some with
        # negative weights) are kept
        weight = consistent_weights(nbrs, weight, h, free=~is_ghost)
    sign = np.ones(j.size)
    sign[is_ghost] = ghosts.sign[gidx]
    offset = np.zeros(j.size)
    offset[is_ghost] = ghosts.offset[gidx]
    flux = np.zeros(j.size)
    flux[is_ghost] = ghosts.flux[gidx]
    dweight = vj * np.abs(kernel.dwdr(nbrs.r, h, dim))
    ghost = np.full(j.size, -1, np.int64)
    ghost[is_ghost] = gidx
    robin = robin_off = None
    if np.any(ghosts.robin != 0.0):
        robin, robin_off = np.zeros(j.size), np.zeros(j.size)
        robin[is_ghost] = ghosts.robin[gidx]
        robin_off[is_ghost] = ghosts.robin_offset[gidx]
    return ConductionPattern(nbrs.indptr, col.astype(np.int64), weight, sign, offset, dweight,
                             flux, ghost, robin, robin_off,
                             symmetric=ghosts.parent is None and not consistent)


def consistent_weights(nbrs: NeighborList, weight: FloatArray, h: float,
                       free: NDArray[np.bool_] | None = None) -> FloatArray:
    r"""Pair weights made exact for every quadratic at every row, by the least change.

    On disordered particles the first moment :math:`\sum_j w_{ij} x_{ji}` of the SPH
    Laplacian's weights does not vanish, and the operator
    :math:`\sum_j w_{ij} (T_j - T_i)` has an error :math:`\propto |\nabla T| / h` that
    grows under refinement. The weights are replaced by
    :math:`w'_{ij} = w_{ij} + |w_{ij}|\, a_{ij}^T \lambda_i`,
    :math:`a = (u, v, u^2, uv, v^2)` with :math:`(u, v) = x_{ji}/h`, the least change in
    the :math:`1/|w|`-weighted norm that satisfies the five moment conditions

    .. math:: \sum_j w'_{ij}\, x_{ji} = 0, \qquad \sum_j w'_{ij}\, x_{ji} x_{ji}^T = 2 I,

    so that :math:`\sum_j w'_{ij} (T_j - T_i) = \nabla^2 T_i` for every quadratic T
    (2-D; a (5, 5) solve per row; a row whose moment matrix has a condition number of
    10¹² or more keeps its weights). On a complete lattice the weights satisfy them
    already and do not change. The correction keeps the pattern (one more multiply-add per pair at
    set-up, nothing per step) but not the symmetry: heat is no longer conserved to
    round-off, and implicit solves use GMRES.

    Returns
    -------
    (nnz,) float64, the new weights [1/m²].
    """
    if nbrs.xij.shape[1] != 2:
        raise ValueError("consistent weights are implemented in 2-D")
    rows = nbrs.rows()
    n = nbrs.n
    u, v = (-nbrs.xij / h).T                       # x_j - x_i, scaled by h
    a = np.stack([u, v, u * u, u * v, v * v], axis=1)
    target = np.array([0.0, 0.0, 2.0, 0.0, 2.0]) / (h * h)
    got = np.zeros((n, 5))
    for c in range(5):
        got[:, c] = np.bincount(rows, weights=weight * a[:, c], minlength=n)
    M = np.zeros((n, 5, 5))
    aw = np.abs(weight) if free is None else np.where(free, np.abs(weight), 0.0)
    for c in range(5):
        for d in range(c, 5):
            M[:, c, d] = M[:, d, c] = np.bincount(rows, weights=aw * a[:, c] * a[:, d],
                                                  minlength=n)
    resid = target[None, :] - got
    lam = np.zeros((n, 5))
    ok = np.linalg.cond(M) < 1e12
    if np.any(ok):
        lam[ok] = np.linalg.solve(M[ok], resid[ok][..., None])[..., 0]
    return np.asarray(weight + aw * np.einsum("pc,pc->p", a, lam[rows]))


def robin_matrix(pattern: ConductionPattern) -> tuple[sp.csr_matrix, FloatArray] | None:
    r"""The convection walls' part of the operator, the same for every chaos mode:
    matrix R and source r of :math:`(RT)_i + r_i = \sum_p w_p c_p (T_\infty - T_{j_p})`.

    A ghost beyond a wall with −k ∂T/∂n = h (T − T∞) continues the temperature so that
    the wall condition holds to second order: with d the source's distance to the wall,
    :math:`T_g = ((1 - \beta) T_{src} + 2\beta T_\infty)/(1 + \beta)`, β = h d / k, so
    the pair term :math:`w_p k_p (T_g - T_i)` is the even-mirror part
    :math:`w_p k_p (T_{src} - T_i)` plus the lever :math:`w_p c_p (T_\infty - T_{src})`
    with :math:`c_p = k_p \cdot 2\beta/(1+\beta) = 2 h d/(1 + h d/k)`. The lever is taken
    with the mean conductivity k̄ in β (so it does not depend on ξ and acts on every mode
    alike): exact for a deterministic k, and for a random one off by a relative
    O(β σ/k̄) in the wall flux (β ~ 10⁻⁴ for h = 10 W/(m² K), d = 1 mm, k = 50). A
    linear profile that satisfies the wall condition is continued exactly, so it is an
    exact discrete steady state (tested). None without convection walls.
    """
    if pattern.robin is None or pattern.robin_offset is None:
        return None
    rows = pattern.rows()
    w = pattern.weight * pattern.robin
    R = sp.csr_matrix((-w, (rows, pattern.col)), shape=(pattern.n, pattern.n))
    R.sum_duplicates()
    r = np.bincount(rows, weights=pattern.weight * pattern.robin_offset,
                    minlength=pattern.n).astype(np.float64)
    return R, r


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


def neumann_source(pattern: ConductionPattern) -> FloatArray:
    r"""Volumetric heat source [W/m^3] that carries the prescribed wall heat fluxes.

    A ghost g beyond a wall with heat flux q into the plate continues the temperature
    linearly, :math:`T_g = T_{src} + 2 d q / k` (:mod:`sssph.sph.particles`), so its pair
    term :math:`w_p k_p (T_g - T_i)` splits into the even-mirror part
    :math:`w_p k_p (T_{src} - T_i)` and the flux part :math:`w_p f_p`, with the lever
    :math:`f_p = 2 d q` taken independent of k (the flux, not the temperature jump, is
    prescribed):

    .. math:: s_i = \sum_{p \in \mathrm{row}\ i} w_p f_p .

    Properties on a complete lattice with the Laplacian correction (tested):

    - a linear profile with :math:`-k\,\partial T/\partial n = -q` is an exact discrete
      steady state (the ghost values are its exact continuation and the corrected
      operator is exact for linear and quadratic fields), so the wall rows are second
      order like the interior;
    - the power entering, :math:`\sum_i V_i s_i`, is exactly :math:`q\, l` (per unit
      depth) for a flux edge of length l whose ends meet insulated or flux edges: every
      lattice row sees the same complete set of ghosts beyond the edge, and the sum is
      the discrete flux of the field 2d across it, the second moment
      :math:`\sum_j V_j |\tilde F_{ij}| x_{ij}^2 = 1` of the corrected weights;
    - where a flux edge meets a Dirichlet edge, the corner ghosts carry the image sink
      (:mod:`sssph.sph.particles`): the heat that enters next to the corner and leaves at
      once through the cold edge is not counted in :math:`s`, which then sums to
      :math:`q l - 0.49\, q\, \Delta x` per such corner (h/dx = 1.3; first order in
      :math:`\Delta x`). The continuous problem is singular there
      (:math:`T - T_w \sim r \ln r`), and the image keeps the corner error 4x smaller than
      the flux counted in full;
    - the flux does not depend on the conductivity, so in a stochastic run it enters
      the mean only.
    """
    return pair_flux_source(pattern, pattern.flux)


def pair_flux_source(pattern: ConductionPattern, levers: FloatArray) -> FloatArray:
    r""":math:`s_i = \sum_{p \in \mathrm{row}\ i} w_p f_p` [W/m^3] for per-pair flux levers
    ``levers`` (nnz,) [W/m] (:func:`neumann_source` with the pattern's own)."""
    return np.bincount(pattern.rows(), weights=pattern.weight * levers,
                       minlength=pattern.n).astype(np.float64)


def artificial_diffusion(alpha: float, rho_c: float, conductivity: float,
                         size: tuple[float, ...], signal_velocity: float | None = None) -> float:
    r"""Coefficient :math:`\rho c\,\alpha_u v_{sig}` [W/(m² K)] of the artificial diffusion
    of the paper's eq. (18), 0 when ``alpha`` is 0.

    The default signal velocity is the diffusion velocity :math:`a / L` of the plate
    (:math:`a = \bar k / \rho c`, L the shorter side), independent of h, so the added
    diffusivity :math:`\sim \alpha_u v_{sig} h` is O(h): a first-order error that vanishes
    under refinement (docs/theory.md, section 3).

    Examples
    --------
    >>> artificial_diffusion(1.0, 3.85e6, 50.0, (0.1, 0.1))
    500.0
    """
    if alpha <= 0.0:
        return 0.0
    v = signal_velocity or conductivity / (rho_c * min(size))
    return float(rho_c * alpha * v)

