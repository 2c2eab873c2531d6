"""The plain-loop lattice kernel (sssph.operator.backends.plain) gives the intrinsic
lattice kernel's result, and the scipy backend's, to round-off: Dirichlet and Neumann
plates, P = 5 and 15, both pair forms, with the fused epilogue of an explicit stage
(cx ≠ 0, sources, scalings) and its returned Σ X ⊙ out, on the same plan
(LatticeArrays, LatticeScratch) as the intrinsic kernel.

Like tests/test_stencil.py, these compare the code with itself (the same pattern,
weights and conductivity arrays), not with an independent reference. Each coupling
structure compiles once per module (a minute or two on a busy machine): P = 5 and 15
share one kernel directory for all tests here.
"""

import numpy as np
import pytest

from sssph.config import load_case
from sssph.driver.problem import build_problem
from sssph.operator.backends.arguments import Epilogue
from sssph.operator.backends.lattice import lattice_arrays, lattice_buffers
from sssph.operator.backends.plain import (load_plain_lattice_kernel, plain_tile_layout,
                                           render_plain_lattice_kernel)
from sssph.operator.galerkin import GalerkinOperator

KL = ["conductivity.kl_terms=4", "conductivity.kl_cluster_tolerance=0"]


@pytest.fixture(scope="module")
def kernel_dir(tmp_path_factory):
    """One kernel directory (SSSPH_KERNEL_DIR) for the module's tests, so that each
    rendered kernel compiles once."""
    d = tmp_path_factory.mktemp("plain_kernels")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("SSSPH_KERNEL_DIR", str(d))
        yield d


def _operator(case, res, order, form=None, backend="compiled"):
    op = build_problem(load_case(case, [f"domain.resolution={res}",
                                        f"chaos.order={order}", *KL])).operator
    if (form is None or form == op.form) and backend == "compiled":
        return op
    return GalerkinOperator(op.pattern, op.kappa, op.coupling, op.rho_c, op.volumes,
                            op.flux_source, form=form or op.form, backend=backend,
                            positions=op.data.positions, spacing=op.data.spacing)


def _epilogue(op, T, out, cx, X, xs, xp, gs, gp, cs):
    """The Epilogue as GalerkinOperator.fused builds it (xp, gp padded to Pp)."""
    Pp = op.cdata.Pp
    xpp = np.zeros(Pp)
    xpp[:op.P] = xp
    gpp = np.zeros(Pp)
    gpp[:op.P] = gp
    return Epilogue(T.reshape(-1), T.shape[1], out.reshape(-1), out.shape[1], float(cx),
                    X.reshape(-1), X.shape[1], xs, xpp, gs, gpp, float(cs), op.cdata.srow,
                    op.cdata.svf)


def _close(a, ref, tol=1e-12):
    np.testing.assert_allclose(a, ref, rtol=tol, atol=tol * np.abs(ref).max())


@pytest.mark.parametrize("order", [1, 2])                       # P = 5, 15
@pytest.mark.parametrize("case,res", [("paper-dirichlet", 30), ("paper-neumann", 45)])
@pytest.mark.parametrize("form", ["arithmetic", "neighbour"])
def test_plain_kernel_equals_the_intrinsic_kernel_and_scipy(kernel_dir, case, res, order,
                                                            form):
    op = _operator(case, res, order, form)
    assert op.uses_stencil and op.P == {1: 5, 2: 15}[order] and op.form == form
    plan = op.plan()
    kernel = load_plain_lattice_kernel(op.entries, op.kappa.shape[1], op.P, op.lattice_tile)
    assert kernel is not None and kernel is not plan.kernel
    rng = np.random.default_rng(7 + order)
    n, P = op.n, op.P
    T = rng.standard_normal((n, P))
    X = rng.standard_normal((n, P))
    xs = 1.0 + rng.random(n)
    xp = 1.0 + rng.random(P)
    gs = 1.0 / op.rho_c
    gp = 1.0 / op.norms
    args = dict(cx=0.75, X=X, xs=xs, xp=xp, gs=gs, gp=gp, cs=1.0)
    # the intrinsic kernel the operator uses (through fused) ...
    ref = np.empty_like(T)
    dot_ref = op.fused(T, ref, **args)
    # ... the plain one on the same plan ...
    out = np.full_like(T, np.nan)
    dot = kernel(plan.arrays, plan.coupling, _epilogue(op, T, out, **args), plan.scratch)
    _close(out, ref)
    assert np.isclose(dot, dot_ref, rtol=1e-12, atol=0.0)
    # ... and the scipy backend
    sc = _operator(case, res, order, form, backend="scipy")
    out_sc = np.empty_like(T)
    dot_sc = sc.fused(T, out_sc, **args)
    _close(out, out_sc)
    assert np.isclose(dot, dot_sc, rtol=1e-12, atol=0.0)
    # without the X term (rhs: cs = 1, no scalings): X is not read
    out0 = np.empty_like(T)
    zero = kernel(plan.arrays, plan.coupling,
                  _epilogue(op, T, out0, 0.0, np.full_like(T, np.nan), np.ones(n),
                            np.ones(P), np.ones(n), np.ones(P), 1.0), plan.scratch)
    assert zero == 0.0
    _close(out0, sc.rhs(T))


def test_padded_rows_and_the_shape_check(kernel_dir):
    """Padded state rows (ld > P): the first P columns are the result, columns P..Pp are
    zeroed as the intrinsic kernel does; a plan with another tile shape is refused."""
    op = _operator("paper-dirichlet", 30, 1)
    plan = op.plan()
    kernel = load_plain_lattice_kernel(op.entries, op.kappa.shape[1], op.P, op.lattice_tile)
    rng = np.random.default_rng(3)
    n, P, Pp = op.n, op.P, op.cdata.Pp
    Tpad = rng.standard_normal((n, Pp + 3))
    T = np.ascontiguousarray(Tpad[:, :P])
    ones_n, ones_p = np.ones(n), np.ones(P)
    outs = []
    for fn in (plan.kernel, kernel):
        out = np.full((n, Pp + 3), 5.0)
        fn(plan.arrays, plan.coupling,
           _epilogue(op, Tpad, out, 1.0, Tpad, ones_n, ones_p, ones_n, ones_p, 1.0),
           plan.scratch)
        outs.append(out)
    _close(outs[1][:, :P], outs[0][:, :P])
    assert np.all(outs[1][:, P:Pp] == 0.0) and np.all(outs[0][:, P:Pp] == 0.0)
    assert np.all(outs[1][:, Pp:] == 5.0)
    _close(outs[1][:, :P], op.rhs(T) + Tpad[:, :P])
    # the kernel is rendered for 32 x 32 tiles: a plan of 32 x 16 tiles is refused
    arrays = lattice_arrays(op.lattice_tiles((32, 16)), op.lattice)
    scratch = lattice_buffers(op.lattice_tiles((32, 16)), Pp, plan.scratch.Ts.shape[0])
    with pytest.raises(ValueError, match="another shape"):
        kernel(arrays, plan.coupling,
               _epilogue(op, T, np.empty_like(T), 0.0, T, ones_n, ones_p, ones_n, ones_p,
                         0.0), scratch)


def test_rendering():
    """The rendering: literals of the coupling and of the tile, no vector intrinsics."""
    op = _operator("paper-dirichlet", 12, 1)
    src = render_plain_lattice_kernel(op.entries, op.kappa.shape[1], op.P, (32, 32))
    assert "vload" not in src and "transpose8" not in src and "simd" not in src
    assert "PS = 1480" in src and "P = 5\n" in src and "K = 5\n" in src
    lay = plain_tile_layout((32, 32))
    lt = op.lattice_tiles((32, 32))
    assert (lay["nxl"], lay["stride"]) == (lt.nxl, lt.stride) and lay["nsites"] == lt.sites
    assert src == render_plain_lattice_kernel(op.entries, op.kappa.shape[1], op.P)
    with pytest.raises(ValueError, match="multiple of 32"):
        plain_tile_layout((24, 8))
    with pytest.raises(ValueError, match="out of range"):
        render_plain_lattice_kernel(op.entries, 2, op.P)
