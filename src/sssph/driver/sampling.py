r"""Non-intrusive methods on the same particles and operators: Monte Carlo and
collocation (pseudo-spectral projection).

A sample ξ is one deterministic conductivity field :math:`k = \kappa_0 + \sum_m
\kappa_m \xi_m`, i.e. the Galerkin system with P = 1. A batch of S samples is solved at
once as an (N, S) state with the diagonal coupling c[k, s, s] = ξ_{s,k}
(:meth:`~sssph.operator.galerkin.ModeCoupling.batch`), so the fused operator makes one pass over
the pairs for the whole batch and the pair data are built once.

Pseudo-spectral projection onto the chaos basis of the Galerkin run:

.. math:: T_\alpha \approx \frac{1}{E[\Psi_\alpha^2]} \sum_q w_q\, T(\xi_q)\, \Psi_\alpha(\xi_q),

with tensor Gauss–Hermite nodes (or a Smolyak sparse grid, through chaospy).

:func:`run_sampling` runs a whole case this way — Monte Carlo (random, Latin
hypercube or Sobol points) or collocation (tensor or Smolyak grids) — batch by batch,
serially or on Dask (:mod:`sssph.driver.distributed`), and returns a Result with the
layout of a Galerkin run.

Levels: collocation ``level`` L means L Gauss–Hermite points in the finest 1-D rule,
for both grids: the tensor grid has L**M nodes and is exact for degree 2L − 1 in each
variable; the Smolyak grid combines the 1-D rules of 1..L points and is exact for
total degree 2L − 1 (L = 1 is the single node ξ = 0, the mean-field run).
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import os
import time as _time
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np
from numpy.typing import NDArray

from sssph.operator.galerkin import GalerkinOperator, ModeCoupling
from sssph.solvers.timestepping import get_integrator

__all__ = [
    "SampleBatch",
    "batch_operator",
    "solve_samples",
    "tensor_gauss_hermite",
    "pseudo_spectral",
    "sample_dt",
    "SAMPLINGS",
    "GRIDS",
    "sample_points",
    "smolyak_gauss_hermite",
    "collocation_rule",
    "sample_conductivity_range",
    "SamplingSetup",
    "BatchStats",
    "batch_statistics",
    "merge_stats",
    "solve_batch",
    "SampleMoments",
    "monte_carlo_moments",
    "projection_coefficients",
    "default_batch_size",
    "sampling_dt",
    "run_sampling",
]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class SampleBatch:
    """Deterministic solutions of a batch of samples.

    xi : (S, M) sample points; values : (n_out, N, S) temperatures [°C];
    iterations : Krylov iterations per implicit step (empty for explicit schemes).
    """

    xi: FloatArray
    values: FloatArray
    iterations: NDArray[np.int64]


def batch_operator(op: GalerkinOperator, xi: FloatArray) -> GalerkinOperator:
    """The operator of S deterministic runs at the sample points ``xi`` (S, M), sharing
    the pair data of ``op`` (whose conductivity terms are (N, M+1))."""
    xi = np.atleast_2d(np.asarray(xi, np.float64))
    if xi.shape[1] != op.kappa.shape[1] - 1:
        raise ValueError(f"samples have {xi.shape[1]} variables, the conductivity has "
                         f"{op.kappa.shape[1] - 1} KL terms")
    return op.with_coupling(ModeCoupling.batch(xi))


def sample_dt(op: GalerkinOperator, xi: FloatArray, h: float, courant: float,
              chunk: int = 256) -> float:
    """Explicit step C ρc h² / k_max for the largest sampled pair conductivity."""
    kmax = 0.0
    kp = op._pair_k
    for s in range(0, xi.shape[0], chunk):
        full = np.column_stack([np.ones(min(chunk, xi.shape[0] - s)), xi[s:s + chunk]])
        kmax = max(kmax, float((kp @ full.T).max()))
    return courant * float(op.rho_c.min()) * h * h / kmax


def solve_samples(op: GalerkinOperator, xi: FloatArray, times: FloatArray, dt: float,
                  initial: float, integrator: str = "predictor-corrector",
                  tolerance: float = 1e-10, startup_steps: int = 4,
                  progress: Callable[[int], None] | None = None,
                  guard: Any = None) -> SampleBatch:
    """Integrate the deterministic runs at ``xi`` (S, M) together.

    Raises ValueError if a sample's conductivity is not positive at every pair, and
    (with a :class:`~sssph.driver.galerkin.TemperatureGuard`) RunError if a sample's
    temperature at an output time is not finite or breaks the maximum principle.
    """
    bop = batch_operator(op, xi)
    wp = bop.well_posedness()
    if wp.minimum <= 0.0:
        raise ValueError(f"a sample has a non-positive conductivity ({wp.minimum:.4g} W/(m K) "
                         f"at particle {wp.argmin}); the Gaussian field is too wide for this "
                         f"sample")
    T0 = np.full((bop.n, bop.P), float(initial))
    out = get_integrator(integrator).integrate(bop, T0, times, dt, tolerance=tolerance,
                                               startup_steps=startup_steps, progress=progress)
    if guard is not None:
        g = guard.with_conductivity(wp.minimum)
        for t, values in zip(out.times, out.snapshots):
            g.check_samples(float(t), values)
    return SampleBatch(np.atleast_2d(xi), out.snapshots, out.iterations)


def tensor_gauss_hermite(dim: int, points: int) -> tuple[FloatArray, FloatArray]:
    """Tensor Gauss–Hermite rule for the standard normal in ``dim`` variables.

    Returns nodes (points**dim, dim) and weights summing to 1; exact for polynomials of
    degree <= 2 points - 1 in each variable.

    >>> x, w = tensor_gauss_hermite(2, 3)
    >>> x.shape, round(float(w.sum()), 12), round(float(w @ x[:, 0] ** 2), 12)
    ((9, 2), 1.0, 1.0)
    """
    x1, w1 = np.polynomial.hermite_e.hermegauss(points)
    w1 = w1 / np.sqrt(2.0 * np.pi)
    nodes = np.array(list(itertools.product(x1, repeat=dim))).reshape(-1, dim)
    weights = np.array([np.prod(c) for c in itertools.product(w1, repeat=dim)])
    return nodes, weights


def pseudo_spectral(values: FloatArray, xi: FloatArray, weights: FloatArray,
                    basis: Any) -> FloatArray:
    """Project sample values (..., S) onto the chaos basis: (..., P) coefficients
    T_α = Σ_q w_q T(ξ_q) Ψ_α(ξ_q) / E[Ψ_α²]."""
    psi = np.asarray(basis.evaluate(xi))                 # (S, P)
    return np.einsum("...s,s,sp->...p", values, weights, psi) / np.asarray(basis.norms)


# ----------------------------------------------------------------------------- points
#: Monte Carlo point sets by name (``method.sampling``).
SAMPLINGS = ("random", "latin-hypercube", "sobol")
#: Collocation grids by name (``method.grid``).
GRIDS = ("tensor", "smolyak")
#: Uniform variates are clipped to [CLIP, 1 - CLIP] before the normal quantile
#: (|ξ| <= 6.4), so that no point of a quasi-random set maps to ±inf.
CLIP = 1e-10


def sample_points(n: int, dim: int, sampling: str = "random", seed: int = 0) -> FloatArray:
    r"""``n`` standard normal points in ``dim`` variables, (n, dim).

    Uniform points u in [0, 1)^dim — ``random`` (``numpy.random.default_rng(seed)``),
    ``latin-hypercube`` or scrambled ``sobol`` (:mod:`scipy.stats.qmc`, seeded) — are
    mapped by :math:`\xi = \Phi^{-1}(u)` with u clipped to [CLIP, 1 − CLIP]. For
    ``random`` the first n' < n points of a seed are the n' points of the same seed,
    so smaller runs are prefixes of larger ones.

    >>> x = sample_points(1000, 2, "latin-hypercube", seed=1)
    >>> x.shape, bool(abs(x.mean()) < 0.05), bool(abs(x.std() - 1) < 0.05)
    ((1000, 2), True, True)
    """
    from scipy.stats import norm, qmc

    if sampling not in SAMPLINGS:
        raise ValueError(f"unknown sampling {sampling!r}; allowed: {', '.join(SAMPLINGS)}")
    if n < 1 or dim < 1:
        raise ValueError(f"need n >= 1 and dim >= 1, got {n}, {dim}")
    if sampling == "random":
        u = np.random.default_rng(seed).random((n, dim))
    elif sampling == "latin-hypercube":
        u = qmc.LatinHypercube(d=dim, seed=seed).random(n)
    else:
        engine = qmc.Sobol(d=dim, scramble=True, seed=seed)
        m = int(np.ceil(np.log2(n)))
        u = engine.random_base2(m)[:n]          # a power of two keeps the balance properties
    return np.asarray(norm.ppf(np.clip(u, CLIP, 1.0 - CLIP)), np.float64)


def smolyak_gauss_hermite(dim: int, level: int) -> tuple[FloatArray, FloatArray]:
    r"""Smolyak sparse grid of Gauss–Hermite rules for the standard normal (chaospy).

    ``level`` L combines the 1-D Gauss–Hermite rules of 1..L points (chaospy's
    ``generate_quadrature(L - 1, Iid(Normal(0, 1), dim), rule="gaussian", sparse=True)``),
    so its finest 1-D rule is that of the tensor grid of the same level and it
    integrates every polynomial of total degree <= 2L − 1 exactly. Weights sum to 1
    and can be negative. Returns nodes (Q, dim) and weights (Q,).

    >>> x, w = smolyak_gauss_hermite(4, 3)
    >>> x.shape, round(float(w.sum()), 12), round(float(w @ (x[:, 0] ** 2 * x[:, 1] ** 2)), 10)
    ((45, 4), 1.0, 1.0)
    """
    import chaospy

    if level < 1:
        raise ValueError(f"level must be >= 1, got {level}")
    dist = chaospy.Iid(chaospy.Normal(0.0, 1.0), dim)
    x, w = chaospy.generate_quadrature(level - 1, dist, rule="gaussian", sparse=True)
    x = np.asarray(x, np.float64).reshape(dim, -1).T
    return np.ascontiguousarray(x), np.asarray(w, np.float64)


def collocation_rule(dim: int, level: int, grid: str = "tensor") -> tuple[FloatArray, FloatArray]:
    """Nodes (Q, dim) and weights (Q,) of a collocation ``grid`` at ``level``:
    ``tensor`` — L Gauss–Hermite points per variable (Q = L**dim,
    :func:`tensor_gauss_hermite`); ``smolyak`` — :func:`smolyak_gauss_hermite`.

    >>> [collocation_rule(4, L, "smolyak")[0].shape[0] for L in (1, 2, 3, 4)]
    [1, 9, 45, 165]
    >>> [collocation_rule(4, L, "tensor")[0].shape[0] for L in (1, 2, 3, 4)]
    [1, 16, 81, 256]
    """
    if grid == "tensor":
        return tensor_gauss_hermite(dim, level)
    if grid == "smolyak":
        return smolyak_gauss_hermite(dim, level)
    raise ValueError(f"unknown collocation grid {grid!r}; allowed: {', '.join(GRIDS)}")


def sample_conductivity_range(op: GalerkinOperator, xi: FloatArray,
                              chunk: int = 256) -> tuple[float, float]:
    """Smallest and largest pair conductivity [W/(m K)] over the samples ``xi`` (S, M)."""
    lo, hi = np.inf, -np.inf
    kp = op._pair_k
    for s in range(0, xi.shape[0], chunk):
        part = xi[s:s + chunk]
        k = kp @ np.column_stack([np.ones(part.shape[0]), part]).T
        lo, hi = min(lo, float(k.min())), max(hi, float(k.max()))
    return lo, hi


# ----------------------------------------------------------------------------- statistics
@dataclass(frozen=True)
class SamplingSetup:
    """What every batch needs, built once and shared with the workers.

    operator : GalerkinOperator with the deterministic coupling (pair data,
    conductivity terms κ (N, M+1)); basis : ChaosBasis of the projection (P terms);
    times : (n_out,) output times [s]; dt : time step [s]; initial : [°C];
    integrator, tolerance, startup_steps : as ``time.*``; kind : ``monte-carlo``
    (equal weights, moment sums) or ``collocation`` (quadrature weights);
    threshold : [°C] or None, for exceedance counts (Monte Carlo).
    """

    operator: GalerkinOperator
    basis: Any
    times: FloatArray
    dt: float
    initial: float
    integrator: str
    tolerance: float
    startup_steps: int
    kind: str
    threshold: float | None = None
    guard: Any = None


@dataclass(frozen=True)
class BatchStats:
    r"""Sufficient statistics of a batch of samples, over (time, particle).

    Attributes
    ----------
    n : int
        Number of samples (deterministic solves).
    mean : (n_out, N)
        Sample mean [°C] (Monte Carlo; weighted mean for collocation).
    m2, m3, m4 : (n_out, N) or None
        Sums of the 2nd, 3rd, 4th powers of deviations from ``mean`` (Monte Carlo).
    wsum, wsq : (n_out, N) or None
        :math:`\sum_q w_q (T_q - T_0)` and :math:`\sum_q w_q (T_q - T_0)^2` with
        T_0 = ``shift`` (collocation's direct quadrature moments).
    proj : (n_out, N, P)
        :math:`\sum_q w_q T_q \Psi_\alpha(\xi_q)` (w = 1 for Monte Carlo).
    gram : (P, P)
        :math:`\sum_q w_q \Psi(\xi_q) \Psi(\xi_q)^T`.
    exceed : (n_out, N) or None
        Number of samples with T > threshold (Monte Carlo).
    weight : float
        Σ w_q.
    iterations : int
        Krylov iterations of the batch's implicit steps (0 for explicit schemes).
    steps : int
        Time steps.
    seconds : float
        Wall time of the batch's solve [s].
    shift : float
        T_0 [°C] of ``wsum`` and ``wsq``.
    """

    n: int
    mean: FloatArray
    proj: FloatArray
    gram: FloatArray
    weight: float
    m2: FloatArray | None = None
    m3: FloatArray | None = None
    m4: FloatArray | None = None
    wsum: FloatArray | None = None
    wsq: FloatArray | None = None
    exceed: FloatArray | None = None
    iterations: int = 0
    steps: int = 0
    seconds: float = 0.0
    shift: float = 0.0

    def arrays(self) -> dict[str, Any]:
        """The fields as a flat dict of arrays (None left out), for ``np.savez``."""
        return {f: np.asarray(getattr(self, f)) for f in self.__dataclass_fields__
                if getattr(self, f) is not None}

    @classmethod
    def from_arrays(cls, data: Any) -> "BatchStats":
        """Inverse of :meth:`arrays`."""
        kw: dict[str, Any] = {}
        for f in cls.__dataclass_fields__:
            if f in data:
                v = np.asarray(data[f])
                kw[f] = v.item() if v.ndim == 0 else v
        kw["n"] = int(kw["n"])
        kw["iterations"] = int(kw.get("iterations", 0))
        kw["steps"] = int(kw.get("steps", 0))
        for f in ("weight", "seconds", "shift"):
            if f in kw:
                kw[f] = float(kw[f])
        return cls(**kw)


def batch_statistics(values: FloatArray, xi: FloatArray, weights: FloatArray | None,
                     basis: Any, kind: str, shift: float = 0.0,
                     threshold: float | None = None) -> BatchStats:
    """Reduce sample values (n_out, N, S) at points ``xi`` (S, M) to :class:`BatchStats`
    (``weights`` None: equal weights 1, Monte Carlo)."""
    S = values.shape[-1]
    psi = np.asarray(basis.evaluate(xi), np.float64)                 # (S, P)
    w = np.ones(S) if weights is None else np.asarray(weights, np.float64)
    proj = np.einsum("tns,s,sp->tnp", values, w, psi, optimize=True)
    gram = (psi * w[:, None]).T @ psi
    if kind == "monte-carlo":
        mean = values.mean(axis=-1)
        d = values - mean[..., None]
        d2 = d * d
        exceed = None if threshold is None else (values > threshold).sum(axis=-1).astype(float)
        return BatchStats(S, mean, proj, gram, float(S), m2=d2.sum(-1), m3=(d2 * d).sum(-1),
                          m4=(d2 * d2).sum(-1), exceed=exceed)
    d = values - shift
    W = float(w.sum())
    wsum = d @ w
    mean = wsum / W + shift if W != 0 else np.full(values.shape[:-1], shift)
    return BatchStats(S, mean, proj, gram, W, wsum=wsum, wsq=(d * d) @ w, shift=shift)


def merge_stats(a: BatchStats, b: BatchStats) -> BatchStats:
    r"""Statistics of the union of two batches.

    Central sums combine exactly (Chan, Golub & LeVeque 1979; Pébay 2008): with
    δ = mean_b − mean_a and n = n_a + n_b,

    .. math::

        M_2 &= M_{2a} + M_{2b} + \delta^2 n_a n_b / n, \\
        M_3 &= M_{3a} + M_{3b} + \delta^3 n_a n_b (n_a - n_b)/n^2
               + 3\delta (n_a M_{2b} - n_b M_{2a})/n, \\
        M_4 &= M_{4a} + M_{4b} + \delta^4 n_a n_b (n_a^2 - n_a n_b + n_b^2)/n^3
               + 6\delta^2 (n_a^2 M_{2b} + n_b^2 M_{2a})/n^2
               + 4\delta (n_a M_{3b} - n_b M_{3a})/n;

    projection sums, Gram matrices, weighted sums and counts add.

    >>> rng = np.random.default_rng(0); x = rng.standard_normal((1, 1, 50)) ** 3
    >>> class B:  # the constant basis
    ...     def evaluate(self, xi): return np.ones((len(xi), 1))
    >>> s = [batch_statistics(x[..., i:j], np.zeros((j - i, 1)), None, B(), "monte-carlo")
    ...      for i, j in ((0, 17), (17, 50))]
    >>> m = merge_stats(*s); d = x - x.mean()
    >>> got = [float(m.m2[0, 0]), float(m.m3[0, 0]), float(m.m4[0, 0])]
    >>> bool(np.allclose(got, [(d**2).sum(), (d**3).sum(), (d**4).sum()]))
    True
    """
    n = a.n + b.n
    exceed = None if a.exceed is None or b.exceed is None else a.exceed + b.exceed
    common = dataclasses.replace(
        a, n=n, proj=a.proj + b.proj, gram=a.gram + b.gram, weight=a.weight + b.weight,
        iterations=a.iterations + b.iterations, steps=a.steps + b.steps,
        seconds=a.seconds + b.seconds, exceed=exceed)
    if a.m2 is None or b.m2 is None:                         # collocation: plain sums
        if a.wsum is None or b.wsum is None or a.wsq is None or b.wsq is None:
            raise ValueError("cannot merge Monte Carlo and collocation statistics")
        if a.shift != b.shift:
            raise ValueError("batches with different shifts cannot be merged")
        wsum = a.wsum + b.wsum
        W = common.weight
        mean = wsum / W + a.shift if W != 0 else a.mean
        return dataclasses.replace(common, mean=mean, wsum=wsum, wsq=a.wsq + b.wsq)
    assert a.m3 is not None and a.m4 is not None and b.m3 is not None and b.m4 is not None
    na, nb = float(a.n), float(b.n)
    nf = na + nb
    delta = b.mean - a.mean
    mean = a.mean + delta * (nb / nf)
    m2 = a.m2 + b.m2 + delta**2 * (na * nb / nf)
    m3 = (a.m3 + b.m3 + delta**3 * (na * nb * (na - nb) / nf**2)
          + 3.0 * delta * (na * b.m2 - nb * a.m2) / nf)
    m4 = (a.m4 + b.m4 + delta**4 * (na * nb * (na * na - na * nb + nb * nb) / nf**3)
          + 6.0 * delta**2 * (na * na * b.m2 + nb * nb * a.m2) / nf**2
          + 4.0 * delta * (na * b.m3 - nb * a.m3) / nf)
    return dataclasses.replace(common, mean=mean, m2=m2, m3=m3, m4=m4)


def solve_batch(setup: SamplingSetup, xi: FloatArray,
                weights: FloatArray | None = None) -> BatchStats:
    """Solve the deterministic runs at ``xi`` (S, M) as one (N, S) state
    (:func:`solve_samples`) and reduce them to :class:`BatchStats`."""
    t0 = _time.perf_counter()
    batch = solve_samples(setup.operator, xi, setup.times, setup.dt, setup.initial,
                          integrator=setup.integrator, tolerance=setup.tolerance,
                          startup_steps=setup.startup_steps, guard=setup.guard)
    seconds = _time.perf_counter() - t0
    stats = batch_statistics(batch.values, batch.xi, weights, setup.basis, setup.kind,
                             shift=setup.initial, threshold=setup.threshold)
    from sssph.solvers.timestepping import step_counts

    counts, _ = step_counts(setup.times, setup.dt)
    return dataclasses.replace(stats, iterations=int(batch.iterations.sum()),
                               steps=int(counts.sum()), seconds=seconds)


@dataclass(frozen=True)
class SampleMoments:
    """Moments of the merged samples (time, particle), with standard errors for
    Monte Carlo (NaN for collocation)."""

    mean: FloatArray
    std: FloatArray
    mean_stderr: FloatArray
    std_stderr: FloatArray


def monte_carlo_moments(stats: BatchStats) -> SampleMoments:
    r"""Sample mean and standard deviation with their standard errors.

    :math:`s^2 = M_2/(n-1)`; :math:`\mathrm{se}(\bar T) = s/\sqrt n`; for the standard
    deviation the delta method on the large-sample variance of :math:`s^2`,
    :math:`\mathrm{Var}(s^2) \approx (\mu_4 - \tfrac{n-3}{n-1} s^4)/n` with
    :math:`\mu_4 = M_4/n`, gives :math:`\mathrm{se}(s) = \sqrt{\mathrm{Var}(s^2)}/(2s)`
    (0 where s = 0). For Gaussian T this is :math:`s/\sqrt{2(n-1)}`. Both formulas
    assume independent samples; for Latin hypercube and scrambled Sobol points they
    overestimate the error.
    """
    n = stats.n
    if n < 2:
        raise ValueError("Monte Carlo moments need at least 2 samples")
    var = stats.m2 / (n - 1)                                  # type: ignore[operator]
    std = np.sqrt(var)
    mu4 = stats.m4 / n                                        # type: ignore[operator]
    var_s2 = np.maximum(mu4 - (n - 3) / (n - 1) * var**2, 0.0) / n
    with np.errstate(invalid="ignore", divide="ignore"):
        se_std = np.where(std > 0, np.sqrt(var_s2) / (2.0 * np.where(std > 0, std, 1.0)), 0.0)
    return SampleMoments(stats.mean.copy(), std, std / np.sqrt(n), se_std)


def projection_coefficients(stats: BatchStats, basis: Any, kind: str) -> tuple[FloatArray, str]:
    r"""Chaos coefficients (n_out, N, P) from merged statistics, and how they were got.

    Collocation: pseudo-spectral projection :math:`T_\alpha = \sum_q w_q T_q
    \Psi_\alpha(\xi_q) / E[\Psi_\alpha^2]`. Monte Carlo: least-squares regression
    :math:`(\Psi^T\Psi)\,T = \Psi^T \mathbf T` on the samples when n >= 2P (and the Gram
    matrix is well conditioned), else the sample-average projection
    :math:`T_\alpha = \tfrac1n \sum_s T_s \Psi_\alpha(\xi_s)/E[\Psi_\alpha^2]`.
    """
    norms = np.asarray(basis.norms, np.float64)
    P = norms.size
    if kind == "collocation":
        return np.asarray(stats.proj / norms, np.float64), \
            "pseudo-spectral projection on the collocation grid"
    if stats.n >= 2 * P and np.linalg.cond(stats.gram) < 1e10:
        flat = stats.proj.reshape(-1, P)
        coef = np.asarray(np.linalg.solve(stats.gram, flat.T).T.reshape(stats.proj.shape),
                          np.float64)
        return coef, (f"least-squares regression of the {stats.n} samples on the chaos "
                      f"basis (P = {P})")
    avg = np.asarray(stats.proj / (stats.n * norms), np.float64)
    return avg, (f"sample-average projection of the {stats.n} samples on the chaos basis "
                 f"(P = {P})")


# ----------------------------------------------------------------------------- runs
def default_batch_size(n: int, workers: int) -> int:
    """Samples per task: about three batches per worker, at most 64 (an (N, 64) state
    keeps the pass over the pairs memory-efficient) and at least 1."""
    return int(max(1, min(64, math.ceil(n / (3 * max(1, workers))))))


def sampling_dt(problem: Any, op: GalerkinOperator, xi: FloatArray) -> float:
    r"""The time step [s] of a sampling run, one for all samples (so that it does not
    depend on the batches): ``time.dt`` if given (refused for an explicit scheme above
    the stability limit 2/ρ of the stiffest sample); else for explicit schemes
    :math:`C \rho c h^2 / k_{max}` with k_max the largest sampled pair conductivity
    (plus the artificial diffusion's equivalent), for implicit ones
    output_interval / 30 (as :func:`sssph.driver.galerkin.time_step`)."""
    from sssph.errors import CaseError

    case = problem.case
    if not get_integrator(case.time.integrator).explicit:
        return float(case.time.dt or case.time.output_interval / 30.0)
    full = np.column_stack([np.ones(xi.shape[0]), xi])
    kmax_s = np.concatenate([(op._pair_k @ full[s:s + 256].T).max(axis=0)
                             for s in range(0, xi.shape[0], 256)])
    worst = int(np.argmax(kmax_s))
    extra = op.max_conductivity() - op.well_posedness().maximum     # artificial diffusion
    rho_c = float(op.rho_c.min())
    h = problem.particles.h
    default = case.time.courant * rho_c * h * h / (float(kmax_s[worst]) + extra)
    if case.time.dt is None:
        return float(default)
    limit = 2.0 / batch_operator(op, xi[worst:worst + 1]).spectral_radius()
    if case.time.dt > limit:
        raise CaseError("time.dt", f"{case.time.dt:g} s is above the stability limit "
                        f"{limit:.4g} s of the explicit '{case.time.integrator}' scheme for "
                        f"the stiffest sample; use time.dt <= {limit:.3g} or "
                        f"time.integrator = \"crank-nicolson\"")
    return float(case.time.dt)


def _points(case: Any, dim: int) -> tuple[FloatArray, FloatArray | None]:
    m = case.method
    if m.name == "monte-carlo":
        return sample_points(m.samples, dim, m.sampling, m.seed), None
    return collocation_rule(dim, m.level, m.grid)


def run_sampling(case: Any, progress: bool | Callable[[int, int], None] = True, *,
                 client: Any = None, cache_dir: Any = None, keep_cache: bool = False,
                 hook: Callable[[int], None] | None = None) -> Any:
    r"""Run a case by Monte Carlo or collocation (``method.name``) and return a
    :class:`~sssph.output.dataset.Result` with the layout of a Galerkin run.

    Each sample ξ is a deterministic run with the conductivity
    :math:`\kappa_0 + \sum_m \kappa_m \xi_m` on the particles, KL terms and pair
    weights of :func:`~sssph.driver.galerkin.build_problem` (built once, shared with the
    workers). Samples are grouped in batches of ``method.batch_size``
    (default :func:`default_batch_size`), each solved as one (N, S) state.

    Execution (:mod:`sssph.driver.distributed`): in-process and serial when ``method.workers``
    is 1 (or the run is one batch) and no scheduler is given; else on the Dask cluster
    at ``method.scheduler`` or on a local cluster of ``method.workers`` single-threaded
    processes (default: the machine's cores). Failed tasks are retried twice. Finished
    batches are checkpointed (one ``.npz`` of :class:`BatchStats` each) in
    ``cache_dir`` (default ``$SSSPH_CACHE_DIR``, else ``~/.cache/sssph``; ``False`` or
    ``SSSPH_CACHE_DIR=off`` turns it off), keyed by a hash of the resolved case
    (output and execution keys left out), the time step and the batch's points, so an
    interrupted run resumes without re-solving them. They are removed when the run
    completes unless ``keep_cache``.

    Results: Monte Carlo — ``mean``/``std`` are the sample moments, with
    ``mean_stderr``/``std_stderr`` (:func:`monte_carlo_moments`), and
    ``coefficients`` are the least-squares projection of the samples on the chaos basis
    of ``chaos.order`` (:func:`projection_coefficients`), which the Sobol indices use.
    Collocation — ``coefficients`` by pseudo-spectral projection, ``mean``/``std``
    from them as for Galerkin, and ``quadrature_mean``/``quadrature_std`` by direct
    quadrature of the samples (no truncation of the expansion).

    Parameters
    ----------
    case : Case
        A resolved case with ``method.name`` ``monte-carlo`` or ``collocation``.
    progress : bool or callable
        tqdm bar of samples done, or ``progress(done, total)``; False for none.
    client : distributed.Client, optional
        Use this client (overrides ``method.scheduler`` and ``method.workers``).
    cache_dir : str, Path or False, optional
        Checkpoint directory.
    keep_cache : bool
        Keep the checkpoints after a successful run.
    hook : callable, optional
        ``hook(batch_index)`` called before each batch is solved, where it runs (tests
        use it to inject failures).
    """
    from sssph.driver import distributed as dist
    from sssph._version import __version__
    from sssph.config.case import ChaosSpec, load_case
    from sssph.uq.chaos.basis import ChaosBasis
    from sssph.errors import CaseError, IllPosedError
    from sssph.operator.galerkin import deterministic_coupling
    from sssph.output.dataset import Result, build_dataset, exceedance_variables
    from sssph.uq.statistics import exceedance_probability
    from sssph.driver.galerkin import build_problem, output_times

    case = load_case(case)
    kind = case.method.name
    if kind not in ("monte-carlo", "collocation"):
        raise CaseError("method.name", f"run_sampling runs 'monte-carlo' or 'collocation', "
                        f"not {kind!r}")
    if case.conductivity.std <= 0.0:
        raise CaseError("conductivity.std", f"method '{kind}' needs a random conductivity "
                        f"(conductivity.std > 0)")
    wall0 = _time.perf_counter()
    timings: dict[str, float] = {}
    build = case if case.chaos.order >= 1 else case.replace(chaos=ChaosSpec(1))
    problem = build_problem(build)
    M = problem.n_kl
    basis = ChaosBasis.create(M, case.chaos.order)
    op = problem.operator.with_coupling(deterministic_coupling())
    xi, weights = _points(case, M)
    lo, hi = sample_conductivity_range(op, xi)
    if lo <= 0.0:
        raise IllPosedError(
            f"a {kind} sample has a non-positive conductivity ({lo:.4g} W/(m K)); a Gaussian "
            f"field of std {case.conductivity.std:g} is too wide for these points: reduce "
            f"conductivity.std, or use fewer collocation levels (a lognormal conductivity "
            f"would always be positive)")
    dt = sampling_dt(problem, op, xi)
    times = output_times(case)
    from sssph.driver.galerkin import TemperatureGuard

    # the flux bound's conductivity is set per batch (solve_samples: its smallest one)
    guard = TemperatureGuard.from_parts(case, problem.particles.positions, problem.particles.h,
                                        case.material.conductivity, dt)
    setup = SamplingSetup(op, basis, times, dt, case.initial.temperature, case.time.integrator,
                          case.time.tolerance, case.time.startup_steps, kind,
                          case.output.threshold if kind == "monte-carlo" else None, guard)
    n = xi.shape[0]
    workers = case.method.workers or (os.cpu_count() or 1)
    bs = case.method.batch_size or default_batch_size(n, workers)
    bounds = [(s, min(n, s + bs)) for s in range(0, n, bs)]
    batches = [(xi[a:b], None if weights is None else weights[a:b]) for a, b in bounds]
    if cache_dir is None and case.method.cache_dir is not None:
        cache_dir = False if case.method.cache_dir in ("off", "") else case.method.cache_dir
    cache = dist.BatchCache.open(cache_dir, dist.case_key(case, dt))
    timings["setup"] = _time.perf_counter() - wall0

    t0 = _time.perf_counter()
    report = dist.run_batches(setup, batches, client=client, scheduler=case.method.scheduler,
                              workers=workers, cache=cache, progress=progress,
                              label=f"{case.name} ({kind})", hook=hook)
    timings["solve"] = _time.perf_counter() - t0
    stats = report.stats

    t0 = _time.perf_counter()
    coef, how = projection_coefficients(stats, basis, kind)
    m = case.method
    attrs: dict[str, Any] = {
        "sssph_version": __version__, "method": kind, "n_samples": int(n),
        "integrator": case.time.integrator, "dt": dt,
        "n_steps": int(stats.steps // max(1, len(batches))),
        "n_particles": op.n, "n_modes": basis.size,
        "smoothing_length": problem.particles.h,
        "conductivity_form": case.sph.conductivity_mean,
        "sample_conductivity_min": lo, "sample_conductivity_max": hi,
        "batch_size": int(bs), "n_batches": len(batches),
        "cached_batches": int(report.cached), "workers": int(report.workers),
        "scheduler": report.scheduler, "solve_time_s": float(stats.seconds),
        "coefficients_method": how,
        "kl_captured_fraction": float(problem.kl.captured_fraction),
        "kl_method": case.conductivity.kl_method,
        "kl_truncation": problem.kl.truncation,
    }
    if kind == "monte-carlo":
        attrs.update(sampling=m.sampling, seed=int(m.seed))
    else:
        attrs.update(grid=m.grid, level=int(m.level))
    if stats.iterations:
        attrs["cg_iterations_mean"] = stats.iterations / max(1, stats.steps)
    extra: dict[str, Any] = {}
    moments = None
    if kind == "monte-carlo":
        moments = monte_carlo_moments(stats)
        extra["mean_stderr"] = (("time", "particle"), moments.mean_stderr, {
            "units": "degC", "long_name": "standard error of the sample mean",
            "formula": "s / sqrt(n)"})
        extra["std_stderr"] = (("time", "particle"), moments.std_stderr, {
            "units": "degC", "long_name": "standard error of the sample standard deviation",
            "formula": "sqrt((m4 - (n-3)/(n-1) s^4) / n) / (2 s) (delta method)"})
    else:
        W = stats.weight
        qmean = stats.shift + stats.wsum / W                  # type: ignore[operator]
        qvar = stats.wsq / W - (stats.wsum / W) ** 2          # type: ignore[operator]
        extra["quadrature_mean"] = (("time", "particle"), qmean, {
            "units": "degC", "long_name": "mean temperature by direct quadrature"})
        extra["quadrature_std"] = (("time", "particle"), np.sqrt(np.maximum(qvar, 0.0)), {
            "units": "degC", "long_name": "standard deviation by direct quadrature"})
    thr = case.output.threshold
    if thr is not None:
        if kind == "monte-carlo":
            assert stats.exceed is not None
            p = stats.exceed / n
            err = np.sqrt(p * (1.0 - p) / n)
            how_p = "fraction of the Monte Carlo samples"
            samples = n
        else:
            p, err = exceedance_probability(coef, basis.evaluate, M, thr,
                                            case.output.exceedance_samples, case.output.seed)
            how_p = "sampling of the chaos surrogate"
            samples = case.output.exceedance_samples
        extra.update(exceedance_variables(p, err, threshold=thr, samples=samples,
                                          method=how_p))
    ds = build_dataset(case=case, positions=problem.particles.positions,
                       volumes=problem.particles.volumes, times=times, coefficients=coef,
                       multi_index=np.asarray(basis.multi_indices, np.int64),
                       norms=np.asarray(basis.norms, np.float64),
                       kl_eigenvalues=problem.kl.eigenvalues, kl_terms=problem.kappa[:, 1:],
                       conductivity_mean=problem.kappa[:, 0], attrs=attrs, extra=extra)
    ds["coefficients"].attrs["projection"] = how
    if moments is not None:
        ds["mean"] = (("time", "particle"), moments.mean, {
            "units": "degC", "long_name": "mean temperature (sample mean)"})
        ds["std"] = (("time", "particle"), moments.std, {
            "units": "degC", "long_name": "standard deviation of temperature "
            "(sample standard deviation, n - 1)"})
    timings["postprocess"] = _time.perf_counter() - t0
    timings["total"] = _time.perf_counter() - wall0
    ds.attrs["wall_time_s"] = timings["total"]
    cache.finish(report.keys, keep=keep_cache)
    return Result(ds, case, timings)
