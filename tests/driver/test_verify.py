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


ITEM1 = ["domain.resolution=10", "conductivity.std=0", "time.integrator=crank-nicolson",
         "time.dt=0.25", "time.end=30", "time.output_interval=15", "chaos.order=4",
         "material.specific_heat={mean=490.0,std=49.0}", "output.formats=['netcdf']",
         'boundary.left={type="convection",heat_transfer_coefficient=500.0,'
         'ambient_temperature=100.0}',
         'boundary.right={type="convection",heat_transfer_coefficient=500.0,'
         'ambient_temperature=20.0}',
         'boundary.top={type="neumann",heat_flux=0.0}',
         'boundary.bottom={type="neumann",heat_flux=0.0}']


def test_verify_sees_a_defect_the_galerkin_and_sample_operators_share(tmp_path,
                                                                     monkeypatch):
    """Issue 26, items 1 and 5: the defect of item 1 (the convection levers applied with
    diag E[Ψ²] in the variables of a random heat capacity, in the Galerkin and the sample
    operators alike), put back by hand: verify's plain runs do not go through those
    operators, so it fails the run (before: '0.156 %: passed'); on the mended operator
    the same run passes."""
    import dataclasses

    import numpy as np

    from sssph.operator.data import CouplingData

    build = CouplingData.build.__func__

    def old_build(cls, data, coupling):
        cd = build(cls, data, coupling)
        n = cd.input_extras
        ex = list(cd.extras[:n]) + [(A, np.diag(cd.coupling.norms)) for A, _ in
                                    cd.extras[n:]]
        return dataclasses.replace(cd, extras=tuple(ex))

    with monkeypatch.context() as m:
        m.setattr(CouplingData, "build", classmethod(old_build))
        sssph.run("paper-dirichlet", ITEM1, progress=False).write(str(tmp_path / "bad"))
        bad = verify_results(tmp_path / "bad", samples=6, seed=3)
    sssph.run("paper-dirichlet", ITEM1, progress=False).write(str(tmp_path / "good"))
    good = verify_results(tmp_path / "good", samples=6, seed=3)
    assert not bad.passed and bad.relative_max > 0.3, bad       # measured 1.24
    assert good.passed and good.relative_max < 5e-3, good      # measured 1.1e-3


def test_a_deterministic_run_is_refused_before_any_output(tmp_path, capsys):
    sssph.run("paper-dirichlet", ["domain.resolution=10", "time.end=15",
                                  "conductivity.std=0"], progress=False).write(
        str(tmp_path), ("netcdf",))
    assert main(["verify", str(tmp_path)]) == 2
    out, err = capsys.readouterr()
    assert out == "" and err.strip().endswith("nothing to verify"), (out, err)


def test_verify_reports_progress_per_sample(runs):
    seen = []
    verify_results(runs[3], samples=3, seed=4, batch=2,
                   progress=lambda done, total: seen.append((done, total)))
    assert seen == [(1, 3), (2, 3), (3, 3)]
