r"""The heat balance of a shape's walls: ghost weights that conserve heat, exact wall flux.

A shape's ghost g (:func:`sssph.sph.particles.shape_ghosts`) takes its value through the
moving-least-squares weights :math:`\theta_{gj}` of its mirror point. Row i then gains
:math:`w_{ig}(\sum_j \theta_{gj} T_j - T_i)`, and nothing takes that heat from the
particles j: with the quadrature volumes :math:`V_i` (:func:`~sssph.sph.particles.
cell_volumes`), :math:`\sum_i V_i (L T)_i = c^T T \ne 0` for an insulated shape, with
O(1) entries in the column defect c that do not shrink with refinement. And the flux
levers :math:`2 d q` sum to :math:`q |\Gamma|` only to within 6 to 20 % on a disk.

The weights are not unique: only the values of the fields that satisfy the wall
condition matter. At a wall with :math:`\partial_n T = g` (a flux or convection wall),
with t and n the tangential and inward normal coordinates at the ghost's foot point and
κ the wall's signed curvature, those are, to second order, the constants, :math:`t -
\kappa t n`, :math:`t^2`, :math:`n^2` (the even space) and :math:`g\, n`. So every such
ghost may take a change :math:`\delta_{gj}` over its interpolation particles with

.. math:: \sum_j \delta_{gj}\, \phi(x_j) = 0, \qquad \phi \in \{1,\ t - \kappa t n,\
          t^2,\ n^2\},

and its flux lever takes the change of its odd part, :math:`f_g = 2 d q + q \sum_j
\delta_{gj} n_j` (a convection lever likewise), so that every row stays exact for the
fields of the wall condition. Among those changes over the particles within 2h + 2 dx of the
mirror point, :func:`ghost_balance` takes the one of least :math:`\sum_g W_g \sum_j (1 +
\rho_{gj}^2/\Delta x^2)\, \delta_{gj}^2` (:math:`W_g = \sum_i V_i w_{ig}`, ρ the
distance to the mirror point) for which the even operator is conservative in the
volumes V,

.. math:: c_m + \sum_g W_g\, \delta_{gm} = 0 \quad \text{for every particle } m,

a sparse least-norm problem, solved once per shape and set of wall kinds. It is
solvable because c annihilates the constants exactly and, with second-order volumes,
the fields of the wall conditions to O(dx²) (with equal volumes only to O(dx), which is
why the volumes come first). Then :math:`\sum_i V_i (L T)_i` is the power of the walls
alone, for every T: the levers of the flux walls, the convection levers, and the
exchange with the ghosts of the Dirichlet walls (which keep their weights: their odd
part carries the unknown wall gradient). Last, each flux wall's levers are scaled so
that they inject exactly :math:`q |\Gamma_b|`: the scale is 1 to round-off where the
wall's ghosts are apart from the other walls' (a disk; an annulus from 60 across), and
measured within 0.5 % on an annulus at 20 and 24 across and 3.6 % on a hole 2.9 dx in
radius; a wall that meets a Dirichlet wall at a sharp corner is not scaled (the corner's
image sink takes its share by design).

The correction holds for a conductivity uniform in space (a deterministic run, the mean
of a random one); the pair conductivities of a non-uniform field are not symmetric
between a row and its ghosts' particles.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from sssph.sph.conduction import build_pattern
from sssph.sph.domain import Wall
from sssph.sph.particles import GhostLayer, Particles
from sssph.sph.shapes import Shape
from sssph.sph.smoothing import Kernel, cubic_spline

__all__ = ["GhostBalance", "ghost_balance", "balanced_ghosts", "piece_shares",
           "ghost_pieces", "exchange_shares"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class GhostBalance:
    r"""The conservative change of a shape's ghost weights (module docstring).

    Attributes
    ----------
    delta : (G',) float64
        :math:`\delta_{gj}` of each sub-ghost (0 where the ghost is not changed: beyond a
        Dirichlet wall, at a sharp corner, on the boundary itself).
    odd : (G',) float64
        :math:`\sum_j \delta_{gj} n_j` of each sub-ghost's ghost [m].
    distance : (G',) float64
        d, the ghost's distance to its wall [m].
    piece : (G',) int64
        The boundary piece of each sub-ghost's ghost (its closest).
    changed : (G',) bool
        The sub-ghosts whose ghost takes the change.
    scale : (B,) float64
        λ_b, the scale of each piece's flux levers (1 where not scaled).
    kinds : tuple of str
        The wall kind of each piece the change was computed for.
    cell_volume : float
        The kernel volume of a lattice cell [m²] (a sub-ghost's volume is θ times it).
    residual : float
        The largest column defect left, relative to the largest before.
    parent, source : (G',) int64
        The ghost and the particle of each sub-ghost of the changed layer: the given
        layer's ``n_given`` sub-ghosts first, then the particles the change adds to a
        ghost (weight 0 before the change). The other arrays are over these G'.
    n_given : int
        G, the number of sub-ghosts of the layers it applies to.
    """

    delta: FloatArray
    odd: FloatArray
    distance: FloatArray
    piece: NDArray[np.int64]
    changed: NDArray[np.bool_]
    scale: FloatArray
    kinds: tuple[str, ...]
    cell_volume: float
    residual: float
    parent: NDArray[np.int64]
    source: NDArray[np.int64]
    n_given: int

    def apply(self, ghosts: GhostLayer, walls: Mapping[str, Wall], names: tuple[str, ...],
              conductivity: float | None = None) -> GhostLayer:
        r"""The ghosts with the changed weights :math:`\theta + \delta` and the levers
        that carry the change of their odd part: :math:`f = \lambda_b (2 d q + q\, o)`
        beyond a flux wall, and beyond a convection wall
        :math:`c' = c + h o (1 - c/\bar k)/(1 + \beta + h o/\bar k)`, β = hd/k̄, with
        :math:`o = \sum_j \delta_{gj} n_j` (both exact for a linear profile that
        satisfies the wall condition). ``walls`` may hold other values than the ones the
        change was computed for (the unit walls of random inputs), not other kinds.
        """
        if ghosts.parent is None or ghosts.n != self.n_given or not np.array_equal(
                ghosts.parent, self.parent[:self.n_given]):
            raise ValueError(f"the balance is for other ghosts ({self.n_given} sub-ghosts, "
                             f"not {ghosts.n})")
        kinds = tuple(walls[n].kind == "dirichlet" for n in names)
        if kinds != tuple(k == "dirichlet" for k in self.kinds):
            raise ValueError("the balance was computed for other wall kinds")
        # every added sub-ghost takes its ghost's map (the same for all its sub-ghosts)
        rep = np.full(int(self.parent.max()) + 1, -1, np.int64)
        rep[ghosts.parent[::-1]] = np.arange(ghosts.n)[::-1]
        take = np.concatenate([np.arange(ghosts.n), rep[self.parent[self.n_given:]]])
        base = np.concatenate([ghosts.volumes, np.zeros(self.parent.size - self.n_given)])
        vol = base + self.cell_volume * self.delta
        flux = ghosts.flux[take].copy()
        robin = ghosts.robin[take].copy()
        robin_off = ghosts.robin_offset[take].copy()
        for b, name in enumerate(names):
            w = walls[name]
            on = self.changed & (self.piece == b)
            if not np.any(on):
                continue
            if w.kind == "neumann":
                q = w.ghost_map()[2]
                flux[on] = self.scale[b] * (flux[on] + q * self.odd[on])
            elif w.kind == "convection":
                if conductivity is None:
                    raise ValueError("a convection wall needs the conductivity k")
                h, k = w.heat_transfer_coefficient, float(conductivity)
                o, c = self.odd[on], robin[on]
                beta = h * self.distance[on] / k
                robin[on] = c + h * o * (1.0 - c / k) / (1.0 + beta + h * o / k)
                robin_off[on] = robin[on] * w.ambient_temperature
        return GhostLayer(ghosts.positions[take], vol, self.source, ghosts.sign[take],
                          ghosts.offset[take], flux, robin, robin_off, self.parent)


def ghost_pieces(shape: Shape, points: FloatArray) -> FloatArray:
    """(n, B) the boundary pieces each ghost position lies beyond: the piece of its
    closest boundary point (the one whose wall gives the ghost its map), or at a sharp
    convex corner (:meth:`Shape.corners`) the two pieces that meet there; zero rows for
    points inside the shape."""
    pts = np.asarray(points, np.float64).reshape(-1, 2)
    member = np.zeros((pts.shape[0], len(shape.names)))
    out = np.flatnonzero(~shape.contains(pts))
    if out.size == 0:
        return member
    _, _, piece = shape.closest(pts[out])
    c1, c2 = shape.corners(pts[out])
    corner = c1 >= 0
    member[out[~corner], piece[~corner]] = 1.0
    member[out[corner], shape.seg_piece[c1[corner]]] = 1.0
    member[out[corner], shape.seg_piece[c2[corner]]] = 1.0
    return member


def exchange_shares(member: FloatArray, dirichlet: NDArray[np.bool_]) -> FloatArray:
    """(n, B) the shares of a ghost's exchange among the walls it lies beyond
    (``member``, :func:`ghost_pieces`): its Dirichlet walls in equal parts if it has any
    (the odd part of its map is theirs), else all its walls in equal parts."""
    dmem = member * np.asarray(dirichlet, float)[None, :]
    share = np.where(dmem.sum(axis=1, keepdims=True) > 0, dmem, member)
    return np.asarray(share / np.maximum(share.sum(axis=1, keepdims=True), 1e-300))


def piece_shares(shape: Shape, points: FloatArray, tolerance: float) -> sp.csr_matrix:
    """(n, B) the share of each point's closest boundary pieces: 1 for the closest, split
    equally among the pieces within ``tolerance`` [m] of the closest distance (no
    tie-break)."""
    pts = np.asarray(points, np.float64).reshape(-1, 2)
    dist = shape.piece_distances(pts)
    near = dist <= dist.min(axis=1, keepdims=True) + tolerance
    share = near / near.sum(axis=1, keepdims=True)
    return sp.csr_matrix(share)


def ghost_balance(particles: Particles, shape: Shape, ghosts: GhostLayer,
                  walls: Mapping[str, Wall], kernel: Kernel = cubic_spline, *,
                  correction: bool = True) -> GhostBalance:
    r"""The least change of a shape's ghost weights that makes its even operator
    conservative in the particle volumes, and the flux levers' scales (module docstring).

    Parameters
    ----------
    particles : Particles
        The shape's particles, with their quadrature volumes and ``cell_volume``.
    shape : Shape
    ghosts : GhostLayer
        Their ghosts (:func:`~sssph.sph.particles.shape_ghosts`, sub-ghosts with
        ``parent``), built for wall kinds ``walls``.
    walls : mapping
        The wall of each piece (only the kinds matter).
    kernel, correction
        As the run's :func:`~sssph.sph.conduction.build_pattern`.

    Returns
    -------
    GhostBalance
    """
    import scipy.sparse.linalg as spla

    if ghosts.parent is None:
        raise ValueError("ghost_balance needs a shape's sub-ghosts (parent)")
    parent: NDArray[np.int64] = ghosts.parent
    names = shape.names
    kinds = tuple(walls[n].kind for n in names)
    dirichlet = np.array([k == "dirichlet" for k in kinds])
    dx = float(particles.spacing[0])
    cell = (float(particles.cell_volume) if particles.cell_volume is not None
            else float(particles.volumes.mean()))
    G = ghosts.n
    n_ghost = int(parent.max()) + 1 if G else 0
    gpos = np.zeros((n_ghost, 2))
    gpos[parent] = ghosts.positions[:, :2]
    foot, dist, piece = shape.closest(gpos)
    c1, c2 = shape.corners(gpos)
    corner = c1 >= 0
    # a ghost is of the even kind when its wall (both walls at a corner) is not Dirichlet
    seg_piece = np.append(shape.seg_piece, -1)          # index -1: no segment
    other = np.where(corner, seg_piece[c2], piece)
    first = np.where(corner, seg_piece[c1], piece)
    even_ghost = ~dirichlet[first] & ~dirichlet[other]
    change = even_ghost & ~corner & (dist > 1e-9 * dx)
    sub_piece = piece[parent].astype(np.int64)
    sub_dist = dist[parent]
    zeros = np.zeros(G)
    changed = change[parent]
    scale = np.ones(len(names))
    if not np.any(changed):
        return GhostBalance(zeros, zeros.copy(), sub_dist, sub_piece, changed, scale, kinds,
                            cell, 0.0, parent.copy(), ghosts.source.copy(), G)

    # the even operator with every ghost's weights (k = 1): its pairs' weights are the
    # run's (they do not depend on the ghosts' maps)
    even = GhostLayer(ghosts.positions, ghosts.volumes, ghosts.source, np.ones(G),
                      np.zeros(G), parent=parent)
    pat = build_pattern(particles, even, kernel, correction=correction)
    V = particles.volumes
    rows = pat.rows()
    assert pat.ghost is not None
    gp: NDArray[np.int64] = pat.ghost
    is_ghost = gp >= 0
    vw = V[rows] * pat.weight
    # each even wall's share of the pairs (as its wall power counts them,
    # sssph.driver.power): its ghosts' pairs (at a corner in equal parts with the other
    # wall), and the real pairs closest to it whose two ends' volumes differ (the others
    # cancel with their reverse)
    B = len(names)
    share = np.zeros((pat.nnz, B))
    share[is_ghost] = exchange_shares(ghost_pieces(shape, gpos), dirichlet)[
        parent[gp[is_ghost]]]
    real = np.flatnonzero(~is_ghost & (V[rows] != V[pat.col]))
    if real.size:
        mid = 0.5 * (particles.positions[rows[real], :2] + particles.positions[pat.col[real], :2])
        share[real] = piece_shares(shape, mid, 1e-9 * dx).toarray()
    # their sum over the even walls (one condition per column for all of them: the
    # tangential fields of one straight wall alone would be a null space its defect
    # does not annihilate exactly)
    n = particles.n
    chi = share @ (~dirichlet).astype(float)
    cdef = (np.bincount(pat.col, weights=chi * vw, minlength=n)
            - np.bincount(rows, weights=chi * vw, minlength=n))
    # W_g = Σ_i V_i w_ig (the sub-ghosts' weights sum to the ghost's: Σ_j θ_gj = 1)
    Wg = np.bincount(parent[gp[is_ghost]], weights=vw[is_ghost], minlength=n_ghost)

    # the change's support: each changed ghost's interpolation particles and every
    # particle within 2h + 2 dx of its mirror point (the defect reaches 2h beyond the
    # particles whose volumes differ from dx², up to 2 dx deep), new ones as sub-ghosts
    # of weight 0
    from scipy.spatial import cKDTree

    mirror = 2.0 * foot - gpos
    reach = float(particles.h) * kernel.support + 2.0 * dx
    todo = np.flatnonzero(change)
    near = cKDTree(particles.positions[:, :2]).query_ball_point(mirror[todo], reach)
    have = set(zip(parent.tolist(), ghosts.source.tolist()))
    extra_g, extra_j = [], []
    for g, lst in zip(todo, near):
        for j in sorted(lst):
            if (int(g), int(j)) not in have:
                extra_g.append(int(g))
                extra_j.append(int(j))
    ext_parent = np.concatenate([parent, np.asarray(extra_g, np.int64)])
    ext_source = np.concatenate([ghosts.source, np.asarray(extra_j, np.int64)])
    ext_changed = change[ext_parent]
    # the even space of each changed ghost at its foot, in units of dx
    var = np.flatnonzero(ext_changed)
    g_of = ext_parent[var]
    j_of = ext_source[var]
    nrm = (foot - gpos) / np.where(dist > 0, dist, 1.0)[:, None]
    tan = np.column_stack([-nrm[:, 1], nrm[:, 0]])
    kappa = shape.curvature(piece) * dx
    rel = (particles.positions[j_of, :2] - foot[g_of]) / dx
    t = np.einsum("ij,ij->i", rel, tan[g_of])
    nn = np.einsum("ij,ij->i", rel, nrm[g_of])
    fields = np.stack([np.ones_like(t), t - kappa[g_of] * t * nn, t * t, nn * nn])
    nf = fields.shape[0]
    ghosts_used, gmap = np.unique(g_of, return_inverse=True)
    nr = nf * ghosts_used.size
    # δ = u / √ω, least Σ ω δ² with ω = W_g (1 + ρ²/dx²), ρ the distance to the mirror
    # point: a change is cheapest where it enters most rows and where a particle's
    # cubic terms are small
    far = np.hypot(*((particles.positions[j_of, :2] - mirror[g_of]) / dx).T)
    root = np.sqrt(Wg[g_of] * (1.0 + far * far))
    A = sp.csr_matrix(
        (np.concatenate([(fields / root[None, :]).ravel(), Wg[g_of] / root]),
         (np.concatenate([(gmap[None, :] * nf + np.arange(nf)[:, None]).ravel(),
                          nr + j_of]),
          np.concatenate([np.tile(np.arange(var.size), nf), np.arange(var.size)]))),
        shape=(nr + n, var.size))
    rhs = np.concatenate([np.zeros(nr), -cdef])
    used = np.flatnonzero(np.diff(A.indptr) > 0)
    Ak = A[used].tocsr()
    rk = rhs[used]
    # the least-norm solution of the (compatible, rank-deficient: one dependency per
    # group of overlapping supports, four along a lone straight wall) system by iterated
    # Tikhonov steps u += Aᵀ (A Aᵀ + ε I)⁻¹ (b − A u), ε = 1e-14 of A Aᵀ's largest
    # diagonal entry: each step divides the error by (σ² + ε)/ε along every singular
    # direction σ and leaves the null space alone (b has no part in it); until the
    # residual is round-off or stops falling
    M = (Ak @ Ak.T).tocsc()
    eps = 1e-14 * float(M.diagonal().max())
    lu = spla.splu((M + eps * sp.identity(M.shape[0], format="csc")).tocsc())
    u = np.zeros(var.size)
    r = rk.copy()
    target = 1e-14 * max(float(np.abs(rk).max()), 1e-300)
    best, stalled = np.inf, 0
    for _ in range(100):
        u += Ak.T @ lu.solve(r)
        r = rk - Ak @ u
        now = float(np.abs(r).max())
        if now <= target:
            break
        stalled = stalled + 1 if now > 0.9 * best else 0
        if stalled >= 5:
            break
        best = min(best, now)
    delta = np.zeros(ext_parent.size)
    delta[var] = u / root
    left = cdef + np.bincount(j_of, weights=Wg[g_of] * delta[var], minlength=n)
    residual = float(np.abs(left).max() / max(np.abs(cdef).max(), 1e-300))
    odd_g = np.bincount(g_of, weights=delta[var] * nn * dx, minlength=n_ghost)
    odd = np.where(ext_changed, odd_g[ext_parent], 0.0)
    sub_piece = piece[ext_parent].astype(np.int64)
    sub_dist = dist[ext_parent]

    # the flux levers per unit q of each piece: 2d + o (changed ghosts), and at a sharp
    # corner the piece's own lever seen through the other wall's mirror
    unit = np.zeros(len(names))
    fixed = np.zeros(len(names))
    sink = np.zeros(len(names), bool)
    np.add.at(unit, piece[ghosts_used], Wg[ghosts_used] * (2.0 * dist[ghosts_used]
                                                           + odd_g[ghosts_used]))
    for kk in np.flatnonzero(corner):
        for sa, sb in ((c1[kk], c2[kk]), (c2[kk], c1[kk])):
            pa, pb = int(shape.seg_piece[sa]), int(shape.seg_piece[sb])
            if dirichlet[pb]:
                sink[pa] = True
                continue
            a, b = shape.seg_a[sa], shape.seg_b[sa]
            e = b - a
            d = abs(e[0] * (gpos[kk, 1] - a[1]) - e[1] * (gpos[kk, 0] - a[0])) / np.hypot(*e)
            fixed[pa] += Wg[kk] * 2.0 * d
    for b, k in enumerate(kinds):
        if k == "neumann" and not sink[b] and unit[b] > 0:
            scale[b] = (shape.lengths[b] - fixed[b]) / unit[b]
    return GhostBalance(delta, odd, sub_dist, sub_piece, ext_changed, scale, kinds, cell,
                        residual, ext_parent, ext_source, G)


def balanced_ghosts(particles: Particles, shape: Shape, resolution: int,
                    walls: Mapping[str, Wall], depth: float,
                    conductivity: float | None = None, source: float = 0.0,
                    kernel: Kernel = cubic_spline, *, correction: bool = True) -> GhostLayer:
    """A shape's ghosts (:func:`~sssph.sph.particles.shape_ghosts`, same arguments) with
    the conservative change of :func:`ghost_balance` applied: the ghosts a run on the
    shape uses (the driver computes the change once per case,
    :func:`sssph.driver.problem.wall_balance`)."""
    from sssph.sph.particles import shape_ghosts

    ghosts = shape_ghosts(particles, shape, resolution, walls, depth,
                          conductivity=conductivity, source=source)
    balance = ghost_balance(particles, shape, ghosts, walls, kernel, correction=correction)
    return balance.apply(ghosts, walls, shape.names, conductivity)
