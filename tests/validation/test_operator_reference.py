r"""An independent reference for the stochastic Galerkin conduction operator.

The other operator tests compare the package's backends with one another: they share
the pair pattern, the ghosts and the boundary sources with the code under test. This
module rebuilds all of it from the mathematical description with numpy/scipy only:

- the cell-centred lattice, h = smoothing_ratio * max(dx, dy);
- its own cubic B-spline (support 2h, alpha_2 = 15 / (7 pi)) and its derivative;
- its own mirror ghosts (edges: reflections of the particles within 2h of the edge;
  corners: point reflections), with their affine temperature maps T_g = s T_src + a
  (Dirichlet: s = -1, a = 2 T_w; Neumann: s = +1, a = 0) and flux levers f = 2 d q
  (corners: offset = the mean of the two compositions, f = 2 (s_y q_x d_x + s_x q_y d_y));
- its own pair list (scipy.spatial.cKDTree, 0 < r < 2h), Brookshaw factors
  F = W'(r) r / (r^2 + eta^2), eta = 0.1 h, and the tensor Laplacian correction
  sum_j V_j F_ij (x^T C_i x / r^2) x x^T = -I, F~ = F x^T (C_i + C_j)/2 x / r^2,
  w = 2 V_j |F~|;
- the *deterministic* operator (L T)_i = sum_j w_ij k_ij (T_j - T_i) + sum_ghosts w f,
  split into A T + b, for a given per-particle conductivity k;
- the Galerkin projection (G T)_beta = E[Psi_beta A(xi) sum_alpha T_alpha Psi_alpha],
  s_beta = E[Psi_beta b(xi)] (unnormalised probabilists' Hermite chaos), by a tensor
  Gauss-Hermite rule with p + 1 nodes per variable (exact: the integrands have degree
  <= 2p + 1 per variable), one deterministic operator per node.

From the package it takes only what is input, not under test: the case builder (to
build the thing under test), the per-particle conductivity terms ``problem.kappa``, the
particle positions (to match the Morton order) and the multi-indices (the order of the
chaos terms). The reference is first checked on its own (kernel normalisation,
symmetry, conservation, exactness for quadratics, exact linear steady states), so that
a bug in it shows up by itself, and then compared with ``GalerkinOperator.apply``,
``.source``, ``.rhs`` and ``problem.flux_source`` at every particle and chaos mode, for
the default (compiled), the tiled and the scipy backends.

Measured: the package and the reference agree to <= 4e-15 of the max norm in every
case (tolerance 1e-12). Limitation: on these complete lattices (every particle's
neighbourhood, ghosts included, is the same) all correction tensors C_i are equal, so
the C_i vs (C_i + C_j)/2 distinction is not exercised here.
"""

from __future__ import annotations

import functools
import itertools
import math
from dataclasses import dataclass

import numpy as np
import pytest
from numpy.polynomial import hermite_e
from scipy import integrate
from scipy.spatial import cKDTree

from sssph.driver.problem import build_problem

SIDES = ("left", "right", "bottom", "top")
#: relative tolerance (of the max norm over all particles and modes)
RTOL = 1e-12
K_MEAN = 50.0          # mean conductivity of every case [W/(m K)]


# ---------------------------------------------------------------------------- cases
@dataclass(frozen=True)
class Wall:
    """``dirichlet`` at ``value`` °C, or ``neumann`` with heat flux ``value`` W/m^2 into
    the plate (0 = insulated)."""

    kind: str
    value: float

    def override(self, side: str) -> str:
        if self.kind == "dirichlet":
            return f'boundary.{side}={{type="dirichlet", temperature={self.value!r}}}'
        return f'boundary.{side}={{type="neumann", heat_flux={self.value!r}}}'


def D(t: float) -> Wall:
    return Wall("dirichlet", float(t))


def Q(q: float) -> Wall:
    return Wall("neumann", float(q))


@dataclass(frozen=True)
class Geometry:
    size: tuple[float, float]
    resolution: int
    walls: tuple[Wall, Wall, Wall, Wall]        # left, right, bottom, top
    smoothing_ratio: float = 1.3

    def wall(self, side: str) -> Wall:
        return self.walls[SIDES.index(side)]

    def overrides(self) -> list[str]:
        lx, ly = self.size
        out = [f"domain.size=[{lx!r}, {ly!r}]", f"domain.resolution={self.resolution}",
               f"domain.smoothing_ratio={self.smoothing_ratio!r}",
               f"material.conductivity={K_MEAN!r}", "sph.artificial_diffusion=0.0",
               "sph.laplacian_correction=true"]
        return out + [w.override(s) for s, w in zip(SIDES, self.walls)]


WALLS = {
    # paper-dirichlet: hot left edge, others 20 °C
    "dirichlet": (D(100.0), D(20.0), D(20.0), D(20.0)),
    # paper-neumann: 1e5 W/m^2 into the left edge, others 20 °C
    "neumann": (Q(1.0e5), D(20.0), D(20.0), D(20.0)),
    # flux left and bottom, top insulated, right 20 °C
    "neumann-insulated": (Q(1.0e5), D(20.0), Q(3.0e4), Q(0.0)),
    # mixed: left Dirichlet, bottom flux, right insulated, top Dirichlet
    "mixed": (D(100.0), Q(0.0), Q(3.0e4), D(20.0)),
    # no Dirichlet edge at all: every row conserves (A 1 = 0)
    "all-flux": (Q(1.0e5), Q(-2.0e4), Q(3.0e4), Q(0.0)),
}

#: (geometry name) -> (size, resolution); the square one and two with dx != dy
LATTICES = {
    "square": ((0.1, 0.1), 12),
    "rect-0.08": ((0.1, 0.08), 12),     # dx = 8.33 mm, dy = 8 mm
    "rect-0.07": ((0.1, 0.07), 14),     # dx = 7.14 mm, dy = 7 mm
}

#: chaos settings: (overrides, expected P). On the square the analytic KL eigenvalues
#: lambda_4 = lambda_5 are tied and the package refuses kl_terms = 4 there, so the square
#: uses M = 5 (P = 21) and the 0.1 x 0.08 plate, where M = 4 is admissible, P = 15.
CHAOS = {
    "P1": (["conductivity.kl_terms=3", "chaos.order=0"], 1),
    "P15": (["conductivity.kl_terms=4", "chaos.order=2"], 15),
    "P21": (["conductivity.kl_terms=5", "chaos.order=2"], 21),
    "P10": (["conductivity.kl_terms=3", "chaos.order=2"], 10),
}


def geometry(lattice: str, walls: str) -> Geometry:
    size, res = LATTICES[lattice]
    return Geometry(size, res, WALLS[walls])


# ---------------------------------------------------------------------------- kernel
ALPHA_2D = 15.0 / (7.0 * math.pi)


def kernel_w(r: np.ndarray, h: float) -> np.ndarray:
    """Cubic B-spline W(r, h) in 2-D, support 2h."""
    q = np.asarray(r, np.float64) / h
    f = np.where(q < 1.0, 2.0 / 3.0 - q**2 + 0.5 * q**3,
                 np.where(q < 2.0, (2.0 - np.minimum(q, 2.0)) ** 3 / 6.0, 0.0))
    return ALPHA_2D / h**2 * f


def kernel_dw(r: np.ndarray, h: float) -> np.ndarray:
    """dW/dr."""
    q = np.asarray(r, np.float64) / h
    df = np.where(q < 1.0, -2.0 * q + 1.5 * q**2,
                  np.where(q < 2.0, -0.5 * (2.0 - np.minimum(q, 2.0)) ** 2, 0.0))
    return ALPHA_2D / h**3 * df


# ---------------------------------------------------------------------------- reference
class Reference:
    """Particles, ghosts, pairs and geometric weights of one geometry, rebuilt from the
    description; particle n = ix * ny + iy."""

    def __init__(self, g: Geometry) -> None:
        self.g = g
        lx, ly = g.size
        nx = g.resolution
        dx = lx / nx
        ny = int(round(ly / dx))
        dy = ly / ny
        self.nx, self.ny, self.dx, self.dy = nx, ny, dx, dy
        self.h = h = g.smoothing_ratio * max(dx, dy)
        ix, iy = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
        self.pos = np.column_stack([-lx / 2 + (ix.ravel() + 0.5) * dx,
                                    -ly / 2 + (iy.ravel() + 0.5) * dy])
        n = self.n = nx * ny
        self.vol = dx * dy
        support = 2.0 * h

        # --- ghosts: (position, source, sign, offset, lever)
        half = {"left": lx / 2, "right": lx / 2, "bottom": ly / 2, "top": ly / 2}
        axis = {"left": 0, "right": 0, "bottom": 1, "top": 1}
        outward = {"left": -1.0, "right": 1.0, "bottom": -1.0, "top": 1.0}

        def dist(side: str) -> np.ndarray:
            return half[side] - outward[side] * self.pos[:, axis[side]]

        def mirror(x: np.ndarray, side: str) -> np.ndarray:
            y = x.copy()
            a = axis[side]
            y[:, a] = 2.0 * outward[side] * half[side] - x[:, a]
            return y

        def edge_map(side: str) -> tuple[float, float, float]:
            w = g.wall(side)
            if w.kind == "dirichlet":
                return -1.0, 2.0 * w.value, 0.0
            return 1.0, 0.0, w.value

        gpos, gsrc, gsign, goff, gflux = [], [], [], [], []
        for side in SIDES:
            d = dist(side)
            idx = np.flatnonzero(d < support)
            s, a, q = edge_map(side)
            gpos.append(mirror(self.pos[idx], side))
            gsrc.append(idx)
            gsign.append(np.full(idx.size, s))
            goff.append(np.full(idx.size, a))
            gflux.append(2.0 * d[idx] * q)
        for xs in ("left", "right"):
            for ys in ("bottom", "top"):
                dxs, dys = dist(xs), dist(ys)
                idx = np.flatnonzero((dxs < support) & (dys < support))
                (sx, ax, qx), (sy, ay, qy) = edge_map(xs), edge_map(ys)
                gpos.append(mirror(mirror(self.pos[idx], xs), ys))
                gsrc.append(idx)
                gsign.append(np.full(idx.size, sx * sy))
                goff.append(np.full(idx.size, 0.5 * ((ax + sx * ay) + (ay + sy * ax))))
                gflux.append(2.0 * (sy * qx * dxs[idx] + sx * qy * dys[idx]))
        gsrc_a = np.concatenate(gsrc)
        # extended set: interior 0..n-1, then the ghosts
        self.ext_pos = np.vstack([self.pos] + gpos)
        self.ext_src = np.concatenate([np.arange(n), gsrc_a])
        self.ext_sign = np.concatenate([np.ones(n)] + gsign)
        self.ext_off = np.concatenate([np.zeros(n)] + goff)
        self.ext_flux = np.concatenate([np.zeros(n)] + gflux)
        self.n_ghosts = gsrc_a.size

        # --- pairs 0 < r < 2h (interior rows, extended columns)
        tree = cKDTree(self.ext_pos)
        rows, cols = [], []
        for i, nb in enumerate(tree.query_ball_point(self.pos, support * (1 + 1e-6))):
            nb = np.asarray(nb, np.int64)
            rows.append(np.full(nb.size, i))
            cols.append(nb)
        i_ = np.concatenate(rows)
        j_ = np.concatenate(cols)
        xij = self.pos[i_] - self.ext_pos[j_]
        r = np.hypot(xij[:, 0], xij[:, 1])
        # no pair may sit at the support's edge, where rounding would decide it
        assert not np.any(np.abs(r - support) < 1e-9 * support)
        keep = (r > 0.0) & (r < support)
        self.i, self.j, self.x, self.r = i_[keep], j_[keep], xij[keep], r[keep]

        # --- Brookshaw factors and the tensor correction
        eta = 0.1 * h
        F = kernel_dw(self.r, h) * self.r / (self.r**2 + eta**2)
        assert np.all(F < 0.0)
        self.F = F
        self.C = self._correction(F)
        cbar = 0.5 * (self.C[self.i] + self.C[self.ext_src[self.j]])
        quad = np.einsum("pa,pab,pb->p", self.x, cbar, self.x) / self.r**2
        self.Ft = F * quad
        self.w = 2.0 * self.vol * np.abs(self.Ft)

    def _correction(self, F: np.ndarray) -> np.ndarray:
        """C_i (N, 2, 2): sum_j V_j F_ij (x^T C x / r^2) x x^T = -I, minimum norm."""
        g = self.vol * F / self.r**2
        x, y = self.x[:, 0], self.x[:, 1]
        # unknowns (Cxx, Cxy, Cyy): x^T C x = Cxx x^2 + 2 Cxy x y + Cyy y^2
        basis = np.column_stack([x * x, 2.0 * x * y, y * y])
        comps = np.column_stack([x * x, x * y, y * y])      # equations xx, xy, yy
        M = np.zeros((self.n, 3, 3))
        for a in range(3):
            for b in range(3):
                M[:, a, b] = np.bincount(self.i, weights=g * comps[:, a] * basis[:, b],
                                         minlength=self.n)
        rhs = np.array([-1.0, 0.0, -1.0])
        C = np.empty((self.n, 2, 2))
        self.correction_condition = 0.0
        for i in range(self.n):
            sol, *_ = np.linalg.lstsq(M[i], rhs, rcond=None)
            assert np.allclose(M[i] @ sol, rhs, rtol=0, atol=1e-12)
            self.correction_condition = max(self.correction_condition, np.linalg.cond(M[i]))
            C[i] = [[sol[0], sol[1]], [sol[1], sol[2]]]
        return C

    # ------------------------------------------------------------------ operators
    def pair_k(self, k: np.ndarray, form: str) -> np.ndarray:
        kj = k[self.ext_src[self.j]]            # a ghost carries its source's k
        if form == "arithmetic":
            return 0.5 * (k[self.i] + kj)
        if form == "neighbour":
            return kj
        raise ValueError(form)

    def deterministic(self, k: np.ndarray, form: str) -> tuple[np.ndarray, np.ndarray]:
        """Dense A (N, N) and b (N,) of L T = A T + b for conductivity k (N,)."""
        c = self.w * self.pair_k(k, form)
        A = np.zeros((self.n, self.n))
        np.add.at(A, (self.i, self.ext_src[self.j]), c * self.ext_sign[self.j])
        np.add.at(A, (self.i, self.i), -c)
        b = np.bincount(self.i, weights=c * self.ext_off[self.j]
                        + self.w * self.ext_flux[self.j], minlength=self.n)
        return A, b

    def lever_source(self) -> np.ndarray:
        """sum over ghost pairs of w f (the flux part of b) [W/m^3]."""
        return np.bincount(self.i, weights=self.w * self.ext_flux[self.j], minlength=self.n)

    def on_positions(self, k: float, f: np.ndarray) -> np.ndarray:
        """sum_j w_ij k (f(x_j) - f(x_i)) for values f (N + G,) at the real positions of
        the extended set (no ghost maps)."""
        return np.bincount(self.i, weights=self.w * k * (f[self.j] - f[self.i]),
                           minlength=self.n)

    def galerkin(self, kappa: np.ndarray, multi: np.ndarray, form: str,
                 T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(G T, s), both (N, P), by Gauss-Hermite quadrature of deterministic operators."""
        M = kappa.shape[1] - 1
        multi = np.asarray(multi, np.int64)
        assert multi.ndim == 2 and multi.shape[1] == M
        P = multi.shape[0]
        p = int(multi.sum(axis=1).max()) if P else 0
        x1, w1 = hermite_e.hermegauss(p + 1)
        w1 = w1 / math.sqrt(2.0 * math.pi)
        GT = np.zeros((self.n, P))
        s = np.zeros((self.n, P))
        for node in itertools.product(range(p + 1), repeat=M):
            xi = x1[list(node)]
            wq = float(np.prod(w1[list(node)]))
            psi = np.ones(P)
            for m in range(M):
                for beta in range(P):
                    e = np.zeros(multi[beta, m] + 1)
                    e[-1] = 1.0
                    psi[beta] *= hermite_e.hermeval(xi[m], e)
            k = kappa[:, 0] + kappa[:, 1:] @ xi
            A, b = self.deterministic(k, form)
            GT += wq * np.outer(A @ (T @ psi), psi)
            s += wq * np.outer(b, psi)
        return GT, s

    # ------------------------------------------------------------------ order
    def permutation(self, positions: np.ndarray) -> np.ndarray:
        """perm such that package particle n is reference particle perm[n]."""
        lx, ly = self.g.size
        fx = (positions[:, 0] + lx / 2) / self.dx - 0.5
        fy = (positions[:, 1] + ly / 2) / self.dy - 0.5
        ix, iy = np.rint(fx).astype(np.int64), np.rint(fy).astype(np.int64)
        assert np.abs(fx - ix).max() < 1e-6 and np.abs(fy - iy).max() < 1e-6
        perm = ix * self.ny + iy
        assert positions.shape[0] == self.n
        assert np.array_equal(np.sort(perm), np.arange(self.n))
        np.testing.assert_allclose(self.pos[perm], positions, rtol=0, atol=1e-12)
        return perm


@functools.lru_cache(maxsize=None)
def reference(g: Geometry) -> Reference:
    return Reference(g)


# ---------------------------------------------------------------------------- sanity
def test_kernel_normalised_and_derivative() -> None:
    h = 0.7
    total = integrate.quad(lambda r: 2.0 * math.pi * r * float(kernel_w(r, h)), 0.0, 2 * h,
                           points=[h], epsabs=1e-14)[0]
    assert abs(total - 1.0) < 1e-12
    r = np.linspace(0.01, 2.2 * h, 300)
    eps = 1e-6
    num = (kernel_w(r + eps, h) - kernel_w(r - eps, h)) / (2 * eps)
    np.testing.assert_allclose(kernel_dw(r, h), num, rtol=0, atol=1e-7 * ALPHA_2D / h**3)
    assert kernel_w(np.array([2 * h]), h)[0] == 0.0


GEOMS = [("square", w) for w in WALLS] + [("rect-0.08", "mixed"), ("rect-0.07", "mixed"),
                                           ("rect-0.07", "all-flux")]


@pytest.mark.parametrize("lat,walls", GEOMS)
def test_reference_geometry_exact_for_quadratics(lat: str, walls: str) -> None:
    """Over the real ghost positions the corrected weights reproduce
    L(1) = L(x) = L(y) = L(xy) = 0, L(x^2) = L(y^2) = 2 k at every particle."""
    ref = reference(geometry(lat, walls))
    x, y = ref.ext_pos[:, 0], ref.ext_pos[:, 1]
    k = K_MEAN
    scale = k * ref.w.sum() / ref.n * max(ref.g.size) ** 2
    for f, want in [(np.ones_like(x), 0.0), (x, 0.0), (y, 0.0), (x * y, 0.0),
                    (x * x, 2.0 * k), (y * y, 2.0 * k), (x * x + 3 * y * y - x * y, 8.0 * k)]:
        np.testing.assert_allclose(ref.on_positions(k, f), want, rtol=0, atol=1e-11 * scale)
    # the lattice extended by the ghosts is complete: every particle has the same
    # neighbourhood, so the same tensor, diagonal; the correction system is regular
    assert ref.correction_condition < 1e3
    np.testing.assert_allclose(ref.C, np.broadcast_to(ref.C[0], ref.C.shape), rtol=1e-10,
                               atol=1e-12)
    assert abs(ref.C[0, 0, 1]) < 1e-10 * ref.C[0, 0, 0]
    counts = np.bincount(ref.i, minlength=ref.n)
    assert np.all(counts == counts[0])


def _random_k(ref: Reference, seed: int = 3) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return K_MEAN * (1.0 + 0.3 * rng.uniform(-1.0, 1.0, ref.n))


@pytest.mark.parametrize("lat,walls", GEOMS)
def test_reference_symmetric_and_conservative(lat: str, walls: str) -> None:
    """V_i A_ij = V_j A_ji (arithmetic form); A 1 = 0 without Dirichlet edges; the
    rows of A sum to minus the Dirichlet-ghost coupling otherwise."""
    g = geometry(lat, walls)
    ref = reference(g)
    k = _random_k(ref)
    A, b = ref.deterministic(k, "arithmetic")
    scale = np.abs(A).max()
    # uniform volumes: V A symmetric <=> A symmetric
    np.testing.assert_allclose(A, A.T, rtol=0, atol=1e-13 * scale)
    for form in ("arithmetic", "neighbour"):
        A, b = ref.deterministic(k, form)
        row = A.sum(axis=1)
        if all(w.kind == "neumann" for w in g.walls):
            np.testing.assert_allclose(row, 0.0, rtol=0, atol=1e-12 * scale)
            if all(w.value == 0.0 for w in g.walls):
                assert np.all(b == 0.0)
        else:
            # only rows that see an odd (Dirichlet) ghost lose their conservation
            odd = np.bincount(ref.i, weights=(ref.ext_sign[ref.j] < 0), minlength=ref.n) > 0
            np.testing.assert_allclose(row[~odd], 0.0, rtol=0, atol=1e-12 * scale)
            assert np.all(row[odd] < 0.0)


@pytest.mark.parametrize("lat", ["square", "rect-0.07"])
def test_reference_exact_linear_steady_states(lat: str) -> None:
    """Exact steady states of uniform conductivity are discrete steady states,
    A T + b = 0 at every particle: this fixes the signs of the ghost maps and levers
    (flux q into the plate: -k dT/dn = -q on the outward normal n)."""
    size, res = LATTICES[lat]
    lx, ly = size
    k = K_MEAN
    q = 1.0e5
    cases = [
        # all walls at 37 °C, T = 37
        ((D(37.0), D(37.0), D(37.0), D(37.0)), lambda x, y: 37.0 + 0 * x),
        # left/right Dirichlet, top/bottom insulated: linear in x
        ((D(100.0), D(20.0), Q(0.0), Q(0.0)), lambda x, y: 100.0 - 80.0 * (x + lx / 2) / lx),
        # flux q in on the left, out on the right (heat flux into the plate -q there)
        ((Q(q), Q(-q), Q(0.0), Q(0.0)), lambda x, y: 20.0 - q * x / k),
        # flux in at the left, right at 20 °C
        ((Q(q), D(20.0), Q(0.0), Q(0.0)), lambda x, y: 20.0 + q * (lx / 2 - x) / k),
        # flux in at the bottom, top at 50 °C, left/right insulated: linear in y
        ((Q(0.0), Q(0.0), Q(q), D(50.0)), lambda x, y: 50.0 + q * (ly / 2 - y) / k),
    ]
    for walls, field in cases:
        ref = Reference(Geometry(size, res, walls))
        T = field(ref.pos[:, 0], ref.pos[:, 1])
        for form in ("arithmetic", "neighbour"):
            A, b = ref.deterministic(np.full(ref.n, k), form)
            r = A @ T + b
            scale = np.abs(A).max() * np.abs(T).max()
            np.testing.assert_allclose(r, 0.0, rtol=0, atol=1e-12 * scale)


def test_reference_flux_power() -> None:
    """Power entering through a flux edge whose ends meet insulated or flux edges is
    exactly q l (the levers' second moment of the corrected weights is 1)."""
    q = 1.0e5
    for lat in ("square", "rect-0.07"):
        size, res = LATTICES[lat]
        ref = Reference(Geometry(size, res, (Q(q), Q(0.0), Q(0.0), Q(0.0))))
        power = ref.vol * ref.lever_source().sum()
        assert abs(power - q * size[1]) < 1e-12 * q * size[1]


def test_quadrature_projection_is_exact() -> None:
    """The Gauss-Hermite rule reproduces E[xi_k Psi_a Psi_b] for the order-2 basis of
    two variables (checked against the closed form for one pair)."""
    x1, w1 = hermite_e.hermegauss(3)
    w1 = w1 / math.sqrt(2 * math.pi)
    # E[xi He_1 He_2] = E[He_2 He_2] = 2, E[xi He_2 He_2] = 0, E[He_2^2] = 2
    he = [lambda t: 1 + 0 * t, lambda t: t, lambda t: t * t - 1]
    assert abs(np.sum(w1 * x1 * he[1](x1) * he[2](x1)) - 2.0) < 1e-13
    assert abs(np.sum(w1 * x1 * he[2](x1) * he[2](x1))) < 1e-13
    assert abs(np.sum(w1 * he[2](x1) ** 2) - 2.0) < 1e-13


# ---------------------------------------------------------------------------- comparison
COMPARE = (
    # (lattice, walls, chaos)
    [("square", w, c) for w in ("dirichlet", "neumann", "neumann-insulated", "mixed",
                                "all-flux") for c in ("P1", "P21")]
    + [("rect-0.08", w, "P15") for w in ("dirichlet", "neumann", "neumann-insulated",
                                         "mixed")]
    + [("rect-0.08", "mixed", "P1"), ("rect-0.07", "mixed", "P1"),
       ("rect-0.07", "mixed", "P10"), ("rect-0.07", "all-flux", "P10")]
)

#: max relative differences measured by the last comparisons (for the report)
MEASURED: dict[str, float] = {}


@functools.lru_cache(maxsize=None)
def _reference_result(lat: str, walls: str, chaos: str, form: str):
    g = geometry(lat, walls)
    chaos_over, P = CHAOS[chaos]
    problem = build_problem("paper-dirichlet", g.overrides() + chaos_over
                            + [f'sph.conductivity_mean="{form}"'])
    ref = reference(g)
    perm = ref.permutation(np.asarray(problem.particles.positions))
    kappa_pkg = np.asarray(problem.kappa, np.float64)
    kappa = np.empty_like(kappa_pkg)
    kappa[perm] = kappa_pkg
    multi = np.asarray(problem.multi_index, np.int64)
    assert multi.shape[0] == P and multi.shape[1] == kappa.shape[1] - 1
    rng = np.random.default_rng(20240611)
    T_pkg = 20.0 + 10.0 * rng.standard_normal((ref.n, P))
    T = np.empty_like(T_pkg)
    T[perm] = T_pkg
    GT, s = ref.galerkin(kappa, multi, form, T)
    return problem, perm, T_pkg, GT[perm], s[perm], ref.lever_source()[perm]


def _rel(got: np.ndarray, want: np.ndarray) -> float:
    scale = np.abs(want).max()
    return float(np.abs(got - want).max() / scale) if scale > 0 else float(np.abs(got).max())


def _assert_close(what: str, got: np.ndarray, want: np.ndarray, problem) -> None:
    got = np.asarray(got, np.float64)
    assert got.shape == want.shape, what
    scale = np.abs(want).max()
    err = np.abs(got - want)
    if scale == 0.0:
        assert np.all(got == 0.0), what
        return
    if err.max() > RTOL * scale:
        n, beta = np.unravel_index(np.argmax(err), err.shape)
        x, y = np.asarray(problem.particles.positions)[n]
        pytest.fail(f"{what}: max |package - reference| = {err.max():.4g} "
                    f"({err.max() / scale:.3g} of the max norm {scale:.4g}) at particle {n} "
                    f"(x = {x:.5g}, y = {y:.5g}), mode {beta}: package {got[n, beta]:.12g}, "
                    f"reference {want[n, beta]:.12g}")


@pytest.mark.parametrize("backend", ["compiled", "tiled", "scipy"])
@pytest.mark.parametrize("form", ["arithmetic", "neighbour"])
@pytest.mark.parametrize("lat,walls,chaos", COMPARE)
def test_operator_matches_reference(lat: str, walls: str, chaos: str, form: str,
                                    backend: str) -> None:
    problem0, perm, T, GT, s, lever = _reference_result(lat, walls, chaos, form)
    if backend == problem0.case.sph.operator:
        problem = problem0
    else:
        g = geometry(lat, walls)
        problem = build_problem("paper-dirichlet", g.overrides() + CHAOS[chaos][0]
                                + [f'sph.conductivity_mean="{form}"',
                                   f'sph.operator="{backend}"'])
        np.testing.assert_array_equal(problem.kappa, problem0.kappa)
    op = problem.operator
    assert op.backend == backend and op.form == form
    assert (op.n, op.P) == T.shape
    got_apply = op.apply(T.copy())
    got_source = np.asarray(op.source)
    got_rhs = op.rhs(T.copy())
    key = f"{lat}/{walls}/{chaos}/{form}/{backend}"
    MEASURED[key] = max(_rel(got_apply, GT), _rel(got_source, s))
    _assert_close(f"{key}: apply", got_apply, GT, problem)
    _assert_close(f"{key}: source", got_source, s, problem)
    _assert_close(f"{key}: rhs", got_rhs, GT + s, problem)
    # the package's flux source alone (the levers) against the reference's
    _assert_close(f"{key}: flux_source", np.asarray(problem.flux_source)[:, None],
                  lever[:, None], problem)
