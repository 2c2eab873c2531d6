"""The command-line tool, run as a user would (subprocesses)."""

import subprocess
import sys

import pytest
import xarray as xr

pytestmark = pytest.mark.slow          # every test runs the tool in a subprocess


def sssph(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "sssph", *args], capture_output=True,
                          text=True, cwd=cwd, timeout=600)


SMALL = ["--set", "domain.resolution=12", "--set", "time.end=30"]


def test_cases_lists_builtins():
    r = sssph("cases")
    assert r.returncode == 0
    lines = r.stdout.strip().splitlines()
    assert any(line.startswith("paper-dirichlet ") for line in lines)
    assert any(line.startswith("paper-neumann ") for line in lines)


def test_show_prints_resolved_toml():
    import tomllib
    r = sssph("show", "paper-neumann", "--set", "domain.resolution=77")
    assert r.returncode == 0
    data = tomllib.loads(r.stdout)
    assert data["domain"]["resolution"] == 77
    assert data["time"]["courant"] == 0.1          # defaults are filled in


def test_show_keeps_the_case_files_comments_and_writes_arrays_on_one_line(tmp_path):
    """Issue 32, item 6: the case file's comments stay (beside a value an override
    changed too), arrays are one line each, and the text reads back to the same case."""
    import tomllib

    from sssph.config import load_case

    case = tmp_path / "c.toml"
    case.write_text("# my plate\n[domain]\nsize = [0.1, 0.05]   # m\nresolution = 20  # along x\n"
                    "[conductivity]\nstd = 0.0\n")
    r = sssph("show", str(case), "--set", "domain.resolution=30")
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith("# my plate")
    assert "size = [0.1, 0.05]   # m" in r.stdout and "resolution = 30  # along x" in r.stdout
    assert "quantiles = [0.05, 0.5, 0.95]" in r.stdout
    assert load_case(tomllib.loads(r.stdout)) == load_case(str(case), ["domain.resolution=30"])


def test_run_writes_all_outputs(tmp_path):
    out = tmp_path / "out"
    r = sssph("run", *SMALL, "--set", "chaos.order=0", "--out", str(out))
    assert r.returncode == 0, r.stderr
    ds = xr.open_dataset(out / "results.nc", engine="h5netcdf")
    assert ds["coefficients"].dims == ("time", "particle", "mode")
    assert ds.sizes["kl"] == 0 and ds.sizes["particle"] == 144
    assert "case" in ds.attrs
    ds.close()
    assert (out / "vtk" / "results.pvd").exists()
    assert list((out / "figures").glob("*.png"))


def test_default_output_directory_is_results_case(tmp_path):
    r = sssph("run", "paper-dirichlet", *SMALL, "--set", "chaos.order=0",
              "--set", "output.formats=[\"netcdf\"]", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "results" / "paper-dirichlet" / "results.nc").exists()


@pytest.mark.parametrize("args,key", [
    (["run", "--set", "domain.resolution=-4"], "domain.resolution"),
    (["run", "--set", "time.integrator=euler"], "time.integrator"),
    (["run", "--set", "boundary.left.type=robin"], "boundary.left.type"),
    (["run", "nonexistent-case"], "nonexistent-case"),
    (["run", "--set", "noequals"], "noequals"),
    (["show", "paper-dirichlet", "--set", "chaos.orderr=2"], "chaos.orderr"),
])
def test_bad_input_one_line_error_no_traceback_no_output(tmp_path, args, key):
    out = tmp_path / "never"
    r = sssph(*args, "--out", str(out)) if args[0] == "run" else sssph(*args)
    assert r.returncode == 2
    assert "Traceback" not in r.stderr
    lines = [line for line in r.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and key in lines[0] and lines[0].startswith("sssph: error:")
    assert not out.exists()


def test_existing_results_survive_a_failed_run(tmp_path):
    out = tmp_path / "keep"
    ok = sssph("run", *SMALL, "--set", "chaos.order=0", "--set", "output.formats=[\"netcdf\"]",
               "--out", str(out))
    assert ok.returncode == 0
    before = (out / "results.nc").read_bytes()
    bad = sssph("run", *SMALL, "--set", "time.dt=-1", "--out", str(out))
    assert bad.returncode == 2
    assert (out / "results.nc").read_bytes() == before


def test_plot_command_redraws_figures(tmp_path):
    out = tmp_path / "p"
    assert sssph("run", *SMALL, "--set", "chaos.order=0", "--set", "output.formats=[\"netcdf\"]",
                 "--out", str(out)).returncode == 0
    r = sssph("plot", str(out))
    assert r.returncode == 0, r.stderr
    assert list((out / "figures").glob("*.png"))
    bad = sssph("plot", str(tmp_path / "nothing"))
    assert bad.returncode == 2 and "Traceback" not in bad.stderr


def test_plot_redraws_the_figures_of_the_run(tmp_path):
    """A slender stochastic part with probes and the quantile map: `sssph plot` writes
    the files the run wrote, quantile_map.png and the probe's figure among them."""
    out = tmp_path / "fin"
    r = sssph("run", "cooling-fin", "--set", "domain.resolution=30", "--set", "time.dt=100",
              "--set", "time.output_interval=300", "--set", "conductivity.kl_terms=2",
              "--set", "output.quantile_map=true", "--set", "output.probes=[[0.0, 0.0]]",
              "--set", "output.exceedance_samples=500", "--set", 'output.formats=["netcdf", "png"]',
              "--out", str(out), "-q")
    assert r.returncode == 0, r.stderr
    ran = sorted(p.name for p in (out / "figures").glob("*.png"))
    assert "quantile_map.png" in ran and "probe_p0.png" in ran and "frames.png" in ran
    again = sssph("plot", str(out), "--out", str(tmp_path / "again"))
    assert again.returncode == 0, again.stderr
    assert sorted(p.name for p in (tmp_path / "again").glob("*.png")) == ran
