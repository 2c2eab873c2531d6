"""Backend agreement: the fused Galerkin operator and the scipy backend Σ_k (L_k T) C_k
(and ``assembled()``) give the same result. They share the pattern, the pair weights and the
conductivity arrays, so this checks the compiled kernels against a plain formulation of the
same code, not the operator against an independent reference."""

import numpy as np
import pytest

from sssph.config import load_case
from sssph.operator.galerkin import GalerkinOperator
from sssph.operator.coupling import ModeCoupling
from sssph.driver.problem import build_problem


def random_coupling(rng, M, P, density=0.3):
    """A random symmetric sparse tensor with c[0] = diag(norms)."""
    norms = rng.uniform(1.0, 6.0, P)
    ks, als, bes, vals = list(range(0, 1)) * P, list(range(P)), list(range(P)), list(norms)
    ks = [0] * P
    for k in range(1, M + 1):
        for a in range(P):
            for b in range(a, P):
                if rng.random() < density:
                    v = rng.standard_normal()
                    ks += [k, k] if a != b else [k]
                    als += [a, b] if a != b else [a]
                    bes += [b, a] if a != b else [a]
                    vals += [v, v] if a != b else [v]
    return ModeCoupling(np.array(ks), np.array(als), np.array(bes), np.array(vals), norms,
                        M + 1, 1.0)


@pytest.mark.parametrize("M,P", [(0, 1), (1, 3), (2, 6), (4, 15), (3, 35)])
@pytest.mark.parametrize("form", ["arithmetic", "neighbour"])
def test_compiled_and_scipy_backends_agree_on_random_states(M, P, form):
    rng = np.random.default_rng(100 * M + P)
    case = load_case("paper-neumann", ["domain.resolution=13", "chaos.order=0",
                                       'boundary.top={type="neumann", heat_flux=-3.0e4}'])
    prob = build_problem(case)
    n = prob.particles.n
    kappa = np.column_stack([50 + rng.uniform(-5, 5, n)] + [rng.standard_normal(n)
                                                            for _ in range(M)])
    coup = random_coupling(rng, M, P)
    args = (prob.pattern, kappa, coup, 3.8e6, prob.particles.volumes, prob.flux_source)
    for diffusion in (0.0, 1.0e3):
        a = GalerkinOperator(*args, form=form, diffusion=diffusion, backend="compiled")
        b = GalerkinOperator(*args, form=form, diffusion=diffusion, backend="scipy")
        for _ in range(3):
            T = rng.standard_normal((n, P))
            ra, rb = a.rhs(T), b.rhs(T)
            np.testing.assert_allclose(ra, rb, rtol=1e-11, atol=1e-11 * np.abs(rb).max())
        # and the operator's own assembled matrix agrees with both backends
        T = rng.standard_normal((n, P))
        np.testing.assert_allclose(a.apply(T).ravel(), a.assembled() @ T.ravel(),
                                   rtol=1e-11, atol=1e-11 * np.abs(a.apply(T)).max())


def test_arithmetic_form_is_symmetric_in_the_volume_inner_product():
    rng = np.random.default_rng(7)
    prob = build_problem(load_case("paper-dirichlet", ["domain.resolution=10", "chaos.order=0"]))
    n = prob.particles.n
    kappa = np.column_stack([50 + rng.uniform(-5, 5, n), rng.standard_normal(n)])
    op = GalerkinOperator(prob.pattern, kappa, random_coupling(rng, 1, 4), 1.0,
                          prob.particles.volumes)
    A = op.assembled().toarray()
    VA = np.repeat(prob.particles.volumes, 4)[:, None] * A
    np.testing.assert_allclose(VA, VA.T, atol=1e-12 * np.abs(VA).max())


@pytest.mark.parametrize("extra", [
    [],
    ["material.specific_heat={mean=490.0,std=49.0}"],
    ["material.specific_heat={mean=490.0,std=49.0}", "sph.artificial_diffusion=1.0"],
], ids=["films", "films-heat-capacity", "films-heat-capacity-diffusion"])
def test_the_inputs_matrices_in_one_sparse_product_equal_the_reference(extra):
    """The random film coefficients' lever matrices and mode couplings (and, with a
    random heat capacity, the levers' and the artificial diffusion's Qᵀ E Q) applied as
    one sparse (NP, NP) product equal Σ (A T) C with dense C, pass by pass."""
    from case_files import assert_fused_matches_reference

    walls = [f"boundary.{s}={{type='convection',heat_transfer_coefficient={{mean=50.0,"
             f"std=10.0,distribution='lognormal'}},ambient_temperature={{mean=20.0,"
             f"std=2.0}}}}" for s in ("right", "top")]
    op = build_problem("paper-dirichlet", ["domain.resolution=12", "conductivity.kl_terms=1",
                                           "chaos.order=2"] + walls + extra).operator
    assert op.cdata.extra_matrix is not None and op.cdata.extras
    assert_fused_matches_reference(op)
    x = np.random.default_rng(3).standard_normal((op.n, op.P))
    ref = op._apply_reference(x).ravel()
    assert np.abs(op.assembled() @ x.ravel() - ref).max() < 1e-13 * np.abs(ref).max()
