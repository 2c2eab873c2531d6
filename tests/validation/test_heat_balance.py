"""The heat balance on shapes (issue 26, item 4): second-order particle volumes, a wall
closure that conserves heat and injects exactly q·(perimeter), and the walls' powers.

The references do not come from the code under test: closed-form geometry (areas and
first moments of cut cells, integrals of polynomials over disks, annuli and a plate
with a hole), the injected energy q |Γ| t, the logarithmic profile of an annulus, and
the Bessel series of a disk held at a wall temperature with its wall power
4πk(T_w − T0) Σ_n exp(−λ_n² a t/R²). Transients are the exact exponential of the
semi-discrete system (``scipy.sparse.linalg.expm_multiply``): no time-stepping error.
Every check runs at several resolutions and times, so non-convergence fails it.
"""

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.special import jn_zeros

from sssph.config.load import case_from_dict
from sssph.driver.power import wall_power_terms
from sssph.driver.problem import build_problem
from sssph.sph.balance import balanced_ghosts
from sssph.sph.conduction import build_pattern, laplacian_matrix, neumann_source
from sssph.sph.domain import Wall
from sssph.sph.particles import shape_grid, shape_particles
from sssph.sph.shapes import annulus, disk, polygon

K, RHO_C = 50.0, 3.85e6
R, RI = 0.05, 0.02
Q = 1e5
PLATE = [[-0.05, -0.03], [0.05, -0.03], [0.05, 0.03], [-0.05, 0.03]]
HOLE_C, HOLE_R = (-0.015, 0.0), 0.012


def _shapes():
    """The issue's three shapes, each heated by Q through one curved wall: the disk's,
    the annulus' inner wall (outer insulated), the plate's round hole (edges insulated)."""
    plate = polygon(PLATE, holes=[{"center": list(HOLE_C), "radius": HOLE_R}])
    return {
        "disk": (disk(R), {"outer": Wall.neumann(Q)}, 2 * np.pi * R),
        "annulus": (annulus(R, RI), {"inner": Wall.neumann(Q), "outer": Wall.neumann(0.0)},
                    2 * np.pi * RI),
        "plate-hole": (plate, {**{f"edge{k}": Wall.neumann(0.0) for k in range(4)},
                               "hole0": Wall.neumann(Q)}, 2 * np.pi * HOLE_R),
    }


def _operator(shape, resolution, walls):
    p = shape_particles(shape, resolution)
    g = balanced_ghosts(p, shape, resolution, walls, 2 * p.h * (1 + 1e-9), conductivity=K)
    pat = build_pattern(p, g)
    L, b = laplacian_matrix(pat, np.full(pat.nnz, K))
    return p, L, b + neumann_source(pat)


def _states(L, b, n, times, t0):
    """T(t) of ρc dT/dt = L T + b from T0, exactly in time."""
    A = sp.bmat([[L / RHO_C, (b / RHO_C)[:, None]], [None, sp.csr_matrix((1, 1))]]).tocsc()
    y0 = np.concatenate([np.full(n, t0), [1.0]])
    return [spla.expm_multiply(t * A, y0)[:n] for t in times]


def _order(res, err):
    return -np.polyfit(np.log(res), np.log(err), 1)[0]


# --------------------------------------------------------------------------- geometry
def test_cut_cells_have_their_exact_areas_and_moments():
    # a triangle's own cell, and a cell cut by its hypotenuse x + y = 1
    tri = polygon([[0, 0], [1, 0], [0, 1]])
    a, m = tri.cell_areas(np.array([[0.5, 0.5], [0.5, 0.5]]), 1.0)
    np.testing.assert_allclose(a, [0.5, 0.5], rtol=1e-14)
    np.testing.assert_allclose(m, [[1 / 6, 1 / 6]] * 2, rtol=1e-14)
    a, m = tri.cell_areas(np.array([[0.5, 0.5]]), 0.5)      # [0.25, 0.75]²: 0.25 − 0.125
    np.testing.assert_allclose(a, [0.125], rtol=1e-14)
    # the unit circle: its right half ([0, 2] × [−1, 1]), the cap x > 1/2, whole
    # ([0.5, 2.5] × [−1, 1]: r² acos d − d √(r² − d²), x-moment ⅔ (r² − d²)^{3/2}) and
    # its upper half ([0.5, 2.5] × [0, 2]: y-moment ½ ∫_{1/2}^{1} (1 − x²) dx)
    c = disk(1.0)
    a, m = c.cell_areas(np.array([[1.0, 0.0], [1.5, 0.0], [1.5, 1.0]]), 2.0)
    cap = np.arccos(0.5) - 0.5 * np.sqrt(0.75)
    np.testing.assert_allclose(a, [np.pi / 2, cap, cap / 2], rtol=1e-13)
    np.testing.assert_allclose(m[:2], [[2 / 3, 0.0], [2 / 3 * 0.75 ** 1.5, 0.0]], atol=1e-14)
    np.testing.assert_allclose(m[2], [1 / 3 * 0.75 ** 1.5, 0.5 * ((1 - 1 / 3) - (0.5 - 0.5 ** 3 / 3))],
                               rtol=1e-13)


@pytest.mark.parametrize("res", [7, 8, 20, 33, 80])
def test_the_cells_of_a_lattice_hold_the_exact_area_and_moments(res):
    """Σ over all cells of |C ∩ Ω| and ∫_{C∩Ω} x: the area and the first moment, to
    round-off, with circles tangent to cell edges (resolutions 7 and 8) and holes of both
    kinds."""
    shapes = [
        (disk(R), np.pi * R ** 2, (0.0, 0.0)),
        (annulus(R, RI, center=(0.01, -0.02)), np.pi * (R ** 2 - RI ** 2), (0.01, -0.02)),
    ]
    sq = [[0.015, -0.01], [0.035, -0.01], [0.035, 0.01], [0.015, 0.01]]
    plate = polygon(PLATE, holes=[{"center": list(HOLE_C), "radius": HOLE_R},
                                  {"vertices": sq}])
    area = 0.1 * 0.06 - np.pi * HOLE_R ** 2 - 0.02 * 0.02
    mx = -np.pi * HOLE_R ** 2 * HOLE_C[0] - 0.02 ** 2 * 0.025
    shapes.append((plate, area, (mx / area, 0.0)))
    for shape, exact, centroid in shapes:
        grid, dx = shape_grid(shape, res, 2)
        a, m = shape.cell_areas(grid, dx)
        assert a.min() > -1e-12 * dx * dx and a.max() < dx * dx * (1 + 1e-12)
        assert a.sum() == pytest.approx(exact, rel=1e-13)
        np.testing.assert_allclose(m.sum(axis=0) / exact, centroid, atol=1e-14)


def _integral(shape_name):
    """∫ f over the shape of f = (x² + 2y²)/R² + x⁴/R⁴, in closed form."""
    def disk_int(r, cx=0.0):
        # ∫ x², ∫ y², ∫ x⁴ over the disk of radius r centred at (cx, 0)
        ix2 = cx ** 2 * np.pi * r ** 2 + np.pi * r ** 4 / 4
        iy2 = np.pi * r ** 4 / 4
        ix4 = cx ** 4 * np.pi * r ** 2 + 6 * cx ** 2 * np.pi * r ** 4 / 4 + np.pi * r ** 6 / 8
        return (ix2 + 2 * iy2) / R ** 2 + ix4 / R ** 4
    if shape_name == "disk":
        return disk_int(R)
    if shape_name == "annulus":
        return disk_int(R) - disk_int(RI)
    a, b = 0.05, 0.03
    rect = ((2 * a ** 3 / 3) * 2 * b + 2 * (2 * a) * (2 * b ** 3 / 3)) / R ** 2 \
        + (2 * a ** 5 / 5) * 2 * b / R ** 4
    return rect - disk_int(HOLE_R, HOLE_C[0])


@pytest.mark.parametrize("name", ["disk", "annulus", "plate-hole"])
def test_particle_volumes_are_a_second_order_quadrature(name):
    """Σ V = |Ω| to round-off, and Σ V f(x_i) → ∫ f at second order, the error falling by
    about 4 at each doubling (the midpoint rule's smooth dx²/24 ∫∇²f leads: the cut cells
    do not add a term that changes sign with the lattice)."""
    shape = _shapes()[name][0]
    exact = _integral(name)
    res_list = (20, 40, 80, 160)
    errs = []
    for res in res_list:
        p = shape_particles(shape, res)
        assert p.volumes.sum() == pytest.approx(shape.area, rel=1e-13)
        assert p.volumes.min() > 0.3 * p.spacing[0] ** 2
        x, y = p.positions.T
        f = (x * x + 2 * y * y) / R ** 2 + x ** 4 / R ** 4
        errs.append(abs(p.volumes @ f - exact) / exact)
    # measured 3.5e-3, 9.9e-4, 2.6e-4, 6.6e-5 (disk), 3.0e-3 … 5.9e-5 (annulus), 5.0e-3 …
    # 8.0e-5 (plate): ratios 3.4 to 4.0, rising to 3.9 to 4.0 at the last doubling
    assert _order(res_list, errs) >= 1.85, errs
    assert all(e1 < e0 / 3.3 for e0, e1 in zip(errs, errs[1:])), errs
    assert errs[-1] < errs[-2] / 3.8, errs


# --------------------------------------------------------------------------- heat balance
@pytest.mark.parametrize("name", ["disk", "annulus", "plate-hole"])
def test_the_closure_conserves_heat_and_injects_q_times_the_perimeter(name):
    """At the issue's resolutions (where the power at uniform T was +6.6, −9.9, +19, +4.1,
    +11.8 % off on the disk): Σ_i V_i (L T)_i = 0 for every T (the column sums), and the
    power at uniform T, Σ V s, is q |Γ| to round-off (the issue asks 1e-3)."""
    shape, walls, perimeter = _shapes()[name]
    for res in (20, 24, 30, 36, 40):
        p, L, s = _operator(shape, res, walls)
        column = p.volumes @ L
        scale = p.volumes @ abs(L)
        assert np.abs(column).max() <= 1e-11 * scale.max(), (res, np.abs(column).max())
        power = p.volumes @ s / (Q * perimeter) - 1
        assert abs(power) < 1e-3 and abs(power) < 1e-12, (res, power)


@pytest.mark.parametrize("name", ["disk", "annulus", "plate-hole"])
def test_the_heat_content_is_the_injected_energy_at_every_time(name):
    """Σ ρc V (T − T0) against q |Γ| t at t = 0.1, 1, 3, 10, 30 s. Before: 6.3/4.9/3.3/1.8/
    0.79 % (resolution 20), 17/9.5/5.4/2.6/1.1 % (30), 10/4.6/2.6/1.2/0.53 % (40) on the
    disk; the issue asks 1 % at 40 and 0.3 % at 80. The closure conserves heat, so it
    holds to round-off at every resolution (measured below 1e-12)."""
    shape, walls, perimeter = _shapes()[name]
    times = (0.1, 1.0, 3.0, 10.0, 30.0)
    for res, target in ((20, None), (40, 1e-2), (80, 3e-3)):
        p, L, s = _operator(shape, res, walls)
        for t, T in zip(times, _states(L, s, p.n, times, 20.0)):
            rel = RHO_C * (p.volumes @ (T - 20.0)) / (Q * perimeter * t) - 1
            if target is not None:
                assert abs(rel) < target, (res, t, rel)
            assert abs(rel) < 1e-9, (res, t, rel)


def test_a_pure_flux_annulus_has_its_exact_logarithmic_steady_state():
    """Q in through the inner wall, Q r_i/R out through the outer one: a steady state
    exists only when the injected powers cancel exactly, and then T = C − (Q r_i/k) ln r.
    The singular system L T = −s is solved, its constant set by the heat content of the
    exact field; the error is taken at every particle (orders from 20, 40, 80)."""
    shape = annulus(R, RI)
    walls = {"inner": Wall.neumann(Q), "outer": Wall.neumann(-Q * RI / R)}
    res_list = (20, 40, 80)
    rms, mx = [], []
    for res in res_list:
        p, L, s = _operator(shape, res, walls)
        assert abs(p.volumes @ s) < 1e-12 * Q * 2 * np.pi * RI
        r = np.hypot(*p.positions.T)
        exact = 100.0 - Q * RI / K * np.log(r / RI)
        # a solution of the consistent singular system (least norm), then the constant
        # of the exact field's heat content
        T = spla.lsqr(L, -s, atol=1e-15, btol=1e-15, iter_lim=200000)[0]
        assert np.abs(L @ T + s).max() < 1e-6 * np.abs(s).max()
        T += p.volumes @ (exact - T) / p.volumes.sum()
        e = T - exact
        rms.append(float(np.sqrt(np.mean(e * e))))
        mx.append(float(np.abs(e).max()))
    # measured max 0.11, 0.036, 0.0044 K (rms 0.034, 0.0072, 0.00076) on a rise of 37 K
    assert _order(res_list, rms) >= 1.8 and _order(res_list, mx) >= 1.8, (rms, mx)


def test_a_convection_wall_takes_the_change_with_its_lever():
    """A disk with a source s = 1 MW/m³ and a convection wall (h = 500 W/(m² K), T∞ =
    20 °C): T = T∞ + sR/(2h) + s(R² − r²)/(4k), steady. The convection levers carry the
    change of the ghosts' odd part, so every particle converges at second order, and the
    steady convection loss is the source's power to round-off (conservation)."""
    from sssph.sph.conduction import robin_matrix

    s, h, t_inf = 1e6, 500.0, 20.0
    res_list = (20, 40, 80)
    mx = []
    for res in res_list:
        shape = disk(R)
        p = shape_particles(shape, res)
        walls = {"outer": Wall.convection(h, t_inf)}
        g = balanced_ghosts(p, shape, res, walls, 2 * p.h * (1 + 1e-9), conductivity=K)
        pat = build_pattern(p, g)
        L, b = laplacian_matrix(pat, np.full(pat.nnz, K))
        Rm, r_src = robin_matrix(pat)
        T = spla.spsolve((L + Rm).tocsc(), -(b + r_src + s))
        r = np.hypot(*p.positions.T)
        mx.append(float(np.abs(T - (t_inf + s * R / (2 * h) + s * (R * R - r * r) / (4 * K)))
                        .max()))
        loss = p.volumes @ (Rm @ T + r_src)
        assert loss == pytest.approx(-s * np.pi * R ** 2, rel=1e-11)
    # measured 0.093, 0.024, 0.0055 K (the previous closure: 0.103, 0.026, 0.0061)
    assert _order(res_list, mx) >= 1.8 and mx[-1] < 0.01, mx


# --------------------------------------------------------------------------- wall power
def _disk_case(res, wall, **extra):
    raw = {"name": "disk", "domain": {"shape": "disk", "radius": R, "resolution": res},
           "material": {"conductivity": K, "density": 7700.0, "specific_heat": 500.0},
           "conductivity": {"std": 0.0, "kl_method": "numerical"}, "chaos": {"order": 0},
           "initial": {"temperature": 20.0}, "boundary": {"outer": wall},
           "time": {"end": 30.0, "output_interval": 10.0}}
    raw.update(extra)
    return case_from_dict(raw)


def test_the_dirichlet_wall_power_converges_to_the_bessel_series():
    """A disk at 20 °C, its wall at 100 °C from t = 0: the power in through the wall is
    4πk(T_w − T0) Σ exp(−λ_n² a t/R²), λ_n the roots of J0. ``wall_power`` of the run's
    problem against it at t = 1, 3, 10, 30 s; the issue asks order ≥ 1 (measured 2.2 at
    every time). It is also d/dt of the heat content, to round-off."""
    lam = jn_zeros(0, 400)
    a = K / RHO_C
    times = (1.0, 3.0, 10.0, 30.0)
    res_list = (20, 40, 80)
    err = np.zeros((len(res_list), len(times)))
    for r_i, res in enumerate(res_list):
        prob = build_problem(_disk_case(res, {"type": "dirichlet", "temperature": 100.0}))
        op = prob.operator
        L, s = op.matrices()[0], op.source[:, 0]
        terms = wall_power_terms(prob)
        for t_i, (t, T) in enumerate(zip(times, _states(L, s, op.n, times, 20.0))):
            power = terms.coefficients(T[:, None])[0, 0]
            V = prob.particles.volumes
            assert power == pytest.approx(V @ (L @ T + s), rel=1e-12)
            exact = 4 * np.pi * K * 80.0 * np.sum(np.exp(-lam ** 2 * a * t / R ** 2))
            err[r_i, t_i] = abs(power / exact - 1)
    for t_i, t in enumerate(times):
        assert _order(res_list, err[:, t_i]) >= 1.5, (t, err[:, t_i])
    assert err[-1].max() < 0.02, err


def test_each_dirichlet_wall_of_an_annulus_reports_its_own_power():
    """Walls at 150 and 20 °C, steady: 2πk(T_i − T_o)/ln(R/r_i) in through the inner wall
    and out through the outer one, each converging (orders from 20, 40, 80)."""
    exact = 2 * np.pi * K * 130.0 / np.log(R / RI)
    res_list = (20, 40, 80)
    err = []
    for res in res_list:
        raw = {"name": "ring", "domain": {"shape": "annulus", "radius": R,
                                          "inner_radius": RI, "resolution": res},
               "material": {"conductivity": K},
               "conductivity": {"std": 0.0, "kl_method": "numerical"}, "chaos": {"order": 0},
               "boundary": {"inner": {"type": "dirichlet", "temperature": 150.0},
                            "outer": {"type": "dirichlet", "temperature": 20.0}}}
        prob = build_problem(case_from_dict(raw))
        T = prob.operator.steady_state()
        terms = wall_power_terms(prob)
        assert terms.names == ("inner", "outer")
        inner, outer = terms.coefficients(T)[:, 0]
        err.append(max(abs(inner / exact - 1), abs(outer / exact + 1)))
    # measured 1.3e-3, 5.7e-4, 6.1e-5
    assert _order(res_list, err) >= 1.0 and err[-1] < 1e-3, err


@pytest.mark.parametrize("case, overrides", [
    ("paper-neumann", ["domain.resolution=12"]),
    ("pipe-wall", ["domain.resolution=16", "chaos.order=1", "conductivity.kl_terms=1",
                   "boundary.outer.heat_transfer_coefficient={mean=25.0, std=3.0, "
                   "distribution='uniform'}"]),
    ("plate-holes", ["domain.resolution=30", "chaos.order=1", "conductivity.kl_terms=1",
                     "boundary.hole0.heat_flux={mean=-20000.0, std=2000.0}",
                     "boundary.hot.temperature={mean=100.0, std=5.0}",
                     "source.power_density=1e5"]),
])
def test_the_walls_powers_add_up_to_the_heat_rate_in_every_mode(case, overrides):
    """For any state and in every chaos mode, Σ_walls P_b + the heat source equals
    Σ_i V_i (G T + S)_i / E[Ψ²] (random wall temperatures, fluxes and film coefficients
    included), to round-off."""
    prob = build_problem(case, overrides)
    op = prob.operator
    T = np.random.default_rng(3).standard_normal((op.n, op.P)) + 20.0
    P = wall_power_terms(prob).coefficients(T)
    V = prob.particles.volumes
    total = (V @ op.rhs(T)) / op.norms
    heat = 1e5 * V.sum() if "source.power_density=1e5" in overrides else 0.0
    total[0] -= heat
    assert np.abs(P.sum(axis=0) - total).max() <= 1e-11 * np.abs(total).max()


def test_a_rectangle_s_flux_wall_gives_q_l_and_its_insulated_walls_nothing():
    """Left 10⁵ W/m², right at 20 °C, top and bottom insulated: for any state, the left
    wall's power is q·l and the insulated walls' is 0, to round-off (mirror ghosts)."""
    prob = build_problem("paper-neumann", [
        "domain.resolution=12", "conductivity.std=0", "chaos.order=0",
        "boundary.bottom={type='neumann', heat_flux=0.0}",
        "boundary.top={type='neumann', heat_flux=0.0}"])
    op = prob.operator
    T = np.random.default_rng(4).standard_normal((op.n, 1)) + 20.0
    terms = wall_power_terms(prob)
    P = dict(zip(terms.names, terms.coefficients(T)[:, 0]))
    assert P["left"] == pytest.approx(1e5 * 0.1, rel=1e-13)
    assert abs(P["top"]) < 1e-9 and abs(P["bottom"]) < 1e-9, P


def test_a_run_writes_wall_power_and_its_heat_content_is_the_injected_energy(tmp_path,
                                                                           capsys):
    """``sssph run`` of a disk heated by Q (Crank–Nicolson): results.nc holds
    ``wall_power`` = Q 2πR at every output time, the heat content from ``volume`` and
    ``mean`` is Q 2πR t (to the solver's tolerance), and the summary prints the power."""
    import xarray as xr

    from sssph.cli import main

    text = f"""
name = "disk-flux"
[domain]
shape = "disk"
radius = {R}
resolution = 24
[material]
conductivity = {K}
density = 7700.0
specific_heat = 500.0
[conductivity]
std = 0.0
kl_method = "numerical"
[chaos]
order = 0
[initial]
temperature = 20.0
[boundary]
outer = {{ type = "neumann", heat_flux = {Q} }}
[time]
end = 3.0
output_interval = 1.0
integrator = "crank-nicolson"
dt = 0.05
[output]
formats = ["netcdf"]
"""
    case = tmp_path / "disk.toml"
    case.write_text(text)
    assert main(["run", str(case), "--out", str(tmp_path / "out"), "--progress", "log"]) == 0
    printed = capsys.readouterr().out
    assert "wall power at t = 3 s (W/m, into the body): outer 3.142e+04" in printed
    ds = xr.open_dataset(tmp_path / "out" / "results.nc")
    np.testing.assert_allclose(ds["wall_power"].values, Q * 2 * np.pi * R, rtol=1e-12)
    assert ds["wall_power"].dims == ("boundary", "time")
    heat = RHO_C * ((ds["mean"].values - 20.0) @ ds["volume"].values)
    t = ds["time"].values
    np.testing.assert_allclose(heat[1:], Q * 2 * np.pi * R * t[1:], rtol=1e-8)
    assert float(np.abs(ds["wall_power_std"]).max()) == 0.0
    ds.close()


@pytest.mark.parametrize("name", ["annulus", "plate-hole"])
def test_the_balanced_operator_does_not_depend_on_the_particle_order(name):
    """The same shape with its particles in the lattice's row order, along a Morton
    curve and shuffled: the volumes, the operator and the sources agree (up to the
    permutation) to round-off (measured 2e-13 of the largest entry)."""
    shape, walls, _ = _shapes()[name]
    ops = {}
    for order in ("lattice", "morton", "random"):
        p = shape_particles(shape, 30, order=order)
        g = balanced_ghosts(p, shape, 30, walls, 2 * p.h * (1 + 1e-9), conductivity=K)
        pat = build_pattern(p, g)
        L, b = laplacian_matrix(pat, np.full(pat.nnz, K))
        key = np.lexsort(np.round(p.positions / p.spacing[0], 6).T[::-1])
        perm = sp.csr_matrix((np.ones(p.n), (np.arange(p.n), key)), shape=(p.n, p.n))
        ops[order] = (p.volumes[key], (perm @ L @ perm.T).toarray(),
                      (b + neumann_source(pat))[key])
    va, la, sa = ops["lattice"]
    for order in ("morton", "random"):
        vb, lb, sb = ops[order]
        np.testing.assert_allclose(vb, va, rtol=1e-14)
        assert np.abs(lb - la).max() <= 1e-11 * np.abs(la).max(), order
        assert np.abs(sb - sa).max() <= 1e-11 * np.abs(sa).max(), order
