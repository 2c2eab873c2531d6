"""Shared pieces of the benchmarks: thread settings, machine description, a STREAM-like
bandwidth probe, repeat timing, tables and JSON output.

Import this module before numpy/numba: it fixes the thread settings first.

- BLAS threads are pinned to 1 (``OPENBLAS_NUM_THREADS`` etc.): the heavy work is in
  numba kernels, and BLAS worker threads would only compete with them for the cores.
- numba threads: ``--threads`` (default: all cores) through ``numba.set_num_threads``.
- ``GOMP_SPINCOUNT=10000`` unless set: numba's OpenMP workers otherwise spin about
  300 000 times at every barrier, which on a machine shared with other processes costs
  milliseconds per parallel region (measured here: 1.7 ms instead of 20 µs).
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path
from typing import Any, Callable, Sequence

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")
os.environ.setdefault("GOMP_SPINCOUNT", "10000")

import numba  # noqa: E402
import numpy as np  # noqa: E402

#: The benchmarks' stochastic size: M = 4 KL terms, as in the recorded tables (P = 1, 5,
#: 15, 35 at chaos orders 0..3). On the square plate terms 4 and 5 are tied, so the
#: cluster rule is switched off here: which half of the pair is kept does not change
#: the cost of anything measured (the built-in cases use M = 5).
BENCH_KL = ["conductivity.kl_terms=4", "conductivity.kl_cluster_tolerance=0"]

HERE = Path(__file__).resolve().parent
OUT = HERE / "out"
ROOT = HERE.parent


def machine() -> dict[str, Any]:
    """CPU model, cores, caches, memory, load and library versions."""
    info: dict[str, Any] = {"python": platform.python_version(), "numpy": np.__version__,
                            "numba": numba.__version__, "cores": os.cpu_count(),
                            "numba_threading_layer": numba.config.THREADING_LAYER,
                            "numba_max_threads": numba.config.NUMBA_NUM_THREADS}
    try:
        lscpu = subprocess.run(["lscpu"], capture_output=True, text=True, timeout=10).stdout
        for line in lscpu.splitlines():
            k, _, v = line.partition(":")
            if k.strip() in ("Model name", "L1d cache", "L2 cache", "L3 cache", "CPU(s)"):
                info[k.strip()] = v.strip()
    except (OSError, subprocess.SubprocessError):
        pass
    try:
        info["load_average"] = os.getloadavg()
        with open("/proc/meminfo") as f:
            info["MemTotal"] = f.readline().split(":")[1].strip()
    except OSError:
        pass
    try:
        import scipy
        info["scipy"] = scipy.__version__
        import pyamg
        info["pyamg"] = pyamg.__version__
    except ImportError:
        pass
    return info


def git_commit() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT,
                              capture_output=True, text=True, timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "?"


def repeat(fn: Callable[[], Any], n: int, warmup: int = 1) -> list[float]:
    """Wall times [s] of n calls after ``warmup`` untimed ones."""
    for _ in range(warmup):
        fn()
    out = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return out


def interleaved(fns: dict[Any, Callable[[], Any]], repeats: int) -> dict[Any, dict[str, float]]:
    """Time several callables interleaved (one call each per round, after a warm-up
    call each), so that a change of the machine's load hits all alike; stats per key."""
    for f in fns.values():
        f()
    times: dict[Any, list[float]] = {k: [] for k in fns}
    for _ in range(repeats):
        for k, f in fns.items():
            t0 = time.perf_counter()
            f()
            times[k].append(time.perf_counter() - t0)
    return {k: stats(v) for k, v in times.items()}


def interleaved_passes(ops: dict[Any, Any], repeats: int, applications: int,
                       method: str = "fused", seed: int = 0) -> dict[Any, dict[str, float]]:
    """:func:`interleaved` timing of ``applications`` operator passes per call
    (``op.fused(T, out)`` or ``op.apply(T, out)`` on a random state of each operator's
    shape, seeded), for each operator of ``ops``; stats of one call per key."""
    rng = np.random.default_rng(seed)
    states = {k: (rng.standard_normal((op.n, op.P)), np.empty((op.n, op.P)))
              for k, op in ops.items()}

    def passes(k: Any) -> None:
        T, out = states[k]
        run = getattr(ops[k], method)
        for _ in range(applications):
            run(T, out)

    return interleaved({k: (lambda k=k: passes(k)) for k in ops}, repeats)


def stats(ts: Sequence[float]) -> dict[str, float]:
    a = np.asarray(ts, float)
    return {"median": float(np.median(a)), "min": float(a.min()), "max": float(a.max()),
            "n": int(a.size)}


# ----------------------------------------------------------------------------- bandwidth
@numba.njit(parallel=True, cache=True)
def _copy(a, b):  # pragma: no cover - compiled
    for i in numba.prange(a.size):
        a[i] = b[i]


@numba.njit(parallel=True, cache=True)
def _triad(a, b, c, s):  # pragma: no cover - compiled
    for i in numba.prange(a.size):
        a[i] = b[i] + s * c[i]


@numba.njit(parallel=True, cache=True)
def _read(a):  # pragma: no cover - compiled
    s = 0.0
    for i in numba.prange(a.size):
        s += a[i]
    return s


def bandwidth(threads: int, n: int = 40_000_000, repeats: int = 10) -> dict[str, float]:
    """STREAM-like bandwidth [GB/s] on ``threads`` numba threads, arrays of n doubles
    (3 x 320 MB by default, 10 x the L3): copy (16 B/element), triad (24 B/element,
    STREAM's count, without the write-allocate read) and read (8 B/element); the best of
    ``repeats`` (STREAM's convention) and the median."""
    old = numba.get_num_threads()
    numba.set_num_threads(threads)
    try:
        a = np.zeros(n)
        b = np.ones(n)
        c = np.full(n, 2.0)
        res: dict[str, float] = {}
        for name, fn, nbytes in (("copy", lambda: _copy(a, b), 16 * n),
                                 ("triad", lambda: _triad(a, b, c, 3.0), 24 * n),
                                 ("read", lambda: _read(b), 8 * n)):
            ts = repeat(fn, repeats)
            res[name] = nbytes / min(ts) / 1e9
            res[name + "_median"] = nbytes / float(np.median(ts)) / 1e9
        return res
    finally:
        numba.set_num_threads(old)


# ----------------------------------------------------------------------------- output
def table(rows: list[dict[str, Any]], cols: list[tuple[str, str, str]]) -> str:
    """Markdown table; cols = (key, header, format)."""
    head = "| " + " | ".join(h for _, h, _ in cols) + " |"
    sep = "|" + "|".join("---:" for _ in cols) + "|"
    lines = [head, sep]
    for r in rows:
        cells = []
        for key, _, fmt in cols:
            v = r.get(key, "")
            cells.append(format(v, fmt) if isinstance(v, (int, float)) and fmt else str(v))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def write_json(name: str, payload: dict[str, Any]) -> Path:
    OUT.mkdir(parents=True, exist_ok=True)
    path = OUT / f"{name}.json"
    payload = {"benchmark": name, "commit": git_commit(), "machine": machine(),
               "argv": sys.argv[1:], "date": time.strftime("%Y-%m-%d %H:%M:%S"), **payload}
    path.write_text(json.dumps(payload, indent=1, default=float))
    return path


def _busy_seconds() -> float:
    """CPU seconds all cores spent busy since boot (/proc/stat; 0 where unavailable)."""
    try:
        with open("/proc/stat") as f:
            fields = [float(x) for x in f.readline().split()[1:]]
    except OSError:
        return 0.0
    idle = fields[3] + (fields[4] if len(fields) > 4 else 0.0)        # idle + iowait
    return (sum(fields[:8]) - idle) / os.sysconf("SC_CLK_TCK")


class ExternalLoad:
    """The CPU load of everything but this process over a window, in cores: busy CPU time
    of the machine (/proc/stat) minus this process's own CPU time and that of its
    children waited for in the window (a benchmark run as a subprocess), per wall
    second. A benchmark's own threads count in the load average; they do not count here,
    so this tells whether the machine was quiet *around* the benchmark.

    >>> with ExternalLoad() as w:
    ...     pass
    >>> w.cores >= -1.0
    True
    """

    def __enter__(self) -> "ExternalLoad":
        self._t = time.perf_counter()
        self._busy = _busy_seconds()
        t = os.times()
        self._own = t.user + t.system + t.children_user + t.children_system
        return self

    def __exit__(self, *exc: Any) -> None:
        wall = max(time.perf_counter() - self._t, 1e-9)
        t = os.times()
        own = t.user + t.system + t.children_user + t.children_system - self._own
        self.cores = max(0.0, (_busy_seconds() - self._busy - own) / wall)


def wait_for_quiet(max_load: float, timeout_s: float = 900.0) -> float:
    """Wait until the 1-minute load average is at most ``max_load`` (or ``timeout_s``
    passed); returns the load average then."""
    t0 = time.perf_counter()
    while os.getloadavg()[0] > max_load and time.perf_counter() - t0 < timeout_s:
        time.sleep(10.0)
    return float(os.getloadavg()[0])


def kernel_epilogue(op: Any, T: np.ndarray, out: np.ndarray, stage: bool) -> Any:
    """The :class:`~sssph.operator.backends.arguments.Epilogue` of ``apply`` (cx = cs = 0,
    no scalings) or of an explicit stage (cx = 1, X = T, cs = 1, gs = 1/ρc,
    gp = 1/E[Ψ²]), as ``GalerkinOperator.fused`` builds it, for calling a kernel's
    ``run_lattice`` / ``run_tiles`` directly."""
    from sssph.operator.backends.arguments import Epilogue

    n, P, Pp = op.n, op.P, op.cdata.Pp
    ones = np.ones(n)
    xp = np.zeros(Pp)
    xp[:P] = 1.0
    gp = np.zeros(Pp)
    gp[:P] = 1.0 / op.norms if stage else 1.0
    gs = 1.0 / op.rho_c if stage else ones
    return Epilogue(T.reshape(-1), T.shape[1], out.reshape(-1), out.shape[1],
                    1.0 if stage else 0.0, T.reshape(-1), T.shape[1], ones, xp,
                    np.ascontiguousarray(gs), gp, 1.0 if stage else 0.0, op.cdata.srow,
                    op.cdata.svf)
