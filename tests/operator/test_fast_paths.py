"""Backend agreement of the fast paths: the tiled compiled operator agrees with the scipy
backend (both built from the same pattern and arrays, so the code is compared with itself,
not with an independent reference), its fused epilogue with its formula, the block PCG
solves the system of the operator's own ``assembled()`` matrix, the cell-list neighbour
search equals the k-d tree, and results do not depend on the order of the particles.
(Timings live in benchmarks/.)"""

import numpy as np
import pytest

from sssph.config import load_case
from sssph.uq.chaos.basis import ChaosBasis
from sssph.uq.chaos.bounds import galerkin_radius
from sssph.uq.chaos.tensors import linear_tensor
from sssph.sph.conduction import build_pattern, neumann_source
from sssph.operator.galerkin import GalerkinOperator
from sssph.operator.coupling import ModeCoupling
from sssph.solvers.krylov import BlockPCG
from sssph.solvers.preconditioners import MeanBlockPreconditioner
from sssph.solvers.timestepping import get_integrator
from sssph.driver.memory import estimate_memory, peak_rss
from sssph.sph.neighbors import find_neighbors
from sssph.sph.particles import ORDERINGS, hilbert_order, lattice, mirror_ghosts
from sssph.uq.randomfield.kl import compute_kl
from sssph.driver.problem import build_problem


def _operator(res, order="morton", chaos_order=2, backend="compiled", case_name="paper-dirichlet",
              overrides=()):
    """The paper's case built by hand on a lattice in a chosen particle order."""
    case = load_case(case_name, [f"domain.resolution={res}", *overrides])
    d = case.domain
    p = lattice(d.size, d.resolution, d.smoothing_ratio, order=order)
    g = mirror_ghosts(p, d.size, case.boundary.walls(), depth=2 * p.h * (1 + 1e-9))
    pat = build_pattern(p, g)
    c = case.conductivity
    kl = compute_kl(c.kl_method, covariance=c.covariance, std=c.std,
                    correlation_length=c.correlation_length, positions=p.positions,
                    volumes=p.volumes, size=d.size, n_terms=c.kl_terms)
    basis = ChaosBasis.create(kl.n_terms, chaos_order)
    coup = ModeCoupling.from_tensor(linear_tensor(basis), basis.norms,
                                    galerkin_radius(chaos_order))
    kappa = np.column_stack([np.full(p.n, case.material.conductivity), kl.terms])
    rho_c = case.material.density * case.material.specific_heat
    op = GalerkinOperator(pat, kappa, coup, rho_c, p.volumes,
                          neumann_source(pat), backend=backend,
                          positions=p.positions, spacing=p.spacing)
    return p, op


@pytest.mark.parametrize("chaos_order", [0, 1, 2, 3])
@pytest.mark.parametrize("form", ["arithmetic", "neighbour"])
def test_tiled_backend_agrees_with_scipy_backend_for_several_P(chaos_order, form):
    rng = np.random.default_rng(chaos_order)
    prob = build_problem(load_case("paper-neumann", ["domain.resolution=23",
                                                     f"chaos.order={chaos_order}"]))
    o = prob.operator
    args = (o.pattern, o.kappa, o.coupling, o.rho_c, o.volumes, o.flux_source)
    a = GalerkinOperator(*args, form=form)
    b = GalerkinOperator(*args, form=form, backend="scipy")
    for _ in range(2):
        T = rng.standard_normal((o.n, o.P))
        scipy_rhs = b.rhs(T)
        np.testing.assert_allclose(a.rhs(T), scipy_rhs, rtol=1e-11,
                                   atol=1e-11 * np.abs(scipy_rhs).max())


@pytest.mark.parametrize("size", [16, 64, 4096])
def test_result_does_not_depend_on_the_tile_size(size):
    rng = np.random.default_rng(size)
    op = build_problem(load_case("paper-dirichlet", ["domain.resolution=30",
                                                     "sph.operator=tiled"])).operator
    T = rng.standard_normal((op.n, op.P))
    ref = op.apply(T).copy()
    op.tile_size = size
    np.testing.assert_allclose(op.apply(T), ref, rtol=1e-12, atol=1e-12 * np.abs(ref).max())


def test_tiles_reproduce_the_columns():
    op = build_problem(load_case("paper-dirichlet", ["domain.resolution=40"])).operator
    t = op.tiles(128)
    size, hp, halo, lcol = t.size, t.halo_ptr, t.halo, t.lcol
    ip, col = op.pattern.indptr, op.pattern.col
    for blk in range(hp.size - 1):
        b0, b1 = blk * size, min(op.n, (blk + 1) * size)
        local = np.concatenate([np.arange(b0, b1), halo[hp[blk]:hp[blk + 1]]])
        assert np.all(np.diff(halo[hp[blk]:hp[blk + 1]]) > 0)
        assert not np.isin(halo[hp[blk]:hp[blk + 1]], np.arange(b0, b1)).any()
        np.testing.assert_array_equal(local[lcol[ip[b0]:ip[b1]]], col[ip[b0]:ip[b1]])


def test_fused_epilogue_matches_its_formula_on_padded_rows():
    rng = np.random.default_rng(3)
    prob = build_problem(load_case("paper-dirichlet", ["domain.resolution=21"]))
    op = prob.operator
    n, P = op.n, op.P
    lanes = -(-P // 8) * 8                                     # P rounded up to 8 lanes
    for ld in (P, lanes, lanes + 3):
        T = np.zeros((n, ld))
        X = np.zeros((n, ld))
        T[:, :P] = rng.standard_normal((n, P))
        X[:, :P] = rng.standard_normal((n, P))
        out = np.full((n, ld), 7.0)
        xs, gs = rng.uniform(1, 2, n), rng.uniform(1, 2, n)
        xp, gp = rng.uniform(1, 2, P), rng.uniform(1, 2, P)
        dot = op.fused(T, out, cx=0.3, X=X, xs=xs, xp=xp, gs=gs, gp=gp, cs=1.7)
        g = op.apply(np.ascontiguousarray(T[:, :P]))
        want = 0.3 * xs[:, None] * xp * X[:, :P] + gs[:, None] * gp * (g + 1.7 * op.source)
        np.testing.assert_allclose(out[:, :P], want, rtol=1e-12, atol=1e-12 * np.abs(want).max())
        pp = min(ld, lanes)
        assert np.all(out[:, P:pp] == 0.0) and np.all(out[:, pp:] == 7.0)
        np.testing.assert_allclose(dot, np.sum(X[:, :P] * want), rtol=1e-10)


@pytest.mark.parametrize("kl_method", ["analytic", "numerical"])
@pytest.mark.parametrize("order", [o for o in ORDERINGS if o != "morton"])
def test_particle_order_changes_nothing(order, kl_method):
    """The same plate with particles in Morton order and in another order (a random
    permutation included): identical operators up to round-off, and identical runs of
    both integrators after mapping the particles back.

    With the numerical KL the Nyström matrix is permuted with the particles, and within
    each tied pair of eigenvalues (M = 5 keeps the pairs 2-3 and 4-5 whole) the
    eigenvectors are defined only up to a rotation, which the round-off of each order
    picks. So there the test compares what does not depend on that choice: the
    truncated covariance Σ_m terms_m(x_i) terms_m(x_j) at the particles, and the mean and
    std of both runs (the total-degree chaos is invariant under rotations of ξ)."""
    kl = [f"conductivity.kl_method={kl_method}"]
    pm, om = _operator(18, "morton", overrides=kl)
    po, oo = _operator(18, order, overrides=kl)
    assert om.uses_stencil and oo.uses_stencil        # the lattice kernel, in any order
    # map order-particles onto Morton particles by position
    km = np.lexsort(pm.positions.T)
    ko = np.lexsort(po.positions.T)
    perm = np.empty(pm.n, np.int64)
    perm[km] = ko                                     # morton index -> other index
    np.testing.assert_allclose(po.positions[perm], pm.positions, atol=1e-15)
    cov_m = om.kappa[:, 1:] @ om.kappa[:, 1:].T
    cov_o = oo.kappa[perm, 1:] @ oo.kappa[perm, 1:].T
    np.testing.assert_allclose(cov_o, cov_m, rtol=0, atol=1e-12 * np.abs(cov_m).max())
    if kl_method == "analytic":
        rng = np.random.default_rng(5)
        T = rng.standard_normal((pm.n, om.P))
        To = np.empty_like(T)
        To[perm] = T
        ref = om.rhs(T)
        np.testing.assert_allclose(oo.rhs(To)[perm], ref, rtol=1e-11,
                                   atol=1e-11 * np.abs(ref).max())
    times = np.array([0.0, 2.0, 4.0])
    for name, dt in (("predictor-corrector", 0.01), ("crank-nicolson", 0.25)):
        T0 = np.zeros((pm.n, om.P))
        T0[:, 0] = 20.0
        a = get_integrator(name).integrate(om, T0, times, dt, tolerance=1e-12).snapshots
        b = get_integrator(name).integrate(oo, T0, times, dt, tolerance=1e-12).snapshots[:, perm]
        if kl_method == "analytic":
            np.testing.assert_allclose(b, a, rtol=0, atol=1e-9 * np.abs(a).max())
        std_a = np.sqrt(np.einsum("tip,p->ti", a[..., 1:] ** 2, om.norms[1:]))
        std_b = np.sqrt(np.einsum("tip,p->ti", b[..., 1:] ** 2, oo.norms[1:]))
        np.testing.assert_allclose(b[..., 0], a[..., 0], rtol=0,
                                   atol=1e-9 * np.abs(a[..., 0]).max())
        np.testing.assert_allclose(std_b, std_a, rtol=0, atol=1e-9 * std_a.max())


@pytest.mark.parametrize("method", ["lu", "amg"])
def test_block_pcg_solves_the_implicit_system(method):
    rng = np.random.default_rng(11)
    op = build_problem(load_case("paper-dirichlet", ["domain.resolution=24"])).operator
    theta = 0.3
    pcg = BlockPCG(op, theta, 1e-12, method)
    assert pcg.pre.method == method
    b = np.zeros((op.n, pcg.Pp))
    b[:, :op.P] = rng.standard_normal((op.n, op.P))
    x = np.zeros_like(b)
    pcg.solve(b, x)
    assert np.all(x[:, op.P:] == 0.0)
    A = op.assembled()
    M = np.repeat(op.rho_c, op.P) * np.tile(op.norms, op.n)
    V = np.repeat(op.volumes, op.P)
    import scipy.sparse as sp
    sysA = sp.diags(V) @ (sp.diags(M) - theta * A)   # from the operator's own matrix: tests PCG
    res = sysA @ x[:, :op.P].ravel() - b[:, :op.P].ravel()
    assert np.linalg.norm(res) <= 1e-11 * np.linalg.norm(b)
    assert 0 < pcg.iterations[-1] < 60


def test_amg_cycle_is_a_symmetric_positive_preconditioner():
    rng = np.random.default_rng(2)
    op = build_problem(load_case("paper-dirichlet", ["domain.resolution=40"])).operator
    pre = MeanBlockPreconditioner(op, 0.25, "amg")
    u = np.zeros((op.n, pre.Pp))
    v = np.zeros((op.n, pre.Pp))
    u[:, :op.P] = rng.standard_normal((op.n, op.P))
    v[:, :op.P] = rng.standard_normal((op.n, op.P))
    Mu, Mv = np.zeros_like(u), np.zeros_like(v)
    uMu = pre.apply(u, Mu)
    pre.apply(v, Mv)
    assert uMu > 0
    np.testing.assert_allclose(np.sum(v * Mu), np.sum(u * Mv), rtol=1e-10)
    # close to the exact mean-block solve
    exact = MeanBlockPreconditioner(op, 0.25, "lu").solve(u[:, :op.P])
    err = np.linalg.norm(Mu[:, :op.P] - exact) / np.linalg.norm(exact)
    assert err < 0.5


@pytest.mark.parametrize("dim", [1, 2, 3])
def test_cell_lists_equal_kdtree(dim):
    rng = np.random.default_rng(dim)
    pts = np.vstack([rng.uniform(-1, 1, (1500, dim)), np.round(rng.uniform(-1, 1, (500, dim)), 1)])
    targets = pts[::3]
    for radius in (0.07, 0.43):          # (rounded points: no ties at the radius)
        a = find_neighbors(targets, pts, radius, method="cells")
        b = find_neighbors(targets, pts, radius, method="kdtree")
        np.testing.assert_array_equal(a.indptr, b.indptr)
        np.testing.assert_array_equal(a.indices, b.indices)
        np.testing.assert_array_equal(a.r, b.r)
        np.testing.assert_array_equal(a.xij, b.xij)
    with pytest.raises(ValueError, match="allowed"):
        find_neighbors(targets, pts, 0.1, method="octree")


def test_hilbert_order_is_a_permutation_of_unit_steps():
    g = np.array([[x, y] for x in range(8) for y in range(8)], float)
    o = hilbert_order(g, bits=3)
    np.testing.assert_array_equal(np.sort(o), np.arange(64))
    assert np.all(np.abs(np.diff(g[o], axis=0)).sum(axis=1) == 1)


def test_memory_estimate_grows_with_the_case_and_peak_is_measured():
    small = estimate_memory(load_case("paper-dirichlet"))
    big = estimate_memory(load_case("paper-dirichlet", ["domain.resolution=1000",
                                                         'time.integrator="crank-nicolson"']))
    assert small.n_particles == 2500 and big.n_particles == 10**6
    assert 0.2 * 2**30 < small.total < big.total < 8 * 2**30
    assert big.total == max(big.phases.values())
    assert peak_rss() > 50 * 2**20
