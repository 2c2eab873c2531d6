r"""Non-intrusive methods on the same particles and operators: Monte Carlo and
collocation (pseudo-spectral projection).

A sample ξ is one deterministic conductivity field :math:`k = \kappa_0 + \sum_m
\kappa_m \xi_m`, i.e. the Galerkin system with P = 1. A batch of S samples is solved at
once as an (N, S) state with the diagonal coupling c[k, s, s] = ξ_{s,k}
(:meth:`~sssph.galerkin.ModeCoupling.batch`), so the fused operator makes one pass over
the pairs for the whole batch and the pair data are built once.

Pseudo-spectral projection onto the chaos basis of the Galerkin run:

.. math:: T_\alpha \approx \frac{1}{E[\Psi_\alpha^2]} \sum_q w_q\, T(\xi_q)\, \Psi_\alpha(\xi_q),

with tensor Gauss–Hermite nodes (or a Smolyak sparse grid, through chaospy).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np
from numpy.typing import NDArray

from .galerkin import GalerkinOperator, ModeCoupling
from .integrators import get_integrator

__all__ = [
    "SampleBatch",
    "batch_operator",
    "solve_samples",
    "tensor_gauss_hermite",
    "pseudo_spectral",
    "sample_dt",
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
                  progress: Callable[[int], None] | None = None) -> SampleBatch:
    """Integrate the deterministic runs at ``xi`` (S, M) together.

    Raises ValueError if a sample's conductivity is not positive at every pair.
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
