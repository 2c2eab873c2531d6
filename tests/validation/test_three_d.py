"""3-D boxes against exact solutions and independent methods: second order in the far
field and at every particle, heat balance, Galerkin against collocation and against the
exact time rescaling of a fully correlated field, the 3-D KL."""

import numpy as np
import pytest
from case_files import assert_fused_matches_reference
import scipy.linalg as sla

import sssph
from sssph.config import load_case
from sssph.driver.dispatch import run
from sssph.driver.checks import check_well_posed
from sssph.driver.problem import build_problem
from sssph.errors import IllPosedError
from sssph.sph.analytic import heated_slab, hot_face_box
from sssph.uq.randomfield.covariance import make_covariance
from sssph.uq.randomfield.kl import analytic_kl, numerical_kl

K, RHO_C = 50.0, 7850.0 * 490.0
A = K / RHO_C
CUBE = ["domain.size=[0.1, 0.1, 0.1]", "conductivity.correlation_length=0.1",
        "conductivity.kl_terms=4"]
COLD = [f'boundary.{f}={{type="dirichlet", temperature=20.0}}' for f in ("back", "front")]


def _order(res, err):
    return -np.polyfit(np.log(res), np.log(err), 1)[0]


def test_hot_face_box_converges_at_second_order_in_the_far_field():
    """The paper's hot-edge problem on a cube (x = −L/2 at 100 °C, the five other faces at
    20 °C), t = 60 s, against the exact 3-D series: the far-field RMS (≥ 10 % of L from
    every face) has order ≥ 1.8 over 10, 20, 30 particles across (measured 0.153, 0.0360,
    0.0158 K: order 2.06). The max norm stalls at 0.82 K next to the hot face's edges,
    where the exact field jumps from 100 to 20 °C: the error there is the same at every
    resolution (the field is self-similar about the edge), as on the 2-D plate's hot
    corners (0.59, 0.54 K)."""
    res = np.array([10, 20, 30])
    rms = []
    for n in res:
        ds = run("paper-dirichlet", ["chaos.order=0", f"domain.resolution={n}", *CUBE, *COLD],
                 progress=False).dataset
        pos = ds["position"].values
        assert pos.shape == (n ** 3, 3)
        exact = hot_face_box(pos, 60.0, (0.1, 0.1, 0.1), A, 100.0, 20.0)
        far = np.all(np.abs(pos) <= 0.04 + 1e-12, axis=1)
        T = ds["mean"].isel(time=-1).values
        rms.append(float(np.sqrt(np.mean((T[far] - exact[far]) ** 2))))
    assert _order(res, rms) >= 1.8, rms
    assert rms[-1] < 0.02, rms


def test_exact_box_series_is_consistent():
    """The reference itself: the heat equation to finite-difference accuracy, the face
    values, the cube's steady centre (the mean of the faces) and the 1-D limit near the
    hot face at early times (erfc)."""
    from scipy.special import erfc

    size = (0.1, 0.08, 0.06)

    def T(p, t):
        return hot_face_box(np.atleast_2d(p), t, size, A, 100.0, 20.0)

    x = np.array([0.01, 0.005, -0.01])
    h, dt = 1e-4, 1e-2
    lap = sum((T(x + h * e, 60) - 2 * T(x, 60) + T(x - h * e, 60)) / h ** 2 for e in np.eye(3))
    rate = (T(x, 60 + dt) - T(x, 60 - dt)) / (2 * dt)
    assert abs(rate - A * lap) < 1e-3 * abs(rate)
    assert abs(T([-0.05 + 1e-4, 0, 0], 60)[0] - 100.0) < 0.5
    assert abs(T([0.05 - 1e-5, 0, 0], 60)[0] - 20.0) < 1e-3
    cube = hot_face_box(np.zeros((1, 3)), np.inf, (0.1, 0.1, 0.1), A, 100.0, 40.0)
    assert abs(cube[0] - 50.0) < 1e-9
    near = T([-0.05 + 1e-3, 0, 0], 1.0)[0]
    assert abs(near - (20 + 80 * erfc(1e-3 / (2 * np.sqrt(A * 1.0))))) < 1e-6


FLUX = (2e4, 1e4, 5e3)        # into the left, bottom and back faces [W/m^2]
SIZE = (0.1, 0.08, 0.06)


def _three_flux_faces(res, end=60.0, interval=60.0):
    sets = [f'boundary.{f}={{type="neumann", heat_flux={q}}}'
            for f, q in zip(("left", "bottom", "back"), FLUX)]
    sets += [f'boundary.{f}={{type="neumann", heat_flux=0.0}}' for f in ("right", "top", "front")]
    return run("paper-neumann", ["chaos.order=0", f"domain.resolution={res}",
                                 f"domain.size={list(SIZE)}", "conductivity.std=0",
                                 "conductivity.correlation_length=0.1", *sets,
                                 f"time.end={end}", f"time.output_interval={interval}"],
               progress=False).dataset


def test_three_heated_faces_are_second_order_at_every_particle():
    """Flux into three faces that meet at a corner, the other three insulated: the exact
    field is the sum of three 1-D heated slabs, smooth up to the faces, so every particle
    counts, edges and corners included (their ghosts compose the three mirrors and
    levers). Measured max error 0.0736, 0.0186, 0.00827 K at 10, 20, 30 particles across
    (order 1.99; RMS order 2.00)."""
    res = np.array([10, 20, 30])
    rms, mx = [], []
    for n in res:
        ds = _three_flux_faces(n)
        pos = ds["position"].values
        T = ds["mean"].isel(time=-1).values
        exact = 20.0 + sum(heated_slab(pos[:, a] + SIZE[a] / 2, 60.0, SIZE[a], K, A, FLUX[a],
                                       far="insulated") for a in range(3))
        rms.append(float(np.sqrt(np.mean((T - exact) ** 2))))
        mx.append(float(np.abs(T - exact).max()))
    assert _order(res, rms) >= 1.8 and _order(res, mx) >= 1.5, (rms, mx)
    assert mx[-1] < 0.012, mx


def test_flux_faces_deliver_exactly_their_power():
    """d/dt Σ ρc V T = Σ_f q_f A_f to round-off at every output time."""
    ds = _three_flux_faces(10, end=30.0, interval=10.0)
    vol = np.prod(SIZE) / ds.sizes["particle"]
    heat = RHO_C * vol * (ds["mean"].values - 20.0).sum(axis=1)
    areas = (SIZE[1] * SIZE[2], SIZE[0] * SIZE[2], SIZE[0] * SIZE[1])
    power = sum(q * a for q, a in zip(FLUX, areas))
    np.testing.assert_allclose(heat, power * ds["time"].values, rtol=1e-10, atol=1e-9 * heat[-1])


def test_each_chaos_mode_conserves_heat_in_an_insulated_box():
    """Every face insulated: Σ_i V_i (L T)_i = 0 for any T, in every chaos mode."""
    sets = [f'boundary.{f}={{type="neumann", heat_flux=0.0}}'
            for f in ("left", "right", "bottom", "top", "back", "front")]
    prob = build_problem(load_case("heated-block", ["domain.resolution=12", *sets]))
    op = prob.operator
    T = np.random.default_rng(3).standard_normal((op.n, op.P))
    per_mode = op.volumes @ op.rhs(T)
    scale = op.volumes @ np.abs(op.rhs(T))
    assert op.P == 15 and np.all(np.abs(per_mode) < 1e-12 * scale.max()), per_mode


def test_galerkin_on_the_heated_block_matches_tensor_collocation():
    """The built-in heated block (flux face, convection face, analytic 3-D KL): Galerkin
    at order p against tensor collocation at level p + 1 on the same particles. Measured
    std gaps 3.2e-3, 1.0e-4, 3.5e-6 of the largest std at p = 1, 2, 3 (mean 7.9e-8 at
    p = 3)."""
    base = ["domain.resolution=12", "time.end=30", "time.output_interval=10",
            "conductivity.kl_terms=3", "method.workers=1"]
    gaps = []
    for p in (1, 2, 3):
        g = sssph.run("heated-block", [*base, f"chaos.order={p}"], progress=False).dataset
        c = sssph.run("heated-block", [*base, f"chaos.order={p}", "method.name=collocation",
                                       f"method.level={p + 1}"], progress=False).dataset
        scale = float(c["std"].values[-1].max())
        gaps.append(float(np.abs(g["std"].values[-1] - c["std"].values[-1]).max()) / scale)
        mean_gap = float(np.abs(g["mean"].values - c["mean"].values).max()) / scale
    assert mean_gap < 1e-5, mean_gap
    assert gaps[1] < gaps[0] / 10 and gaps[2] < gaps[1] / 10, gaps
    assert gaps[2] < 1e-5, gaps


def test_fully_correlated_conductivity_is_a_time_rescaling_in_3d():
    """One KL term with correlation lengths ≫ L: k = k̄(1 + cov ξ) is uniform, so
    T(x, t, ξ) = T_det(x, t (1 + cov ξ)) with every face Dirichlet. The Galerkin mean
    and std agree with that exact solution (the semi-discrete one, by the eigenvectors
    of the mean operator) averaged over ξ by 60-node Gauss–Hermite quadrature."""
    case = load_case("paper-dirichlet", ["domain.resolution=8", "domain.size=[0.1, 0.1, 0.1]",
                                         "conductivity.kl_terms=1",
                                         "conductivity.correlation_length=1000.0",
                                         "chaos.order=6", "time.courant=0.02", *COLD])
    r = run(case, progress=False)
    prob = build_problem(case)
    op = prob.operator
    term = prob.kappa[:, 1]
    assert np.ptp(term) < 1e-4 * term.mean()
    cov = float(term.mean()) / K
    L0 = op.mean_matrix().toarray()
    Ts = np.linalg.solve(L0, -op.source[:, 0])
    d = np.sqrt(prob.particles.volumes)
    S = (d[:, None] * (L0 / RHO_C)) / d[None, :]
    lam, Q = sla.eigh(0.5 * (S + S.T))
    c0 = Q.T @ (d * (20.0 - Ts))
    x, w = np.polynomial.hermite_e.hermegauss(60)
    w = w / np.sqrt(2 * np.pi)
    for it, t in enumerate(r.dataset["time"].values[1:], start=1):
        vals = np.array([Ts + (Q @ (np.exp(lam * t * (1 + cov * xi)) * c0)) / d for xi in x])
        mean = w @ vals
        std = np.sqrt(w @ (vals - mean) ** 2)
        assert np.abs(r.dataset["mean"].values[it] - mean).max() < 2e-4 * 80
        assert np.abs(r.dataset["std"].values[it] - std).max() < 2e-3 * std.max()


def test_ill_posed_3d_case_is_refused():
    case = load_case("heated-block", ["domain.resolution=12", "conductivity.std=25",
                                      "chaos.order=4"])
    with pytest.raises(IllPosedError) as info:
        check_well_posed(build_problem(case))
    assert "conductivity.std" in str(info.value) and "\n" not in str(info.value)


def test_analytic_3d_kl_is_orthonormal_and_matches_the_numerical_kl():
    """On a box, the analytic KL (products of three 1-D eigenpairs) against the Nyström
    KL on the particles, an independent discretisation of the same covariance: the six
    leading eigenvalues converge to the analytic ones and the analytic eigenfunctions
    become orthonormal under the particles' midpoint quadrature, both at about second
    order (measured eigenvalue gaps 0.150, 0.054, 0.031 and Gram errors 0.021, 0.0079,
    0.0044 at 8, 12, 16 particles across); the trace is C0 |Ω|; the cube's ties come
    in threes (the permutations of one index triple)."""
    from sssph.sph.particles import lattice

    size, b, std = (0.1, 0.08, 0.06), (0.1, 0.05, 0.08), 2.0
    res = np.array([8, 12, 16])
    gap, gram_err = [], []
    for n in res:
        p = lattice(size, int(n))
        an = analytic_kl(size, std, b, p.positions, n_terms=6)
        nu = numerical_kl(make_covariance("exponential", std, b), p.positions, p.volumes,
                          n_terms=6, quadrature_size=p.n)
        gap.append(float(np.abs(nu.eigenvalues / an.eigenvalues - 1).max()))
        phi = an.terms / np.sqrt(an.eigenvalues)
        gram_err.append(float(np.abs((phi * p.volumes[:, None]).T @ phi - np.eye(6)).max()))
        assert an.total_variance == pytest.approx(std ** 2 * np.prod(size), rel=1e-12)
    assert _order(res, gap) >= 1.5 and gap[-1] < 0.04, gap
    assert _order(res, gram_err) >= 1.5 and gram_err[-1] < 0.006, gram_err
    cube = analytic_kl((0.1, 0.1, 0.1), 1.0, (0.1, 0.1, 0.1), np.zeros((1, 3)), n_terms=4)
    lam = cube.eigenvalues
    assert lam[1] == pytest.approx(lam[3], rel=1e-12) and lam[0] > lam[1]


def test_extruded_disk_held_at_its_walls_is_second_order_at_every_particle():
    """A disk (R = 50 mm) extruded to 40 mm, at T0, its round wall and both faces held
    at T_w from t = 0: the exact field is the product of the disk's Bessel series and
    the slab's sine series. The extrusion's edge ghosts compose the shape's curved
    Dirichlet ghost with the face's mirror. Measured RMS 0.426, 0.151, 0.0867 K and max
    1.03, 0.375, 0.221 K at 16, 24, 32 particles across (orders 2.31 / 2.24)."""
    from scipy.special import j0, j1, jn_zeros

    radius, depth, t0, tw, t = 0.05, 0.04, 20.0, 100.0, 30.0
    lam, p = jn_zeros(0, 100), np.arange(1, 200, 2)
    res = np.array([16, 24, 32])
    rms, mx = [], []
    for n in res:
        case = {"domain": {"shape": "disk", "radius": radius, "thickness": depth,
                           "resolution": int(n)},
                "conductivity": {"std": 0.0}, "initial": {"temperature": t0},
                "boundary": {f: {"type": "dirichlet", "temperature": tw}
                             for f in ("outer", "back", "front")},
                "time": {"end": t, "output_interval": t}}
        ds = run(case, progress=False).dataset
        pos = ds["position"].values
        r = np.hypot(pos[:, 0], pos[:, 1]) / radius
        zeta = (pos[:, 2] + depth / 2) / depth
        radial = 2 * j0(np.outer(r, lam)) / (lam * j1(lam)) * np.exp(-lam ** 2 * A * t / radius ** 2)
        axial = 4 / (p * np.pi) * np.sin(np.outer(zeta, p) * np.pi) \
            * np.exp(-(p * np.pi / depth) ** 2 * A * t)
        err = ds["mean"].isel(time=-1).values - (tw + (t0 - tw) * radial.sum(1) * axial.sum(1))
        rms.append(float(np.sqrt(np.mean(err ** 2))))
        mx.append(float(np.abs(err).max()))
    assert _order(res, rms) >= 1.8 and _order(res, mx) >= 1.5, (rms, mx)


@pytest.mark.parametrize("case,sets", [
    ("heated-block", ["domain.resolution=12"]),
    ("heated-block", ["domain.resolution=12", "chaos.order=1", "sph.conductivity_mean=neighbour"]),
    ({"domain": {"shape": "annulus", "radius": 0.05, "inner_radius": 0.02, "thickness": 0.03,
                 "resolution": 20},
      "conductivity": {"std": 5.0, "kl_method": "numerical", "kl_terms": 3,
                       "correlation_length": 0.05},
      "boundary": {"inner": {"type": "dirichlet", "temperature": 90.0},
                   "front": {"type": "convection", "heat_transfer_coefficient": 30.0,
                             "ambient_temperature": 20.0}}}, []),
])
def test_the_3d_operator_matches_the_sparse_reference(case, sets):
    """In 3-D every row runs on the CSR-tile kernel (there is no 3-D stencil kernel): one
    fused pass with every epilogue term against the scipy matrices Σ_k (L_k T) C_k, on a
    box (both pair forms) and an extruded annulus."""
    op = build_problem(load_case(case, sets)).operator
    assert op.lattice is None and not op.uses_stencil
    assert_fused_matches_reference(op)


def test_hot_face_of_an_otherwise_insulated_box_is_second_order_at_every_particle():
    """One face held at 100 °C, the five others insulated: the exact field is the 1-D
    series u = ΔT [1 − Σ_n 4/((2n + 1)π) sin(μ_n ξ) exp(−a μ_n² t)], μ_n = (n + ½)π/L,
    and it is smooth up to every face and edge, so the max norm over all particles
    converges too (the insulated faces' ghosts, and their edges and corners with the
    Dirichlet face, keep the field 1-D). Measured max 0.462, 0.115, 0.0511 K at 10, 20,
    30 particles across (order 2.00; RMS 0.279, 0.068, 0.030 K, order 2.02)."""
    size, t = (0.1, 0.08, 0.06), 60.0
    res = np.array([10, 20, 30])
    sets = [f'boundary.{f}={{type="neumann", heat_flux=0.0}}'
            for f in ("right", "bottom", "top", "back", "front")]
    rms, mx = [], []
    for n in res:
        ds = run("paper-dirichlet", ["chaos.order=0", f"domain.resolution={n}",
                                     f"domain.size={list(size)}", "conductivity.std=0",
                                     "conductivity.correlation_length=0.1", *sets],
                 progress=False).dataset
        pos = ds["position"].values
        xi = pos[:, 0] + size[0] / 2
        k = np.arange(400)
        mu = (k + 0.5) * np.pi / size[0]
        series = (4 / ((2 * k + 1) * np.pi) * np.sin(np.outer(xi, mu))
                  * np.exp(-A * mu ** 2 * t)).sum(axis=1)
        err = ds["mean"].isel(time=-1).values - (20.0 + 80.0 * (1 - series))
        rms.append(float(np.sqrt(np.mean(err ** 2))))
        mx.append(float(np.abs(err).max()))
    assert _order(res, rms) >= 1.8 and _order(res, mx) >= 1.5, (rms, mx)
