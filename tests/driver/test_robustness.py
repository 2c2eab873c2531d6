"""Interrupt, resume, kill, unstable steps and progress (issue 7).

- SIGINT during a run writes a checkpoint and exits cleanly; ``--resume`` continues
  and matches the uninterrupted run to round-off (here: bit for bit).
- SIGKILL at any point of writing leaves the previous complete results or none
  (no ``results.nc``), never a mixture.
- A diverging explicit step is stopped with the step, time and particle.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from sssph import cli
from sssph.config import load_case
from sssph.driver.checkpoint import CHECKPOINT_FILENAME, read_checkpoint
from sssph.errors import RunError, RunInterrupted
from sssph.output.files import MANIFEST_FILENAME, read_manifest
from sssph.output.netcdf import read_results
from sssph.output.write import write_outputs
from sssph.driver.guard import TemperatureGuard
from sssph.driver.problem import build_problem
from sssph.driver.dispatch import run

SMALL = ["domain.resolution=14", "time.end=24", "time.output_interval=8"]


def _interrupt_at(step: int, sig: int = signal.SIGINT):
    """A progress callback that sends `sig` to this process once `step` steps are done."""
    def cb(done: int, total: int) -> None:
        if done == step:
            os.kill(os.getpid(), sig)
    return cb


@pytest.mark.slow
@pytest.mark.parametrize("integrator", ["predictor-corrector", "crank-nicolson"])
def test_sigint_checkpoint_then_resume_matches_uninterrupted(tmp_path, integrator):
    # with probes: their records before the checkpoint come back from it
    ov = SMALL + [f"time.integrator={integrator}", "output.probes=[[0.0, 0.0], [0.02, 0.01]]",
                  "chaos.error_estimate=true"]
    whole = run("paper-dirichlet", ov, progress=False)
    n = int(whole.dataset.attrs["n_steps"])
    stop = n // 2 + 1          # not an output time
    ck = tmp_path / CHECKPOINT_FILENAME
    with pytest.raises(RunInterrupted, match=f"at step {stop} ") as info:
        run("paper-dirichlet", ov, progress=_interrupt_at(stop), checkpoint=ck)
    assert info.value.checkpoint == str(ck)
    state = read_checkpoint(ck).state
    assert state is not None and state.step == stop
    assert state.snapshots.shape[0] == stop * 3 // n + 1   # output times reached
    if integrator == "crank-nicolson":
        assert len(state.history) > 0 and state.iterations.size > 0
    again = run("paper-dirichlet", ov, progress=False, checkpoint=ck, resume=True)
    a = whole.dataset["coefficients"].values
    b = again.dataset["coefficients"].values
    np.testing.assert_allclose(b, a, rtol=0, atol=1e-12 * np.abs(a).max())
    assert again.dataset.attrs["resumed_at_step"] == stop
    pa = whole.dataset["probe_coefficients"].values
    pb = again.dataset["probe_coefficients"].values
    assert np.isfinite(pb).all()
    np.testing.assert_allclose(pb, pa, rtol=0, atol=1e-12 * np.abs(pa).max())
    # and the truncation estimate's correction comes back from the checkpoint too
    ea = whole.dataset["chaos_error_estimate"].values
    eb = again.dataset["chaos_error_estimate"].values
    assert ea[-1].max() > 0
    np.testing.assert_allclose(eb, ea, rtol=1e-9, atol=1e-12 * ea.max())
    if integrator == "crank-nicolson":
        np.testing.assert_array_equal(again.dataset["cg_iterations"].values,
                                      whole.dataset["cg_iterations"].values)


def test_periodic_checkpoints_do_not_change_the_result(tmp_path):
    ov = SMALL + ["output.checkpoint_interval=5"]
    plain = run("paper-dirichlet", SMALL, progress=False)
    ck = tmp_path / "ck.npz"
    with_ck = run("paper-dirichlet", ov, progress=False, checkpoint=ck)
    np.testing.assert_array_equal(with_ck.dataset["coefficients"].values,
                                  plain.dataset["coefficients"].values)
    st = read_checkpoint(ck).state
    dt = float(plain.dataset.attrs["dt"])
    every = round(5 / dt)
    n = int(plain.dataset.attrs["n_steps"])
    assert st is not None and st.step == (n // every) * every


@pytest.mark.slow
def test_sigterm_stops_cleanly_too(tmp_path):
    """A batch scheduler's SIGTERM is handled like Ctrl-C; the handlers are restored."""
    before = signal.getsignal(signal.SIGTERM)
    ck = tmp_path / CHECKPOINT_FILENAME
    with pytest.raises(RunInterrupted, match="SIGTERM at step 5 "):
        run("paper-dirichlet", SMALL, progress=_interrupt_at(5, signal.SIGTERM), checkpoint=ck)
    assert ck.exists() and signal.getsignal(signal.SIGTERM) is before


@pytest.mark.slow
def test_resume_refuses_a_checkpoint_of_another_case(tmp_path):
    ck = tmp_path / CHECKPOINT_FILENAME
    with pytest.raises(RunInterrupted):
        run("paper-dirichlet", SMALL, progress=_interrupt_at(3), checkpoint=ck)
    with pytest.raises(Exception, match="belongs to another case"):
        run("paper-dirichlet", SMALL + ["chaos.order=1"], progress=False, checkpoint=ck,
            resume=True)


def _sssph(*args: str, **kw) -> subprocess.Popen:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.Popen([sys.executable, "-m", "sssph", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env, **kw)


@pytest.mark.slow
def test_cli_sigint_then_resume(tmp_path):
    """A user presses Ctrl-C during `sssph run`, then runs `sssph run --resume DIR`."""
    out = tmp_path / "run"
    ref = tmp_path / "ref"
    args = ["--set", "domain.resolution=80", "--set", "time.end=60",
            "--set", "chaos.order=1", "--progress", "log"]
    assert cli.main(["run", *args, "--out", str(ref), "-q",
                     "--set", "output.formats=['netcdf']"]) == 0
    p = _sssph("run", *args, "--out", str(out), "--set", "output.formats=['netcdf']")
    assert p.stderr is not None
    for line in p.stderr:            # wait until it is stepping
        if " step " in line and "%" in line:
            break
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 130, err
    assert "Traceback" not in err
    assert "checkpoint written" in err and "--resume" in err
    assert sorted(os.listdir(out)) == [CHECKPOINT_FILENAME]   # no results yet
    r = _sssph("run", "--resume", str(out), "--progress", "log")
    sout, err = r.communicate(timeout=120)
    assert r.returncode == 0, err
    assert not (out / CHECKPOINT_FILENAME).exists()       # removed once results exist
    # the summary counts the steps this session ran, not the whole run's
    total = int(read_results(out).attrs["n_steps"])
    at = int(read_results(out).attrs["resumed_at_step"])
    assert 0 < at < total
    assert f" {total - at} (steps {at + 1}-{total}, resumed) steps of " in sout, sout
    a = read_results(ref)["coefficients"].values
    b = read_results(out)["coefficients"].values
    np.testing.assert_allclose(b, a, rtol=0, atol=1e-12 * np.abs(a).max())


def test_cli_resume_errors(tmp_path, capsys):
    assert cli.main(["run", "--resume", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no checkpoint found" in err[0]
    assert cli.main(["run", "paper-neumann", "--resume", str(tmp_path)]) == 2
    assert "give no CASE" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


# ----------------------------------------------------------------------- SIGKILL
_KILL_SCRIPT = textwrap.dedent("""
    import os, signal, sys
    from sssph.output.netcdf import read_results
    from sssph.output.write import write_outputs
    ds = read_results(sys.argv[1])
    target = int(sys.argv[3])
    count = [0]
    real_replace, real_unlink = os.replace, os.unlink
    def hit():
        count[0] += 1
        if count[0] == target:
            os.kill(os.getpid(), signal.SIGKILL)
    def replace(a, b):
        hit(); real_replace(a, b); hit()
    def unlink(p, *a, **k):
        hit(); real_unlink(p, *a, **k)
    os.replace, os.unlink = replace, unlink
    write_outputs(ds, sys.argv[2], ["netcdf", "vtk"])
    print("calls", count[0])
""")


def _snapshot(directory: Path) -> dict[str, bytes]:
    return {p.relative_to(directory).as_posix(): p.read_bytes()
            for p in sorted(directory.rglob("*")) if p.is_file()
            and not any(part.startswith(".sssph-staging-") for part in p.parts)}


def _check_complete_or_none(directory: Path, sets: dict[str, dict[str, bytes]]) -> str:
    """'none' if there is no results.nc, else the name of the complete set it holds."""
    if not (directory / "results.nc").exists():
        return "none"
    files = read_manifest(directory)
    assert files, "results.nc without a manifest"
    now = _snapshot(directory)
    with xr.open_dataset(directory / "results.nc") as ds:
        n_times = ds.sizes["time"]
    for name, ref in sets.items():
        with xr.open_dataset(ref["__dir__"] / "results.nc") as ds:   # type: ignore[operator]
            if ds.sizes["time"] != n_times:
                continue
        for f in files:
            if f != "results.nc":
                assert now[f] == ref[f], f"{f} does not belong to the {name} results"
        assert set(files) == set(ref) - {MANIFEST_FILENAME, "__dir__"}
        return name
    raise AssertionError("results.nc is neither the previous nor the new one")


@pytest.mark.slow
def test_sigkill_while_writing_leaves_previous_results_or_none(tmp_path):
    old_src, new_src = tmp_path / "old", tmp_path / "new"
    # two different complete result sets: 3 and 2 output times
    run("paper-dirichlet", ["domain.resolution=12", "chaos.order=1", "time.end=30",
                            "time.output_interval=10"], progress=False).write(str(old_src))
    run("paper-dirichlet", ["domain.resolution=12", "chaos.order=1", "time.end=20",
                            "time.output_interval=10"], progress=False).write(str(new_src))
    sets = {}
    for name, src in (("old", old_src), ("new", new_src)):
        ref = tmp_path / f"{name}-ref"     # written by the same path as the test writes
        write_outputs(read_results(src), ref, ["netcdf", "vtk"])
        sets[name] = {**_snapshot(ref), "__dir__": ref}
    def fill_with_old(d: Path) -> None:
        d.mkdir()
        for f, b in sets["old"].items():
            if f != "__dir__":
                (d / f).parent.mkdir(parents=True, exist_ok=True)
                (d / f).write_bytes(b)  # type: ignore[arg-type]
        (d / "my-notes.txt").write_text("user file")

    # the number of file operations of one write over the old results
    probe = tmp_path / "probe"
    fill_with_old(probe)
    res = subprocess.run([sys.executable, "-c", _KILL_SCRIPT, str(new_src), str(probe), "0"],
                         capture_output=True, text=True, check=True)
    n_calls = int(res.stdout.split()[-1])
    assert n_calls > 15
    assert _check_complete_or_none(probe, sets) == "new"
    seen = set()
    # killed before the first operation, in the middle of the commit, after the last
    for target in sorted({1, n_calls // 2, n_calls - 6, n_calls - 3, n_calls - 1, n_calls}):
        d = tmp_path / f"kill{target}"
        fill_with_old(d)
        p = subprocess.run([sys.executable, "-c", _KILL_SCRIPT, str(new_src), str(d),
                            str(target)], capture_output=True, text=True)
        assert p.returncode == -signal.SIGKILL, p.stderr
        state = _check_complete_or_none(d, sets)
        seen.add(state)
        assert (d / "my-notes.txt").read_text() == "user file"
        # the next write cleans up the killed run's staging folder and completes
        write_outputs(read_results(new_src), d, ["netcdf", "vtk"])
        assert _check_complete_or_none(d, sets) == "new"
        assert not list(d.glob(".sssph-staging-*"))
        assert not [p for p in d.rglob("*.tmp")]
        assert (d / "my-notes.txt").exists()
        # stale files of the old set (its third output time) are gone
        assert not (d / "vtk" / "results_0003.vtu").exists()
    assert seen == {"old", "none", "new"}


@pytest.mark.slow
def test_sigkill_during_the_run_keeps_previous_results(tmp_path):
    out = tmp_path / "out"
    ov = ["--set", "domain.resolution=12", "--set", "chaos.order=1", "--set", "time.end=20",
          "--set", "time.output_interval=10"]
    assert cli.main(["run", *ov, "--out", str(out), "-q"]) == 0
    before = _snapshot(out)
    p = _sssph("run", "--set", "domain.resolution=60", "--set", "time.end=60",
               "--progress", "log", "--out", str(out))
    assert p.stderr is not None
    for line in p.stderr:
        if " step " in line:
            break
    p.kill()
    p.communicate(timeout=60)
    assert _snapshot(out) == before


# ----------------------------------------------------------------------- guard
def test_unstable_explicit_step_is_stopped_with_step_time_and_particle(monkeypatch, capsys,
                                                                       tmp_path):
    import sssph.driver.galerkin as simulation

    real = simulation.time_step

    def too_long(problem):
        return 3.0 * 2.0 / problem.operator.spectral_radius() + 0 * real(problem)

    monkeypatch.setattr(simulation, "time_step", too_long)
    with pytest.raises(RunError, match=r"at step \d+ \(t = .* s\): particle \d+ "
                                       r"\(x = .* m, y = .* m\)") as info:
        run("paper-dirichlet", SMALL, progress=False)
    assert "time.courant" in str(info.value)
    out = tmp_path / "out"
    code = cli.main(["run", *sum((["--set", o] for o in SMALL), []), "--out", str(out), "-q"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 1 and len(err) == 1 and "maximum principle" in err[0]
    # only the checkpoint of the failed run (for inspection) may be there, no results
    assert not (out / "results.nc").exists()


def test_guard_bounds_hold_for_the_paper_cases():
    """The guard's range contains the real runs (Dirichlet and heated Neumann plate),
    with room, and is tight enough to catch a departure of a few kelvin."""
    for name in ("paper-dirichlet", "paper-neumann"):
        res = run(name, SMALL, progress=False)
        problem = build_problem(name, SMALL)
        guard = TemperatureGuard(problem.case, problem, float(res.dataset.attrs["dt"]))
        mean = res.dataset["mean"].values
        for i, t in enumerate(res.dataset["time"].values):
            lo, hi = guard.bounds(float(t))
            assert lo < mean[i].min() and mean[i].max() < hi
        lo, hi = guard.bounds(0.0)
        assert hi - lo < 1.2 * (guard.hi0 - guard.lo0) + 5.0


def test_courant_beyond_the_stability_limit_is_refused(capsys, tmp_path):
    code = cli.main(["run", "--set", "domain.resolution=12", "--set", "time.courant=0.9",
                     "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1
    assert "time.courant" in err[-1] and "stability limit" in err[-1]
    assert not (tmp_path / "o").exists()


# ----------------------------------------------------------------------- progress
def test_progress_log_lines_show_simulated_time_rate_and_eta(capsys):
    run("paper-dirichlet", SMALL, progress="log")
    lines = capsys.readouterr().err.strip().splitlines()
    assert 5 <= len(lines) <= 12
    last = lines[-1]
    assert "(100%)" in last and "t = 24 s of 24 s" in last
    assert "steps/s" in last and "ETA" in last


def test_quiet_run_prints_nothing(tmp_path, capsys):
    assert cli.main(["run", "--set", "domain.resolution=12", "--set", "time.end=15",
                     "--out", str(tmp_path / "o"), "-q"]) == 0
    cap = capsys.readouterr()
    assert cap.out == "" and cap.err == ""


@pytest.mark.slow
def test_non_terminal_progress_is_plain_lines(tmp_path):
    p = _sssph("run", "--set", "domain.resolution=12", "--set", "time.end=15",
               "--set", "output.formats=['netcdf']", "--out", str(tmp_path / "o"))
    _, err = p.communicate(timeout=120)
    assert p.returncode == 0
    assert "\r" not in err and "step" in err and "ETA" in err


def test_output_manifest_lists_the_set(tmp_path):
    res = run("paper-dirichlet", ["domain.resolution=12", "chaos.order=1", "time.end=20",
                                  "time.output_interval=10"], progress=False)
    paths = res.write(str(tmp_path))
    files = json.loads((tmp_path / MANIFEST_FILENAME).read_text())["files"]
    assert sorted(files) == sorted(p.relative_to(tmp_path).as_posix() for p in paths)
    assert files[0] == "results.nc"
    ds = xr.open_dataset(tmp_path / "results.nc")
    assert ds.sizes["time"] == 3
    ds.close()


def test_resume_of_a_sampling_run_reruns_its_case(tmp_path, capsys):
    """A sampling run's checkpoint records its case; --resume finishes it (the cached
    batches are reused) and gives the same numbers as an uninterrupted run."""
    from sssph.config import load_case
    from sssph.driver.checkpoint import write_case_checkpoint

    ov = ["domain.resolution=12", "time.end=15", "method.name=monte-carlo",
          "method.samples=16", "method.batch_size=8", "method.workers=1",
          f"method.cache_dir={json.dumps(str(tmp_path / 'cache'))}"]
    case = load_case("paper-dirichlet", ov)
    out = tmp_path / "out"
    write_case_checkpoint(out / CHECKPOINT_FILENAME, case)
    assert cli.main(["run", "--resume", str(out), "-q"]) == 0
    assert not (out / CHECKPOINT_FILENAME).exists()
    ref = run(case, progress=False).dataset
    np.testing.assert_array_equal(read_results(out)["std"].values, ref["std"].values)


def test_unstable_sample_batch_is_stopped(tmp_path, capsys):
    """Monte Carlo samples go through the same guard (checked at the output times)."""
    ov = ["domain.resolution=12", "time.end=15", "method.name=monte-carlo",
          "method.samples=8", "method.workers=1", 'method.cache_dir="off"',
          "time.courant=0.9"]
    with pytest.raises(RunError, match=r"sample \d+ of the batch .* particle \d+"):
        run("paper-dirichlet", ov, progress=False)
    out = tmp_path / "o"
    assert cli.main(["run", *sum((["--set", o] for o in ov), []), "--out", str(out), "-q"]) == 1
    assert "maximum principle" in capsys.readouterr().err
    assert not out.exists() or list(out.iterdir()) == []
    # the same samples with a stable step pass the guard
    run("paper-dirichlet", ov[:-1], progress=False)


def test_progress_bar_shows_simulated_time_rate_and_eta():
    import io

    from sssph.driver.runtime import ProgressReporter

    buf = io.StringIO()
    rep = ProgressReporter(40, "case", mode="bar", stream=buf, step_time=0.5, end_time=20.0)
    rep.bar.mininterval = 0  # type: ignore[union-attr]   # draw every update
    for _ in range(20):
        rep.update(1)
    text = buf.getvalue()
    rep.close()
    assert "20/40" in text and "t = 10 s of 20 s" in text
    assert "step/s" in text and "<" in text          # rate and remaining time


def test_a_second_run_into_a_busy_directory_is_refused(tmp_path, capsys):
    from sssph.driver.runtime import DirectoryBusy, directory_lock

    out = tmp_path / "busy"
    with directory_lock(out):
        code = cli.main(["run", "--set", "domain.resolution=12", "--out", str(out), "-q"])
        err = capsys.readouterr().err.strip().splitlines()
        assert code == 2 and len(err) == 1 and "another sssph run" in err[0]
        assert not out.exists()
        with pytest.raises(DirectoryBusy):
            with directory_lock(tmp_path / "busy" / ".." / "busy"):   # same directory
                pass
    with directory_lock(out):          # released
        pass


@pytest.mark.parametrize("integrator, dt", [("predictor-corrector", None),
                                            ("backward-euler", 30.0)])
def test_guard_allows_a_heated_insulated_plate_to_keep_warming(integrator, dt):
    """All the heat stays in: T grows like q t / (ρ c L), beyond any half-space bound."""
    edges = ['boundary.right={type="neumann",heat_flux=0.0}',
             'boundary.top={type="neumann",heat_flux=0.0}',
             'boundary.bottom={type="neumann",heat_flux=0.0}']
    ov = ["domain.resolution=12", "chaos.order=0", "conductivity.std=0", "time.end=3000",
          "time.output_interval=300", f"time.integrator={integrator}", *edges]
    if dt:
        ov.append(f"time.dt={dt}")
    ds = run("paper-neumann", ov, progress=False).dataset
    case = load_case("paper-neumann", ov)
    rho_c = case.material.density * case.material.specific_heat
    gain = case.boundary.left.heat_flux * 3000.0 / (rho_c * case.domain.size[0])
    mean_rise = float((ds["mean"].isel(time=-1) * ds["volume"]).sum() / ds["volume"].sum()
                      - case.initial.temperature)
    assert mean_rise == pytest.approx(gain, rel=1e-6)      # energy balance, and no stop


def test_a_commit_that_cannot_complete_leaves_the_old_results(tmp_path, capsys):
    out = tmp_path / "o"
    base = ["run", "-q", "--set", "domain.resolution=12", "--set", "time.end=15",
            "--set", "chaos.order=0", "--out", str(out)]
    assert cli.main([*base, "--set", "output.formats=['netcdf']"]) == 0
    before = _snapshot(out)
    (out / "vtk").write_text("a file where sssph wants a directory")
    code = cli.main([*base, "--set", "output.formats=['netcdf','vtk']"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "vtk is a file" in err[0]
    after = _snapshot(out)
    after.pop("vtk")
    assert after == before
    assert not list(out.glob(".sssph-staging-*"))


def test_the_lock_does_not_depend_on_tmpdir(tmp_path, monkeypatch):
    import tempfile

    from sssph.driver.runtime import DirectoryBusy, directory_lock

    out = tmp_path / "o"
    with directory_lock(out):
        other = tmp_path / "other-tmp"
        other.mkdir()
        monkeypatch.setattr(tempfile, "tempdir", str(other))
        monkeypatch.setenv("TMPDIR", str(other))
        with pytest.raises(DirectoryBusy):
            with directory_lock(out):
                pass


@pytest.mark.slow
def test_resume_accepts_the_checkpoint_file_itself(tmp_path):
    out = tmp_path / "o"
    ck = out / CHECKPOINT_FILENAME
    ov = ["domain.resolution=12", "time.end=15", "chaos.order=1"]
    with pytest.raises(RunInterrupted):
        run("paper-dirichlet", ov, progress=_interrupt_at(4), checkpoint=ck)
    assert cli.main(["run", "--resume", str(ck), "-q"]) == 0
    assert (out / "results.nc").exists() and not ck.exists()


@pytest.mark.slow
def test_ctrl_c_while_writing_completes_the_results_first(tmp_path, sigint_during, capsys):
    import sssph.output.write as writer

    sigint_during(writer, "write_vtk")
    out = tmp_path / "o"
    code = cli.main(["run", "--set", "domain.resolution=12", "--set", "time.end=15",
                     "--set", "chaos.order=1", "--out", str(out), "-q"])
    err = capsys.readouterr().err
    assert code == 130 and "results were completed" in err
    assert _check_complete_or_none(out, {"new": {**_snapshot(out), "__dir__": out}}) == "new"
    assert not (out / CHECKPOINT_FILENAME).exists()
