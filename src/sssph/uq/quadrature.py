r"""Quadrature rules and sample points of the standard normal: tensor and Smolyak
Gauss–Hermite rules (collocation), Monte Carlo point sets (random, Latin hypercube,
Sobol), and the pseudo-spectral projection of sampled values onto a chaos basis,

.. math:: T_\alpha \approx \frac{1}{E[\Psi_\alpha^2]} \sum_q w_q\, T(\xi_q)\,
          \Psi_\alpha(\xi_q).

Levels: collocation ``level`` L means L Gauss–Hermite points in the finest 1-D rule,
for both grids: the tensor grid has L**M nodes and is exact for degree 2L − 1 in each
variable; the Smolyak grid combines the 1-D rules of 1..L points and is exact for
total degree 2L − 1 (L = 1 is the single node ξ = 0, the mean-field run).
"""

from __future__ import annotations

import itertools
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["tensor_gauss_hermite", "smolyak_gauss_hermite", "tensor_gauss", "smolyak_gauss",
           "collocation_rule", "SAMPLINGS",
           "GRIDS", "CLIP", "sample_points", "pseudo_spectral"]

FloatArray = NDArray[np.float64]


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


def _gauss_1d(family: str, points: int) -> tuple[FloatArray, FloatArray]:
    """The ``points``-point Gauss rule of one germ: Gauss–Hermite (standard normal) or
    Gauss–Legendre (uniform on [−1, 1]), weights summing to 1."""
    if family == "legendre":
        x, w = np.polynomial.legendre.leggauss(points)
        return x, w / 2.0
    x, w = np.polynomial.hermite_e.hermegauss(points)
    return x, w / np.sqrt(2.0 * np.pi)


def tensor_gauss(families: tuple[str, ...], points: int) -> tuple[FloatArray, FloatArray]:
    """Tensor Gauss rule of mixed germs (one family per variable, :func:`_gauss_1d`),
    ``points`` nodes per variable; exact for degree <= 2 points − 1 in each.

    >>> x, w = tensor_gauss(("hermite", "legendre"), 3)
    >>> round(float(w @ x[:, 1] ** 2), 12), round(float(w @ x[:, 0] ** 2), 12)
    (0.333333333333, 1.0)
    """
    rules = [_gauss_1d(f, points) for f in families]
    nodes = np.array(list(itertools.product(*[r[0] for r in rules]))).reshape(-1, len(rules))
    weights = np.array([np.prod(c) for c in itertools.product(*[r[1] for r in rules])])
    return nodes, weights


def smolyak_gauss(families: tuple[str, ...], level: int) -> tuple[FloatArray, FloatArray]:
    """Smolyak sparse grid of Gauss rules of mixed germs (chaospy's
    ``generate_quadrature(L - 1, J(Normal(0, 1) | Uniform(-1, 1), ...), rule="gaussian",
    sparse=True)``): exact for total degree <= 2L − 1."""
    import chaospy

    if level < 1:
        raise ValueError(f"level must be >= 1, got {level}")
    dist = chaospy.J(*[chaospy.Uniform(-1.0, 1.0) if f == "legendre" else
                       chaospy.Normal(0.0, 1.0) for f in families])
    x, w = chaospy.generate_quadrature(level - 1, dist, rule="gaussian", sparse=True)
    x = np.asarray(x, np.float64).reshape(len(families), -1).T
    return np.ascontiguousarray(x), np.asarray(w, np.float64)


def collocation_rule(dim: int, level: int, grid: str = "tensor",
                     families: tuple[str, ...] | None = None) -> tuple[FloatArray, FloatArray]:
    """Nodes (Q, dim) and weights (Q,) of a collocation ``grid`` at ``level``:
    ``tensor`` — L Gauss–Hermite points per variable (Q = L**dim,
    :func:`tensor_gauss_hermite`); ``smolyak`` — :func:`smolyak_gauss_hermite`. With
    ``families`` (one per variable; ``legendre`` for a uniform germ on [−1, 1]) the
    rules of mixed germs (:func:`tensor_gauss`, :func:`smolyak_gauss`).

    >>> [collocation_rule(4, L, "smolyak")[0].shape[0] for L in (1, 2, 3, 4)]
    [1, 9, 45, 165]
    >>> [collocation_rule(4, L, "tensor")[0].shape[0] for L in (1, 2, 3, 4)]
    [1, 16, 81, 256]
    """
    if families is not None and any(f != "hermite" for f in families):
        if len(families) != dim:
            raise ValueError(f"{len(families)} families for {dim} variables")
        if grid == "tensor":
            return tensor_gauss(tuple(families), level)
        if grid == "smolyak":
            return smolyak_gauss(tuple(families), level)
    if grid == "tensor":
        return tensor_gauss_hermite(dim, level)
    if grid == "smolyak":
        return smolyak_gauss_hermite(dim, level)
    raise ValueError(f"unknown collocation grid {grid!r}; allowed: {', '.join(GRIDS)}")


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


def pseudo_spectral(values: FloatArray, xi: FloatArray, weights: FloatArray,
                    basis: Any) -> FloatArray:
    """Project sample values (..., S) onto the chaos basis: (..., P) coefficients
    T_α = Σ_q w_q T(ξ_q) Ψ_α(ξ_q) / E[Ψ_α²]."""
    psi = np.asarray(basis.evaluate(xi))                 # (S, P)
    return np.einsum("...s,s,sp->...p", values, weights, psi) / np.asarray(basis.norms)
