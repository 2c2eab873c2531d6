"""sssph verify: the surrogate against deterministic solves at seeded germ values.

It passes on a good run, fails on a deliberately truncated one (chaos order 1), gives
the same numbers on Dask as in-process, and refuses what it cannot check in one line."""

import pytest

import sssph
from sssph.cli import main
from sssph.driver.verify import verify_results

CASE = ["domain.resolution=16", "time.end=30", "time.output_interval=15",
        "conductivity.kl_terms=3", "output.formats=['netcdf']"]


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    out = {}
    for order in (1, 3):
        d = tmp_path_factory.mktemp(f"order{order}")
        sssph.run("paper-dirichlet", CASE + [f"chaos.order={order}"],
                  progress=False).write(str(d))
        out[order] = d
    return out


def test_a_good_run_passes_and_a_truncated_one_fails(runs, capsys):
    good = verify_results(runs[3], samples=6, seed=1)
    bad = verify_results(runs[1], samples=6, seed=1)
    # order 3 is far more accurate than order 1 at the same points
    assert good.relative_max < bad.relative_max / 5, (good, bad)
    assert good.passed and good.relative_max < 0.01
    assert main(["verify", str(runs[3]), "--samples", "6", "--seed", "1"]) == 0
    assert "passed" in capsys.readouterr().out
    assert main(["verify", str(runs[1]), "--samples", "6", "--seed", "1",
                 "--tolerance", str(bad.relative_max / 2)]) == 1
    out = capsys.readouterr().out
    assert "FAILED" in out and "% of the largest std" in out and "RMS error" in out


@pytest.mark.slow
def test_dask_gives_the_same_numbers(runs):
    serial = verify_results(runs[3], samples=4, seed=2, batch=2)
    dask = verify_results(runs[3], samples=4, seed=2, batch=2, workers=2)
    assert dask == serial


def test_what_cannot_be_verified_is_one_line(tmp_path, capsys):
    assert main(["verify", str(tmp_path / "none")]) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"sssph: error: no results file at {tmp_path / 'none' / 'results.nc'}" \
        or err == f"sssph: error: no results file at {tmp_path / 'none'}", err


@pytest.mark.slow
def test_a_local_cluster_leaves_this_process_environment_alone():
    """distributed's nanny writes the workers' NUMBA_NUM_THREADS=1 into the parent's
    os.environ before spawning; local_cluster puts the parent's values back."""
    import os

    from sssph.driver.distributed import WORKER_ENV, local_cluster

    before = {k: os.environ.get(k) for k in WORKER_ENV}
    cluster = local_cluster(1)
    try:
        assert {k: os.environ.get(k) for k in WORKER_ENV} == before
    finally:
        cluster.close()
