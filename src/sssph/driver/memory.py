r"""Memory of a run: an estimate from the case before anything is allocated, and the
measured peak afterwards.

The estimate counts the arrays that dominate at 10^5-10^6 particles, in bytes, from the
numbers the case fixes: N particles, G ghosts, about :math:`\pi (2h)^2/(dx\,dy)` pairs
per particle, P chaos terms, K = M + 1 conductivity terms (a lognormal field's chaos to
order 2p: (M + 2p)!/(M! (2p)!)), the number of output times
and the integrator. It is an estimate (the Python interpreter and its libraries, about
0.3 GiB, are a fixed term; allocator slack is not modelled); ``benchmarks/bench_memory.py``
compares it with the measured peak.

:func:`check_memory` refuses, before anything is allocated, a run whose estimate exceeds
90 % of the memory available (``MemAvailable``, capped by a cgroup limit), with a
:class:`~sssph.errors.CaseError` naming the key to lower and the largest value that
fits; ``SSSPH_MEMORY_CHECK=off`` turns it off.

Examples
--------
>>> from sssph.config import load_case
>>> est = estimate_memory(load_case("paper-dirichlet"))
>>> est.n_particles, est.n_modes, 0.3 < est.total / 2**30 < 1.0
(2500, 21, True)
"""

from __future__ import annotations

import dataclasses
import math
import resource
import sys
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from sssph.config import Case
from sssph.sph.domain import lattice_shape, smoothing_length
from sssph.solvers.timestepping import get_integrator

__all__ = ["MemoryEstimate", "estimate_memory", "check_memory", "available_memory", "peak_rss",
           "format_bytes"]

#: Interpreter, numpy/scipy/numba/xarray/matplotlib imports and compiled kernels [bytes].
BASELINE = 320 * 2**20
#: What the Monte Carlo and collocation runs import on top (dask.distributed, chaospy).
SAMPLING_BASELINE = 64 * 2**20


@dataclass(frozen=True)
class MemoryEstimate:
    """Estimated peak memory of a run [bytes].

    Attributes
    ----------
    total : int
        Estimated peak resident memory [bytes].
    phases : dict of str to int
        Estimated resident memory at the end of each phase (setup, integrate,
        postprocess) [bytes]; ``total`` is their maximum.
    parts : dict of str to int
        The largest items [bytes].
    n_particles, n_pairs, n_modes : int
        The sizes it was computed from.
    """

    total: int
    phases: dict[str, int] = field(default_factory=dict)
    parts: dict[str, int] = field(default_factory=dict)
    n_particles: int = 0
    n_pairs: int = 0
    n_modes: int = 0


def _n_modes(case: Case) -> tuple[int, int]:
    """(P, M); with an energy criterion instead of kl_terms, M = 10 is assumed."""
    if not case.stochastic:
        return 1, 0
    m = (case.conductivity.kl_terms or 10) if case.random_conductivity else 0
    v = m + len(case.random_inputs())
    p = case.chaos.order
    return math.comb(v + p, p), m


def _ceil_div(a: int, b: int) -> int:
    return -(-a // b)


def _n_points(case: Case, m: int) -> int:
    """Samples of a Monte Carlo or collocation run with M = ``m`` KL variables (exact
    integers: a tensor grid of L**M nodes can be far beyond any float)."""
    meth = case.method
    if meth.name == "monte-carlo":
        return meth.samples
    if meth.grid == "tensor":
        return meth.level ** m
    # Smolyak combination of the non-nested 1-D rules of 1..L points: the union of the
    # tensor grids with sum(l_k - 1) <= L - 1, sum over those of prod l_k nodes
    # = C(2M + L - 1, L - 1) (exact for the grids sssph builds: 9, 45, 165 for M = 4).
    return math.comb(2 * m + meth.level - 1, meth.level - 1)


#: Samples per chunk of :func:`sssph.output.dataset.exceedance_probability` (at most).
EXCEEDANCE_CHUNK = 2000


def _exceedance_chunk(n_values: int, samples: int) -> int:
    from sssph.uq.statistics import exceedance_chunk

    return exceedance_chunk(n_values, samples, EXCEEDANCE_CHUNK)


def estimate_memory(case: Case) -> MemoryEstimate:
    """Estimate the peak memory of :func:`sssph.run` for ``case`` (see module docs).

    Pure arithmetic on the case's numbers: nothing is allocated, so it is instant for
    any resolution and order (the sizes are exact integers, a tensor collocation grid
    of L**M nodes included).
    """
    n, dx, dy = case.domain.lattice_size()
    three = case.domain.dim == 3
    spacing = case.domain.spacing
    h = smoothing_length(case.domain.smoothing_ratio, *spacing)
    support = 2.0 * h                                   # cubic spline
    if three:
        # the lattice offsets within 2h (every row has them all: ghosts fill the rest)
        per = float(_offsets_within(support, spacing))
        counts = [max(1, round(length / d)) for length, d in zip(case.domain.extent, spacing)]
        layers = math.ceil(support / min(spacing))
        if case.domain.shape == "rectangle":
            nx, ny, nz = counts
            ghosts = 2 * (nx * ny + ny * nz + nx * nz) * layers \
                + 4 * (nx + ny + nz) * layers ** 2 + 8 * layers ** 3
        else:   # the 2-D ghosts (about 15 per interpolated one) in every layer, the faces
            perimeter = float(np.sum(case.domain.geometry().lengths))
            ghosts = int(15 * perimeter / dx * layers) * (counts[2] + 2 * layers) \
                + 2 * (n // counts[2]) * layers
    else:
        per = max(1.0, math.pi * support * support / (dx * dy) - 1.0)
        if case.domain.shape == "rectangle":
            nx, ny = lattice_shape(case.domain.size, case.domain.resolution)[:2]
            ghosts = 2 * (nx + ny) * math.ceil(support / min(dx, dy)) + \
                4 * math.ceil(support / dx) ** 2
        else:   # a shape's ghosts are stored once per interpolation particle (about 15)
            perimeter = float(np.sum(case.domain.geometry().lengths))
            ghosts = int(15 * perimeter / dx * math.ceil(support / dx))
    nnz = int(per * n)
    sampling = case.method.name != "galerkin"
    if sampling:
        # the problem is built as a Galerkin one of order >= 1, then solved sample by sample
        M = (case.conductivity.kl_terms or 10) if case.random_conductivity else 0
        V = M + len(case.random_inputs())
        P = math.comb(V + case.chaos.order, V)
        p_build = max(1, case.chaos.order)
        P_build = math.comb(V + p_build, V)
    else:
        P, M = _n_modes(case)
        P_build = P
    # conductivity terms: M + 1 for a Gaussian field, the chaos to order 2p of a lognormal
    lognormal = case.conductivity.distribution == "lognormal" and M > 0 and not sampling
    K = math.comb(M + 2 * case.chaos.order, M) if lognormal else M + 1
    Pp = 8 * _ceil_div(P, 8)
    n_out = int(round(case.time.end / case.time.output_interval)) + 1
    f8 = 8
    # (auto is counted as implicit, the larger of the two)
    implicit = (case.time.integrator == "auto"
                or not get_integrator(case.time.integrator).explicit)
    parts: dict[str, int] = {}
    parts["particles and KL terms"] = (n + ghosts) * 6 * f8 + n * M * f8
    if three:
        # the pattern's seven pair arrays and the signed weights (measured 64 bytes per
        # pair); the CSR tiles of every row (about 13 bytes per pair, measured): no
        # stencil kernel, so neither its tiles nor its compilation
        parts["pattern"] = nnz * 8 * f8 + (n + 1) * f8
        parts["neighbour search (transient)"] = nnz * (f8 + f8 + 3 * f8 + 3 * f8)
        parts["operator"] = nnz * 13 + n * (3 * K * f8) + int(0.4 * n) * f8
    else:
        parts["pattern"] = nnz * 5 * f8 + (n + 1) * f8             # col, w, sign, offset, dw
        parts["neighbour search (transient)"] = nnz * (f8 + f8 + 2 * f8 + 3 * f8)
        parts["operator"] = nnz * (f8 + 4) + n * (3 * K * f8) + int(0.4 * n) * f8
    if not three and (P > 1 or sampling):
        # the lattice kernel's tiles: κ and −d at every local site (about 1.45 sites per
        # particle with 32 x 32 tiles), site lists and the lattice plan
        parts["operator"] += n * (2 * K * f8 * 3 // 2) + n * 7 * f8
    if not sampling and not three and n >= 20_000 and 2 <= P <= 20:
        # compiling the kernel with this coupling built in, on the first run of a
        # coupling structure (measured: ≈ 0.2 GiB at 10^6 particles)
        parts["kernel compilation (first run)"] = 256 * 2**20
    c = case.conductivity
    if M and c.kl_method == "numerical":
        q = min(n, c.kl_quadrature)
        # W^1/2 C W^1/2 (built in place from the distance matrix) and eigh's workspace,
        # and all eigenvectors for an energy criterion (measured: 1.6 q^2 doubles)
        parts["KL eigenproblem (transient)"] = (2 + (c.kl_terms is None)) * q * q * f8
    if M:
        # multi-indices (P, M) and the sparse c[k, alpha, beta] (about P + 2 M P entries)
        parts["chaos basis and tensor"] = P_build * M * f8 + (P_build + 2 * M * P_build) * 4 * f8
    kl_setup = parts.get("KL eigenproblem (transient)", 0)
    chaos = parts.get("chaos basis and tensor", 0)
    setup = parts["pattern"] + parts["neighbour search (transient)"] \
        + parts["particles and KL terms"] + max(kl_setup, chaos)
    steady = parts["pattern"] + parts["particles and KL terms"] + parts["operator"] + chaos
    threshold = case.output.threshold is not None
    if not sampling:
        parts["snapshots"] = n_out * n * P * f8
        if implicit:
            csr = (nnz + n) * 12
            parts["mean block and multigrid"] = 3 * csr + nnz * f8 + 4 * n * Pp * f8
            if three:   # smoothed aggregation of the 3-D lattice: measured 31 B per pair
                parts["mean block and multigrid"] = nnz * 31 + 4 * n * Pp * f8
            parts["solver vectors"] = 11 * n * Pp * f8           # r z p q b, 4 history, spare
        else:
            parts["solver vectors"] = 2 * n * P * f8
        parts["result dataset"] = n_out * n * (2 + 2 * M) * f8 + n_out * n * P * f8
        if threshold and M:
            chunk = _exceedance_chunk(n_out * n, case.output.exceedance_samples)
            # the chunk's values, einsum's transposed copy and the comparison's booleans
            parts["exceedance sampling (transient)"] = chunk * (n_out * n * (2 * f8 + 1)
                                                                + P * f8) + n_out * n * f8
        integrate = steady + parts["snapshots"] + parts["solver vectors"] \
            + parts.get("mean block and multigrid", 0) \
            + parts.get("kernel compilation (first run)", 0)
        post = steady + parts["snapshots"] + parts["result dataset"] \
            + parts.get("exceedance sampling (transient)", 0)
    else:
        import os

        from sssph.driver.batches import default_batch_size

        q_pts = _n_points(case, M)
        meth = case.method
        workers = meth.workers or (os.cpu_count() or 1)
        # (the default is at most 64 samples, so capping the count keeps it exact)
        bs = min(meth.batch_size or default_batch_size(min(q_pts, 10**9), workers), q_pts)
        n_batches = _ceil_div(q_pts, bs)
        parts["dask and chaospy imports"] = SAMPLING_BASELINE
        steady += SAMPLING_BASELINE
        parts["sample points"] = q_pts * (M + 1) * f8
        stats = n_out * n * (P + 6) * f8                       # proj, mean, m2-m4/wsum, ...
        batch = n_out * n * bs * f8 + (11 if implicit else 2) * n * bs * f8 \
            + bs * P * f8 + stats
        if implicit:                           # mean-block preconditioner of the batch
            batch += 3 * (nnz + n) * 12 + nnz * f8 + 4 * n * bs * f8
        parts["batch (per worker)"] = batch
        parts["statistics"] = stats
        local_cluster = meth.scheduler is None and workers > 1 and n_batches > 1
        if local_cluster:
            parts["worker processes"] = workers * (BASELINE + steady + batch)
        parts["result dataset"] = n_out * n * (4 + 2 * M) * f8 + n_out * n * P * f8
        if threshold and meth.name == "collocation":
            chunk = _exceedance_chunk(n_out * n, case.output.exceedance_samples)
            # the chunk's values, einsum's transposed copy and the comparison's booleans
            parts["exceedance sampling (transient)"] = chunk * (n_out * n * (2 * f8 + 1)
                                                                + P * f8) + n_out * n * f8
        setup += parts["sample points"] + SAMPLING_BASELINE
        integrate = steady + parts["sample points"] + stats \
            + (parts["worker processes"] if local_cluster else batch)
        post = steady + parts["sample points"] + stats + parts["result dataset"] \
            + parts.get("exceedance sampling (transient)", 0)
    phases = {"setup": BASELINE + setup, "integrate": BASELINE + integrate,
              "postprocess": BASELINE + post}
    return MemoryEstimate(max(phases.values()), phases, parts, n, nnz, P)


def _offsets_within(radius: float, spacing: tuple[float, ...]) -> int:
    """The lattice offsets (not 0) closer than ``radius`` on a lattice of ``spacing``:
    the pairs of a row whose neighbours (particles or ghosts) fill the kernel support."""
    reach = [int(radius // d) + 1 for d in spacing]
    axes = [np.arange(-r, r + 1) * d for r, d in zip(reach, spacing)]
    grids = np.meshgrid(*axes, indexing="ij")
    r2 = sum(g * g for g in grids)
    return int(np.count_nonzero(r2 < radius * radius)) - 1


# --------------------------------------------------------------------------- refusal
#: Environment variable that turns :func:`check_memory` off (``off``, ``0``, ``no``).
MEMORY_CHECK_ENV = "SSSPH_MEMORY_CHECK"
#: A run is refused when its estimate exceeds this fraction of the available memory.
MEMORY_MARGIN = 0.9


def _read_int(path: str) -> int | None:
    try:
        with open(path, encoding="ascii") as fh:
            text = fh.read().strip()
    except (OSError, ValueError):
        return None
    return int(text) if text.isdigit() else None


def available_memory() -> int | None:
    """Memory this process can still allocate [bytes], or None when unknown.

    ``MemAvailable`` of ``/proc/meminfo`` (else the physical memory,
    ``os.sysconf``), capped by the limit of the process's cgroup (v2 ``memory.max``
    minus ``memory.current``, or v1 ``memory.limit_in_bytes`` minus its usage) when
    there is one.
    """
    import os

    avail: int | None = None
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    avail = int(line.split()[1]) * 1024
                    break
    except (OSError, ValueError, IndexError):
        avail = None
    if avail is None:
        try:
            pages, size = os.sysconf("SC_PHYS_PAGES"), os.sysconf("SC_PAGE_SIZE")
            if pages > 0 and size > 0:
                avail = pages * size
        except (AttributeError, OSError, ValueError):
            avail = None
    for limit_file, usage_file in (("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory.current"),
                                   ("/sys/fs/cgroup/memory/memory.limit_in_bytes",
                                    "/sys/fs/cgroup/memory/memory.usage_in_bytes")):
        limit = _read_int(limit_file)
        if limit is not None and limit < 2**60:                 # v1 'unlimited' is ~2^63
            room = max(0, limit - (_read_int(usage_file) or 0))
            avail = room if avail is None else min(avail, room)
            break
    return avail


def _resident() -> int:
    """Current resident memory of this process [bytes] (0 if unknown)."""
    import os

    try:
        with open("/proc/self/statm", encoding="ascii") as fh:
            return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError, AttributeError):
        return 0


def _with(case: Case, section: str, **values: object) -> Case:
    return case.replace(**{section: dataclasses.replace(getattr(case, section), **values)})


def _levers(case: Case) -> list[tuple[str, object, Callable[[int], Case], int, int]]:
    """(key, value, case with that key set to v, smallest v, current v) for every key
    that sets the size of a run, the one a user lowers first listed first."""
    out: list[tuple[str, object, Callable[[int], Case], int, int]] = []
    d, c, meth = case.domain, case.conductivity, case.method
    out.append(("domain.resolution", d.resolution,
                lambda v: _with(case, "domain", resolution=v), 2, d.resolution))
    random = c.std > 0 and (case.chaos.order > 0 or meth.name != "galerkin")
    if random and case.chaos.order > 0:
        out.append(("chaos.order", case.chaos.order,
                    lambda v: _with(case, "chaos", order=v), 1, case.chaos.order))
    if random and c.kl_terms is not None and c.kl_terms > 1:
        out.append(("conductivity.kl_terms", c.kl_terms,
                    lambda v: _with(case, "conductivity", kl_terms=v), 1, c.kl_terms))
    if random and c.kl_method == "numerical":
        out.append(("conductivity.kl_quadrature", c.kl_quadrature,
                    lambda v: _with(case, "conductivity", kl_quadrature=v), 16, c.kl_quadrature))
    if meth.name == "monte-carlo":
        out.append(("method.samples", meth.samples,
                    lambda v: _with(case, "method", samples=v), 2, meth.samples))
    if meth.name == "collocation":
        out.append(("method.level", meth.level,
                    lambda v: _with(case, "method", level=v), 1, meth.level))
    if meth.name != "galerkin" and meth.scheduler is None and (meth.workers or 0) != 1:
        import os

        w = meth.workers or (os.cpu_count() or 1)
        out.append(("method.workers", w, lambda v: _with(case, "method", workers=v), 1, w))
    n_out = round(case.time.end / case.time.output_interval)
    if n_out > 1:
        # fewer output times: output_interval = end / v for v output intervals
        out.append(("time.output_interval", case.time.output_interval,
                    lambda v: _with(case, "time", output_interval=case.time.end / v), 1, n_out))
    return out


def admissible_kl_terms(case: Case, key: str, fit: int | None) -> int | None:
    """``fit`` lowered to the largest ``kl_terms`` that splits no cluster of tied analytic
    KL eigenvalues (the numerical KL's clusters are known only after its eigensolve)."""
    c = case.conductivity
    if key != "conductivity.kl_terms" or fit is None or c.kl_method != "analytic":
        return fit
    from sssph.uq.randomfield.kl import admissible_truncations, analytic_product_eigenvalues

    lam = analytic_product_eigenvalues(case.domain.box, c.std, c.correlation_length, fit + 1)
    ok = [m for m in admissible_truncations(lam, c.kl_cluster_tolerance) if m <= fit]
    return ok[-1] if ok else None


def _largest_fitting(make: Callable[[int], Case], lo: int, hi: int, budget: float) -> int | None:
    """Largest v in [lo, hi] whose estimate fits ``budget`` (bisection; None if none)."""
    if estimate_memory(make(lo)).total > budget:
        return None
    while lo < hi:
        mid = (lo + hi + 1) // 2
        if estimate_memory(make(mid)).total <= budget:
            lo = mid
        else:
            hi = mid - 1
    return lo


def check_memory(case: Case, available: int | None = None) -> MemoryEstimate:
    """Refuse, before anything is allocated, a run that would not fit in memory.

    Parameters
    ----------
    case : Case
        A validated case.
    available : int, optional
        Memory that may still be allocated [bytes]; default :func:`available_memory`
        (the check is skipped when that is unknown). The process's current resident
        memory is counted as already there.

    Returns
    -------
    MemoryEstimate
        The estimate, when the run fits (or the check is off: ``SSSPH_MEMORY_CHECK=off``).

    Raises
    ------
    CaseError
        When the estimated peak exceeds 90 % of the available memory, naming the key
        whose reduction helps most (``domain.resolution``, ``chaos.order``,
        ``conductivity.kl_terms``, ...), the estimate, the memory available and the
        largest value of that key that would fit.
    """
    import os

    from sssph.errors import CaseError

    est = estimate_memory(case)
    if os.environ.get(MEMORY_CHECK_ENV, "").strip().lower() in ("off", "0", "no", "false"):
        return est
    if available is None:
        available = available_memory()
        if available is None:
            return est
        resident = _resident()
    else:
        resident = 0
    budget = MEMORY_MARGIN * available + resident
    if est.total <= budget:
        return est
    levers = _levers(case)
    fits = [_largest_fitting(make, lo, cur, budget) for _, _, make, lo, cur in levers]
    fits = [admissible_kl_terms(case, key, fit) for (key, *_), fit in zip(levers, fits)]
    # the gentlest fix: the key that needs the smallest relative change to fit (ties:
    # the first listed, domain.resolution first); then the keys that cannot make the
    # run fit alone, by how much their step down (one less, or half) saves
    steps = [estimate_memory(make(max(lo, cur - 1 if cur <= 12 else cur // 2))).total
             for _, _, make, lo, cur in levers]
    ranked = sorted(((lv[4] - f) / lv[4], i) for i, (lv, f) in enumerate(zip(levers, fits))
                    if f is not None)
    order = [i for _, i in ranked] + [i for _, i in sorted(
        (steps[i], i) for i in range(len(levers)) if fits[i] is None and steps[i] < est.total)]
    order = order or [0]
    i = order[0]
    key, value, fit = levers[i][0], levers[i][1], fits[i]
    if key == "time.output_interval":
        how = (f"raise {key} ({value:g} s" + (f"; {case.time.end / fit:g} s fits)" if fit
                                              else ")"))
    else:
        how = f"lower {key} ({value}" + (f"; at most {fit} fits)" if fit is not None
                                         else "; even the smallest does not fit)")
    others = [levers[j][0] for j in order[1:3]]
    also = f" or {' or '.join(others)}" if others else ""
    raise CaseError(key, f"the run needs an estimated {format_bytes(est.total)} of memory, "
                    f"{format_bytes(available)} available; {how}{also} "
                    f"({MEMORY_CHECK_ENV}=off runs it anyway)")


def peak_rss() -> int:
    """Peak resident memory of this process so far [bytes] (``getrusage``)."""
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return int(peak if sys.platform == "darwin" else peak * 1024)


def format_bytes(n: float) -> str:
    """'1.23 GiB', '456 MiB'; '1.5 TiB' and beyond; any size (exact integers above the
    float range are written as a power of ten)."""
    if n >= 2**70 * 1024:                          # beyond ZiB, possibly beyond floats
        return f"10^{int(math.log10(n))} bytes"
    if n >= 2**40:
        for unit, power in (("ZiB", 70), ("EiB", 60), ("PiB", 50), ("TiB", 40)):
            if n >= 2**power:
                return f"{n / 2**power:.2f} {unit}"
    if n >= 2**30:
        return f"{n / 2**30:.2f} GiB"
    return f"{n / 2**20:.0f} MiB"
