r"""Memory of a run: an estimate from the case before anything is allocated, and the
measured peak afterwards.

The estimate counts the arrays that dominate at 10^5-10^6 particles, in bytes, from the
numbers the case fixes: N particles, G ghosts, about :math:`\pi (2h)^2/(dx\,dy)` pairs
per particle, P chaos terms, K = M + 1 conductivity terms, the number of output times
and the integrator. It is an estimate (the Python interpreter and its libraries, about
0.3 GiB, are a fixed term; allocator slack is not modelled); ``benchmarks/bench_memory.py``
compares it with the measured peak.

Examples
--------
>>> from sssph.case import load_case
>>> est = estimate_memory(load_case("paper-dirichlet"))
>>> est.n_particles, est.n_modes, 0.3 < est.total / 2**30 < 1.0
(2500, 15, True)
"""

from __future__ import annotations

import math
import resource
import sys
from dataclasses import dataclass, field

from .case import Case

__all__ = ["MemoryEstimate", "estimate_memory", "peak_rss", "format_bytes"]

#: Interpreter, numpy/scipy/numba/xarray/matplotlib imports and compiled kernels [bytes].
BASELINE = 320 * 2**20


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
    m = case.conductivity.kl_terms or 10
    p = case.chaos.order
    return math.comb(m + p, p), m


def estimate_memory(case: Case) -> MemoryEstimate:
    """Estimate the peak memory of :func:`sssph.run` for ``case`` (see module docs)."""
    lx, ly = case.domain.size
    nx = case.domain.resolution
    dx = lx / nx
    ny = max(1, round(ly / dx))
    dy = ly / ny
    n = nx * ny
    h = case.domain.smoothing_ratio * max(dx, dy)
    support = 2.0 * h                                   # cubic spline
    per = max(1.0, math.pi * support * support / (dx * dy) - 1.0)
    ghosts = 2 * (nx + ny) * math.ceil(support / min(dx, dy)) + 4 * math.ceil(support / dx) ** 2
    nnz = int(per * n)
    P, M = _n_modes(case)
    K = M + 1
    Pp = 8 * math.ceil(P / 8)
    n_out = int(round(case.time.end / case.time.output_interval)) + 1
    f8 = 8
    parts: dict[str, int] = {}
    parts["pattern"] = nnz * 5 * f8 + (n + 1) * f8                 # col, w, sign, offset, dw
    parts["neighbour search (transient)"] = nnz * (f8 + f8 + 2 * f8 + 3 * f8)
    parts["particles and KL terms"] = (n + ghosts) * 6 * f8 + n * M * f8
    parts["operator"] = nnz * (f8 + 4) + n * (3 * K * f8) + int(0.4 * n) * f8
    parts["snapshots"] = n_out * n * P * f8
    implicit = case.time.integrator != "predictor-corrector"
    if implicit:
        csr = (nnz + n) * 12
        parts["mean block and multigrid"] = 3 * csr + nnz * f8 + 4 * n * Pp * f8
        parts["solver vectors"] = 11 * n * Pp * f8               # r z p q b, 4 history, spare
    else:
        parts["solver vectors"] = 2 * n * P * f8
    parts["result dataset"] = n_out * n * (2 + 2 * M) * f8 + n_out * n * P * f8
    setup = parts["pattern"] + parts["neighbour search (transient)"] \
        + parts["particles and KL terms"]
    steady = parts["pattern"] + parts["particles and KL terms"] + parts["operator"]
    integrate = steady + parts["snapshots"] + parts["solver vectors"] \
        + parts.get("mean block and multigrid", 0)
    post = steady + parts["snapshots"] + parts["result dataset"]
    phases = {"setup": BASELINE + setup, "integrate": BASELINE + integrate,
              "postprocess": BASELINE + post}
    return MemoryEstimate(max(phases.values()), phases, parts, n, nnz, P)


def peak_rss() -> int:
    """Peak resident memory of this process so far [bytes] (``getrusage``)."""
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return int(peak if sys.platform == "darwin" else peak * 1024)


def format_bytes(n: float) -> str:
    """'1.23 GiB', '456 MiB'."""
    if n >= 2**30:
        return f"{n / 2**30:.2f} GiB"
    return f"{n / 2**20:.0f} MiB"
