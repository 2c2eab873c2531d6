r"""A spot-check of a run's chaos surrogate against deterministic solves.

At n seeded germ values ξ_s (standard normal, uniform on [−1, 1] for a Legendre
variable) the case is run as a plain deterministic case (:mod:`sssph.driver.plain`):
its random inputs set to their values at ξ_s as ordinary numbers, the conductivity
:math:`k(x, \xi_s)` of the same truncated KL field given as a field file, the same
particles, scheme and step. No chaos code takes part in these runs (no coupling, change
of variables or sample operator), so a defect of the Galerkin operator is not repeated
in its reference. They are compared with the surrogate
:math:`\sum_\alpha T_\alpha \Psi_\alpha(\xi_s)` at every output time and particle. The
difference is the chaos truncation error at those points (the space and time
discretisation is common to both). It is reported relative to the std:

.. math::

    e_{\max} = \frac{\max_{s,t,i} |T_{\mathrm{sur}} - T_{\mathrm{det}}|}{\max_{t,i} \sigma},
    \qquad
    e_{\mathrm{rms}} = \frac{\mathrm{rms}_{s,t,i}(T_{\mathrm{sur}} - T_{\mathrm{det}})}
                            {\mathrm{rms}_{t,i}\, \sigma},

over the output times after the first, and the check passes when
:math:`e_{\max} \le` ``tolerance``. The solves run in batches, in-process or on Dask
(a local cluster of ``workers`` processes, or a ``scheduler``).
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from sssph.errors import SssphError

__all__ = ["Verification", "verify_results"]


@dataclass(frozen=True)
class Verification:
    """The outcome of :func:`verify_results` (errors in K; relative ones as fractions)."""

    samples: int
    seed: int
    max_error: float
    rms_error: float
    max_std: float
    rms_std: float
    tolerance: float
    worst: tuple[int, float, int]       # (sample, time [s], particle) of the max error

    @property
    def relative_max(self) -> float:
        """e_max: the largest error over the largest std."""
        return self.max_error / self.max_std if self.max_std > 0 else math.inf

    @property
    def relative_rms(self) -> float:
        """e_rms: the RMS error over the RMS std."""
        return self.rms_error / self.rms_std if self.rms_std > 0 else math.inf

    @property
    def passed(self) -> bool:
        """e_max ≤ tolerance."""
        return self.relative_max <= self.tolerance


def _solve_task(setup: "_Setup", xi: np.ndarray) -> np.ndarray:
    """:func:`_solve` as a Dask task: single-threaded (one task per worker thread)."""
    import numba

    numba.set_num_threads(1)
    return _solve(setup, xi)


@dataclass(frozen=True)
class _Setup:
    """What the plain runs of a batch need: the case, the step, the stochastic model (its
    random scalars' germs after the M KL ones), the conductivity's terms (N, M+1): κ of a Gaussian
    field, or [μ_g, a_m] of ln k for a lognormal one (``lognormal``), and the particle
    positions (for the field files)."""

    case: Any
    dt: float
    model: Any
    terms: np.ndarray | None
    lognormal: bool
    positions: np.ndarray


def _solve(setup: _Setup, xi: np.ndarray, done: Any = None) -> np.ndarray:
    """One batch of plain deterministic runs (:func:`sssph.driver.plain.plain_runs`) at
    the germs ``xi`` (S, M + R): (n_out, N, S) temperatures (``done(1)`` after each)."""
    from sssph.driver.plain import plain_runs

    M = 0 if setup.terms is None else setup.terms.shape[1] - 1
    values = [{s.key: float(s.law.value(x[s.germ])) for s in setup.model.inputs}
              for x in xi]
    fields = None
    if setup.terms is not None:
        full = np.column_stack([np.ones(xi.shape[0]), xi[:, :M]])       # (S, M+1)
        fields = setup.terms @ full.T                                     # (N, S)
        if setup.lognormal:
            fields = np.exp(fields)
    return plain_runs(setup.case, values, fields, setup.positions, setup.dt, done)


def verify_results(path: str | Path, samples: int = 20, seed: int = 0,
                   tolerance: float = 0.05, *, workers: int = 1, scheduler: str | None = None,
                   batch: int = 8, progress: bool | str | Any = False) -> Verification:
    """Compare the surrogate of the results at ``path`` with ``samples`` deterministic
    solves at seeded germ values (module docstring). ``progress`` as in
    :func:`sssph.run` (the unit is a sample; counted per batch of ``batch``).

    Raises
    ------
    SssphError
        If the results cannot be read, hold no chaos expansion, or their case no longer
        rebuilds the same particles.
    """
    from sssph.config import load_case
    from sssph.driver.problem import build_problem
    from sssph.output.surrogate import Surrogate

    if int(samples) < 1:
        raise SssphError(f"--samples must be at least 1, got {samples}")
    if not tolerance > 0:
        raise SssphError(f"--tolerance must be positive, got {tolerance:g}")
    sur = Surrogate.open(path)
    ds = sur.dataset
    if sur.dim == 0:
        raise SssphError(f"{path}: a deterministic run (no random variables): nothing to "
                         f"verify")
    try:
        case = load_case(tomllib.loads(str(ds.attrs["case"])))
    except (KeyError, tomllib.TOMLDecodeError) as exc:
        raise SssphError(f"{path}: the results do not hold a readable case ({exc})") from None
    problem = build_problem(case)
    pos = problem.particles.positions
    if pos.shape != sur.positions.shape or not np.allclose(pos, sur.positions, rtol=0,
                                                           atol=1e-12):
        raise SssphError(f"{path}: its case does not rebuild the particles of the results "
                         f"(written by sssph {ds.attrs.get('sssph_version', '?')})")
    if problem.n_variables != sur.dim:
        raise SssphError(f"{path}: the rebuilt case has {problem.n_variables} random "
                         f"variables, the results {sur.dim}")
    xi = sur.draw(int(samples), seed)
    terms = None
    if problem.kl is not None:
        terms = problem.log_kappa if problem.lognormal else problem.kappa
    setup = _Setup(case, float(ds.attrs["dt"]), problem.model,
                   None if terms is None else np.ascontiguousarray(terms),
                   bool(problem.lognormal), pos)
    from sssph.driver.runtime import progress_reporter

    chunks = [xi[a:a + batch] for a in range(0, xi.shape[0], batch)]
    update, close = progress_reporter(progress, xi.shape[0], "verify", unit="sample")
    try:
        if scheduler is None and workers <= 1:
            parts = []
            for c in chunks:
                parts.append(_solve(setup, c, update))
        else:
            parts = _on_dask(setup, chunks, workers, scheduler, update)
    finally:
        close()
    det = np.concatenate(parts, axis=2)                     # (n_out, N, S)
    got = sur.evaluate(xi).values                           # (S, n_out, N)
    err = got - np.moveaxis(det, 2, 0)
    later = slice(1, None) if sur.times.size > 1 else slice(None)
    e = err[:, later]
    std = sur.std().values[later]
    s, t, i = np.unravel_index(int(np.argmax(np.abs(e))), e.shape)
    times = sur.times[later]
    return Verification(int(samples), int(seed), float(np.abs(e).max()),
                        float(np.sqrt(np.mean(e * e))), float(std.max()),
                        float(np.sqrt(np.mean(std * std))), float(tolerance),
                        (int(s), float(times[t]), int(i)))


def _on_dask(setup: Any, chunks: list[np.ndarray], workers: int, scheduler: str | None,
             update: Any = None) -> list[np.ndarray]:
    from sssph.driver.distributed import dask_client

    with dask_client(None, scheduler, workers) as client:
        shared = client.scatter(setup, broadcast=True, hash=False)
        futures = [client.submit(_solve_task, shared, c, pure=False) for c in chunks]
        out = []
        for f, c in zip(futures, chunks):
            out.append(f.result())
            if update is not None:
                update(c.shape[0])
        return out
