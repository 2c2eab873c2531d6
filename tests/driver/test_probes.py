"""Probes (output.probes) and quantile maps (output.quantile_map).

A probe is the interpolated chaos expansion recorded after every step: it converges at
second order to the field at its point, agrees with the run's own snapshots at the
output times, and its quantiles are those of its expansion. The quantile map and the
exceedance come from one seeded set of surrogate samples."""

import numpy as np
import pytest

import sssph
from sssph.cli import main
from sssph.sph.interpolation import interpolation_matrix
from sssph.uq.chaos.basis import ChaosBasis
from sssph.uq.statistics import surrogate_quantiles

POINTS = [[0.0, 0.0], [-0.045, 0.01], [0.02, -0.03], [0.05, 0.05]]   # a corner too
BASE = ["time.end=20", "time.output_interval=10", "conductivity.kl_terms=3",
        f"output.probes={POINTS}"]


@pytest.fixture(scope="module")
def probed():
    return sssph.run("paper-dirichlet", ["domain.resolution=16", *BASE,
                                         "output.probe_names=['centre','hot','low','corner']"],
                     progress=False)


def test_probe_series_every_step_and_equal_to_the_snapshots(probed):
    ds = probed.dataset
    assert list(ds["probe"].values) == ["centre", "hot", "low", "corner"]
    n = int(ds.attrs["n_steps"])
    t = ds["probe_time"].values
    assert t.size == n + 1
    np.testing.assert_allclose(t, np.arange(n + 1) * ds.attrs["dt"], rtol=1e-12)
    phi = interpolation_matrix(np.array(POINTS), ds["position"].values, ds["volume"].values,
                               float(ds.attrs["smoothing_length"]))
    for time in ds["time"].values:
        k = int(np.argmin(np.abs(t - time)))
        want = np.einsum("ij,jp->ip", phi.toarray(), ds["coefficients"].sel(time=time).values)
        np.testing.assert_allclose(ds["probe_coefficients"].values[k], want, rtol=1e-12,
                                   atol=1e-10)
    assert np.isfinite(ds["probe_coefficients"].values).all()
    # the corner sits between two 20 °C walls
    assert abs(float(ds["probe_mean"].values[-1, 3]) - 20.0) < 0.05


def test_probe_quantiles_are_those_of_its_expansion(probed):
    ds, case = probed.dataset, probed.case
    c = ds["probe_coefficients"].values
    mi = ds["multi_index"].values
    basis = ChaosBasis(mi.shape[1], int(mi.sum(axis=1).max()), mi, ds["mode_norm"].values)
    xi = np.random.default_rng(case.output.seed).standard_normal(
        (case.output.exceedance_samples, mi.shape[1]))
    want, _ = surrogate_quantiles(c, basis.evaluate(xi), np.array([0.05, 0.5, 0.95]))
    np.testing.assert_array_equal(ds["probe_quantile"].values, want)
    q = ds["probe_quantile"].values[-1]
    assert (q[:, 0] <= q[:, 1]).all() and (q[:, 1] <= q[:, 2]).all()
    # near-Gaussian at CoV 0.1: the 5-95 % width is about 2 x 1.645 std
    width = q[:3, 2] - q[:3, 0]
    np.testing.assert_allclose(width, 2 * 1.645 * ds["probe_std"].values[-1, :3], rtol=0.05)


def test_probe_values_converge_at_second_order():
    vals = []
    for n in (16, 32, 64):
        ds = sssph.run("paper-dirichlet", [f"domain.resolution={n}", *BASE],
                       progress=False).dataset
        vals.append(np.concatenate([ds["probe_mean"].values[-1, :3],
                                    ds["probe_std"].values[-1, :3]]))
    d1 = np.abs(vals[0] - vals[1]).max()
    d2 = np.abs(vals[1] - vals[2]).max()
    assert np.log2(d1 / d2) > 1.7, (d1, d2)


def test_probe_interval():
    ds = sssph.run("paper-dirichlet", ["domain.resolution=12", *BASE,
                                       "output.probe_interval=2.5"], progress=False).dataset
    # each record at the step nearest to a multiple of 2.5 s
    dt = float(ds.attrs["dt"])
    t = ds["probe_time"].values
    assert t.size == 9 and t[-1] == pytest.approx(20.0)
    assert np.abs(t - np.arange(0, 20.01, 2.5)).max() <= dt / 2 + 1e-12
    np.testing.assert_allclose(t / dt, np.rint(t / dt), atol=1e-9)


def test_quantile_map_and_exceedance_from_the_same_samples():
    case = ["domain.resolution=12", "time.end=20", "time.output_interval=10",
            "conductivity.kl_terms=3", "output.threshold=40"]
    plain = sssph.run("paper-dirichlet", case, progress=False).dataset
    res = sssph.run("paper-dirichlet", case + ["output.quantile_map=true",
                                               "output.quantiles=[0.1, 0.9]"], progress=False)
    ds = res.dataset
    assert ds["quantile"].dims == ("time", "particle", "q")
    np.testing.assert_array_equal(ds["q"].values, [0.1, 0.9])
    for name in ("exceedance", "exceedance_stderr", "exceedance_lower", "exceedance_upper"):
        np.testing.assert_array_equal(ds[name].values, plain[name].values)
    o = res.case.output
    again = res.surrogate.quantile([0.1, 0.9], samples=o.exceedance_samples, seed=o.seed)
    np.testing.assert_array_equal(ds["quantile"].values, again.values)


@pytest.mark.parametrize("setting, message", [
    ("output.probes=[[0.06, 0.0]]", "case key 'output.probes': probe 0 at (0.06, 0) m is "
     "outside the domain [-0.05, 0.05] x [-0.05, 0.05] m"),
    ("output.probe_names=['a']", "case key 'output.probe_names': gives 1 name(s) for 0 "
     "probe(s)"),
    ("output.quantiles=[0.0]", "case key 'output.quantiles': must be > 0"),
])
def test_bad_probes_are_one_line(capsys, tmp_path, setting, message):
    assert main(["run", "paper-dirichlet", "--set", setting, "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err, err


def test_probe_figures(probed, tmp_path):
    paths = probed.write(str(tmp_path), ("png",))
    names = {p.name for p in paths}
    assert {"probe_centre.png", "probe_hot.png", "probe_low.png", "probe_corner.png"} <= names


def test_a_probe_at_a_particle_converges_to_that_particle():
    """At a particle's own position the probe is the linear fit through the particles
    around it, which differs from the particle's value by the O(h²) interpolation error:
    on lattices of 15, 45 and 135 particles across, whose particle centres include those
    of the coarsest, the difference at those centres falls at second order."""
    # particle centres at n = 15: -0.05 + (i + 1/2) 0.1/15
    points = [[-0.05 + (i + 0.5) / 150, -0.05 + (j + 0.5) / 150] for i, j in ((1, 7), (5, 10), (11, 3))]
    diffs = []
    for n in (15, 45, 135):
        ds = sssph.run("paper-dirichlet", [f"domain.resolution={n}", "time.end=10",
                                           "time.output_interval=10", "chaos.order=1",
                                           "conductivity.kl_terms=3",
                                           'time.integrator="crank-nicolson"', "time.dt=0.5",
                                           f"output.probes={points}"], progress=False).dataset
        pos = ds["position"].values
        at = [int(np.argmin(np.sum((pos - p) ** 2, axis=1))) for p in points]
        assert np.allclose(pos[at], points, atol=1e-12)           # they are particles
        diffs.append(max(np.abs(ds["probe_mean"].values[-1] - ds["mean"].values[-1, at]).max(),
                         np.abs(ds["probe_std"].values[-1] - ds["std"].values[-1, at]).max()))
    rates = np.log(np.array(diffs[:-1]) / np.array(diffs[1:])) / np.log(3.0)
    assert np.all(rates > 1.7), (diffs, rates)
