"""Execution of sample batches: in-process, or on a Dask cluster, with checkpoints.

:func:`run_batches` solves the batches of a Monte Carlo or collocation run
(:func:`sssph.driver.batches.solve_batch`) and merges their statistics in batch order, so
the numbers do not depend on where or in which order the batches finished.

- Serial: in this process, one batch after another.
- Dask: the :class:`~sssph.driver.batches.SamplingSetup` (operator pair data and KL terms,
  built once) is scattered to every worker with ``broadcast=True``; each batch is one
  task (``retries=2``; the scheduler also re-runs the tasks of a lost worker). Worker
  processes run single-threaded (numba and BLAS), one task per worker
  (:func:`local_cluster`; for a cluster of your own, start the workers with
  ``--nthreads 1`` and ``OMP_NUM_THREADS=1``, and see :data:`WORKER_ENV`).
- Checkpoints: :class:`BatchCache` writes each finished batch's statistics to a small
  ``.npz`` (atomically: write aside, then rename) named by a hash of the case, the time
  step and the batch's points and weights; an interrupted run finds them and solves
  only the rest.

This module does I/O (checkpoints) and talks to Dask; the numerics stay in
:mod:`sssph.driver.sampling`.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import tempfile
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterator, Sequence

import numpy as np

from sssph.uq.statistics import BatchStats, merge_stats
from sssph.driver.batches import SamplingSetup, solve_batch

__all__ = ["BatchCache", "ExecutionReport", "case_key", "default_cache_dir", "run_batches",
           "local_cluster", "dask_client", "WORKER_ENV"]

#: Bump when the layout of a checkpoint changes.
CACHE_FORMAT = 1


def default_cache_dir() -> Path | None:
    """``$SSSPH_CACHE_DIR`` (``off`` or empty: no checkpoints), else
    ``$XDG_CACHE_HOME/sssph`` or ``~/.cache/sssph``."""
    env = os.environ.get("SSSPH_CACHE_DIR")
    if env is not None:
        return None if env.strip().lower() in ("", "off", "none", "0", "false") else Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "sssph"


def case_key(case: Any, dt: float) -> str:
    """Hash of what determines a sample's solution: the resolved case without its
    ``output`` keys and with only ``method.name`` of the method (points and weights
    enter each batch's own key), and the time step."""
    d = case.to_dict()
    d.pop("output", None)
    d.pop("name", None)
    d.pop("description", None)
    d["method"] = {"name": case.method.name}
    d["_dt"] = float(dt).hex()
    d["_format"] = CACHE_FORMAT
    text = json.dumps(d, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:20]


def _batch_key(case_hash: str, xi: np.ndarray, weights: np.ndarray | None) -> str:
    h = hashlib.sha256(case_hash.encode())
    h.update(np.ascontiguousarray(xi, np.float64).tobytes())
    h.update(str(xi.shape).encode())
    if weights is not None:
        h.update(np.ascontiguousarray(weights, np.float64).tobytes())
    return h.hexdigest()[:32]


@dataclass
class BatchCache:
    """Checkpoints of finished batches in ``directory/<case hash>/`` (None: off)."""

    directory: Path | None
    case_hash: str

    @classmethod
    def open(cls, cache_dir: Any, case_hash: str) -> "BatchCache":
        """``cache_dir`` None: :func:`default_cache_dir`; False: no checkpoints."""
        if cache_dir is False:
            return cls(None, case_hash)
        base = default_cache_dir() if cache_dir is None else Path(cache_dir)
        return cls(None if base is None else base / case_hash, case_hash)

    def key(self, xi: np.ndarray, weights: np.ndarray | None) -> str:
        """The checkpoint name of a batch."""
        return _batch_key(self.case_hash, xi, weights)

    def _path(self, key: str) -> Path:
        assert self.directory is not None
        return self.directory / f"batch-{key}.npz"

    def load(self, key: str) -> BatchStats | None:
        """The batch's statistics if checkpointed (an unreadable file counts as absent)."""
        if self.directory is None:
            return None
        path = self._path(key)
        if not path.is_file():
            return None
        try:
            with np.load(path) as data:
                return BatchStats.from_arrays(data)
        except (OSError, ValueError, KeyError):
            return None

    def save(self, key: str, stats: BatchStats) -> None:
        """Write a checkpoint atomically (write aside, then rename)."""
        if self.directory is None:
            return
        self.directory.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=self.directory, prefix=".tmp-", suffix=".npz")
        try:
            with os.fdopen(fd, "wb") as fh:
                np.savez(fh, **stats.arrays())
            os.replace(tmp, self._path(key))
        except BaseException:
            if os.path.exists(tmp):
                os.unlink(tmp)
            raise

    def finish(self, keys: Sequence[str], keep: bool = False) -> None:
        """After a complete run: remove its checkpoints (unless ``keep``) and the case
        directory if that leaves it empty."""
        if self.directory is None or keep:
            return
        for k in keys:
            try:
                self._path(k).unlink()
            except FileNotFoundError:
                pass
        try:
            self.directory.rmdir()
        except OSError:
            pass


@dataclass
class ExecutionReport:
    """Outcome of :func:`run_batches`: merged statistics, the checkpoint keys, how
    many batches came from checkpoints and how many were solved here, the number of
    workers and the scheduler address (``"serial"`` in-process)."""

    stats: BatchStats
    keys: list[str]
    cached: int
    solved: int
    workers: int
    scheduler: str
    solved_indices: list[int] = field(default_factory=list)


class _OrderedMerge:
    """Merge batch statistics in index order whatever order they arrive in."""

    def __init__(self) -> None:
        self.pending: dict[int, BatchStats] = {}
        self.next = 0
        self.total: BatchStats | None = None

    def add(self, index: int, stats: BatchStats) -> None:
        self.pending[index] = stats
        while self.next in self.pending:
            s = self.pending.pop(self.next)
            self.total = s if self.total is None else merge_stats(self.total, s)
            self.next += 1


def _progress(progress: bool | Callable[[int, int], None] | None, total: int, label: str
              ) -> tuple[Callable[[int], None], Callable[[], None]]:
    from sssph.driver.runtime import progress_reporter

    update, close = progress_reporter(progress, total, label, unit="sample")
    return (update or (lambda n: None)), close


def _batch_task(setup: SamplingSetup, xi: np.ndarray, weights: np.ndarray | None,
                index: int, hook: Callable[[int], None] | None) -> BatchStats:
    """One Dask task: a batch, single-threaded (one task per worker thread)."""
    import numba

    numba.set_num_threads(1)
    if hook is not None:
        hook(index)
    return solve_batch(setup, xi, weights)


def run_batches(setup: SamplingSetup,
                batches: Sequence[tuple[np.ndarray, np.ndarray | None]], *,
                client: Any = None, scheduler: str | None = None, workers: int = 1,
                cache: BatchCache | None = None,
                progress: bool | Callable[[int, int], None] = False, label: str = "samples",
                hook: Callable[[int], None] | None = None, retries: int = 2) -> ExecutionReport:
    """Solve ``batches`` [(xi (S, M), weights (S,) or None), ...] and merge them in order.

    In-process when no ``client`` or ``scheduler`` is given and ``workers`` is 1 or
    there is one batch; else on ``client``, on a new client of ``scheduler``, or on a
    new :class:`distributed.LocalCluster` of ``workers`` single-threaded processes
    (closed afterwards). Checkpointed batches are loaded, not solved; progress counts
    samples.
    """
    cache = cache or BatchCache(None, "")
    total = sum(int(xi.shape[0]) for xi, _ in batches)
    keys = [cache.key(xi, w) for xi, w in batches]
    merged = _OrderedMerge()
    update, close = _progress(progress, total, label)
    todo: list[int] = []
    cached = 0
    try:
        for i, k in enumerate(keys):
            got = cache.load(k)
            if got is None:
                todo.append(i)
            else:
                merged.add(i, got)
                cached += 1
                update(got.n)
        serial = client is None and scheduler is None and (workers <= 1 or len(todo) <= 1)
        if serial:
            for i in todo:
                if hook is not None:
                    hook(i)
                xi, w = batches[i]
                stats = solve_batch(setup, xi, w)
                cache.save(keys[i], stats)
                merged.add(i, stats)
                update(stats.n)
            address, n_workers = "serial", 1
        else:
            address, n_workers = _run_dask(setup, batches, todo, keys, cache, merged, update,
                                           client, scheduler, workers, hook, retries)
    finally:
        close()
    assert merged.total is not None and merged.next == len(batches)
    return ExecutionReport(merged.total, keys, cached, len(todo), n_workers, address, todo)


#: Environment of the worker processes of :func:`local_cluster`: single-threaded BLAS
#: and numba, and *not* Dask's default ``MALLOC_TRIM_THRESHOLD_=65536``: setting it
#: switches off glibc's dynamic mmap threshold, so every temporary array above 128 KiB
#: is mmap-ed and page-faulted anew, which made a batch solve 1.45x slower (measured).
WORKER_ENV = {"OMP_NUM_THREADS": 1, "MKL_NUM_THREADS": 1, "OPENBLAS_NUM_THREADS": 1,
              "NUMBA_NUM_THREADS": 1}


def local_cluster(workers: int, processes: bool = True) -> Any:
    """A :class:`distributed.LocalCluster` of ``workers`` single-threaded workers with
    :data:`WORKER_ENV` (close it when done)."""
    import dask
    from distributed import LocalCluster

    # the nanny sets these in *this* process's environment before it spawns a worker
    # (distributed.nanny); put them back, or a later numba config reload here would
    # read NUMBA_NUM_THREADS=1
    saved = {k: os.environ.get(k) for k in WORKER_ENV}
    try:
        with dask.config.set({"distributed.nanny.pre-spawn-environ": dict(WORKER_ENV)}):
            return LocalCluster(n_workers=workers, threads_per_worker=1, processes=processes,
                                dashboard_address=None)
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


@contextlib.contextmanager
def dask_client(client: Any = None, scheduler: str | None = None,
                workers: int = 1) -> Iterator[Any]:
    """``client`` as given; else a new client of ``scheduler``, or of a new
    :func:`local_cluster` of ``workers`` processes. What this opens it closes on exit."""
    from distributed import Client

    owned: list[Any] = []
    try:
        if client is None:
            if scheduler:
                client = Client(scheduler)
                owned.append(client)
            else:
                cluster = local_cluster(max(int(workers), 1))
                owned.append(cluster)
                client = Client(cluster)
                owned.insert(0, client)
        yield client
    finally:
        for obj in owned:
            obj.close()


def _run_dask(setup: SamplingSetup, batches: Sequence[tuple[np.ndarray, np.ndarray | None]],
              todo: list[int], keys: list[str], cache: BatchCache, merged: _OrderedMerge,
              update: Callable[[int], None], client: Any, scheduler: str | None, workers: int,
              hook: Callable[[int], None] | None, retries: int) -> tuple[str, int]:
    from distributed import as_completed

    with dask_client(client, scheduler, workers) as client:
        n_workers = max(1, len(client.scheduler_info().get("workers", {})))
        address = str(client.scheduler.address)
        if not todo:
            return address, n_workers
        shared = client.scatter(setup, broadcast=True, hash=False)
        run_id = uuid.uuid4().hex[:8]
        futures = {}
        for i in todo:
            xi, w = batches[i]
            fut = client.submit(_batch_task, shared, xi, w, i, hook, retries=retries,
                                pure=False, key=f"sssph-batch-{run_id}-{i}-{keys[i][:12]}")
            futures[fut] = i
        for fut in as_completed(futures):
            i = futures.pop(fut)
            stats = fut.result()
            cache.save(keys[i], stats)
            merged.add(i, stats)
            update(stats.n)
            fut.release()
        return address, n_workers
