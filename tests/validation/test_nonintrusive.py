"""Non-intrusive methods against the Galerkin solver, and their execution on Dask.

All runs use the same particles, KL terms, operators and time step (``time.dt``), so
what differs is only how the random dimension is treated.
"""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sssph.config import load_case
from sssph.driver.sampling import run_sampling
from sssph.driver.dispatch import run

# M = 2 keeps one half of the tied pair λ2 = λ3 of the square (refused by default); every
# method here sees the same truncated field, so the cluster rule is turned off.
BASE = ["domain.resolution=16", "conductivity.kl_terms=2", "time.end=30",
        "time.output_interval=15", "chaos.order=3", "time.dt=0.3",
        "conductivity.kl_cluster_tolerance=0"]


@pytest.fixture(scope="module")
def galerkin():
    return run(load_case("paper-dirichlet", BASE), progress=False).dataset


def _sampling(*extra, **kw):
    kw.setdefault("cache_dir", False)
    kw.setdefault("progress", False)
    return run_sampling(load_case("paper-dirichlet", BASE + list(extra)), **kw).dataset


def test_monte_carlo_mean_and_std_agree_with_galerkin_within_4_standard_errors(galerkin):
    mc = _sampling("method.name=monte-carlo", "method.samples=800", "method.workers=1")
    later = dict(time=slice(1, None))                       # t = 0 has no spread
    z_mean = np.abs(mc["mean"] - galerkin["mean"]) / mc["mean_stderr"]
    z_std = np.abs(mc["std"] - galerkin["std"]) / mc["std_stderr"]
    assert float(z_mean.isel(later).max()) < 4.0
    assert float(z_std.isel(later).max()) < 4.0
    # and the standard errors are those of 800 samples, not vanishingly small
    rel = float((mc["std_stderr"] / mc["std"]).isel(later).median())
    assert 0.5 / np.sqrt(2 * 800) < rel < 2.0 / np.sqrt(2 * 800)


@pytest.mark.parametrize("grid", ["tensor", "smolyak"])
def test_collocation_coefficients_agree_with_galerkin(galerkin, grid):
    """Order 3, CoV 0.1. Level L has L Gauss–Hermite points per variable (exact to degree
    2L − 1): level 4 = p + 1 is the first rule exact for the degree-2p integrands of the
    projection, and agrees to 1e-5 relative (max coefficient gap / max coefficient);
    level 3 = p aliases the degree-3 modes at the 1e-4 level."""
    g = galerkin["coefficients"].values
    gaps = {}
    for level in (3, 4):
        c = _sampling("method.name=collocation", f"method.grid={grid}", f"method.level={level}",
                      "method.workers=1")
        assert c["coefficients"].dims == galerkin["coefficients"].dims
        np.testing.assert_array_equal(c["multi_index"], galerkin["multi_index"])
        gaps[level] = np.abs(c["coefficients"].values - g).max() / np.abs(g).max()
        for v in ("mean", "std", "sobol_first", "sobol_total"):
            assert v in c
    assert gaps[4] < 1e-5, gaps
    assert gaps[3] < 1e-4, gaps
    assert gaps[4] < gaps[3] / 10


def test_sampling_results_plot_like_galerkin_results(tmp_path):
    from sssph.output.figures import write_figures

    ds = _sampling("method.name=collocation", "method.level=2", "method.workers=1",
                   "domain.resolution=12")
    paths = write_figures(ds, tmp_path)
    assert paths and all(Path(p).stat().st_size > 1000 for p in paths)


# ----------------------------------------------------------------------------- Dask
MC = ["method.name=monte-carlo", "method.samples=48", "method.batch_size=8"]


@pytest.fixture(scope="module")
def cluster():
    from distributed import Client, LocalCluster

    cl = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None)
    client = Client(cl)
    try:
        yield client
    finally:
        client.close()
        cl.close()


@pytest.fixture(scope="module")
def serial_mc():
    return _sampling(*MC, "method.workers=1")


def test_local_cluster_gives_the_serial_numbers(cluster, serial_mc):
    dist = _sampling(*MC, client=cluster)
    assert dist.attrs["workers"] == 2 and dist.attrs["scheduler"].startswith("tcp://")
    for v in ("coefficients", "mean", "std", "mean_stderr", "std_stderr"):
        np.testing.assert_array_equal(dist[v].values, serial_mc[v].values, err_msg=v)


class FailOnce:
    """Raise (or kill the worker process) the first time batch ``index`` starts; a
    marker file makes the second attempt pass, wherever it runs."""

    def __init__(self, marker, index, kill=False):
        self.marker, self.index, self.kill = str(marker), index, kill

    def __call__(self, index):
        if index != self.index or os.path.exists(self.marker):
            return
        Path(self.marker).write_text("failed once")
        if self.kill:
            os._exit(1)                                    # a lost worker
        raise RuntimeError("injected failure")


def test_a_failed_task_is_retried(cluster, serial_mc, tmp_path):
    dist = _sampling(*MC, client=cluster, hook=FailOnce(tmp_path / "m", 2))
    assert (tmp_path / "m").exists()
    np.testing.assert_array_equal(dist["std"].values, serial_mc["std"].values)


def test_a_lost_worker_is_replaced_and_its_batch_rerun(cluster, serial_mc, tmp_path):
    dist = _sampling(*MC, client=cluster, hook=FailOnce(tmp_path / "m", 1, kill=True))
    assert (tmp_path / "m").exists()
    np.testing.assert_array_equal(dist["std"].values, serial_mc["std"].values)


class CountSolves:
    def __init__(self):
        self.batches = []

    def __call__(self, index):
        self.batches.append(index)


def test_an_interrupted_run_resumes_without_resolving_finished_batches(tmp_path, serial_mc):
    case = load_case("paper-dirichlet", BASE + MC + ["method.workers=1"])

    def interrupt(done, total):
        if done >= 24:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_sampling(case, progress=interrupt, cache_dir=tmp_path)
    assert len(list(tmp_path.glob("*/batch-*.npz"))) == 3
    count = CountSolves()
    res = run_sampling(case, progress=False, cache_dir=tmp_path, hook=count).dataset
    assert count.batches == [3, 4, 5]                      # 3 of 6 batches re-used
    assert res.attrs["cached_batches"] == 3
    np.testing.assert_array_equal(res["std"].values, serial_mc["std"].values)
    assert not list(tmp_path.glob("*/batch-*.npz"))       # cleaned after completion


# ----------------------------------------------------------------------------- CLI
def _cli(*args, cwd):
    env = dict(os.environ, SSSPH_CACHE_DIR="off", MPLBACKEND="Agg")
    return subprocess.run([sys.executable, "-m", "sssph", *args], capture_output=True,
                          text=True, cwd=cwd, timeout=600, env=env)


def test_cli_runs_collocation_and_a_quick_comparison(tmp_path):
    small = ["--set", "domain.resolution=10", "--set", "time.end=30", "--set",
             "conductivity.kl_terms=2", "--set", "conductivity.kl_cluster_tolerance=0"]
    r = _cli("run", *small, "--method", "collocation", "--set", "method.workers=1",
             "--set", 'output.formats=["netcdf"]', "--out", str(tmp_path / "run"), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    import xarray as xr

    with xr.open_dataset(tmp_path / "run" / "results.nc", engine="h5netcdf") as ds:
        assert ds.attrs["method"] == "collocation" and ds.attrs["n_samples"] == 9
    r = _cli("compare", *small, "--quick", "--out", str(tmp_path / "cmp"), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    for name in ("comparison.png", "comparison.csv", "comparison.json", "comparison.md"):
        assert (tmp_path / "cmp" / name).stat().st_size > 100
    md = (tmp_path / "cmp" / "comparison.md").read_text()
    assert "| galerkin | 2 |" in md and "monte-carlo" in md
