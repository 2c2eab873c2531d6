"""Shapes (issue 14): disks, annuli and a plate with a hole against exact solutions and an
independent finite-element solution, at every particle (the ones next to the wall
included), with orders from log-log fits over three resolutions.

The spatial operator is tested on its own: steady states by a sparse solve of
L T + b + s = 0, transients by the exact exponential of the semi-discrete system
(``scipy.sparse.linalg.expm_multiply``), so no time-stepping error enters. The references
are Bessel series (``scipy.special``), the logarithmic profile of an annulus, and a P2
finite-element solution by scikit-fem on a refined gmsh mesh of the plate.
"""

import numpy as np
import pytest
from case_files import assert_fused_matches_reference
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.special import j0, j1, jn_zeros

from sssph.sph.balance import balanced_ghosts
from sssph.sph.conduction import build_pattern, laplacian_matrix, neumann_source
from sssph.sph.domain import Wall
from sssph.sph.particles import mirror_interpolation, shape_ghosts, shape_particles
from sssph.sph.shapes import annulus, disk, polygon

K, RHO_C = 50.0, 3.85e6
R = 0.05


def _operator(shape, resolution, walls, smoothing_ratio=1.3, source=0.0):
    """The run's operator on a shape: its particles with their quadrature volumes and the
    ghosts with the conservative change of their weights (sssph.sph.balance)."""
    p = shape_particles(shape, resolution, smoothing_ratio)
    g = balanced_ghosts(p, shape, resolution, walls, 2 * p.h * (1 + 1e-9), conductivity=K,
                        source=source)
    pat = build_pattern(p, g)
    L, b = laplacian_matrix(pat, np.full(pat.nnz, K))
    return p, L, b + neumann_source(pat)


def _steady(shape, resolution, walls, source=0.0):
    p, L, b = _operator(shape, resolution, walls, source=source)
    return p, spla.spsolve(L.tocsc(), -(b + source))


def _transient(shape, resolution, walls, t, t0):
    p, L, b = _operator(shape, resolution, walls)
    n = p.n
    A = sp.bmat([[L / RHO_C, (b / RHO_C)[:, None]], [None, sp.csr_matrix((1, 1))]]).tocsc()
    y = spla.expm_multiply(t * A, np.concatenate([np.full(n, t0), [1.0]]))[:n]
    return p, y


def _orders(res, errors):
    return -np.polyfit(np.log(res), np.log(errors), 1)[0]


def _norms(err):
    return float(np.sqrt(np.mean(err ** 2))), float(np.abs(err).max())


RES = (20, 40, 80)


def test_shapes_know_their_area_lengths_and_inside():
    a = annulus(0.05, 0.02, center=(0.01, -0.02))
    assert a.area == pytest.approx(np.pi * (0.05 ** 2 - 0.02 ** 2), rel=1e-14)
    np.testing.assert_allclose(a.lengths, [2 * np.pi * 0.02, 2 * np.pi * 0.05], rtol=1e-14)
    p = polygon([[0, 0], [2, 0], [2, 1], [0, 1]],
                holes=[{"center": [0.5, 0.5], "radius": 0.25},
                       {"vertices": [[1.2, 0.2], [1.8, 0.2], [1.5, 0.8]]}])
    assert p.area == pytest.approx(2 - np.pi / 16 - 0.18, rel=1e-14)
    assert p.names == ("edge0", "edge1", "edge2", "edge3", "hole0", "hole1")
    inside = p.contains(np.array([[0.5, 0.5], [0.1, 0.1], [1.5, 0.4], [1.5, 0.9], [3, 0]]))
    assert inside.tolist() == [False, True, False, True, False]
    foot, dist, piece = p.closest(np.array([[0.5, 0.9], [1.9, 0.5]]))
    np.testing.assert_allclose(dist, [0.1, 0.1], rtol=1e-12)
    assert [p.names[k] for k in piece] == ["edge2", "edge1"]


@pytest.mark.parametrize("shape", [disk(R), annulus(R, 0.02),
                                   polygon([[0, 0], [0.1, 0], [0.05, 0.08]])])
def test_particles_hold_the_exact_area_and_mirror_weights_reproduce_quadratics(shape):
    p = shape_particles(shape, 30)
    assert p.volumes.sum() == pytest.approx(shape.area, rel=1e-13)
    rng = np.random.default_rng(0)
    lo, hi = np.array(shape.bounds[:2]), np.array(shape.bounds[2:])
    pts = lo + (hi - lo) * rng.random((400, 2))
    pts = pts[shape.contains(pts) & (shape.closest(pts)[1] > 0.5 * p.spacing[0])]
    gi, pj, theta, ok = mirror_interpolation(p, pts)
    assert ok.all()
    monomials = (lambda x, y: np.ones_like(x), lambda x, y: x, lambda x, y: y,
                 lambda x, y: x * x, lambda x, y: x * y, lambda x, y: y * y)
    for f in monomials:
        got = np.bincount(gi, weights=theta * f(*p.positions[pj].T), minlength=pts.shape[0])
        np.testing.assert_allclose(got, f(*pts.T), atol=1e-13)


def test_disk_dirichlet_steady_heated_disk_is_second_order_at_every_particle():
    """−k∇²T = s in a disk with T = T_w on the wall: T = T_w + s (R² − r²)/(4k)."""
    s, tw = 1e6, 20.0
    rms, mx = [], []
    for res in RES:
        p, T = _steady(disk(R), res, {"outer": Wall.dirichlet(tw)}, s)
        r = np.hypot(*p.positions.T)
        e = T - (tw + s * (R ** 2 - r ** 2) / (4 * K))
        rms.append(_norms(e)[0])
        mx.append(_norms(e)[1])
    # measured 0.0466, 0.0125, 0.00246 (rms) and 0.0898, 0.0234, 0.00510 K (max)
    assert _orders(RES, rms) >= 1.8 and _orders(RES, mx) >= 1.5, (rms, mx)
    assert mx[-1] < 0.01


def test_disk_dirichlet_transient_against_the_bessel_series():
    """A disk at T0 with its wall held at T_w from t = 0:
    T = T_w + (T0 − T_w) Σ 2 J0(λ_n r/R) / (λ_n J1(λ_n)) exp(−λ_n² a t / R²)."""
    t0, tw, t = 20.0, 100.0, 30.0
    lam = jn_zeros(0, 200)
    a = K / RHO_C
    rms, mx = [], []
    for res in RES:
        p, T = _transient(disk(R), res, {"outer": Wall.dirichlet(tw)}, t, t0)
        r = np.hypot(*p.positions.T) / R
        ser = (2 * j0(np.outer(r, lam)) / (lam * j1(lam)) * np.exp(-lam ** 2 * a * t / R ** 2))
        e = T - (tw + (t0 - tw) * ser.sum(axis=1))
        rms.append(_norms(e)[0])
        mx.append(_norms(e)[1])
    assert _orders(RES, rms) >= 1.8 and _orders(RES, mx) >= 1.5, (rms, mx)


def test_annulus_with_two_dirichlet_walls_gives_the_logarithmic_profile():
    ri, ti, to = 0.02, 150.0, 20.0
    rms, mx = [], []
    for res in RES:
        p, T = _steady(annulus(R, ri), res, {"inner": Wall.dirichlet(ti),
                                              "outer": Wall.dirichlet(to)})
        r = np.hypot(*p.positions.T)
        e = T - (ti + (to - ti) * np.log(r / ri) / np.log(R / ri))
        rms.append(_norms(e)[0])
        mx.append(_norms(e)[1])
    assert _orders(RES, rms) >= 1.8 and _orders(RES, mx) >= 1.5, (rms, mx)


def test_disk_heated_by_a_uniform_flux_against_the_bessel_series():
    """T = T0 + 2qt/(ρcR) + (qR/k) [r²/(2R²) − 1/4 − Σ 2 J0(λ_n r/R)/(λ_n² J0(λ_n))
    exp(−λ_n² a t/R²)], λ_n the roots of J1 (Carslaw & Jaeger 7.8)."""
    q, t0, t = 1e5, 20.0, 30.0
    lam = jn_zeros(1, 400)
    a = K / RHO_C
    rms, mx = [], []
    for res in RES:
        p, T = _transient(disk(R), res, {"outer": Wall.neumann(q)}, t, t0)
        x = np.hypot(*p.positions.T) / R
        ser = np.sum(2 * j0(np.outer(x, lam)) / (lam ** 2 * j0(lam))
                     * np.exp(-lam ** 2 * a * t / R ** 2), axis=1)
        exact = t0 + 2 * q * t / (RHO_C * R) + q * R / K * (x ** 2 / 2 - 0.25 - ser)
        e = T - exact
        rms.append(_norms(e)[0])
        mx.append(_norms(e)[1])
    # measured max 0.205, 0.0528, 0.0134 K (rms 0.0910, 0.0239, 0.0061) on a rise of
    # 31 K (before the conservative walls, issue 26: 0.219, 0.0550, 0.0146; rms 0.125,
    # 0.0309, 0.0091); the heat balance: tests/validation/test_heat_balance.py
    assert _orders(RES, rms) >= 1.8 and _orders(RES, mx) >= 1.8, (rms, mx)
    assert mx[-1] < 0.015, mx


@pytest.fixture(scope="module")
def fem_plate():
    """P2 solution of −k∇²T = s on the plate with a round hole: T = 100 on x = −0.05,
    20 on x = +0.05, insulated top, bottom and hole (scikit-fem on the committed gmsh
    mesh, refined three times with the new hole nodes put on the circle)."""
    skfem = pytest.importorskip("skfem")
    from pathlib import Path

    from skfem.helpers import dot, grad

    mesh = skfem.MeshTri.load(Path(__file__).parents[1] / "data" / "plate_hole.msh")
    c, rh = np.array([-0.015, 0.0]), 0.012
    for _ in range(3):
        mesh = mesh.refined()
        pts = mesh.p.copy()
        bnd = mesh.boundary_nodes()
        d = np.hypot(pts[0, bnd] - c[0], pts[1, bnd] - c[1])
        on = bnd[d < rh * 1.2]
        v = pts[:, on] - c[:, None]
        pts[:, on] = c[:, None] + rh * v / np.hypot(*v)
        mesh = skfem.MeshTri(pts, mesh.t)
    basis = skfem.Basis(mesh, skfem.ElementTriP2())
    s = 2e5

    @skfem.BilinearForm
    def lap(u, v, w):
        return K * dot(grad(u), grad(v))

    @skfem.LinearForm
    def rhs(v, w):
        return s * v

    A, b = lap.assemble(basis), rhs.assemble(basis)
    x = basis.doflocs
    left = basis.get_dofs(lambda p: np.isclose(p[0], -0.05)).all()
    right = basis.get_dofs(lambda p: np.isclose(p[0], 0.05)).all()
    u = np.zeros(basis.N)
    u[left], u[right] = 100.0, 20.0
    D = np.concatenate([left, right])
    u = skfem.solve(*skfem.condense(A, b, x=u, D=D))
    del x
    return basis, u, s


def _p2_values(basis, u, points):
    """The P2 solution at points: the element found among the nearest centroids, the
    value from the element's own basis functions at the reference coordinates."""
    from scipy.spatial import cKDTree

    mesh = basis.mesh
    p, t = mesh.p, mesh.t
    tree = cKDTree(p[:, t].mean(axis=1).T)
    _, near = tree.query(points, k=12)
    out = np.full(points.shape[0], np.nan)
    for col in range(near.shape[1]):
        todo = np.isnan(out)
        if not todo.any():
            break
        e = near[todo, col]
        p0, p1, p2 = p[:, t[0, e]], p[:, t[1, e]], p[:, t[2, e]]
        J = np.stack([p1 - p0, p2 - p0], axis=-1).transpose(1, 0, 2)      # (n, 2, 2)
        X = np.linalg.solve(J, (points[todo].T - p0).T[..., None])[..., 0]
        inside = (X >= -1e-12).all(axis=1) & (X.sum(axis=1) <= 1 + 1e-12)
        val = np.zeros(X.shape[0])
        for i in range(basis.elem.doflocs.shape[0]):
            phi = basis.elem.lbasis(X.T, i)[0]
            val += u[basis.element_dofs[i, e]] * phi
        idx = np.flatnonzero(todo)[inside]
        out[idx] = val[inside]
    assert not np.isnan(out).any()
    return out


def test_plate_with_a_hole_against_scikit_fem(fem_plate):
    basis, u, s = fem_plate
    shape = polygon([[-0.05, -0.03], [0.05, -0.03], [0.05, 0.03], [-0.05, 0.03]],
                    holes=[{"center": [-0.015, 0.0], "radius": 0.012}])
    walls = {"edge0": Wall.neumann(0.0), "edge1": Wall.dirichlet(20.0),
             "edge2": Wall.neumann(0.0), "edge3": Wall.dirichlet(100.0),
             "hole0": Wall.neumann(0.0)}
    res_list = (40, 80, 160)
    rms, mx = [], []
    for res in res_list:
        p, T = _steady(shape, res, walls, s)
        ref = _p2_values(basis, u, p.positions)
        rms.append(_norms(T - ref)[0])
        mx.append(_norms(T - ref)[1])
    assert _orders(res_list, rms) >= 1.5 and _orders(res_list, mx) >= 1.5, (rms, mx)


def test_galerkin_on_a_plate_with_holes_matches_tensor_collocation():
    """The built-in plate-holes case (numerical KL on the particles, a Dirichlet edge, a
    cooled round hole, an insulated square hole): Galerkin at order p against tensor
    collocation at level p + 1 on the same particles."""
    import sssph

    base = ["domain.resolution=24", "time.end=30", "time.output_interval=10",
            "conductivity.kl_terms=2", "method.workers=1"]
    gaps = []
    for p in (1, 2, 3):
        g = sssph.run("plate-holes", [*base, f"chaos.order={p}"], progress=False).dataset
        c = sssph.run("plate-holes", [*base, f"chaos.order={p}", "method.name=collocation",
                                      f"method.level={p + 1}"], progress=False).dataset
        scale = float(c["std"].values[-1].max())
        gaps.append(float(np.abs(g["std"].values[-1] - c["std"].values[-1]).max()) / scale)
    # measured 3.3e-3, 1.0e-4, 2.6e-6
    assert gaps[1] < gaps[0] / 10 and gaps[2] < gaps[1] / 10, gaps
    assert gaps[2] < 1e-5, gaps


def _plate_series(x, y, t, lx=0.1, ly=0.1, terms=99):
    """(T − T_w)/(T0 − T_w) of a square plate at T0 whose four walls are held at T_w:
    Σ_{m, n odd} 16/(π² m n) sin(mπξ) sin(nπη) exp(−aπ²(m²/Lx² + n²/Ly²) t)."""
    a = K / RHO_C
    m = np.arange(1, terms + 1, 2)
    xi, eta = x / lx + 0.5, y / ly + 0.5
    sx = np.sin(np.outer(xi, m) * np.pi) / m
    sy = np.sin(np.outer(eta, m) * np.pi) / m
    decay = np.exp(-a * np.pi ** 2 * t * (m[:, None] ** 2 / lx ** 2 + m[None, :] ** 2 / ly ** 2))
    return 16 / np.pi ** 2 * np.einsum("pm,pn,mn->p", sx, sy, decay)


@pytest.mark.parametrize("where", ["disk", "rectangle"])
def test_jittered_particles_keep_second_order_with_the_consistent_laplacian(where):
    """Particles moved by up to 0.2 dx (seeded): with the consistent weights (every row
    exact for quadratics) the wall-held transient converges at second order; the SPH
    weights alone stall (their first moment no longer vanishes)."""
    from sssph.sph.particles import jittered, lattice, mirror_ghosts
    from sssph.sph.shapes import rectangle

    t0, tw, t = 20.0, 100.0, 30.0
    lam = jn_zeros(0, 200)
    a = K / RHO_C
    orders = {}
    for consistent in (False, True):
        rms, mx = [], []
        for res in RES:
            if where == "disk":
                shape = disk(R)
                p = jittered(shape_particles(shape, res), 0.2, 0, shape.contains)
                g = shape_ghosts(p, shape, res, {"outer": Wall.dirichlet(tw)},
                                 2 * p.h * (1 + 1e-9), conductivity=K)
            else:
                shape = rectangle((0.1, 0.1))
                p = jittered(lattice((0.1, 0.1), res), 0.2, 0, shape.contains)
                g = mirror_ghosts(p, (0.1, 0.1), {s: Wall.dirichlet(tw) for s in
                                                  ("left", "right", "bottom", "top")},
                                  2 * p.h * (1 + 1e-9))
            pat = build_pattern(p, g, consistent=consistent)
            L, b = laplacian_matrix(pat, np.full(pat.nnz, K))
            n = p.n
            A = sp.bmat([[L / RHO_C, (b / RHO_C)[:, None]],
                         [None, sp.csr_matrix((1, 1))]]).tocsc()
            T = spla.expm_multiply(t * A, np.concatenate([np.full(n, t0), [1.0]]))[:n]
            if where == "disk":
                r = np.hypot(*p.positions.T) / R
                ser = (2 * j0(np.outer(r, lam)) / (lam * j1(lam))
                       * np.exp(-lam ** 2 * a * t / R ** 2)).sum(axis=1)
            else:
                ser = _plate_series(*p.positions.T, t)
            e = T - (tw + (t0 - tw) * ser)
            rms.append(_norms(e)[0])
            mx.append(_norms(e)[1])
        orders[consistent] = (_orders(RES, rms), _orders(RES, mx), rms, mx)
    # measured on the disk: rms 0.266, 0.071, 0.0141 and max 0.378, 0.103, 0.0199 K
    # (order 2.1) with the consistent weights; 0.75, 0.41, 0.30 (order 0.65) without
    assert orders[True][0] >= 1.8 and orders[True][1] >= 1.5, orders
    assert orders[False][0] < 1.2, orders


@pytest.mark.parametrize("case", ["plate-holes", "pipe-wall"])
def test_the_stencil_kernel_with_far_pairs_matches_the_sparse_reference(case):
    """A shape's lattice keeps the stencil kernel; its interpolated ghosts' far pairs are
    added outside it. One fused pass (every epilogue term) against the scipy matrices."""
    from sssph.driver.problem import build_problem

    op = build_problem(case, ["domain.resolution=40"]).operator
    assert op.data.lattice is not None and op.data.lattice.far is not None
    assert_fused_matches_reference(op)


def test_implicit_solves_on_a_shape_try_cg_and_fall_back_to_gmres(monkeypatch):
    """A shape's operator is not symmetric only in its wall rows: Crank–Nicolson solves
    with CG first (a converged CG solve is a solved system for any matrix), and with GMRES
    from the first solve that CG does not finish; both give the same states."""
    import sssph
    import sssph.solvers.timestepping as ts

    over = ["domain.resolution=30", "time.end=20", "time.output_interval=10",
            "chaos.order=1", "conductivity.kl_terms=3"]
    cg = sssph.run("pipe-wall", over, progress=False).dataset
    monkeypatch.setattr(ts, "CG_FIRST_ITERATIONS", 1)
    gm = sssph.run("pipe-wall", over, progress=False).dataset
    scale = float(np.abs(cg["coefficients"].values).max())
    np.testing.assert_allclose(gm["coefficients"].values, cg["coefficients"].values,
                               atol=1e-6 * scale)
