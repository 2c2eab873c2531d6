"""The progress log's rate and ETA come from the recent steps: a first step that carries
a minute of compilation does not make the ETA of a 10-minute run read hours."""

import io


import sssph.driver.runtime as rt


class Clock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def test_log_eta_from_recent_steps_not_the_compile(monkeypatch):
    clock = Clock()
    monkeypatch.setattr(rt._time, "perf_counter", clock)
    buf = io.StringIO()
    rep = rt.ProgressReporter(1000, "demo", mode="log", stream=buf, log_seconds=1e9)
    clock.t = 80.0                       # the first step: 80 s of compilation
    rep.update(1)
    for _ in range(199):                 # then 0.5 s per step
        clock.t += 0.5
        rep.update(1)
    lines = buf.getvalue().splitlines()
    assert lines, "no log line at 10 % and 20 %"
    last = lines[-1]
    assert "step 200/1000 (20%)" in last
    assert "2 steps/s" in last           # 1 / 0.5 s, not 200 / 179.5 s
    assert "ETA 6 min 40 s" in last      # 800 steps at 0.5 s
    rep.close()


def test_log_eta_follows_a_change_of_speed(monkeypatch):
    clock = Clock()
    monkeypatch.setattr(rt._time, "perf_counter", clock)
    buf = io.StringIO()
    rep = rt.ProgressReporter(100, "demo", mode="log", stream=buf, log_seconds=1e9)
    for k in range(100):
        clock.t += 1.0 if k < 50 else 0.1
        rep.update(1)
    rate_line = [ln for ln in buf.getvalue().splitlines() if "(90%)" in ln][0]
    assert "10 steps/s" in rate_line and "ETA 1.0 s" in rate_line
    rep.close()


def test_say_if_slow_speaks_only_for_a_slow_block():
    import time

    buf = io.StringIO()
    with rt.say_if_slow("compiling", after=0.05, stream=buf):
        time.sleep(0.3)
    assert buf.getvalue() == "compiling\n"
    buf = io.StringIO()
    with rt.say_if_slow("compiling", after=5.0, stream=buf):
        pass
    time.sleep(0.05)
    assert buf.getvalue() == ""


def test_a_run_says_so_while_its_kernels_compile(monkeypatch, capsys):
    """The first step's kernels are compiled before the steps, with one line when that
    takes long (the first run after installing); a warm run says nothing."""
    import time

    import sssph
    from sssph.operator.galerkin import GalerkinOperator as G

    case = ["domain.resolution=12", "time.end=1.0", "time.output_interval=1.0"]
    fused, calls = G.fused, []

    def slow_first(self, *args, **kwargs):      # a first call that compiles for 1.3 s
        if not calls:
            time.sleep(1.3)
        calls.append(1)
        return fused(self, *args, **kwargs)

    monkeypatch.setattr(G, "fused", slow_first)
    sssph.run("paper-dirichlet", case, progress="log")
    err = capsys.readouterr().err
    assert err.count("compiling the numerical kernels") == 1
    assert err.index("compiling") < err.index("step ")
    # the clock of the progress line starts with the steps, not with the compilation
    assert "elapsed 0." in err.split("compiling")[1]
    monkeypatch.undo()
    sssph.run("paper-dirichlet", case, progress="log")
    assert "compiling" not in capsys.readouterr().err


def test_a_signal_during_the_set_up_acts_at_once():
    """While the set-up runs (in a worker thread: the compiler), a Ctrl-C is not held
    for a step that has not begun: it interrupts the main thread before the work ends."""
    import os
    import signal
    import threading

    import pytest

    release = threading.Event()
    finished = []

    def work():                       # stands for a compilation that is not interruptible
        release.wait(30.0)
        finished.append(1)
        return 1

    timer = threading.Timer(0.2, os.kill, (os.getpid(), signal.SIGINT))
    with rt.catch_interrupts() as flag:
        timer.start()
        with pytest.raises(KeyboardInterrupt):
            with flag.immediately():
                rt.run_in_thread(work)
        assert not finished           # interrupted while the work still ran
        release.set()
    # outside `immediately` the flag defers a signal again, and results come back
    assert rt.run_in_thread(lambda: 7) == 7
    with pytest.raises(ZeroDivisionError):
        rt.run_in_thread(lambda: 1 / 0)


def test_a_signal_while_the_results_are_completed_is_reported(monkeypatch, sigint_during):
    """A Ctrl-C during the post-processing is held until the result is whole and then
    reported on it (the command line exits 130 after writing)."""
    import sssph
    import sssph.driver.galerkin as dg

    sigint_during(dg, "_galerkin_result")
    case = ["domain.resolution=8", "time.end=1.0", "time.output_interval=1.0"]
    res = sssph.run("paper-dirichlet", case, progress=False, catch_signals=True)
    assert res.interrupted == "SIGINT" and res.dataset["mean"].shape[0] == 2
    monkeypatch.undo()
    assert sssph.run("paper-dirichlet", case, progress=False,
                     catch_signals=True).interrupted == ""
