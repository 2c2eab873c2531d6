"""Run-time plumbing: progress reporting and interrupt handling.

Nothing numerical lives here. A long run reports its progress either as a tqdm bar
(on a terminal) or as plain log lines (when stderr is a file or a pipe, e.g. under a
batch scheduler), and catches SIGINT/SIGTERM so that the time loop can stop after the
current step, write a checkpoint and exit cleanly.

Examples
--------
>>> import io
>>> buf = io.StringIO()
>>> rep = ProgressReporter(4, "demo", mode="log", stream=buf, step_time=0.5, end_time=2.0)
>>> for _ in range(4):
...     rep.update(1)
>>> rep.close()
>>> buf.getvalue().splitlines()[-1].startswith("demo: step 4/4 (100%), t = 2 s of 2 s")
True
"""

from __future__ import annotations

import contextlib
import signal
import sys
import threading
import time as _time
from pathlib import Path
from types import FrameType
from typing import Any, Callable, Iterator, TextIO, TypeVar

from sssph.errors import SssphError

R = TypeVar("R")

__all__ = ["ProgressReporter", "progress_reporter", "InterruptFlag", "catch_interrupts",
           "PROGRESS_MODES", "directory_lock", "DirectoryBusy", "say_if_slow",
           "run_in_thread", "DeferredProgress"]

#: ``bar`` (tqdm), ``log`` (plain lines), ``auto`` (bar on a terminal, else log lines).
PROGRESS_MODES = ("auto", "bar", "log")


def _fmt_duration(seconds: float) -> str:
    if seconds != seconds or seconds == float("inf"):
        return "?"
    seconds = max(0.0, seconds)
    if seconds < 60:
        return f"{seconds:.1f} s"
    m, s = divmod(int(round(seconds)), 60)
    if m < 60:
        return f"{m} min {s:02d} s"
    h, m = divmod(m, 60)
    return f"{h} h {m:02d} min"


#: Units (steps) after the first whose rate gives the early ETA line of log mode.
WARMUP_UNITS = 3


class ProgressReporter:
    """Progress of a loop of ``total`` units (steps or samples).

    Parameters
    ----------
    total : int
        Units to do (after a restart: all of them; pass ``initial`` for those done).
    label : str
        Shown first (the case name).
    unit : str
        ``"step"`` or ``"sample"``.
    mode : {"bar", "log"}
        A tqdm bar with the simulated time, the rate and the ETA, or log lines with
        the same information every tenth of the run and at least every
        ``log_seconds`` of wall time.
    step_time : float, optional
        Simulated time per unit [s]; with ``end_time`` the simulated time is shown.
    initial : int
        Units already done (a resumed run).
    """

    def __init__(self, total: int, label: str, *, unit: str = "step", mode: str = "bar",
                 stream: TextIO | None = None, step_time: float | None = None,
                 end_time: float | None = None, initial: int = 0,
                 log_seconds: float = 30.0) -> None:
        if mode not in ("bar", "log"):
            raise ValueError(f"progress mode must be 'bar' or 'log', not {mode!r}")
        self.total = max(int(total), 0)
        self.label = label
        self.unit = unit
        self.mode = mode
        self.stream = stream if stream is not None else sys.stderr
        self.step_time = step_time
        self.end_time = end_time
        self.done = int(initial)
        self._start_done = self.done
        self._t0 = _time.perf_counter()
        self._last_log = self._t0
        self._prev_log = (self._t0, self.done)
        self._first = True
        self._warm: tuple[float, int] | None = None
        self._next_fraction = 0.1 * (int(10 * self.done / self.total) + 1) if self.total else 1.0
        self.log_seconds = log_seconds
        self.bar = None
        if mode == "bar":
            from tqdm.auto import tqdm

            self.bar = tqdm(total=self.total, initial=self.done, desc=label, unit=unit,
                             leave=False, dynamic_ncols=True, mininterval=0.5,
                             file=self.stream)

    def _sim_time(self) -> str:
        if self.step_time is None or self.end_time is None:
            return ""
        return f"t = {self.done * self.step_time:.4g} s of {self.end_time:g} s"

    def update(self, n: int = 1) -> None:
        """Record ``n`` more units done."""
        self.done += n
        if self.bar is not None:
            if self.step_time is not None:
                self.bar.set_postfix_str(self._sim_time(), refresh=False)
            self.bar.update(n)
            return
        now = _time.perf_counter()
        if self._first:
            # the first update's units carry the start-up (compilation): the rate is
            # measured from here on
            self._first = False
            self._prev_log = (now, self.done)
            self._warm = (now, self.done)
        elif self._warm is not None:
            t_w, d_w = self._warm
            if self.done - d_w >= WARMUP_UNITS and now > t_w and self.done < self.total:
                # the estimate from the first units, not a tenth of the run later
                rate = (self.done - d_w) / (now - t_w)
                print(f"{self.label}: {self.total - self.done} {self.unit}s to go at "
                      f"{rate:.3g} {self.unit}s/s (measured over {self.done - d_w}): about "
                      f"{_fmt_duration((self.total - self.done) / rate)}", file=self.stream,
                      flush=True)
                self._warm = None
        frac = self.done / self.total if self.total else 1.0
        if frac + 1e-12 >= self._next_fraction or now - self._last_log >= self.log_seconds:
            while self._next_fraction <= frac + 1e-12:
                self._next_fraction += 0.1
            self._last_log = now
            self._log(now)

    def _log(self, now: float) -> None:
        elapsed = now - self._t0
        # the rate of the recent units (since the previous line), not the cumulative
        # average, which the first units' compilation would distort for long
        t_prev, done_prev = self._prev_log
        span = now - t_prev
        rate = (self.done - done_prev) / span if span > 0 else float("nan")
        self._prev_log = (now, self.done)
        eta = (self.total - self.done) / rate if rate > 0 else float("nan")
        parts = [f"{self.label}: {self.unit} {self.done}/{self.total} "
                 f"({100.0 * self.done / max(self.total, 1):.0f}%)"]
        sim = self._sim_time()
        if sim:
            parts.append(sim)
        parts.append(f"{rate:.3g} {self.unit}s/s")
        parts.append(f"elapsed {_fmt_duration(elapsed)}, ETA {_fmt_duration(eta)}")
        print(", ".join(parts), file=self.stream, flush=True)

    def close(self) -> None:
        """Close the bar (log mode: nothing more is printed)."""
        if self.bar is not None:
            self.bar.close()
            self.bar = None


def progress_reporter(progress: bool | str | Callable[[int, int], None] | None, total: int,
                      label: str, *, unit: str = "step", step_time: float | None = None,
                      end_time: float | None = None, initial: int = 0,
                      ) -> tuple[Callable[[int], None] | None, Callable[[], None]]:
    """(update, close) for the ``progress`` argument of :func:`sssph.run`.

    ``progress`` is False/None (nothing; update is None), True or ``"auto"`` (a bar
    when stderr is a terminal, else log lines), ``"bar"``, ``"log"``, or a callable
    ``progress(done, total)``.
    """
    if progress is False or progress is None:
        return None, lambda: None
    if callable(progress):
        done = [int(initial)]
        fn = progress

        def cb(n: int) -> None:
            done[0] += n
            fn(done[0], total)

        return cb, lambda: None
    mode = "auto" if progress is True else str(progress)
    if mode not in PROGRESS_MODES:
        raise ValueError(f"progress must be a bool, a callable or one of "
                         f"{', '.join(PROGRESS_MODES)}; got {progress!r}")
    if mode == "auto":
        mode = "bar" if _isatty(sys.stderr) else "log"
    rep = ProgressReporter(total, label, unit=unit, mode=mode, step_time=step_time,
                           end_time=end_time, initial=initial)
    return rep.update, rep.close


class DeferredProgress:
    """:func:`progress_reporter` created when :meth:`start` is called (after a run's
    set-up and compilation), so that its bar, clock and rate begin with the first step;
    :meth:`update` before that does nothing."""

    def __init__(self, progress: bool | str | Callable[[int, int], None] | None, total: int,
                 label: str, **options: Any) -> None:
        self._make = lambda: progress_reporter(progress, total, label, **options)
        self._update: Callable[[int], None] | None = None
        self._close: Callable[[], None] = lambda: None

    def start(self) -> None:
        """Create the reporter (once)."""
        if self._update is None:
            self._update, self._close = self._make()
            if self._update is None:
                self._update = lambda n: None

    def update(self, n: int) -> None:
        """Record ``n`` more units done."""
        if self._update is not None:
            self._update(n)

    def close(self) -> None:
        """Close the reporter's bar."""
        self._close()


def _isatty(stream: TextIO) -> bool:
    """A terminal that a bar can be drawn on (a pseudo-terminal of width 0, as some
    job runners open, counts as none: tqdm would draw nothing there)."""
    import os

    try:
        if not stream.isatty():
            return False
        return os.get_terminal_size(stream.fileno()).columns > 0
    except (AttributeError, ValueError, OSError):
        return False


class InterruptFlag:
    """Set by SIGINT/SIGTERM while :func:`catch_interrupts` is active."""

    def __init__(self) -> None:
        self.signal: int | None = None
        #: while True, a signal acts at once, as if it were not caught (set by
        #: :meth:`immediately`: the set-up before the first step has no step to finish)
        self.immediate = False

    @contextlib.contextmanager
    def immediately(self) -> Iterator[None]:
        """A block during which a signal is not deferred but acts at once."""
        self.immediate = True
        try:
            yield
        finally:
            self.immediate = False

    @property
    def set(self) -> bool:
        """True once a signal arrived."""
        return self.signal is not None

    @property
    def name(self) -> str:
        """The signal's name (``SIGINT``)."""
        return signal.Signals(self.signal).name if self.signal is not None else ""


@contextlib.contextmanager
def catch_interrupts(enabled: bool = True, *,
                     after: str = "stopping after the current step") -> Iterator[InterruptFlag]:
    """Turn the first SIGINT (Ctrl-C) or SIGTERM into a flag that the time loop polls
    (``after`` says on stderr what happens next).

    A second signal of the same kind restores the default behaviour and interrupts at
    once (KeyboardInterrupt); so does the first within :meth:`InterruptFlag.immediately`. Outside the main thread, or with ``enabled`` False,
    nothing is installed and the flag never gets set.
    """
    flag = InterruptFlag()
    if not enabled or threading.current_thread() is not threading.main_thread():
        yield flag
        return
    previous: dict[int, Any] = {}

    def handler(signum: int, frame: FrameType | None) -> None:
        if flag.immediate:
            # nothing to finish yet: the signal does what it would do uncaught
            for sig, old in previous.items():
                signal.signal(sig, old)
            signal.raise_signal(signum)
            return
        if flag.set:
            # second signal: give up on a clean stop
            for sig, old in previous.items():
                signal.signal(sig, old)
            raise KeyboardInterrupt
        flag.signal = int(signum)
        print(f"\nsssph: {signal.Signals(signum).name} received; {after} (send it "
              f"again to stop at once)", file=sys.stderr, flush=True)

    for sig in (signal.SIGINT, signal.SIGTERM):
        current = signal.getsignal(sig)
        if current is signal.SIG_IGN or current is None:
            continue          # ignored on purpose (e.g. a background job) or not ours
        previous[sig] = signal.signal(sig, handler)
    try:
        yield flag
    finally:
        for signum, old in previous.items():
            signal.signal(signum, old)


class DirectoryBusy(SssphError):
    """Another sssph process holds the output directory."""


@contextlib.contextmanager
def directory_lock(directory: str | Path) -> Iterator[None]:
    """Hold an exclusive lock on an output directory for the duration of a run.

    Two runs writing into one directory would mix their checkpoints and result sets,
    so the second is refused at once. The lock is an advisory ``flock`` on a file in
    ``/tmp`` (not ``$TMPDIR``, which batch schedulers set per job) named after the
    directory's real path, and, when the directory exists, on the directory itself
    (its inode); nothing is created in or beside the output directory, which may not
    exist yet. The system releases the locks when the process ends, however it ends.
    They cover processes on this machine only. Where ``fcntl`` is not available,
    nothing is locked.
    """
    import hashlib
    import os
    import tempfile

    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        yield
        return
    real = os.path.realpath(os.fspath(directory))
    key = hashlib.sha256(real.encode("utf-8", "surrogateescape")).hexdigest()[:20]
    # one lock directory for every user (sticky /tmp), the file per user and directory
    base = "/tmp" if os.access("/tmp", os.W_OK | os.X_OK) else tempfile.gettempdir()
    uid = os.getuid() if hasattr(os, "getuid") else 0
    fds: list[int] = []

    def busy(fd: int) -> DirectoryBusy:
        try:
            other = os.pread(fd, 32, 0).decode().strip() or "?"
        except OSError:
            other = "?"
        return DirectoryBusy(f"--out {directory}: another sssph run (pid {other}) is "
                             f"writing to this directory; wait for it to finish or "
                             f"choose another --out")

    try:
        fd = os.open(os.path.join(base, f"sssph-{uid}-{key}.lock"), os.O_CREAT | os.O_RDWR,
                     0o600)
        fds.append(fd)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            raise busy(fd) from None
        if os.path.isdir(real):
            dfd = os.open(real, os.O_RDONLY)
            fds.append(dfd)
            try:
                fcntl.flock(dfd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                raise busy(fd) from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, str(os.getpid()).encode(), 0)
        yield
    finally:
        for fd in reversed(fds):
            os.close(fd)      # closing releases the flock


@contextlib.contextmanager
def say_if_slow(message: str | None, after: float = 1.0,
                stream: TextIO | None = None) -> Iterator[None]:
    """Print ``message`` (one line) if the block is still running ``after`` seconds in,
    from a timer thread (numba's compiler releases the GIL in LLVM, so the line comes
    while it works); nothing for a fast block or when ``message`` is None."""
    if message is None:
        yield
        return
    out = stream if stream is not None else sys.stderr
    timer = threading.Timer(after, lambda: print(message, file=out, flush=True))
    timer.daemon = True
    timer.start()
    try:
        yield
    finally:
        timer.cancel()


def run_in_thread(work: Callable[[], R]) -> R:
    """``work()`` in a worker thread while the main thread waits, so that a signal is
    handled at once in the main thread (as KeyboardInterrupt, or what its handler does)
    rather than when the compiler returns, and never inside the compiler's callbacks.

    Its result is returned and its exception raised here. After an interrupt the
    worker is abandoned (a daemon thread: the process may exit while it compiles;
    numba writes its cache files whole or not at all).
    """
    done: dict[str, Any] = {}

    def target() -> None:
        try:
            done["value"] = work()
        except BaseException as exc:      # re-raised in the caller's thread
            done["error"] = exc

    worker = threading.Thread(target=target, name="sssph-setup", daemon=True)
    worker.start()
    while worker.is_alive():
        worker.join(0.05)
    if "error" in done:
        raise done.pop("error")
    value: R = done["value"]
    return value
