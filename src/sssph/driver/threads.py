"""How many threads a run's kernels use: the cores that are free when it starts.

The compiled kernels run their parallel loops on numba's OpenMP team, which meets at a
barrier at the end of every loop. When another program keeps one of the cores busy,
the thread that shares that core is descheduled for whole time slices, and every
barrier waits for it: measured on the 2-core machine (benchmarks/README.md, "Threads on
a busy machine"), two threads were 3.5 times slower than one. :func:`thread_team`
measures, over :data:`PROBE_SECONDS` before the run, how many cores the rest of the
machine keeps busy (``/proc/stat``, less this process's own time) and uses the others:
``cores − busy`` rounded, at least 1 and at most numba's current thread count (its
``NUMBA_NUM_THREADS``, or what the caller set with ``numba.set_num_threads``).
``SSSPH_THREADS=N`` sets the team instead. The results do not depend on the choice:
every reduction of the kernels is formed in fixed blocks added in order
(tests/solvers/test_thread_count.py).
"""

from __future__ import annotations

import contextlib
import os
import time
from dataclasses import dataclass
from typing import Iterator

__all__ = ["ThreadChoice", "choose_threads", "thread_team", "busy_cores", "PROBE_SECONDS"]

#: How long the load is measured before a run [s].
PROBE_SECONDS = 0.1


def _machine_busy_seconds() -> float | None:
    """CPU seconds all cores have been busy since boot (None where /proc/stat is not)."""
    try:
        with open("/proc/stat") as f:
            fields = [float(x) for x in f.readline().split()[1:]]
    except (OSError, ValueError):
        return None
    idle = fields[3] + (fields[4] if len(fields) > 4 else 0.0)        # idle + iowait
    return (sum(fields[:8]) - idle) / os.sysconf("SC_CLK_TCK")


def busy_cores(seconds: float = PROBE_SECONDS) -> float | None:
    """The cores [1] that everything but this process kept busy over ``seconds`` of
    sleep (None where the machine's CPU time cannot be read)."""
    b0 = _machine_busy_seconds()
    if b0 is None:
        return None
    t = os.times()
    own0 = t.user + t.system
    w0 = time.perf_counter()
    time.sleep(seconds)
    b1 = _machine_busy_seconds()
    if b1 is None:
        return None
    t = os.times()
    own = t.user + t.system - own0
    return max(0.0, (b1 - b0 - own) / max(time.perf_counter() - w0, 1e-9))


@dataclass(frozen=True)
class ThreadChoice:
    """The team size and why (``reason``, one phrase)."""

    threads: int
    reason: str


def choose_threads() -> ThreadChoice:
    """The team of a run (module docstring)."""
    import numba

    most = int(numba.get_num_threads())     # a caller's own setting is the most
    env = os.environ.get("SSSPH_THREADS", "").strip()
    if env:
        try:
            n = int(env)
        except ValueError:
            n = 0
        if n >= 1:
            return ThreadChoice(min(n, most), f"SSSPH_THREADS={env}")
    if most <= 1:
        return ThreadChoice(1, "one core")
    busy = busy_cores()
    if busy is None:
        return ThreadChoice(most, f"{most} cores (the load cannot be read)")
    cores = os.cpu_count() or most
    free = max(1, min(most, int(round(cores - busy))))
    if free == most:
        return ThreadChoice(free, f"{free} threads, {cores} cores free")
    return ThreadChoice(free, f"{free} thread{'s' if free > 1 else ''}: other programs keep "
                        f"{busy:.1f} of {cores} cores busy")


@contextlib.contextmanager
def thread_team(choice: ThreadChoice | None = None) -> Iterator[ThreadChoice]:
    """Run the block on the team of ``choice`` (default :func:`choose_threads`), then
    restore numba's thread count."""
    import numba

    choice = choice or choose_threads()
    before = numba.get_num_threads()
    numba.set_num_threads(choice.threads)
    try:
        yield choice
    finally:
        numba.set_num_threads(before)
