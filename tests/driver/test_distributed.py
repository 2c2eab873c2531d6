"""Execution of the sampling methods: a local Dask cluster gives the serial numbers,
failed tasks and lost workers are retried, interrupted runs resume from their batch
checkpoints, and the command line runs them (subprocesses and worker processes: slow)."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from sampling_cases import BASE
from sampling_cases import sampling as _sampling

from sssph.config import load_case
from sssph.driver.sampling import run_sampling

pytestmark = pytest.mark.slow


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
