"""The KL truncation never splits a cluster of tied eigenvalues (both KL methods).

On the paper's square (Lx = Ly, bx = by) the separable exponential covariance has exact
ties λ(i, j) = λ(j, i): sorted, terms 2-3, 4-5, 7-8, 9-10, ... are pairs, so the
admissible truncations start 1, 3, 5, 6, 8, 10. ``n_terms`` inside a pair is refused with
a one-line message naming ``conductivity.kl_terms``, the cluster and the admissible
values; an ``energy`` target is extended to the end of its cluster and says so.
"""

import numpy as np
import pytest

from sssph.config import load_case
from sssph.errors import CaseError
from sssph.sph.particles import lattice
from sssph.uq.randomfield.covariance import make_covariance
from sssph.uq.randomfield.kl import (
    CLUSTER_TOLERANCE,
    KLTruncationError,
    admissible_truncations,
    analytic_kl,
    analytic_product_eigenvalues,
    check_cluster_split,
    cluster_end,
    compute_kl,
    numerical_kl,
)

SQUARE, STD, B = (0.1, 0.1), 5.0, (0.1, 0.1)
PAPER_ADMISSIBLE = [1, 3, 5, 6, 8, 10, 12, 14, 16, 18]


def _square_particles(res=24, size=SQUARE):
    p = lattice(size, res, 1.3)
    return p.positions, p.volumes


def _numerical(n_terms=None, energy=None, res=24, quadrature_size=2500, tol=CLUSTER_TOLERANCE):
    xy, v = _square_particles(res)
    return numerical_kl(make_covariance("exponential", STD, B), xy, v, n_terms=n_terms,
                        energy=energy, quadrature_size=quadrature_size,
                        cluster_tolerance=tol)


def _analytic(n_terms=None, energy=None, tol=CLUSTER_TOLERANCE):
    xy, _ = _square_particles(8)
    return analytic_kl(SQUARE, STD, B, xy, n_terms=n_terms, energy=energy,
                       cluster_tolerance=tol)


# --------------------------------------------------------------------------- helpers
def test_cluster_helpers_on_given_eigenvalues():
    lam = np.array([8.0, 4.0, 4.0, 2.0, 2.0, 2.0 * (1 - 1e-12), 1.0, 0.5])
    assert admissible_truncations(lam) == [1, 3, 6, 7]
    assert admissible_truncations(lam, tolerance=0.0) == [1, 2, 3, 4, 5, 6, 7]
    assert [cluster_end(lam, m) for m in range(1, 8)] == [1, 3, 3, 6, 6, 6, 7]
    assert cluster_end(lam[:5], 4) is None                # the cluster may go on
    check_cluster_split(lam, 3)                           # admissible: nothing happens
    check_cluster_split(lam, 2, tolerance=0.0)            # rule off
    with pytest.raises(KLTruncationError) as err:
        check_cluster_split(lam, 5)
    msg = str(err.value)
    assert err.value.key == "conductivity.kl_terms" and "\n" not in msg
    assert "M = 5 splits" in msg and "λ_4 = λ_5 = λ_6 = 2" in msg
    assert "use 3 or 6" in msg and "admissible values up to 7: 1, 3, 6, 7" in msg
    # a relative gap of 1e-6 is a cluster only with a tolerance above it
    near = np.array([1.0, 0.5, 0.5 * (1 - 1e-6), 0.1])
    assert admissible_truncations(near) == [1, 2, 3]
    assert admissible_truncations(near, tolerance=1e-5) == [1, 3]


def test_paper_square_eigenvalues_have_exact_pairs_and_wide_gaps():
    """The analytic pairs are tied exactly (λ(i, j) = λ(j, i) to the bit); between the first
    500 distinct eigenvalues the smallest relative gap is > 1e-5, so the default 1e-8
    separates ties and neighbours by orders of magnitude."""
    lam = analytic_product_eigenvalues(SQUARE, STD, B, 500)
    np.testing.assert_allclose(lam[:5], analytic_kl(SQUARE, STD, B, np.zeros((1, 2)),
                                                    n_terms=5).eigenvalues, rtol=0)
    gap = (lam[:-1] - lam[1:]) / lam[:-1]
    assert np.all((gap == 0) | (gap > 1e-5))
    assert admissible_truncations(lam)[:10] == PAPER_ADMISSIBLE


# --------------------------------------------------------------------------- analytic
def test_analytic_refuses_a_split_pair_and_lists_the_admissible_values():
    with pytest.raises(KLTruncationError) as err:
        _analytic(n_terms=4)
    msg = str(err.value)
    assert err.value.key == "conductivity.kl_terms" and "\n" not in msg
    assert "M = 4 splits the cluster of tied KL eigenvalues λ_4 = λ_5 = 0.00832797" in msg
    assert "use 3 or 5" in msg and "1, 3, 5, 6, 8, 10, 12, 14, 16, 18" in msg
    assert "conductivity.kl_cluster_tolerance" in msg and "kl_energy" in msg
    with pytest.raises(KLTruncationError, match="λ_2 = λ_3"):
        _analytic(n_terms=2)
    for m in PAPER_ADMISSIBLE:
        assert _analytic(n_terms=m).n_terms == m
    assert _analytic(n_terms=4, tol=0.0).n_terms == 4       # rule off: the old behaviour
    kl = _analytic(n_terms=5)
    assert kl.truncation == "M = 5 terms as requested" and kl.cluster_extended_from is None


def test_analytic_without_ties_accepts_every_m():
    """A rectangle with bx/Lx != by/Ly has no ties: every M is admissible."""
    xy = np.zeros((2, 2))
    for m in range(1, 41):
        assert analytic_kl((1.0, 0.6), 2.0, (0.5, 0.2), xy, n_terms=m).n_terms == m


def test_analytic_energy_extends_to_the_end_of_the_cluster():
    """Captured fractions on the paper square: 0.7498 (M = 3), 0.7831 (4), 0.8164 (5), so
    energy 0.77 first reaches M = 4, inside the pair 4-5: it keeps 5 and says so."""
    kl = _analytic(energy=0.77)
    assert kl.n_terms == 5 and kl.cluster_extended_from == 4
    assert kl.captured_fraction == pytest.approx(0.8163825, abs=1e-6)
    assert "4 reach the captured variance fraction 0.77, extended to 5" in kl.truncation
    assert "eigenvalues 4-5" in kl.truncation
    plain = _analytic(energy=0.8)
    assert plain.n_terms == 5 and plain.cluster_extended_from is None
    assert "the fewest" in plain.truncation
    off = _analytic(energy=0.77, tol=0.0)
    assert off.n_terms == 4 and off.cluster_extended_from is None


# --------------------------------------------------------------------------- numerical
@pytest.mark.parametrize("res,quadrature_size", [(24, 2500), (40, 700)],
                         ids=["direct", "quadrature-subset"])
def test_numerical_refuses_a_split_pair(res, quadrature_size):
    """Direct Nyström (N = 576) and the quadrature-subset path (N = 1600 > 700 nodes):
    the pairs are tied to round-off and M = 4 is refused like the analytic method."""
    kl = _numerical(n_terms=10, res=res, quadrature_size=quadrature_size)
    lam = kl.eigenvalues
    rel = (lam[:-1] - lam[1:]) / lam[:-1]
    assert np.all(rel[[1, 3, 6, 8]] < 1e-13) and np.all(np.delete(rel, [1, 3, 6, 8]) > 0.1)
    with pytest.raises(KLTruncationError) as err:
        _numerical(n_terms=4, res=res, quadrature_size=quadrature_size)
    msg = str(err.value)
    assert err.value.key == "conductivity.kl_terms" and "\n" not in msg
    assert "M = 4 splits" in msg and "λ_4 = λ_5" in msg
    assert "use 3 or 5" in msg and "1, 3, 5, 6, 8, 10, 12, 14, 16, 18" in msg
    assert _numerical(n_terms=5, res=res, quadrature_size=quadrature_size).n_terms == 5
    assert _numerical(n_terms=4, res=res, quadrature_size=quadrature_size,
                      tol=0.0).n_terms == 4


def test_numerical_energy_extends_to_the_end_of_the_cluster():
    kl = _numerical(energy=0.77)
    assert kl.n_terms == 5 and kl.cluster_extended_from == 4
    assert "extended to 5" in kl.truncation and "eigenvalues 4-5" in kl.truncation
    ref = _numerical(n_terms=12)
    frac = np.cumsum(ref.eigenvalues) / ref.total_variance
    assert frac[2] < 0.77 <= frac[3]                     # the target alone gives M = 4
    np.testing.assert_allclose(kl.eigenvalues, ref.eigenvalues[:5], rtol=1e-12)
    assert _numerical(energy=0.77, tol=0.0).n_terms == 4


def test_numerical_without_ties_accepts_every_m():
    xy, v = _square_particles(20, size=(0.1, 0.06))
    cov = make_covariance("exponential", STD, (0.1, 0.03))
    for m in range(1, 16):
        assert numerical_kl(cov, xy, v, n_terms=m).n_terms == m


# --------------------------------------------------------------------------- case keys
def test_compute_kl_passes_the_cluster_tolerance():
    xy, v = _square_particles(16)
    for method in ("analytic", "numerical"):
        def kl(**kw):
            return compute_kl(method, covariance="exponential", std=STD,
                              correlation_length=(0.1, 0.1), positions=xy, volumes=v,
                              size=SQUARE, n_terms=4, **kw)
        with pytest.raises(KLTruncationError):
            kl()
        assert kl(cluster_tolerance=0.0).n_terms == 4


def test_case_validation_refuses_an_analytic_split_before_any_work(monkeypatch):
    """Analytic: load_case itself refuses (so `sssph run` and `sssph show` do, before
    particles exist); the message is one line naming the key."""
    import sssph
    import sssph.driver.problem as problem

    def no_particles(*args, **kwargs):                    # pragma: no cover - must not run
        raise AssertionError("particles were built")

    monkeypatch.setattr(problem, "lattice", no_particles)
    with pytest.raises(CaseError) as err:
        sssph.run("paper-dirichlet", ["conductivity.kl_terms=4"], progress=False)
    assert err.value.key == "conductivity.kl_terms" and "\n" not in str(err.value)
    assert str(err.value).startswith("case key 'conductivity.kl_terms': M = 4 splits")
    assert "use 3 or 5 (admissible values up to 19: 1, 3, 5, 6, 8, 10, 12, 14, 16, 18)" \
        in str(err.value)
    assert load_case("paper-dirichlet").conductivity.kl_terms == 5
    load_case("paper-dirichlet", ["conductivity.kl_terms=4",
                                  "conductivity.kl_cluster_tolerance=0"])
    with pytest.raises(CaseError) as bad:
        load_case("paper-dirichlet", ["conductivity.kl_cluster_tolerance=0.2"])
    assert bad.value.key == "conductivity.kl_cluster_tolerance"


def test_numerical_split_reaches_the_user_as_a_case_error_for_kl_terms():
    from sssph.driver.problem import build_problem

    case = load_case("paper-dirichlet", ["domain.resolution=16", "conductivity.kl_terms=4",
                                         "conductivity.kl_method=numerical"])
    with pytest.raises(CaseError) as err:
        build_problem(case)
    assert err.value.key == "conductivity.kl_terms" and "\n" not in str(err.value)
    assert "λ_4 = λ_5" in str(err.value) and "use 3 or 5" in str(err.value)


def test_energy_extension_is_recorded_and_printed(tmp_path, capsys):
    """kl_energy = 0.77 on the paper square: the results attribute `kl_truncation` and the
    CLI's `KL:` line say that M = 4 was extended to 5 (same for both methods)."""
    from sssph.cli import main

    small = ["domain.resolution=12", "time.end=15", "time.output_interval=15",
             "chaos.order=1", "conductivity.kl_energy=0.77"]
    for method in ("analytic", "numerical"):
        out = tmp_path / method
        args = ["run", "paper-dirichlet", "--progress", "log", "--out", str(out),
                "--set", f"conductivity.kl_method={method}",
                "--set", 'output.formats=["netcdf"]']
        for s in small:
            args += ["--set", s]
        assert main(args) == 0
        lines = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("  KL:")]
        assert len(lines) == 1, lines
        assert "M = 5 terms: 4 reach the captured variance fraction 0.77, extended to 5" \
            in lines[0] and f"({method}," in lines[0]
        import xarray as xr

        with xr.open_dataset(out / "results.nc", engine="h5netcdf") as ds:
            assert "extended to 5" in ds.attrs["kl_truncation"]
            assert ds.sizes["kl"] == 5


def test_sampling_runs_record_the_truncation_too():
    """Collocation on the same KL: the attribute is written by the sampling driver too."""
    from sssph.driver.dispatch import run

    r = run("paper-dirichlet", ["domain.resolution=10", "time.end=15",
                                "time.output_interval=15", "conductivity.kl_energy=0.77",
                                "method.name=collocation", "method.level=1",
                                "method.workers=1", 'method.cache_dir="off"'], progress=False)
    assert "extended to 5" in r.dataset.attrs["kl_truncation"]


def test_frames_show_whole_clusters_of_first_order_modes():
    """The default case (M = 5, pairs 2-3 and 4-5): plot_frames' n_modes = 4 shows all
    five first-order modes; n_modes = 2 shows ξ1-ξ3, n_modes = 1 only ξ1 (the inputs
    ranked by total Sobol index, a cluster one input: {1}, then {2, 3}, then {4, 5}).
    With the rule turned off (kl_cluster_tolerance = 0 in the run's case) each ξ_m is
    ranked alone and n_modes is taken as given."""
    import sssph
    from sssph.output import figures as plots

    small = ["domain.resolution=12", "time.end=15", "time.output_interval=15",
             "chaos.order=1", "time.integrator=crank-nicolson"]
    ds = sssph.run("paper-dirichlet", small, progress=False).dataset
    assert [m.variable for m in plots.frame_modes(ds, 4)] == [f"kl{m}" for m in range(1, 6)]
    assert [m.variable for m in plots.frame_modes(ds, 2)] == ["kl1", "kl2", "kl3"]
    assert [m.variable for m in plots.frame_modes(ds, 1)] == ["kl1"]
    assert plots.frame_modes(ds, 0) == []
    pair = plots.frame_modes(ds, 4)[1:3]
    assert pair[0].importance == pair[1].importance  # the cluster's total index
    fig = plots.plot_frames(ds)
    titles = [ax.get_title() for ax in fig.axes if ax.get_title()]
    assert titles == ["mean [°C]", "std [°C]"] + [f"mode ξ{m} [°C]" for m in range(1, 6)]
    off = sssph.run("paper-dirichlet", small + ["conductivity.kl_cluster_tolerance=0"],
                    progress=False).dataset
    last = off.isel(time=-1)
    weight = last["std"] ** 2 * last["volume"]
    total = (last["sobol_total"].fillna(0.0) * weight).sum("particle") / weight.sum()
    ranked = [f"kl{int(k)}" for k in total["kl"].values[np.argsort(-total.values)]]
    assert [m.variable for m in plots.frame_modes(off, 4)] == ranked[:4]
