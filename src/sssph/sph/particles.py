r"""Particle sets: the lattice that fills the plate and the mirrored ghost layers.

The plate [-Lx/2, Lx/2] x [-Ly/2, Ly/2] is filled with a cell-centred lattice
(particle i sits at the centre of its cell, volume dx*dy), so every edge lies half a
spacing outside the outermost particle row. Beyond each edge, ghost particles are the
mirror images of the interior particles within one kernel support (>= 2h) of it.

A ghost carries an affine image of its source particle's temperature,
T_g = a_g + s_g T_src, which is how boundary conditions enter:

- Dirichlet wall at T_w: the odd mirror :math:`T_g = 2T_w - T_{src}` (s = -1,
  a = 2 T_w), so that the wall value, half way between the two, is T_w to second order;
- Neumann wall with a heat flux q into the plate: the linear continuation
  :math:`T_g = T_{src} + 2 d\, q / k` (d the source's distance to the wall, so
  :math:`-k\,\partial T/\partial n = -q` at the wall to second order and a linear
  profile is continued exactly). It is stored as an even mirror (s = +1, a = 0) plus a
  *flux lever* :math:`f_g = k (T_g - T_{src}) = 2 d q` [W/m] that does not depend on k:
  in a pair term :math:`k_p (T_g - T_i)` the part :math:`k_p (T_g - T_{src})` is taken
  as :math:`f_g`, which makes the flux a deterministic source
  (:func:`sssph.sph.conduction.neumann_source`) of exactly the prescribed power.
- Convection wall, −k ∂T/∂n = h (T − T∞): the continuation that holds the condition
  to second order, :math:`T_g = ((1-\beta) T_{src} + 2\beta T_\infty)/(1+\beta)`,
  β = h d / k̄, stored as an even mirror plus the lever
  :math:`c_g (T_\infty - T_{src})`, :math:`c_g = 2 h d/(1 + \beta)` [W/(m K)] (``robin``,
  ``robin_offset``; :func:`sssph.sph.conduction.robin_matrix`), with the mean
  conductivity k̄ in β.

Corner ghosts (beyond two edges) are point reflections. Their temperature map is the
average of the two orders of composing the two edge maps, which is exact when both
edges agree. Their flux lever is the sum of the two edges' levers, each seen through
the other edge's mirror (the method of images): :math:`f_g = 2 (s_y q_x d_x + s_x q_y
d_y)`, so a flux edge's lever is kept across an insulated or flux edge and reversed
across a Dirichlet edge, whose odd mirror turns the flux into its image sink. This is
the reflection that keeps the extended field a solution of the heat equation; it is
the same in both orders of composition (the opposite sign at a Dirichlet corner would
be the inconsistent one, measured 4x larger corner error).
Ghosts also carry their source's conductivity (the random field is mirrored).

Examples
--------
>>> p = lattice((0.1, 0.1), 10, smoothing_ratio=1.3)
>>> p.n, p.spacing
(100, (0.01, 0.01))
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Any, Callable, Mapping

import numpy as np
from numpy.typing import NDArray

from sssph.sph.domain import Wall, box_lattice, sides, smoothing_length
from sssph.sph.shapes import Shape

__all__ = ["Particles", "GhostLayer", "lattice", "mirror_ghosts", "morton_order",
           "hilbert_order", "ORDERINGS", "shape_grid", "shape_particles",
           "shape_ghosts", "mirror_interpolation", "jittered", "extruded",
           "extruded_ghosts", "cell_volumes"]


@dataclass(frozen=True)
class Particles:
    """Fixed particles.

    Attributes
    ----------
    positions : (N, d) float64
        Coordinates [m].
    volumes : (N,) float64
        Particle volumes (areas in 2-D) [m^d].
    h : float
        Smoothing length [m].
    spacing : tuple of float
        Lattice spacing (dx, dy) [m] (nominal for non-lattice sets).
    cell_volume : float or None
        The volume of a lattice cell in the kernel sums [m^d] (V_j of the pair weights
        :math:`w_{ij} = 2 V_j |\tilde F_{ij}|`), where it differs from the particle
        volumes: a shape's particles carry the quadrature volumes of their cut cells
        (:func:`shape_particles`) but sit on a lattice of equal cells. None: the
        particle volumes are the kernel's.
    """

    positions: NDArray[np.float64]
    volumes: NDArray[np.float64]
    h: float
    spacing: tuple[float, ...]
    cell_volume: float | None = None

    @property
    def kernel_volumes(self) -> NDArray[np.float64]:
        """(N,) the volumes of the kernel sums [m^d]: ``cell_volume`` for every particle,
        or the particle volumes."""
        if self.cell_volume is None:
            return self.volumes
        return np.full(self.n, float(self.cell_volume))

    @property
    def n(self) -> int:
        """Number of particles N."""
        return int(self.positions.shape[0])

    @property
    def dim(self) -> int:
        """Spatial dimension d."""
        return int(self.positions.shape[1])

    def reordered(self, order: NDArray[np.intp]) -> "Particles":
        """The same particles in the order ``order`` (a permutation of range(N))."""
        return Particles(self.positions[order], self.volumes[order], self.h, self.spacing,
                         self.cell_volume)


@dataclass(frozen=True)
class GhostLayer:
    """Ghost particles beyond the walls, each an affine image of an interior particle.

    Attributes
    ----------
    positions : (G, d) float64
        Ghost coordinates [m].
    volumes : (G,) float64
        Volumes [m^d]: their sources' for mirror images; θ_j V for a shape's sub-ghosts
        (``parent``), so that a ghost's sub-ghosts sum to its volume.
    source : (G,) int64
        Interior particle whose mirror image each ghost is.
    sign : (G,) float64
        s_g in T_g = a_g + s_g T_src (+1 even mirror, -1 odd mirror).
    offset : (G,) float64
        a_g [°C] (2 T_w for a Dirichlet wall, 0 for a Neumann wall).
    flux : (G,) float64
        Flux lever f_g = k (T_g - a_g - s_g T_src) = 2 d q [W/m] of a ghost beyond a
        wall with heat flux q into the plate (d: the source's distance to that wall);
        0 elsewhere.
    robin : (G,) float64
        Convection coefficient c_g [W/(m K)] of a ghost beyond a convection wall: its
        lever is c_g (T∞ − T_src), c_g = 2 h d / (1 + h d / k̄) (module docstring;
        corner ghosts: the edges' coefficients seen through each other's mirror); 0
        elsewhere.
    robin_offset : (G,) float64
        c_g T∞ [W/m], the lever's constant part.
    parent : (G,) int64 or None
        For the ghosts of a shape (:func:`shape_ghosts`), stored as sub-ghosts (one per
        interpolation particle j, at the ghost's position, volume θ_j V, source j; their
        sign, offset and levers are the ghost's): the ghost each belongs to; None for
        mirror images (each ghost its own, with its source's volume).
    """

    positions: NDArray[np.float64]
    volumes: NDArray[np.float64]
    source: NDArray[np.int64]
    sign: NDArray[np.float64]
    offset: NDArray[np.float64]
    flux: NDArray[np.float64] = None  # type: ignore[assignment]  # None: no flux levers
    robin: NDArray[np.float64] = None  # type: ignore[assignment]  # None: no convection
    robin_offset: NDArray[np.float64] = None  # type: ignore[assignment]
    parent: NDArray[np.int64] | None = None

    def __post_init__(self) -> None:
        for name in ("flux", "robin", "robin_offset"):
            if getattr(self, name) is None:
                object.__setattr__(self, name, np.zeros(self.source.shape[0]))

    @property
    def n(self) -> int:
        """Number of ghosts G."""
        return int(self.positions.shape[0])

    def values(self, t_interior: NDArray[np.float64],
               conductivity: float | None = None) -> NDArray[np.float64]:
        """Ghost temperatures a_g + s_g T_src + f_g / k for interior temperatures (N,) or
        (N, P) (the offsets apply to the mean, column 0, only); ``conductivity`` k is
        needed when a ghost has a flux lever."""
        t = np.asarray(t_interior, dtype=np.float64)
        offset = self.offset
        if np.any(self.flux != 0.0):
            if conductivity is None:
                raise ValueError("ghosts beyond a flux wall need the conductivity k")
            offset = offset + self.flux / float(conductivity)
        if t.ndim == 1:
            return offset + self.sign * t[self.source]
        out = self.sign[:, None] * t[self.source]
        out[:, 0] += offset
        return out


def lattice(size: tuple[float, ...], resolution: int,
            smoothing_ratio: float = 1.3, order: str = "morton") -> Particles:
    """Cell-centred lattice on [-Lx/2, Lx/2] x [-Ly/2, Ly/2] (x [-Lz/2, Lz/2] for a box:
    ``size`` of three numbers).

    dx = Lx / resolution; the number of rows is ny = round(Ly / dx) and dy = Ly / ny
    (likewise nz, dz), so the particles tile the rectangle or box exactly;
    h = smoothing_ratio * max(dx, dy[, dz]) (:func:`~sssph.sph.domain.box_lattice`).
    Particles are ordered along a Morton (Z-order) curve so that neighbours are near
    in memory (``order``: any of :data:`ORDERINGS`; the operator's tiles of consecutive
    particles then need the fewest outside neighbours, ``benchmarks/bench_operator.py``).

    >>> p = lattice((0.1, 0.1, 0.05), 10)
    >>> p.n, p.dim, round(float(p.volumes.sum()), 12)
    (500, 3, 0.0005)
    """
    counts, spacing = box_lattice(size, resolution)
    axes = [-float(length) / 2 + (np.arange(n) + 0.5) * d
            for length, n, d in zip(size, counts, spacing)]
    grids = np.meshgrid(*axes, indexing="ij")
    pos = np.column_stack([g.ravel() for g in grids])
    vol = np.full(pos.shape[0], float(np.prod(spacing)))
    p = Particles(pos, vol, smoothing_length(smoothing_ratio, *spacing), tuple(spacing))
    return p.reordered(_ordering(pos, order))


def _quantize(positions: NDArray[np.float64], bits: int) -> NDArray[np.uint64]:
    pos = np.asarray(positions, dtype=np.float64)
    lo = pos.min(axis=0)
    span = np.maximum(pos.max(axis=0) - lo, 1e-300)
    return np.floor((pos - lo) / span * (2**bits - 1)).astype(np.uint64)


def hilbert_order(positions: NDArray[np.float64], bits: int = 16) -> NDArray[np.intp]:
    """Permutation that sorts 2-D points along a Hilbert curve (consecutive points are
    always adjacent cells, unlike Morton's jumps); other dimensions fall back to
    :func:`morton_order`.

    >>> g = np.array([[x, y] for x in range(4) for y in range(4)], float)
    >>> o = hilbert_order(g, bits=2)
    >>> bool(np.all(np.abs(np.diff(g[o], axis=0)).sum(axis=1) == 1))   # unit steps
    True
    """
    pos = np.asarray(positions, dtype=np.float64)
    if pos.ndim != 2 or pos.shape[1] != 2 or pos.shape[0] == 0:
        return morton_order(pos, bits)
    q = _quantize(pos, bits).astype(np.int64)
    x, y = q[:, 0].copy(), q[:, 1].copy()
    n = np.int64(1) << bits
    d = np.zeros(pos.shape[0], np.int64)
    s = n >> 1
    while s > 0:
        rx = (x & s) > 0
        ry = (y & s) > 0
        d += s * s * ((3 * rx.astype(np.int64)) ^ ry.astype(np.int64))
        flip = ~ry & rx
        x = np.where(flip, n - 1 - x, x)
        y = np.where(flip, n - 1 - y, y)
        swap = ~ry
        x, y = np.where(swap, y, x), np.where(swap, x, y)
        s >>= 1
    return np.argsort(d, kind="stable")


def morton_order(positions: NDArray[np.float64], bits: int = 16) -> NDArray[np.intp]:
    """Permutation that sorts points along a Morton (Z-order) space-filling curve."""
    pos = np.asarray(positions, dtype=np.float64)
    q = _quantize(pos, bits)
    code = np.zeros(pos.shape[0], dtype=np.uint64)
    d = pos.shape[1]
    for b in range(bits):
        for a in range(d):
            code |= ((q[:, a] >> np.uint64(b)) & np.uint64(1)) << np.uint64(d * b + a)
    return np.argsort(code, kind="stable")


#: Particle orderings by name (``lattice(order=...)``): space-filling curves, the plain
#: row-major lattice order, and a random permutation (a worst case, for benchmarks).
ORDERINGS = ("morton", "hilbert", "lattice", "random")


def _ordering(positions: NDArray[np.float64], order: str) -> NDArray[np.intp]:
    if order == "morton":
        return morton_order(positions)
    if order == "hilbert":
        return hilbert_order(positions)
    if order == "lattice":
        return np.arange(positions.shape[0])
    if order == "random":
        return np.random.default_rng(0).permutation(positions.shape[0])
    raise ValueError(f"unknown particle order {order!r}; allowed: {', '.join(ORDERINGS)}")


_AXIS = {"left": (0, -1.0), "right": (0, 1.0), "bottom": (1, -1.0), "top": (1, 1.0),
         "back": (2, -1.0), "front": (2, 1.0)}


def mirror_ghosts(particles: Particles, size: tuple[float, ...],
                  walls: Mapping[str, Wall], depth: float,
                  conductivity: float | None = None,
                  axes: tuple[int, ...] | None = None) -> GhostLayer:
    r"""Mirror images of the particles within ``depth`` of each wall (edge or face), and
    of each corner (2-D) or edge and corner (3-D) where two or three walls meet.

    A ghost beyond the walls :math:`w_1, \dots, w_m` (one per axis, m = 1 to d) is the
    composed reflection, with sign :math:`\prod_i s_i`, offset the mean over the m!
    orders of composing the affine maps :math:`T \mapsto a_i + s_i T`, and levers
    :math:`\sum_i 2 q_i d_i \prod_{j \ne i} s_j` (flux) and
    :math:`\sum_i c_i \prod_{j \ne i} s_j` (convection): each wall's lever seen
    through the other walls' mirrors (method of images; the module docstring's 2-D
    corner rule, which this is for m = 2).

    Parameters
    ----------
    particles : Particles
        Interior particles of the rectangle or box.
    size : (Lx, Ly) or (Lx, Ly, Lz)
        Rectangle or box centred at the origin [m].
    walls : mapping of wall name to Wall
        Wall conditions (one per name in :data:`~sssph.sph.domain.SIDES`, or
        :data:`~sssph.sph.domain.FACES` for a box), giving each ghost its affine
        temperature map.
    depth : float
        Layer depth [m]; use at least the kernel support (2h).
    conductivity : float, optional
        k̄ [W/(m K)] of the convection coefficients (needed with a convection wall).
    axes : tuple of int, optional
        The axes that have walls (default all; (2,): only ``back`` and ``front``, the
        faces of an extrusion, whose other sides are not a box's).
    """
    pos = particles.positions
    dim = len(size)
    names = sides(dim)
    axes = tuple(range(dim)) if axes is None else tuple(axes)
    half = np.array([float(x) / 2.0 for x in size])
    maps = {s: walls[s].ghost_map() for a in axes for s in names[2 * a:2 * a + 2]}
    tol = 1e-12 * max(float(size[a]) for a in axes)

    def dist(side: str) -> NDArray[np.float64]:
        axis, direction = _AXIS[side]
        return half[axis] - direction * pos[:, axis]

    def reflect(x: NDArray[np.float64], side: str) -> NDArray[np.float64]:
        axis, direction = _AXIS[side]
        y = x.copy()
        y[:, axis] = 2.0 * direction * half[axis] - x[:, axis]
        return y

    parts: dict[str, list[NDArray[Any]]] = {
        k: [] for k in ("pos", "src", "sign", "off", "flux", "rob", "rob_off")}
    for m in range(1, len(axes) + 1):
        for combo in itertools.combinations(axes, m):
            for group in itertools.product(*(names[2 * a:2 * a + 2] for a in combo)):
                near = np.ones(pos.shape[0], bool)
                for side in group:
                    near &= dist(side) < depth - tol
                idx = np.flatnonzero(near)
                x = pos[idx]
                for side in group:
                    x = reflect(x, side)
                s = [maps[side][0] for side in group]
                a = [maps[side][1] for side in group]
                # the mean over the orders of composition of the maps a_i + s_i T
                offs = []
                for perm in itertools.permutations(range(m)):
                    off, scale = 0.0, 1.0
                    for i in perm:
                        off += scale * a[i]
                        scale *= s[i]
                    offs.append(off)
                others = [float(np.prod([s[j] for j in range(m) if j != i]))
                          for i in range(m)]
                flux = np.zeros(idx.size)
                rob, rob_off = np.zeros(idx.size), np.zeros(idx.size)
                for i, side in enumerate(group):
                    d = dist(side)[idx]
                    flux = flux + others[i] * maps[side][2] * d
                    c, t_inf = _robin_coefficient(walls[side], d, conductivity)
                    rob = rob + others[i] * c
                    rob_off = rob_off + others[i] * c * t_inf
                parts["pos"].append(x)
                parts["src"].append(idx)
                parts["sign"].append(np.full(idx.size, float(np.prod(s))))
                parts["off"].append(np.full(idx.size, sum(offs) / len(offs)))
                parts["flux"].append(2.0 * flux)
                parts["rob"].append(rob)
                parts["rob_off"].append(rob_off)
    src = np.concatenate(parts["src"]).astype(np.int64)
    return GhostLayer(
        positions=np.concatenate(parts["pos"]).reshape(-1, pos.shape[1]),
        volumes=particles.volumes[src],
        source=src,
        sign=np.concatenate(parts["sign"]),
        offset=np.concatenate(parts["off"]),
        flux=np.concatenate(parts["flux"]),
        robin=np.concatenate(parts["rob"]),
        robin_offset=np.concatenate(parts["rob_off"]),
    )


# --------------------------------------------------------------------------- shapes
def shape_grid(shape: Shape, resolution: int, margin: int = 0) -> tuple[NDArray[np.float64],
                                                                          float]:
    """Centres of the square lattice cells over the shape's bounding box, widened by
    ``margin`` cells on every side: dx = width / ``resolution`` (cells of the box's
    lower-left corner at (xmin + dx/2, ymin + dx/2)). Returns (points (n, 2), dx)."""
    x0, y0, x1, y1 = shape.bounds
    dx = (x1 - x0) / int(resolution)
    nx = int(resolution)
    ny = max(1, int(np.ceil((y1 - y0) / dx - 1e-9)))
    ix = np.arange(-margin, nx + margin)
    iy = np.arange(-margin, ny + margin)
    xx, yy = np.meshgrid(x0 + (ix + 0.5) * dx, y0 + (iy + 0.5) * dx, indexing="ij")
    return np.column_stack([xx.ravel(), yy.ravel()]), float(dx)


def shape_particles(shape: Shape, resolution: int, smoothing_ratio: float = 1.3,
                    order: str = "morton") -> Particles:
    r"""The lattice cells whose centres lie inside ``shape`` (dx = width / resolution,
    h = smoothing_ratio · dx), with the quadrature volumes of :func:`cell_volumes`.

    The particles hold the shape's exact area (Σ V = |Ω|), and :math:`\sum_i V_i f(x_i)`
    is a second-order quadrature of :math:`\int_\Omega f` next to curved and slanted
    walls too, so heat content :math:`\sum_i \rho c V_i T_i`, averages and powers are
    second order. The kernel sums stay those of the complete lattice: they use the
    equal cell volume ``cell_volume`` = |Ω|/N (:attr:`Particles.kernel_volumes`; the
    Laplacian correction takes out its ratio to dx²), so the operator's rows are the
    lattice's.
    """
    grid, dx = shape_grid(shape, resolution)
    inside = shape.contains(grid)
    pos = grid[inside]
    if pos.shape[0] == 0:
        raise ValueError("no lattice cell centre lies inside the shape")
    _check_resolved(shape, grid, inside, pos, dx, resolution)
    vol = cell_volumes(shape, grid, inside, dx)
    p = Particles(pos, vol, smoothing_length(smoothing_ratio, dx, dx), (dx, dx),
                  shape.area / pos.shape[0])
    return p.reordered(_ordering(pos, order))


def cell_volumes(shape: Shape, grid: NDArray[np.float64], inside: NDArray[np.bool_],
                 dx: float) -> NDArray[np.float64]:
    r"""Quadrature volumes of the particles ``grid[inside]``: the cut cells' areas, each
    given to the particles around its centroid with weights exact for linear functions.

    A cell C that the boundary does not cut gives its area dx² to its own particle. A cut
    cell gives the exact area :math:`a_C = |C \cap \Omega|` of its part inside
    (:meth:`Shape.cell_areas`), whether its centre lies inside or not, to the particles
    around that part's centroid z: with the bilinear weights of z on the lattice square
    around it where its four corners are particles (so a cell that the boundary only
    touches keeps its area), else with the weights of a linear moving-least-squares fit
    at z, :math:`\omega_j = \psi_j\, p_j^T B^{-1} p(z)`, :math:`p = (1, x - z, y - z)`,
    :math:`B = \sum_j \psi_j p_j p_j^T`, ψ the Wendland weight over 1.5 dx (widened to
    2.1, 2.6 and 3.2 dx where fewer than 3 particles or an ill-conditioned B), so that
    :math:`\sum_j \omega_j = 1` and :math:`\sum_j \omega_j x_j = z`. Then
    :math:`\sum_i V_i = |\Omega|` to round-off and

    .. math:: \sum_i V_i f(x_i) - \int_\Omega f
              = \sum_C \Big(a_C \sum_j \omega_{Cj} f(x_j) - \int_{C\cap\Omega} f\Big)
              = \frac{\Delta x^2}{24} \int_\Omega \nabla^2 f + O(\Delta x^3):

    the midpoint rule's smooth second-order error, the cut cells adding O(dx²) each over
    a band of area O(dx). (Giving a part to the nearest particle instead moves it by
    O(dx) and adds an O(dx²) error that changes sign with the lattice's cut.) A weight
    may be negative where z lies outside the particles' hull (a part beyond the last
    row); the volumes stay positive.

    Returns
    -------
    (N,) float64 [m²], in the order of ``grid[inside]``.
    """
    from scipy.spatial import cKDTree

    grid = np.asarray(grid, np.float64)
    _, dist, _ = shape.closest(grid)
    # only cells within half a diagonal of the boundary can be cut
    cut = np.flatnonzero(dist < dx * (np.sqrt(0.5) + 1e-9))
    vol = np.full(int(inside.sum()), dx * dx)
    if cut.size == 0:
        return vol
    index = np.full(grid.shape[0], -1, np.int64)
    index[inside] = np.arange(vol.size)
    a, m = shape.cell_areas(grid[cut], dx)
    a = np.clip(a, 0.0, dx * dx)
    own = index[cut]
    vol[own[own >= 0]] = 0.0                 # a cut cell gives its part out by weights
    keep = a > 1e-14 * dx * dx
    cut, a, m = cut[keep], a[keep], m[keep]
    # the centroid lies in its cell (a tiny part's quotient may not, by round-off)
    z = np.clip(m / a[:, None], grid[cut] - 0.5 * dx, grid[cut] + 0.5 * dx)
    pos = grid[inside]
    # bilinear weights on the lattice square around z where its four corners are
    # particles (δ for a whole cell; exact for linear functions, positive)
    x0, y0 = shape.bounds[:2]
    nx = int(round((shape.bounds[2] - x0) / dx))
    ny = grid.shape[0] // nx
    u = (z - np.array([x0, y0])) / dx - 0.5
    i0 = np.floor(u + 1e-9).astype(np.int64)          # a centre on a node: that node
    f = np.clip(u - i0, 0.0, 1.0)
    f[f < 1e-9] = 0.0
    corners, weights = [], []
    for ox, oy in ((0, 0), (1, 0), (0, 1), (1, 1)):
        ix, iy = i0[:, 0] + ox, i0[:, 1] + oy
        valid = (ix >= 0) & (ix < nx) & (iy >= 0) & (iy < ny)
        k = np.where(valid, np.clip(ix, 0, nx - 1) * ny + np.clip(iy, 0, ny - 1), 0)
        corners.append(np.where(valid, index[k], -1))
        weights.append((f[:, 0] if ox else 1 - f[:, 0]) * (f[:, 1] if oy else 1 - f[:, 1]))
    corners_a, weights_a = np.array(corners).T, np.array(weights).T
    whole = np.all((corners_a >= 0) | (weights_a == 0.0), axis=1)
    for c_, w_ in zip(corners_a[whole].T, weights_a[whole].T):
        ok = w_ != 0.0
        np.add.at(vol, c_[ok], a[whole][ok] * w_[ok])
    tree = cKDTree(pos)
    todo = np.flatnonzero(~whole)
    for rho in (1.5, 2.1, 2.6, 3.2):
        if todo.size == 0:
            break
        lists = tree.query_ball_point(z[todo], rho * dx)
        cnt = np.array([len(x) for x in lists], np.int64)
        kmax = max(int(cnt.max()), 1)
        J = np.zeros((todo.size, kmax), np.int64)
        mask = np.arange(kmax)[None, :] < cnt[:, None]
        if cnt.sum():
            J[mask] = np.concatenate([np.sort(np.asarray(x, np.int64)) for x in lists
                                      if len(x)])
        rel = (pos[J] - z[todo][:, None, :]) / dx
        basis = np.stack([np.ones(rel.shape[:2]), rel[..., 0], rel[..., 1]], axis=-1)
        psi = _wendland(np.hypot(rel[..., 0], rel[..., 1]) / rho) * mask
        B = np.einsum("gk,gka,gkb->gab", psi, basis, basis)
        good = cnt >= 3
        cond = np.full(todo.size, np.inf)
        if np.any(good):
            cond[good] = np.linalg.cond(B[good])
        good &= cond < 1e8
        if np.any(good):
            c = np.linalg.solve(B[good], np.broadcast_to(np.eye(3)[0], (int(good.sum()), 3))
                                [..., None])[..., 0]
            w = psi[good] * np.einsum("gka,ga->gk", basis[good], c)
            np.add.at(vol, J[good][mask[good]], (a[todo[good]][:, None] * w)[mask[good]])
        todo = todo[~good]
    if todo.size:
        c0 = int(cut[todo[0]])
        raise ValueError(f"the part of the cell at ({grid[c0, 0]:.4g}, {grid[c0, 1]:.4g}) m "
                         f"inside the shape has too few particles within 3.2 dx")
    if np.any(vol <= 0.0):
        i0 = int(np.argmin(vol))
        raise ValueError(f"the quadrature volume of the particle at ({pos[i0, 0]:.4g}, "
                         f"{pos[i0, 1]:.4g}) m is not positive")
    return vol


def _check_resolved(shape: Shape, grid: NDArray[np.float64], inside: NDArray[np.bool_],
                    pos: NDArray[np.float64], dx: float, resolution: int) -> None:
    """Every point of the shape lies within 1.5 dx of a particle (checked at four points
    per cell in the cells within two of the boundary, where a part narrower than the
    lattice leaves no particle); else a ValueError says where."""
    from scipy import ndimage
    from scipy.spatial import cKDTree

    nx = int(resolution)
    mask = inside.reshape(nx, -1)
    band = ndimage.binary_dilation(~mask, np.ones((5, 5), bool), border_value=1)
    cells = grid[band.ravel()]
    if cells.size == 0:
        return
    q = np.array([[-0.25, -0.25], [-0.25, 0.25], [0.25, -0.25], [0.25, 0.25]]) * dx
    pts = (cells[:, None, :] + q[None, :, :]).reshape(-1, 2)
    pts = pts[shape.contains(pts)]
    if pts.size == 0:
        return
    far, _ = cKDTree(pos).query(pts, k=1)
    if np.any(far > 1.5 * dx):
        k = int(np.argmax(far))
        raise ValueError(f"the shape is narrower than the lattice resolves near "
                         f"({pts[k, 0]:.4g}, {pts[k, 1]:.4g}) m: no particle within "
                         f"{far[k] / dx:.1f} dx of it (dx = {dx:.3g} m)")


def extruded(particles: Particles, thickness: float, layers: int,
             smoothing_ratio: float = 1.3, order: str = "morton"
             ) -> tuple[Particles, NDArray[np.int64]]:
    r"""A 2-D particle set extruded along z over [−t/2, t/2] in ``layers`` layers.

    Particle (i, l) sits at :math:`(x_i, y_i, -t/2 + (l + 1/2) d_z)`,
    :math:`d_z = t / n_z`, with volume :math:`V_i d_z`; h = smoothing_ratio ·
    max(dx, dy, dz). Returns the particles (ordered by ``order``) and the (N₂, n_z) map
    of (i, l) to their index.
    """
    n2, nz = particles.n, int(layers)
    dz = float(thickness) / nz
    z = -float(thickness) / 2 + (np.arange(nz) + 0.5) * dz
    pos = np.column_stack([np.repeat(particles.positions, nz, axis=0), np.tile(z, n2)])
    vol = np.repeat(particles.volumes, nz) * dz
    spacing = (*particles.spacing[:2], dz)
    cell = None if particles.cell_volume is None else float(particles.cell_volume) * dz
    out = Particles(pos, vol, smoothing_length(smoothing_ratio, *spacing), spacing, cell)
    perm = _ordering(pos, order)
    where = np.empty(perm.size, np.int64)
    where[perm] = np.arange(perm.size)
    return out.reordered(perm), where.reshape(n2, nz)


def extruded_ghosts(ghosts: GhostLayer, where: NDArray[np.int64], particles: Particles,
                    thickness: float, walls: Mapping[str, Wall], depth: float,
                    conductivity: float | None = None) -> GhostLayer:
    r"""The ghosts of an extruded shape: the 2-D shape's ghosts repeated in every layer,
    the mirror images across the faces ``back`` (z = −t/2) and ``front`` (z = +t/2),
    and the 2-D ghosts mirrored across those faces (the edges where the two meet).

    A 2-D (sub-)ghost :math:`T_g = a_g + s_g T_j` of layer l becomes the 3-D one of
    source (j, l) with volume :math:`\theta V d_z`; a face's ghosts are
    :func:`mirror_ghosts`'s (:math:`T = a_z + s_z T_{src}` and the lever
    :math:`2 d q_z`); a 2-D ghost seen across a face has the sign :math:`s_g s_z`, the
    offset :math:`((a_z + s_z a_g) + (a_g + s_g a_z))/2` (the mean of the two orders of
    composition, as at the rectangle's corners) and each lever seen through the other
    mirror (:math:`s_z f_g + s_g\, 2 d q_z`; convection likewise).

    Parameters
    ----------
    ghosts : GhostLayer
        The 2-D shape's ghosts (:func:`shape_ghosts`, sub-ghosts with ``parent``).
    where : (N₂, n_z) int64
        :func:`extruded`'s map of (2-D particle, layer) to the 3-D particle.
    particles : Particles
        The 3-D particles (:func:`extruded`).
    thickness : float
        t [m].
    walls : mapping
        The ``back`` and ``front`` faces' :class:`Wall`.
    depth : float
        Layer depth [m] (the kernel support 2h).
    conductivity : float, optional
        k̄ [W/(m K)] of a convection face's coefficient.
    """
    nz = where.shape[1]
    dz = float(thickness) / nz
    half = float(thickness) / 2
    z = -half + (np.arange(nz) + 0.5) * dz
    g2 = ghosts.n
    parent = ghosts.parent if ghosts.parent is not None else np.arange(g2)
    n_parent = int(parent.max()) + 1 if g2 else 0
    faces = mirror_ghosts(particles, (0.0, 0.0, float(thickness)), walls, depth,
                          conductivity, axes=(2,))
    parts: dict[str, list[NDArray[Any]]] = {k: [] for k in (
        "pos", "vol", "src", "sign", "off", "flux", "rob", "rob_off", "parent")}

    def add(pos: Any, vol: Any, src: Any, sign: Any, off: Any, flux: Any, rob: Any,
            rob_off: Any, par: Any) -> None:
        for k, v in zip(parts, (pos, vol, src, sign, off, flux, rob, rob_off, par)):
            parts[k].append(np.asarray(v))

    for layer in range(nz):
        add(np.column_stack([ghosts.positions, np.full(g2, z[layer])]),
            ghosts.volumes * dz, where[ghosts.source, layer], ghosts.sign, ghosts.offset,
            ghosts.flux, ghosts.robin, ghosts.robin_offset, parent + layer * n_parent)
    next_parent = nz * n_parent
    add(faces.positions, faces.volumes, faces.source, faces.sign, faces.offset, faces.flux,
        faces.robin, faces.robin_offset, next_parent + np.arange(faces.n))
    next_parent += faces.n
    for name, direction in (("back", -1.0), ("front", 1.0)):
        s_z, a_z, q_z = walls[name].ghost_map()
        for layer in range(nz):
            d = half - direction * z[layer]
            if not d < depth - 1e-12 * thickness:     # as mirror_ghosts' rows
                continue
            c_z, t_z = _robin_coefficient(walls[name], np.array([d]), conductivity)
            add(np.column_stack([ghosts.positions, np.full(g2, 2 * direction * half
                                                           - z[layer])]),
                ghosts.volumes * dz, where[ghosts.source, layer], ghosts.sign * s_z,
                0.5 * ((a_z + s_z * ghosts.offset) + (ghosts.offset + ghosts.sign * a_z)),
                s_z * ghosts.flux + ghosts.sign * 2.0 * q_z * d,
                s_z * ghosts.robin + ghosts.sign * c_z[0],
                s_z * ghosts.robin_offset + ghosts.sign * c_z[0] * t_z,
                parent + next_parent)
            next_parent += n_parent
    cat = {k: np.concatenate(v) if v else np.zeros(0) for k, v in parts.items()}
    return GhostLayer(cat["pos"].reshape(-1, 3), cat["vol"], cat["src"].astype(np.int64),
                      cat["sign"], cat["off"], cat["flux"], cat["rob"], cat["rob_off"],
                      cat["parent"].astype(np.int64))


def _robin_coefficient(wall: Wall, d: NDArray[np.float64], conductivity: float | None
                       ) -> tuple[NDArray[np.float64], float]:
    """c = 2 h d / (1 + h d / k̄) of ghosts at distance d beyond a convection ``wall``
    (zeros for another kind), and its T∞."""
    if wall.kind != "convection":
        return np.zeros(d.size), 0.0
    if conductivity is None:
        raise ValueError("a convection wall needs the conductivity k")
    h = wall.heat_transfer_coefficient
    return 2.0 * h * d / (1.0 + h * d / float(conductivity)), wall.ambient_temperature


def jittered(particles: Particles, jitter: float, seed: int = 0,
             inside: Callable[[NDArray[np.float64]], NDArray[np.bool_]] | None = None
             ) -> Particles:
    """The particles displaced by independent uniform offsets in
    [−jitter·dx, jitter·dx] per coordinate (``numpy.random.default_rng(seed)``), in the
    particles' own order; a particle that would leave the shape (``inside``: a function
    of points giving True inside) keeps its place. Volumes and h are unchanged."""
    if jitter <= 0.0:
        return particles
    rng = np.random.default_rng(seed)
    dx = np.asarray(particles.spacing, np.float64)
    step = rng.uniform(-jitter, jitter, particles.positions.shape) * dx[None, :]
    pos = particles.positions + step
    if inside is not None:
        out = ~np.asarray(inside(pos), bool)
        pos[out] = particles.positions[out]
    return Particles(pos, particles.volumes, particles.h, particles.spacing,
                     particles.cell_volume)


def _wendland(q: NDArray[np.float64]) -> NDArray[np.float64]:
    """Wendland C2 weight (1 − q)⁴ (1 + 4q) for q < 1, else 0."""
    q = np.clip(q, 0.0, 1.0)
    return np.asarray((1.0 - q) ** 4 * (1.0 + 4.0 * q))


def mirror_interpolation(particles: Particles, points: NDArray[np.float64],
                         radii: tuple[float, ...] = (2.1, 2.6, 3.2)
                         ) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.float64],
                                    NDArray[np.bool_]]:
    r"""Quadratic moving-least-squares weights of ``points`` on the particles.

    For each point m the weights :math:`\theta_j = w_j\, p_j^T A^{-1} p(m)`,
    :math:`A = \sum_j w_j p_j p_j^T`, with :math:`p = (1, u, v, u^2, uv, v^2)` in
    coordinates scaled by dx around m and the Wendland C2 weight over a radius of
    2.1 dx (widened to 2.6 and 3.2 dx where fewer than 9 particles or an ill-conditioned
    A). Then :math:`\sum_j \theta_j f(x_j) = f(m)` for every quadratic f. The weights may
    be negative.

    Returns
    -------
    point, particle : (nnz,) int64
        Which point and which particle each weight belongs to.
    theta : (nnz,) float64
    ok : (len(points),) bool
        False where no radius gave a well-posed fit (the point has too few particles
        around it).
    """
    from scipy.spatial import cKDTree

    pts = np.asarray(points, np.float64)
    dx = float(particles.spacing[0])
    tree = cKDTree(particles.positions)
    todo = np.arange(pts.shape[0])
    out_p, out_j, out_t = [], [], []
    ok = np.zeros(pts.shape[0], bool)
    for rad in radii:
        if todo.size == 0:
            break
        rho = rad * dx
        lists = tree.query_ball_point(pts[todo], rho)
        cnt = np.array([len(x) for x in lists], np.int64)
        kmax = max(int(cnt.max()), 1) if cnt.size else 1
        J = np.zeros((todo.size, kmax), np.int64)
        mask = np.arange(kmax)[None, :] < cnt[:, None]
        if cnt.sum():
            J[mask] = np.concatenate([np.asarray(x, np.int64) for x in lists if len(x)])
        rel = (particles.positions[J] - pts[todo][:, None, :]) / dx
        u, v = rel[..., 0], rel[..., 1]
        basis = np.stack([np.ones_like(u), u, v, u * u, u * v, v * v], axis=-1)
        w = _wendland(np.hypot(u, v) * dx / rho) * mask
        A = np.einsum("gk,gka,gkb->gab", w, basis, basis)
        good = cnt >= 9
        cond = np.full(todo.size, np.inf)
        if np.any(good):
            cond[good] = np.linalg.cond(A[good])
        good &= cond < 1e9
        if np.any(good):
            c = np.linalg.solve(A[good], np.broadcast_to(np.eye(6)[0], (int(good.sum()), 6))
                                [..., None])[..., 0]
            theta = w[good] * np.einsum("gka,ga->gk", basis[good], c)
            keep = mask[good] & (np.abs(theta) > 1e-14)
            out_p.append(np.broadcast_to(todo[good][:, None], keep.shape)[keep])
            out_j.append(J[good][keep])
            out_t.append(theta[keep])
            ok[todo[good]] = True
        todo = todo[~good]
    if not out_p:
        return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0), ok
    return (np.concatenate(out_p).astype(np.int64), np.concatenate(out_j).astype(np.int64),
            np.concatenate(out_t), ok)


def shape_ghosts(particles: Particles, shape: Shape, resolution: int,
                 walls: Mapping[str, Wall], depth: float,
                 conductivity: float | None = None, source: float = 0.0) -> GhostLayer:
    r"""Ghosts of a shape: the lattice continued outside it within ``depth`` of the
    boundary, each valued through its mirror point across the closest boundary point.

    A ghost g at distance d outside, with closest boundary point y (on piece b), has the
    mirror point :math:`m = 2y - x_g` at the same distance inside, and the quadratic MLS
    value :math:`T(m) = \sum_j \theta_{gj} T_j` (:func:`mirror_interpolation`). Its value
    is then that of the rectangle's ghosts with T(m) for the source's temperature
    (even plus the lever 2dq for a flux; even plus the convection lever; odd for
    Dirichlet, corrected for the wall's curvature κ (:meth:`Shape.curvature`) and a
    uniform heat source s: at a wall of constant temperature
    :math:`\partial_{nn} T = -\kappa\, \partial_n T - s/k`, so
    :math:`T_g = T_w (2 + \kappa d) - (1 + \kappa d)\, T(m) - d^2 s/k` to O(d³) where
    the plain mirror :math:`2T_w - T(m)` is off by :math:`d^2 \partial_{nn} T`):
    :math:`T_g = a_g + s_g \sum_j \theta_{gj} T_j`, affine in the particles.

    The ghost is stored as sub-ghosts at its position, one per j, with the volume
    :math:`\theta_{gj} V` and source j, so that a pair i–g sums to
    :math:`w_{ig}(\sum_j \theta_{gj} (s T_j) + a - T_i)` with the pair conductivity of
    each (i, j): the ghost's conductivity is the same interpolation of the field. A
    mirror point outside the shape, or one with too few particles around it, means the
    shape is thinner there than the lattice resolves: a ValueError names the place.
    """
    pos = particles.positions
    dx = float(particles.spacing[0])
    margin = int(np.ceil(depth / dx)) + 1
    grid, gdx = shape_grid(shape, resolution, margin)
    if abs(gdx - dx) > 1e-9 * dx:
        raise ValueError(f"resolution {resolution} gives dx = {gdx:.6g} m, the particles "
                         f"have dx = {dx:.6g} m")
    out = ~shape.contains(grid)
    foot, dist, piece = shape.closest(grid)
    cand = out & (dist < depth)
    grid, foot, dist, piece = grid[cand], foot[cand], dist[cand], piece[cand]
    from scipy.spatial import cKDTree
    near = cKDTree(pos).query(grid, k=1, distance_upper_bound=depth)[0] < depth
    grid, foot, dist, piece = grid[near], foot[near], dist[near], piece[near]
    mirror = 2.0 * foot - grid
    # a ghost cell centred on the boundary itself (d = 0) is its own mirror point
    inside = shape.contains(mirror) | (dist < 1e-9 * dx)
    # every boundary point needs ghosts beyond it (a hole or slit narrower than the
    # lattice has no cell centre outside the shape there, and its wall would be lost)
    samples, spiece = shape.sample(dx)
    if grid.shape[0] == 0:
        gap = np.full(samples.shape[0], np.inf)
    else:
        gap = cKDTree(grid).query(samples, k=1)[0]
    if np.any(gap > 1.5 * dx):
        k = int(np.argmax(gap))
        raise ValueError(f"boundary {shape.names[int(spiece[k])]!r} near "
                         f"({samples[k, 0]:.4g}, {samples[k, 1]:.4g}) m has no lattice cell "
                         f"outside the shape within 1.5 dx (dx = {dx:.3g} m): a hole or slit "
                         f"there is narrower than the lattice resolves")
    gi, pj, theta, ok = mirror_interpolation(particles, mirror)
    bad = ~(inside & ok)
    if np.any(bad):
        k = int(np.flatnonzero(bad)[0])
        raise ValueError(f"the shape is thinner than the lattice resolves near "
                         f"({foot[k, 0]:.4g}, {foot[k, 1]:.4g}) m (boundary "
                         f"{shape.names[int(piece[k])]!r}): a ghost's mirror point has too "
                         f"few particles around it")
    vol = (float(particles.cell_volume) if particles.cell_volume is not None
           else float(particles.volumes.mean()))
    # per ghost: the affine map of the wall beyond it, or at a sharp convex corner the
    # composition of both edges' maps (the rectangle's corner rule, method of images)
    G = grid.shape[0]
    g_sign, g_off, g_flux = np.empty(G), np.zeros(G), np.zeros(G)
    g_rob, g_rob_off = np.zeros(G), np.zeros(G)

    def edge_map(name: str, d: NDArray[np.float64], kappa: NDArray[np.float64] | float = 0.0
                 ) -> tuple[Any, Any, NDArray[np.float64], NDArray[np.float64], float]:
        w = walls[name]
        s_, a_, q_ = w.ghost_map()
        if w.kind == "dirichlet":
            # the odd mirror corrected for the wall's curvature: T_nn = −κ T_n at a wall
            # of constant temperature, so T_g = T_w (2 + κd) − (1 + κd) T(m) to O(d³)
            # (κd clipped to ±0.5 for walls curved on the scale of the ghost layer)
            kd = np.clip(np.asarray(kappa) * d, -0.5, 0.5)
            s_, a_ = s_ * (1.0 + kd), a_ * (1.0 + 0.5 * kd)
            if source != 0.0:
                if conductivity is None:
                    raise ValueError("a heat source next to a Dirichlet wall needs the "
                                     "conductivity k")
                a_ = a_ - d * d * float(source) / float(conductivity)
        c = np.zeros(d.size)
        if w.kind == "convection":
            if conductivity is None:
                raise ValueError("a convection wall needs the conductivity k")
            h = w.heat_transfer_coefficient
            c = 2.0 * h * d / (1.0 + h * d / float(conductivity))
        return s_, a_, 2.0 * q_ * d, c, w.ambient_temperature

    kappa = shape.curvature(piece)
    for b, name in enumerate(shape.names):
        on = piece == b
        if np.any(on):
            s_, a_, f_, c_, tinf = edge_map(name, dist[on], kappa[on])
            g_sign[on], g_off[on], g_flux[on] = s_, a_, f_
            g_rob[on], g_rob_off[on] = c_, c_ * tinf
    c1, c2 = shape.corners(grid)
    for kk in np.flatnonzero(c1 >= 0):
        k = int(kk)
        (s1, a1, f1, r1, t1), (s2, a2, f2, r2, t2) = (
            edge_map(shape.names[int(shape.seg_piece[sg])],
                     np.array([_line_distance(grid[k], shape.seg_a[sg], shape.seg_b[sg])]))
            for sg in (c1[k], c2[k]))
        s1, a1, s2, a2 = (float(np.ravel(x)[0]) for x in (s1, a1, s2, a2))
        g_sign[k] = s1 * s2
        g_off[k] = 0.5 * ((a1 + s1 * a2) + (a2 + s2 * a1))
        g_flux[k] = float(s2 * f1[0] + s1 * f2[0])
        g_rob[k] = float(s2 * r1[0] + s1 * r2[0])
        g_rob_off[k] = float(s2 * r1[0] * t1 + s1 * r2[0] * t2)
    sign, offset, flux = g_sign[gi], g_off[gi], g_flux[gi]
    rob, rob_off = g_rob[gi], g_rob_off[gi]
    return GhostLayer(positions=grid[gi], volumes=vol * theta, source=pj, sign=sign,
                      offset=offset, flux=flux, robin=rob, robin_offset=rob_off, parent=gi)


def _line_distance(x: NDArray[np.float64], a: NDArray[np.float64],
                   b: NDArray[np.float64]) -> float:
    """Distance of the point x to the line through a and b [m]."""
    e = b - a
    return float(abs(e[0] * (x[1] - a[1]) - e[1] * (x[0] - a[0])) / np.hypot(*e))


