"""Backend agreement: the lattice stencil kernel (sssph.operator.backends.lattice) agrees with the CSR
kernels and the scipy backend to round-off, on random states, for several P and M, both
pair forms, both boundary kinds, several tile shapes and the fused epilogue; its plan
finds exactly the interior rows, and anything that is not a lattice falls back to the CSR
kernels.

Every backend is built from the same pattern, weights and conductivity arrays, so these
tests compare the code with itself (the kernels, not the discretisation): they are not an
independent reference for the operator."""

import numpy as np
import pytest

from sssph.config import load_case
from sssph.operator.galerkin import GalerkinOperator
from sssph.operator.coupling import ModeCoupling
from sssph.driver.problem import build_problem
from sssph.operator.backends.lattice import HALO, build_lattice_tiles, plan_lattice


def _problem(case="paper-dirichlet", res=30, *overrides):
    return build_problem(load_case(case, [f"domain.resolution={res}", *overrides]))


def _variant(op, backend="compiled", form=None, positions=True, diffusion=None):
    """The same operator with another backend / form (positions kept or dropped)."""
    prob_pos = (op.data.positions, op.data.spacing) if positions else (None, None)
    return GalerkinOperator(op.pattern, op.kappa, op.coupling, op.rho_c, op.volumes,
                            op.flux_source, form=form or op.form,
                            diffusion=op.diffusion if diffusion is None else diffusion,
                            backend=backend, positions=prob_pos[0], spacing=prob_pos[1])


def _close(a, other, tol=1e-11):
    np.testing.assert_allclose(a, other, rtol=tol, atol=tol * np.abs(other).max())


@pytest.mark.parametrize("case", ["paper-dirichlet", "paper-neumann"])
def test_plan_finds_exactly_the_interior_rows(case):
    prob = _problem(case, 30, "domain.size=[0.1, 0.06]")
    plan = prob.operator.lattice
    assert plan is not None and prob.operator.uses_stencil
    nx, ny = plan.nx, plan.ny
    assert (nx, ny) == (30, 18)
    far = ((plan.ix >= HALO) & (plan.ix < nx - HALO) & (plan.iy >= HALO)
           & (plan.iy < ny - HALO))
    # rows within the support of a wall see ghosts (folded pairs): not stencil rows
    np.testing.assert_array_equal(plan.is_stencil, far)
    w = plan.weights
    assert w[0, 0] == 0.0 and np.all(w[0, 1:] > 0) and w[1, 1] > 0 and w[2, 2] == 0.0
    # the stencil is the rows' own weights: a stencil row's pairs sum to the table
    pat, ws = prob.operator.pattern, prob.operator.data.signed_weights
    i = int(np.flatnonzero(plan.is_stencil)[0])
    s, e = pat.indptr[i], pat.indptr[i + 1]
    mult = np.array([[0, 2, 2], [2, 4, 4], [2, 4, 0]])
    assert np.isclose(ws[s:e].sum(), float((w * mult).sum()), rtol=1e-13)


def test_tiles_cover_every_particle_once_and_map_the_csr_rows():
    op = _problem("paper-dirichlet", 45).operator
    lt = op.lattice_tiles((32, 16))
    assert np.array_equal(np.sort(lt.og), np.arange(op.n))
    # each tile's reads include its own rows; the CSR rows' columns map back
    pat = op.pattern
    for t in range(lt.n_tiles):
        local = lt.gmap[t]
        for q in range(lt.bptr[t], lt.bptr[t + 1]):
            i = local[lt.bsite[q]]
            assert i >= 0 and not op.lattice.is_stencil[i]
            cols = local[lt.bcol[lt.bpp[q]:lt.bpp[q + 1]]]
            np.testing.assert_array_equal(cols, pat.col[pat.indptr[i]:pat.indptr[i + 1]])
        own = lt.og[lt.optr[t]:lt.optr[t + 1]]
        assert np.all(np.diff(own) > 0)                      # memory order
        np.testing.assert_array_equal(local[lt.ol[lt.optr[t]:lt.optr[t + 1]]], own)
    with pytest.raises(ValueError, match="multiple of 32"):
        build_lattice_tiles(op.lattice, pat, op.data.signed_weights, op.data.kdt, 24, 8)


@pytest.mark.parametrize("chaos_order", [1, 2, 3])
@pytest.mark.parametrize("form", ["arithmetic", "neighbour"])
@pytest.mark.parametrize("case", ["paper-dirichlet", "paper-neumann"])
def test_stencil_backend_agrees_with_scipy_backend_for_several_P(chaos_order, form, case):
    rng = np.random.default_rng(chaos_order)
    prob = _problem(case, 37, f"chaos.order={chaos_order}", "domain.size=[0.1, 0.08]")
    a = _variant(prob.operator, form=form)
    assert a.uses_stencil
    scipy_op = _variant(prob.operator, backend="scipy", form=form)
    tiled = _variant(prob.operator, backend="tiled", form=form)
    assert not tiled.uses_stencil
    for _ in range(2):
        T = rng.standard_normal((a.n, a.P))
        scipy_rhs = scipy_op.rhs(T)
        _close(a.rhs(T), scipy_rhs)
        _close(tiled.rhs(T), scipy_rhs)


@pytest.mark.parametrize("shape", [(32, 8), (32, 48), (64, 16), (96, 64)])
def test_result_does_not_depend_on_the_lattice_tile(shape):
    rng = np.random.default_rng(sum(shape))
    op = _problem("paper-dirichlet", 70).operator
    T = rng.standard_normal((op.n, op.P))
    ref = _variant(op, backend="scipy").apply(T)
    op.lattice_tile = shape
    _close(op.apply(T), ref)


def test_fused_epilogue_on_the_stencil_path():
    """cx·xs·xp·X + gs·gp·(G T + cs s), padded rows, and the returned X · out."""
    rng = np.random.default_rng(7)
    op = _problem("paper-neumann", 41).operator
    tiled = _variant(op, backend="tiled")
    n, P = op.n, op.P
    T = np.zeros((n, P + 3))
    T[:, :P] = rng.standard_normal((n, P))
    X = rng.standard_normal((n, P + 1))
    xs, gs = rng.random(n) + 0.5, rng.random(n) + 0.5
    xp, gp = rng.random(P) + 0.5, rng.random(P) + 0.5
    outs = []
    for o in (op, tiled):
        out = np.full((n, P + 2), 7.0)
        d = o.fused(T, out, cx=0.7, X=X, xs=xs, xp=xp, gs=gs, gp=gp, cs=1.3)
        outs.append((out, d))
    (a, da), (b, db) = outs
    _close(a[:, :P], b[:, :P])
    assert np.all(a[:, P + 1:] == 7.0)                       # columns past Pp untouched
    G = _variant(op, backend="scipy").rhs(np.ascontiguousarray(T[:, :P]))
    expect = 0.7 * xs[:, None] * xp * X[:, :P] + gs[:, None] * gp * (
        G - op.source + 1.3 * op.source)
    _close(a[:, :P], expect)
    assert np.isclose(da, np.sum(X[:, :P] * a[:, :P]), rtol=1e-12)
    assert np.isclose(da, db, rtol=1e-11)


def test_sample_batches_and_artificial_diffusion_use_the_stencil():
    rng = np.random.default_rng(2)
    prob = _problem("paper-dirichlet", 36, "sph.artificial_diffusion=0.5")
    op = prob.operator
    assert op.uses_stencil and op.data.artificial is not None
    T = rng.standard_normal((op.n, op.P))
    _close(op.rhs(T), _variant(op, backend="scipy").rhs(T))
    xi = rng.standard_normal((11, op.kappa.shape[1] - 1))
    batch = op.with_coupling(ModeCoupling.batch(xi))
    assert batch.uses_stencil and batch.P == 11
    Tb = rng.standard_normal((op.n, 11))
    ref = _variant(batch, backend="scipy").rhs(Tb)
    _close(batch.rhs(Tb), ref)


def test_non_lattices_fall_back_to_the_csr_kernels():
    prob = _problem("paper-dirichlet", 24)
    op = prob.operator
    pos = prob.particles.positions
    jitter = pos + 1e-3 * prob.particles.spacing[0] * np.random.default_rng(0).standard_normal(
        pos.shape)
    assert plan_lattice(op.pattern, op.data.signed_weights, jitter, prob.particles.spacing) is None
    assert plan_lattice(op.pattern, op.data.signed_weights, pos, (prob.particles.spacing[0] / 2,) * 2) is None
    # a wider kernel reaches three sites: no stencil, the CSR kernel, same operator
    wide = _problem("paper-dirichlet", 24, "domain.smoothing_ratio=1.6").operator
    assert wide.lattice is None and not wide.uses_stencil
    det = _problem("paper-dirichlet", 24, "chaos.order=0").operator
    assert det.P == 1 and not det.uses_stencil               # P = 1: one CSR product
    no_pos = _variant(op, positions=False)
    assert no_pos.lattice is None
    T = np.random.default_rng(1).standard_normal((op.n, op.P))
    _close(no_pos.apply(T), op.apply(T))


@pytest.mark.parametrize("backend", ["compiled", "tiled"])
def test_fused_without_x_never_reads_x(backend):
    """cx = 0: X is not read, not even in the last rows (a NaN there stays out)."""
    op = _variant(_problem("paper-dirichlet", 33).operator, backend=backend)
    T = np.random.default_rng(4).standard_normal((op.n, op.P))
    X = np.full((op.n, op.P), np.nan)
    out = np.empty_like(T)
    assert op.fused(T, out, cx=0.0, X=X) == 0.0
    assert np.all(np.isfinite(out))
    _close(out, _variant(op, backend="scipy").apply(T))


@pytest.mark.parametrize("M,P", [(1, 3), (2, 6), (4, 15), (3, 35)])
@pytest.mark.parametrize("form", ["arithmetic", "neighbour"])
def test_stencil_backend_agrees_with_scipy_backend_for_random_couplings(M, P, form):
    """Random conductivity terms and random sparse couplings (any M, P), on the lattice."""
    from test_backend_agreement import random_coupling

    rng = np.random.default_rng(10 * M + P)
    prob = _problem("paper-neumann", 35, "chaos.order=0")
    n = prob.particles.n
    kappa = np.column_stack([50 + rng.uniform(-5, 5, n)] + [rng.standard_normal(n)
                                                            for _ in range(M)])
    args = (prob.pattern, kappa, random_coupling(rng, M, P), 3.8e6, prob.particles.volumes,
            prob.flux_source)
    pos = dict(positions=prob.particles.positions, spacing=prob.particles.spacing)
    a = GalerkinOperator(*args, form=form, **pos)
    assert a.uses_stencil
    scipy_op = GalerkinOperator(*args, form=form, backend="scipy")
    for _ in range(2):
        T = rng.standard_normal((n, P))
        _close(a.rhs(T), scipy_op.rhs(T))


def test_specialized_kernel_equals_the_generic_one(tmp_path, monkeypatch):
    """The lattice kernel with the coupling compiled in (the plain-loop module rendered by
    sssph.operator.backends.plain, cached in SSSPH_KERNEL_DIR) gives the generic
    intrinsic kernel's result; a second request reuses it."""
    import sssph.operator.backends.generated as gen
    from sssph.operator.backends.plain import render_plain_lattice_kernel

    monkeypatch.setenv("SSSPH_KERNEL_DIR", str(tmp_path))
    # numba's own cache directory, when set, may hold this kernel from an earlier session
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    rng = np.random.default_rng(12)
    op = _problem("paper-neumann", 45).operator
    assert not op.specialize                        # small N: generic by default
    T = rng.standard_normal((op.n, op.P))
    ref = _variant(op, backend="scipy").rhs(T)
    generic = op.rhs(T).copy()
    assert not op.needs_compile() and not op.warm_up()
    op.specialize = True
    assert op.needs_compile()                        # nothing in this kernel directory yet
    assert op.warm_up() and not op.needs_compile()
    _close(op.rhs(T), ref)
    np.testing.assert_allclose(op.rhs(T), generic, rtol=1e-13, atol=1e-13 * np.abs(ref).max())
    files = sorted(p.name for p in tmp_path.glob("sssph_lattice_*.py"))
    assert len(files) == 1
    k = gen.load_lattice_kernel(render_plain_lattice_kernel(op.entries, op.kappa.shape[1], op.P,
                                                            op.lattice_tile))
    assert k is op.lattice_kernel
    # the same through the fused epilogue of an explicit stage
    X = rng.standard_normal((op.n, op.P))
    outs = []
    for sp in (False, True):
        op.specialize = sp
        out = np.empty_like(T)
        d = op.fused(T, out, cx=1.0, X=X, cs=1.0, gs=1.0 / op.rho_c, gp=1.0 / op.norms)
        outs.append((out, d))
    _close(outs[1][0], outs[0][0], 1e-13)
    assert np.isclose(outs[1][1], outs[0][1], rtol=1e-12)


def test_specialized_kernel_falls_back_without_a_writable_directory(tmp_path, monkeypatch):
    import sssph.operator.backends.generated as gen
    from sssph.operator.backends.plain import render_plain_lattice_kernel

    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    monkeypatch.setenv("SSSPH_KERNEL_DIR", str(blocker / "kernels"))
    op = _problem("paper-dirichlet", 20, "chaos.order=1").operator
    src = render_plain_lattice_kernel(op.entries, op.kappa.shape[1], op.P, op.lattice_tile)
    assert gen.load_lattice_kernel(src) is None
    op.specialize = True                              # falls back to the generic kernel
    T = np.random.default_rng(3).standard_normal((op.n, op.P))
    _close(op.apply(T), _variant(op, backend="scipy").apply(T))
    big = _problem("paper-dirichlet", 150, "conductivity.kl_terms=3").operator
    assert big.specialize                             # N >= 20 000, P = 10
    xi = np.random.default_rng(0).standard_normal((8, big.kappa.shape[1] - 1))
    assert not big.with_coupling(ModeCoupling.batch(xi)).specialize   # values change
    monkeypatch.setenv("SSSPH_SPECIALIZE", "off")
    assert not _problem("paper-dirichlet", 150).operator.specialize
    monkeypatch.setenv("SSSPH_SPECIALIZE", "on")
    assert _problem("paper-dirichlet", 12).operator.specialize


def test_a_run_says_when_it_compiles_a_kernel_first(monkeypatch, capsys):
    """Before a long first compile, a run with progress output says so and compiles
    before the steps are timed; without it, it says nothing."""
    import sssph
    from sssph.operator.galerkin import GalerkinOperator as G

    calls = []
    monkeypatch.setattr(G, "needs_compile", lambda self: True)
    monkeypatch.setattr(G, "warm_up", lambda self: calls.append(self.n) or True)
    case = ["domain.resolution=12", "time.end=1.0", "time.output_interval=1.0"]
    sssph.run("paper-dirichlet", case, progress="log")
    err = capsys.readouterr().err
    assert "compiling the operator kernel" in err and calls == [144]
    sssph.run("paper-dirichlet", case, progress=False)
    assert "compiling" not in capsys.readouterr().err and calls == [144, 144]


def test_the_generic_kernel_module_is_the_rendering():
    """sssph/operator/backends/lattice_kernel.py is generated: it must equal the template's
    generic rendering (regenerate with sssph.operator.backends.generated.write_generic_kernel())."""
    from pathlib import Path

    import sssph.operator.backends.generated as gen
    import sssph.operator.backends.lattice_kernel as lk

    assert Path(lk.__file__).read_text() == gen.render_lattice_kernel()
    with pytest.raises(ValueError, match="unknown kernel parts"):
        gen.render_lattice_kernel(parts=("copy", "nonsense"))
    partial = gen.render_lattice_kernel(parts=("copy", "epilogue"))
    assert "stencil_plane(Tt" not in partial and "copy_row(" in partial
