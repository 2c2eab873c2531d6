"""The SPH conduction operator: consistency on polynomials, symmetry, conservation."""

import numpy as np
import pytest

from sssph.case import load_case
from sssph.conduction import build_pattern, laplacian_matrix
from sssph.particles import GhostLayer, lattice
from sssph.simulation import build_problem


def _free_pattern(res=30, correction=True, size=(1.0, 1.0)):
    p = lattice(size, res)
    none = GhostLayer(np.zeros((0, 2)), np.zeros(0), np.zeros(0, np.int64), np.zeros(0),
                      np.zeros(0))
    pat = build_pattern(p, none, correction=correction)
    half = np.array(size) / 2
    # particles whose neighbours (2h) all have complete neighbourhoods (another 2h)
    inner = np.all(np.abs(p.positions) < half - 4 * p.h - 1e-9, axis=1)
    L, _ = laplacian_matrix(pat, np.ones(pat.nnz))
    return p, L, inner


@pytest.mark.parametrize("correction", [True, False])
def test_linear_fields_are_exact(correction):
    p, L, inner = _free_pattern(correction=correction)
    x, y = p.positions.T
    for T in (np.ones_like(x), 3.0 * x - 2.0 * y + 1.0):
        assert np.abs((L @ T)[inner]).max() < 1e-9 * np.abs(L).max()


def test_quadratic_laplacian_exact_with_correction():
    p, L, inner = _free_pattern(correction=True)
    x, y = p.positions.T
    T = x**2 + 3.0 * y**2 - x * y + 0.5 * x
    np.testing.assert_allclose((L @ T)[inner], 8.0, rtol=1e-10)


def test_quadratic_laplacian_biased_without_correction():
    """Without the correction the lattice sum misses the Laplacian by a fixed relative
    amount at every resolution (the error floor that the correction removes)."""
    rels = []
    for res in (20, 40):
        p, L, inner = _free_pattern(res=res, correction=False)
        x, y = p.positions.T
        rels.append(np.abs((L @ (x**2 + y**2))[inner] / 4.0 - 1.0))
    assert 1e-4 < rels[0].min() and 1e-4 < rels[1].min()
    np.testing.assert_allclose(rels[0].mean(), rels[1].mean(), rtol=1e-6)


def test_linear_steady_state_with_mirrored_walls_is_exact():
    """Dirichlet left/right, insulated top/bottom: the linear profile is an exact discrete
    steady state, including near the walls and in the corners (ghost maps)."""
    case = load_case("paper-dirichlet", [
        "domain.resolution=24", "domain.size=[0.1, 0.07]", "chaos.order=0",
        'boundary.right={type="dirichlet", temperature=20.0}',
        'boundary.top={type="neumann", heat_flux=0.0}',
        'boundary.bottom={type="neumann", heat_flux=0.0}'])
    prob = build_problem(case)
    x = prob.particles.positions[:, 0]
    T = (100.0 + (20.0 - 100.0) * (x + 0.05) / 0.1)[:, None]
    r = prob.operator.rhs(T)
    scale = np.abs(prob.operator.source).max()
    assert np.abs(r).max() < 1e-11 * scale


def _insulated(res=14, extra=()):
    sides = [f'boundary.{s}={{type="neumann", heat_flux=0.0}}' for s in
             ("left", "right", "bottom", "top")]
    return build_problem(load_case("paper-dirichlet", [f"domain.resolution={res}", *sides,
                                                       *extra]))


@pytest.mark.parametrize("form", ["arithmetic", "neighbour"])
def test_insulated_operator_conserves_energy(form):
    prob = _insulated(extra=(f"sph.conductivity_mean={form}", "chaos.order=0"))
    op = prob.operator
    T = np.random.default_rng(1).standard_normal((op.n, op.P))
    total = np.sum(op.volumes[:, None] * op.rhs(T))
    scale = np.sum(op.volumes[:, None] * np.abs(op.rhs(T)))
    if form == "arithmetic":
        assert abs(total) < 1e-12 * scale
    else:
        # the paper's k_j form is not symmetric; with a uniform k it still conserves
        assert abs(total) < 1e-12 * scale


def test_volume_weighted_operator_is_symmetric_and_negative():
    prob = build_problem(load_case("paper-dirichlet", ["domain.resolution=12",
                                                       "chaos.order=0"]))
    L = prob.operator.mean_matrix()
    VL = (prob.particles.volumes[:, None] * L.toarray())
    np.testing.assert_allclose(VL, VL.T, atol=1e-12 * np.abs(VL).max())
    assert np.linalg.eigvalsh(0.5 * (VL + VL.T)).max() < 0.0   # Dirichlet: definite


def test_heat_flows_from_hot_to_cold():
    """A hot particle in a cold plate cools, its neighbours warm (the sign of eq. 17)."""
    prob = _insulated(extra=("chaos.order=0",))
    op = prob.operator
    T = np.zeros((op.n, 1))
    centre = int(np.argmin(np.linalg.norm(prob.particles.positions, axis=1)))
    T[centre] = 1.0
    d = op.time_derivative(T)[:, 0]
    assert d[centre] < 0
    assert np.all(np.delete(d, centre) >= 0)
    assert (d > 0).sum() == 20   # the 20 neighbours of a lattice particle with h = 1.3 dx


def test_compiled_operator_equals_reference_deterministic():
    case = load_case("paper-neumann", ["domain.resolution=15", "chaos.order=0",
                                       "sph.artificial_diffusion=0.5"])
    a = build_problem(case)
    b = build_problem(case, ["sph.operator=scipy"])
    T = np.random.default_rng(3).standard_normal((a.operator.n, 1))
    np.testing.assert_allclose(a.operator.rhs(T), b.operator.rhs(T), rtol=1e-12, atol=1e-9)
