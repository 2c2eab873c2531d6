"""The SPH conduction operator: consistency on polynomials, symmetry, conservation."""

import numpy as np
import pytest

from sssph.config import load_case
from sssph.sph.conduction import build_pattern, laplacian_matrix
from sssph.sph.particles import GhostLayer, lattice
from sssph.driver.problem import build_problem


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


def _pair_defect(pattern, volumes, k, T):
    """½ Σ_p V_i w_p (k_j - k_i)(T_j - T_i) over the pairs (ghost pairs folded onto their
    sources, which carry the source's k and, behind an insulated wall, its T): the
    energy rate by which the k_j form differs from the arithmetic (k_i + k_j)/2 one,
    because V_i w_ij is symmetric (columns of T: one defect per column)."""
    i, j = pattern.rows(), pattern.col
    vw = (volumes[i] * pattern.weight)[:, None] if np.ndim(T) > 1 else volumes[i] * pattern.weight
    dk = (k[j] - k[i])[:, None] if np.ndim(T) > 1 else k[j] - k[i]
    return 0.5 * np.sum(vw * dk * (T[j] - T[i]), axis=0)


def _deterministic_operator(prob, k, form):
    from sssph.operator.galerkin import GalerkinOperator
    from sssph.operator.coupling import deterministic_coupling

    return GalerkinOperator(prob.pattern, k[:, None], deterministic_coupling(), 3.8e6,
                            prob.particles.volumes, form=form)


def _smooth_fields(prob):
    """k = 50 + 10 cos(πu), T = cos(πu) + cos(2πv)/2 (u, v ∈ [0, 1] across the 0.1 m plate):
    zero normal derivatives at the walls, ∫ ∇k·∇T dA = 10 (π/L)² L²/2 = 5π² W/m."""
    x, y = prob.particles.positions.T
    u, v = (x + 0.05) / 0.1, (y + 0.05) / 0.1
    grad_dot = 10.0 * (np.pi / 0.1) ** 2 * np.sin(np.pi * u) ** 2
    k = 50.0 + 10.0 * np.cos(np.pi * u)
    return k, np.cos(np.pi * u) + 0.5 * np.cos(2 * np.pi * v), grad_dot


@pytest.mark.parametrize("field", ["uniform", "smooth", "random"])
def test_insulated_arithmetic_form_conserves_energy(field):
    """(k_i + k_j)/2: Σ_i V_i (L T)_i = 0 to round-off on an insulated plate, for any k."""
    prob = _insulated(extra=("chaos.order=0",))
    rng = np.random.default_rng(1)
    k = {"uniform": np.full(prob.particles.n, 50.0), "smooth": _smooth_fields(prob)[0],
         "random": 50.0 + rng.uniform(-20.0, 20.0, prob.particles.n)}[field]
    op = _deterministic_operator(prob, k, "arithmetic")
    smooth = k if field != "uniform" else prob.particles.positions[:, 0] ** 2
    for T in (rng.standard_normal(op.n), smooth):
        r = op.rhs(T[:, None])[:, 0]
        assert abs(np.sum(op.volumes * r)) < 1e-12 * np.sum(op.volumes * np.abs(r))


def test_neighbour_form_does_not_conserve_energy():
    """k_j (the paper's eq. 17): Σ_i V_i (L T)_i = ½ Σ_ij V_i w_ij (k_j - k_i)(T_j - T_i)
    (to round-off), so it vanishes for a uniform k only; for T = k it is
    ½ Σ V_i w_ij (k_j - k_i)² > 0: the plate heats itself. Measured at 14², T = k:
    490 W/m of Σ V|LT| = 3.3 kW/m for the smooth k of _smooth_fields (≈ ∫ |∇k|² dA
    = 50π² = 493 W/m), 5.6e4 of 2.3e5 W/m for a random k in 50 ± 20."""
    prob = _insulated(extra=("chaos.order=0",))
    rng = np.random.default_rng(2)
    n = prob.particles.n
    V = prob.particles.volumes
    uniform = np.full(n, 50.0)
    op = _deterministic_operator(prob, uniform, "neighbour")
    for T in (rng.standard_normal(n), prob.particles.positions[:, 0] ** 2):
        r = op.rhs(T[:, None])[:, 0]
        assert abs(np.sum(V * r)) < 1e-12 * np.sum(V * np.abs(r))
    for k in (_smooth_fields(prob)[0], 50.0 + rng.uniform(-20.0, 20.0, n)):
        op = _deterministic_operator(prob, k, "neighbour")
        for T in (rng.standard_normal(n), k):
            r = op.rhs(T[:, None])[:, 0]
            scale = np.sum(V * np.abs(r))
            defect = _pair_defect(prob.pattern, V, k, T)
            assert abs(np.sum(V * r) - defect) < 1e-12 * scale
        assert defect > 1e-2 * scale                         # T = k: energy is created


def test_neighbour_form_adds_grad_k_dot_grad_t():
    """The k_j form is k ∇²T + 2 ∇k·∇T = ∇·(k∇T) + ∇k·∇T, not ∇·(k∇T): pointwise the
    difference from the arithmetic form tends to ∇k·∇T, and the energy it creates on an
    insulated plate to ∫ ∇k·∇T dA = 5π² W/m, both at second order (measured: relative
    errors 6.9e-3, 1.7e-3 of the integral at 14², 28²). The error does not shrink with
    refinement: this form solves another equation where k varies."""
    errors, pointwise = [], []
    for res in (14, 28):
        prob = _insulated(res=res, extra=("chaos.order=0",))
        k, T, grad_dot = _smooth_fields(prob)
        V = prob.particles.volumes
        rn = _deterministic_operator(prob, k, "neighbour").rhs(T[:, None])[:, 0]
        ra = _deterministic_operator(prob, k, "arithmetic").rhs(T[:, None])[:, 0]
        assert abs(np.sum(V * ra)) < 1e-12 * np.sum(V * np.abs(ra))
        errors.append(abs(np.sum(V * rn) / (5 * np.pi**2) - 1.0))
        pointwise.append(np.abs(rn - ra - grad_dot).max() / grad_dot.max())
    assert errors[1] < 3e-3 and pointwise[1] < 1.5e-2
    assert errors[0] / errors[1] > 3.5 and pointwise[0] / pointwise[1] > 3.5   # second order


@pytest.mark.parametrize("form", ["arithmetic", "neighbour"])
def test_insulated_galerkin_operator_energy(form):
    """The stochastic run of an insulated plate: k̄ is uniform, but the KL terms
    √λ_m φ_m(x) vary, so with k_j each L_m (m ≥ 1) creates or destroys energy in the
    modes it couples:
    Σ_i V_i (G T)_iβ = Σ_m Σ_α C_m[α, β] ½ Σ V_i w (κ_mj - κ_mi)(T_αj - T_αi);
    the arithmetic form conserves every mode (measured at 14², M = 5, order 1, random T:
    |Σ V G T| up to 3.5 W/m of Σ V|G T| = 1.2e5 W/m with k_j)."""
    prob = _insulated(extra=(f"sph.conductivity_mean={form}", "chaos.order=1"))
    op = prob.operator
    T = np.random.default_rng(1).standard_normal((op.n, op.P))
    r = op.rhs(T)
    total = np.sum(op.volumes[:, None] * r, axis=0)             # (P,)
    scale = np.sum(op.volumes[:, None] * np.abs(r))
    if form == "arithmetic":
        assert np.abs(total).max() < 1e-12 * scale
        return
    C = op.coupling.dense()                                      # (M+1, P, P)
    want = sum(_pair_defect(prob.pattern, op.volumes, op.kappa[:, m], T) @ C[m]
               for m in range(op.kappa.shape[1]))
    np.testing.assert_allclose(total, want, rtol=0, atol=1e-12 * scale)
    assert np.abs(total).max() > 1e-6 * scale
    assert abs(_pair_defect(prob.pattern, op.volumes, op.kappa[:, 0], T[:, 0])) < 1e-12 * scale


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


def test_compiled_and_scipy_backends_agree_deterministic():
    """Backend agreement (same pattern and arrays): not an independent reference."""
    case = load_case("paper-neumann", ["domain.resolution=15", "chaos.order=0",
                                       "sph.artificial_diffusion=0.5"])
    a = build_problem(case)
    b = build_problem(case, ["sph.operator=scipy"])
    T = np.random.default_rng(3).standard_normal((a.operator.n, 1))
    np.testing.assert_allclose(a.operator.rhs(T), b.operator.rhs(T), rtol=1e-12, atol=1e-9)
