"""Bad input through the command line, as a user would give it: one class of mistake
per test (wrong type, out of range, unknown key, broken TOML, missing case file, bad
``--set``, ill-posed chaos order, a run too big for memory, unknown method or
integrator).

Every one must end with exit status 2, exactly one line on stderr that starts with
``sssph: error:``, names the key and shows the bad value, no traceback (unless
``--debug``), and nothing written: the ``--out`` directory is not created, and an
existing one is left byte for byte as it was.

Most tests call :func:`sssph.cli.main` in-process (fast); a few run ``python -m sssph``
in a subprocess to check the real exit status and stderr.
"""

import subprocess
import sys

import pytest

from sssph.driver import memory
from sssph.cli import main

SMALL = ["--set", "domain.resolution=12", "--set", "chaos.order=1", "--set", "time.end=15"]


def run_main(capsys, *args):
    """(exit status, stderr lines) of ``sssph ARGS`` run in-process."""
    rc = main(list(args))
    err = capsys.readouterr().err
    return rc, err.splitlines()


def run_process(*args, cwd=None, env=None):
    return subprocess.run([sys.executable, "-m", "sssph", *args], capture_output=True,
                          text=True, cwd=cwd, timeout=300, env=env)


def assert_one_line_error(rc, lines, *needles):
    assert rc == 2, lines
    assert len(lines) == 1, lines
    line = lines[0]
    assert line.startswith("sssph: error:"), line
    assert "Traceback" not in line
    for needle in needles:
        assert needle in line, (needle, line)
    return line


def snapshot(directory):
    """{relative path: bytes} of every file under ``directory``."""
    return {str(p.relative_to(directory)): p.read_bytes()
            for p in sorted(directory.rglob("*")) if p.is_file()}


@pytest.fixture
def kept(tmp_path):
    """An output directory from an earlier run, which a failed run must not touch."""
    out = tmp_path / "kept"
    (out / "figures").mkdir(parents=True)
    (out / "results.nc").write_bytes(b"\x89HDF\r\n\x1a\n earlier results")
    (out / "figures" / "mean.png").write_bytes(b"\x89PNG earlier figure")
    (out / "case.toml").write_text('name = "earlier"\n')
    return out


# (arguments after 'run', key, the bad value as shown)
BAD_SETS = {
    "wrong type": [
        (["--set", 'domain.resolution="fifty"'], "domain.resolution", "'fifty'"),
        (["--set", "domain.resolution=fifty"], "domain.resolution", "'fifty'"),
        (["--set", "material.density=[7850, 7900]"], "material.density", "[7850, 7900]"),
        (["--set", "domain.size={x=0.1}"], "domain.size", "{'x': 0.1}"),
        (["--set", "sph.laplacian_correction=1"], "sph.laplacian_correction", "got 1"),
        (["--set", "initial.temperature=1979-05-27"], "initial.temperature", "datetime.date"),
        (["--set", "boundary.left=5"], "boundary.left", "got 5"),
    ],
    "out of range": [
        (["--set", "chaos.order=13"], "chaos.order", "got 13"),
        (["--set", "material.conductivity=-50"], "material.conductivity", "got -50"),
        (["--set", "initial.temperature=-300"], "initial.temperature", "got -300"),
        (["--set", "time.end=nan"], "time.end", "got nan"),
        (["--set", "boundary.left.temperature=inf"], "boundary.left.temperature", "got inf"),
        (["--set", "output.seed=99999999999999999999"], "output.seed", "99999999999999999999"),
        (["--set", "domain.size=[0.1, 0.1, 0.1, 0.1]"], "domain.size", "[0.1, 0.1, 0.1, 0.1]"),
        (["--set", "conductivity.kl_terms=0"], "conductivity.kl_terms", "got 0"),
        (["--set", "time.output_interval=7"], "time.output_interval", "7"),
        (["--set", "conductivity.std=60"], "conductivity.std", "60"),
    ],
    "unknown key": [
        (["--set", "domain.resolutoin=5"], "domain.resolutoin",
         "did you mean 'domain.resolution'"),
        (["--set", "chaoss.order=1"], "chaoss", "did you mean 'chaos'"),
        (["--set", "boundary.left.heatflux=10"], "boundary.left.heatflux",
         "did you mean 'boundary.left.heat_flux'"),
    ],
    "bad --set": [
        (["--set", "noequals"], "noequals", "KEY=VALUE"),
        (["--set", "domain.size=[0.1,"], "domain.size", "'[0.1,'"),
        (["--set", 'output.formats=["netcdf", vtk]'], "output.formats", "vtk"),
        (["--set", "=5"], "=5", "dotted key"),
        (["--set", "domain..resolution=5"], "domain..resolution", "dotted key"),
        (["--set", "domain.resolution.x=5"], "domain.resolution", "is a value ("),
    ],
    "bad uncertain input": [
        (["--set", "boundary.left.temperature={std=5.0}"], "boundary.left.temperature.mean",
         "missing"),
        (["--set", "boundary.left.temperature={mean=100.0,std=-1.0}"],
         "boundary.left.temperature.std", "got -1"),
        (["--set", "initial.temperature={mean=20.0,std=2.0,distribution='beta'}"],
         "initial.temperature.distribution", "'beta'"),
        (["--set", "initial.temperature={mean=-270.0,std=5.0,distribution='uniform'}"],
         "initial.temperature.std", "mean ± √3 std"),
        (["--set", "source.power_density={mean=-1.0,std=5.0,distribution='lognormal'}"],
         "source.power_density.mean", "positive mean"),
        (["--set", "boundary.left.temperature={mean=100.0,sd=5.0}"],
         "boundary.left.temperature.sd", "did you mean 'boundary.left.temperature.std'"),
        (["--set", "boundary.left.temperature={mean=1e13,std=1.0}"],
         "boundary.left.temperature.mean", "got 1e+13"),
    ],
    "unknown boundary type": [
        (["--set", 'boundary.left={type="radiation",emissivity=0.8}'],
         "boundary.left.type", "'radiation'; allowed: convection, dirichlet, neumann"),
    ],
    "unknown method or integrator": [
        (["--set", "method.name=montecarlo"], "method.name", "did you mean 'monte-carlo'"),
        (["--set", "time.integrator=crank-nicholson"], "time.integrator",
         "did you mean 'crank-nicolson'"),
        (["--set", "domain.kernel=gauss"], "domain.kernel", "'gauss'"),
        (["--set", "method.grid=sparse"], "method.grid", "'sparse'"),
    ],
}
CASES = [pytest.param(args, key, shown, id=f"{kind}: {' '.join(args[1::2])}")
         for kind, rows in BAD_SETS.items() for args, key, shown in rows]


@pytest.mark.parametrize("args,key,shown", CASES)
def test_bad_value_is_one_line_naming_key_and_value_nothing_written(
        capsys, tmp_path, kept, args, key, shown):
    before = snapshot(kept)
    for out in (tmp_path / "never", kept):
        rc, lines = run_main(capsys, "run", *SMALL, *args, "--out", str(out))
        assert_one_line_error(rc, lines, f"'{key}'", shown)
    assert not (tmp_path / "never").exists()
    assert snapshot(kept) == before
    # the same for 'show', which writes nothing anyway
    rc, lines = run_main(capsys, "show", "paper-dirichlet", *args)
    assert_one_line_error(rc, lines, f"'{key}'", shown)


def test_wrong_type_in_a_case_file(capsys, tmp_path):
    case = tmp_path / "plate.toml"
    case.write_text('[domain]\nresolution = "12"\n[material]\ndensity = {value = 7850}\n')
    rc, lines = run_main(capsys, "run", str(case), "--out", str(tmp_path / "never"))
    assert_one_line_error(rc, lines, "'domain.resolution'", "'12'")
    assert not (tmp_path / "never").exists()


@pytest.mark.parametrize("text,shown", [
    ("[domain\nresolution = 12\n", "line 1"),
    ("[domain]\nresolution = 12\nresolution = 13\n", "line 3"),
    ("[domain]\nsize = [0.1, 0.1\n", "Unclosed array"),
    ("[time]\nend = 60.0.0\n", "line 2"),
    ('name = "unterminated\n', "line 1"),
])
def test_broken_toml_file(capsys, tmp_path, kept, text, shown):
    case = tmp_path / "broken.toml"
    case.write_text(text)
    before = snapshot(kept)
    rc, lines = run_main(capsys, "run", str(case), "--out", str(kept))
    line = assert_one_line_error(rc, lines, str(case), "not valid TOML", shown)
    assert "Traceback" not in line and "case key" not in line
    assert snapshot(kept) == before


def test_case_file_that_is_not_text(capsys, tmp_path):
    case = tmp_path / "binary.toml"
    case.write_bytes(b"\xff\xfe\x00[domain]")
    rc, lines = run_main(capsys, "run", str(case), "--out", str(tmp_path / "never"))
    line = assert_one_line_error(rc, lines, str(case), "UTF-8")
    assert "case key" not in line
    assert not (tmp_path / "never").exists()


@pytest.mark.parametrize("name,what", [
    ("missing.toml", "no such file"),
    ("no/such/dir/plate.toml", "no such file"),
    ("a-directory.toml", "a directory"),
    ("paper-dirichlett", "did you mean 'paper-dirichlet'"),
])
def test_missing_case_file(capsys, tmp_path, name, what):
    (tmp_path / "a-directory.toml").mkdir()
    case = name if "/" not in name and not name.endswith(".toml") else str(tmp_path / name)
    rc, lines = run_main(capsys, "run", case, "--out", str(tmp_path / "never"))
    line = assert_one_line_error(rc, lines, what, name.split("/")[-1])
    assert "case key" not in line
    assert not (tmp_path / "never").exists()


def test_ill_posed_chaos_order_is_refused_before_stepping(capsys, tmp_path, kept):
    before = snapshot(kept)
    args = ["run", "--set", "domain.resolution=12", "--set", "time.end=15",
            "--set", "conductivity.std=25", "--set", "chaos.order=4"]
    for out in (tmp_path / "never", kept):
        rc, lines = run_main(capsys, *args, "--out", str(out))
        assert_one_line_error(rc, lines, "ill-posed", "conductivity.std", "chaos.order")
    assert not (tmp_path / "never").exists()
    assert snapshot(kept) == before


def test_run_too_big_for_memory_is_refused_before_any_allocation(capsys, tmp_path, kept,
                                                                  monkeypatch):
    monkeypatch.setattr(memory, "available_memory", lambda: 8 * 2**30)
    before = snapshot(kept)
    for out in (tmp_path / "never", kept):
        rc, lines = run_main(capsys, "run", "--set", "domain.resolution=20000",
                             "--out", str(out))
        line = assert_one_line_error(rc, lines, "'domain.resolution'", "20000", "GiB",
                                     "8.00 GiB available", "at most")
        assert "SSSPH_MEMORY_CHECK=off" in line
    assert not (tmp_path / "never").exists()
    assert snapshot(kept) == before
    # a high chaos order with many KL terms is refused on the key that dominates
    rc, lines = run_main(capsys, "run", "--set", "domain.resolution=200", "--set",
                         "chaos.order=8", "--set", "conductivity.kl_terms=29",
                         "--out", str(tmp_path / "never"))
    line = assert_one_line_error(rc, lines, "needs an estimated")
    assert "'conductivity.kl_terms'" in line or "'chaos.order'" in line
    assert not (tmp_path / "never").exists()


# ------------------------------------------------------------------ real processes
@pytest.mark.slow
def test_process_wrong_type_exit_status_and_stderr(tmp_path):
    r = run_process("run", "--set", "domain.resolution=[12]", "--out", str(tmp_path / "never"))
    assert r.returncode == 2
    assert r.stderr.count("\n") == 1 and "Traceback" not in r.stderr
    assert r.stderr.startswith("sssph: error: case key 'domain.resolution': expected an "
                               "integer, got [12]")
    assert not (tmp_path / "never").exists()


@pytest.mark.slow
def test_process_broken_toml_and_missing_file(tmp_path):
    case = tmp_path / "broken.toml"
    case.write_text("[domain]\nresolution = \n")
    for arg, needle in ((str(case), "not valid TOML"), (str(tmp_path / "gone.toml"),
                                                        "no case file")):
        r = run_process("run", arg, "--out", str(tmp_path / "never"))
        assert r.returncode == 2, r.stderr
        assert r.stderr.count("\n") == 1 and "Traceback" not in r.stderr
        assert r.stderr.startswith("sssph: error: ") and needle in r.stderr
        assert "case key" not in r.stderr and arg in r.stderr
    assert not (tmp_path / "never").exists()


@pytest.mark.slow
def test_process_memory_refusal_is_instant(tmp_path):
    import time

    t0 = time.perf_counter()
    r = run_process("run", "--set", "domain.resolution=20000", "--set", "chaos.order=4",
                    "--out", str(tmp_path / "never"))
    assert time.perf_counter() - t0 < 60
    assert r.returncode == 2, r.stderr
    assert r.stderr.count("\n") == 1 and "Traceback" not in r.stderr
    assert "case key 'domain.resolution'" in r.stderr and "available" in r.stderr
    assert not (tmp_path / "never").exists()


@pytest.mark.slow
def test_process_debug_shows_the_traceback(tmp_path):
    r = run_process("--debug", "run", "--set", "chaos.order=13", "--out", str(tmp_path / "x"))
    assert r.returncode != 0
    assert "Traceback" in r.stderr and "CaseError" in r.stderr and "chaos.order" in r.stderr
    assert not (tmp_path / "x").exists()


@pytest.mark.parametrize("where", ["ancestor", "itself"])
def test_out_that_cannot_be_a_directory_is_refused_before_any_work(capsys, tmp_path, where):
    """An --out below a file (or that is a file) is refused at once, exit 2, the file
    untouched; before, the whole run was lost at its end with a NotADirectoryError."""
    blocker = tmp_path / "notes.txt"
    blocker.write_text("keep me")
    out = blocker / "run1" if where == "ancestor" else blocker
    rc, lines = run_main(capsys, "run", *SMALL, "--out", str(out))
    line = assert_one_line_error(rc, lines, "--out", str(blocker))
    assert "memory estimate" not in line
    assert blocker.read_text() == "keep me"


@pytest.mark.skipif(not hasattr(__import__("os"), "geteuid") or __import__("os").geteuid() == 0,
                    reason="root may write anywhere")
def test_out_in_a_read_only_directory_is_refused(capsys, tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        rc, lines = run_main(capsys, "run", *SMALL, "--out", str(ro / "a" / "b"))
        assert_one_line_error(rc, lines, "--out", "not writable", str(ro))
    finally:
        ro.chmod(0o700)


@pytest.mark.slow
@pytest.mark.parametrize("command,delay", [("show", 0.08), ("show", 0.15), ("run", 0.3),
                                           ("run", 0.8), ("run", 1.5), ("run", 3.0)])
def test_ctrl_c_during_start_up_exits_130_with_one_line(tmp_path, command, delay):
    """A SIGINT at any moment of start-up (imports, case loading, assembly, compilation)
    ends with status 130 and one line, never a traceback."""
    import signal
    import time

    # a run long enough (a few seconds) that the signal lands in its start-up
    args = [command, "paper-dirichlet"] + (["-q", "--out", str(tmp_path / "o"), "--set",
                                            "domain.resolution=60", "--set", "time.end=60"]
                                           if command == "run" else [])
    p = subprocess.Popen([sys.executable, "-m", "sssph", *args], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    time.sleep(delay)
    p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=120)
    if p.returncode == 0:
        # it had finished when the signal came (show takes about 0.25 s)
        pytest.skip(f"{command} finished within {delay} s")
    # -2: the process died of the signal, which a shell shows as status 130 (before the
    # interpreter set up its handler, or re-raised at exit after the message)
    assert p.returncode in (130, -signal.SIGINT), (p.returncode, err)
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err
    lines = err.strip().splitlines()
    assert all(ln.startswith("sssph: ") for ln in lines), err
    if "received" in err:     # stepping or writing: the notice, then the outcome
        assert len(lines) == 2, err
    else:
        assert len(lines) == (1 if p.returncode == 130 else len(lines[:1])), err



def test_a_rerun_into_earlier_results_says_it_replaces_them(capsys, tmp_path):
    out = tmp_path / "o"
    args = ["run", *SMALL, "--out", str(out), "--set", "output.formats=['netcdf']"]
    assert main(args) == 0
    first = capsys.readouterr().out
    assert "earlier run" not in first
    assert "writing netcdf to" in first and "output " in first     # the output phase
    assert main(args) == 0
    again = capsys.readouterr().out
    assert f"{out} holds the results of an earlier run; this run will replace them" in again


@pytest.mark.slow
def test_ctrl_c_while_writing_completes_the_results_then_exits_130(tmp_path):
    """docs/cli.md: once the stepping is over, a Ctrl-C is held until the results are
    written, then the exit status is 130."""
    import os
    import signal

    out = tmp_path / "o"
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    p = subprocess.Popen([sys.executable, "-m", "sssph", "run", *SMALL, "--out", str(out),
                          "--progress", "log"], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, env=env)
    assert p.stdout is not None
    for line in p.stdout:
        if ": writing " in line:
            break
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 130, err
    assert "Traceback" not in err
    assert (out / "results.nc").exists() and (out / "figures").is_dir()


@pytest.mark.slow
@pytest.mark.parametrize("after", [0.0, 4.0])
def test_ctrl_c_during_the_first_compilation_acts_at_once(tmp_path, after):
    """With an empty numba cache (the first run after installing), a Ctrl-C while the
    kernels compile before the first step stops the run there (it is not held for a step
    that has not begun): status 130, one line, no results, no checkpoint."""
    import os
    import signal
    import time

    out = tmp_path / "o"
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"), PYTHONUNBUFFERED="1")
    p = subprocess.Popen([sys.executable, "-m", "sssph", "run", *SMALL, "--out", str(out),
                          "--set", 'time.integrator="crank-nicolson"', "--progress", "log"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    assert p.stderr is not None
    seen = []
    for line in p.stderr:
        seen.append(line)
        if "compiling the numerical kernels" in line:
            break
    time.sleep(after)      # about 30 s of compilation in all: the operator, then the solver
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=120)
    err = "".join(seen) + err
    assert p.returncode == 130, err
    assert "Traceback" not in err and "Exception ignored" not in err, err
    assert err.strip().splitlines()[-1] == "sssph: interrupted", err
    assert " step " not in err                      # no step had begun
    assert not (out / "results.nc").exists() and not (out / "checkpoint.npz").exists()


def test_ctrl_c_while_the_results_are_completed_exits_130(tmp_path, sigint_during, capsys):
    """A Ctrl-C in the post-processing after the last step is held until the results
    are whole; they are written, then the status is 130 (docs/cli.md)."""
    import sssph.driver.galerkin as dg

    sigint_during(dg, "_galerkin_result")
    out = tmp_path / "o"
    assert main(["run", *SMALL, "--out", str(out), "--set", "output.formats=['netcdf']"]) == 130
    err = capsys.readouterr().err
    assert "interrupted by SIGINT after the run; the results were completed" in err
    assert (out / "results.nc").exists()
