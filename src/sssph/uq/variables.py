r"""The random variables of a run and the chaos expansions of random scalar inputs.

A run's germs are one list (docs/theory.md, "Uncertain inputs"): the M KL variables of
the conductivity first (standard normal, Hermite), then one variable per random scalar
input, each with its own distribution and the Wiener–Askey family that is orthogonal
for its germ:

=============  ===========================================  ==========  ==============
distribution   input X(ξ)                                   germ ξ      family
=============  ===========================================  ==========  ==============
gaussian       :math:`\mu + \sigma \xi`                     N(0, 1)     Hermite
uniform        :math:`\mu + \sqrt3\, \sigma \xi`            U(−1, 1)    Legendre
lognormal      :math:`\exp(m + s \xi)`                      N(0, 1)     Hermite
=============  ===========================================  ==========  ==============

with :math:`s^2 = \ln(1 + \sigma^2/\mu^2)` and :math:`m = \ln\mu - s^2/2`, so that X has
mean μ and standard deviation σ. The lognormal expansion is
:math:`X = \mu \sum_{n \ge 0} \frac{s^n}{n!} He_n(\xi)` (from the generating function
:math:`e^{s\xi - s^2/2} = \sum_n He_n(\xi)\, s^n/n!`), truncated at the chaos order.

Examples
--------
>>> x = RandomScalar("initial.temperature", 20.0, 2.0, "uniform")
>>> x.family, x.coefficients(2).round(6).tolist()
('legendre', [20.0, 3.464102, 0.0])
>>> float(RandomScalar("q", 1.0, 0.5, "lognormal").coefficients(3)[0])
1.0
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["RandomScalar", "RandomVariable", "FAMILY_OF", "univariate_modes", "product_modes",
           "FILM_TERMS", "germ_polynomials", "germ_rule"]

#: A random film coefficient's lever c(h) = 2hd/(1 + hd/k̄) is expanded in its germ's
#: polynomials ψ_0 … ψ_{FILM_TERMS−1} (Galerkin needs degree ≤ 2p; the samples of Monte
#: Carlo and collocation use all of them, an expansion accurate to round-off for this
#: smooth lever).
FILM_TERMS = 17

FloatArray = NDArray[np.float64]

#: The chaos family of each distribution's germ.
FAMILY_OF = {"gaussian": "hermite", "lognormal": "hermite", "uniform": "legendre"}


@dataclass(frozen=True)
class RandomVariable:
    """One germ of a run, as results.nc names it.

    Attributes
    ----------
    name : str
        ``kl1``, ``kl2``, … for the KL terms, else the case key
        (``boundary.left.temperature``).
    distribution : str
        Of the input it drives (``gaussian``, ``uniform``, ``lognormal``).
    family : str
        The polynomial family of its germ (``hermite``, ``legendre``).
    group : str
        The input it belongs to: ``conductivity`` for every KL term, else its key.
    """

    name: str
    distribution: str
    family: str
    group: str


@dataclass(frozen=True)
class RandomScalar:
    """A random scalar input X(ξ) of one germ ξ (the module's table).

    Attributes
    ----------
    name : str
        Its case key.
    mean, std : float
        μ and σ of X, in the key's unit.
    distribution : {"gaussian", "uniform", "lognormal"}
    """

    name: str
    mean: float
    std: float
    distribution: str = "gaussian"

    def __post_init__(self) -> None:
        if self.distribution not in FAMILY_OF:
            raise ValueError(f"unknown distribution {self.distribution!r}; allowed: "
                             f"{', '.join(FAMILY_OF)}")
        if self.distribution == "lognormal" and not self.mean > 0:
            raise ValueError(f"{self.name}: a lognormal input needs a positive mean")

    @property
    def family(self) -> str:
        """``hermite`` or ``legendre``."""
        return FAMILY_OF[self.distribution]

    @property
    def variable(self) -> RandomVariable:
        """Its :class:`RandomVariable` (group: its own key)."""
        return RandomVariable(self.name, self.distribution, self.family, self.name)

    def _log(self) -> tuple[float, float]:
        s2 = math.log1p((self.std / self.mean) ** 2)
        return math.log(self.mean) - 0.5 * s2, math.sqrt(s2)

    def value(self, xi: ArrayLike) -> FloatArray:
        """X at germ values ξ (any shape)."""
        x = np.asarray(xi, np.float64)
        if self.distribution == "gaussian":
            return self.mean + self.std * x
        if self.distribution == "uniform":
            return self.mean + math.sqrt(3.0) * self.std * x
        m, s = self._log()
        return np.exp(m + s * x)

    def coefficients(self, order: int) -> FloatArray:
        r"""(order+1,) coefficients :math:`x_n` of :math:`X = \sum_n x_n \psi_n(\xi)` in
        its family's polynomials: [μ, σ, 0, …] (gaussian), [μ, √3 σ, 0, …] (uniform),
        :math:`\mu s^n / n!` (lognormal, truncated at ``order``)."""
        out = np.zeros(int(order) + 1)
        out[0] = self.mean
        if order < 1:
            return out
        if self.distribution == "gaussian":
            out[1] = self.std
        elif self.distribution == "uniform":
            out[1] = math.sqrt(3.0) * self.std
        else:
            _, s = self._log()
            for n in range(1, int(order) + 1):
                out[n] = self.mean * s ** n / math.factorial(n)
        return out


def univariate_modes(multi_indices: ArrayLike, variable: int,
                     coefficients: ArrayLike) -> FloatArray:
    r"""(P,) chaos coefficients of a function of germ ``variable`` alone,
    :math:`\sum_n x_n \psi_n(\xi_j)`: :math:`x_n` at the mode with multi-index
    :math:`n e_j` (mode 0 for n = 0), 0 elsewhere; degrees the basis lacks are dropped
    (its Galerkin projection).

    >>> univariate_modes([[0, 0], [1, 0], [0, 1], [0, 2]], 1, [5.0, 2.0, 0.5]).tolist()
    [5.0, 0.0, 2.0, 0.5]
    """
    mi = np.atleast_2d(np.asarray(multi_indices, np.int64))
    x = np.asarray(coefficients, np.float64)
    out = np.zeros(mi.shape[0])
    others = np.delete(mi, variable, axis=1).sum(axis=1) if mi.shape[1] > 1 else \
        np.zeros(mi.shape[0], np.int64)
    n = mi[:, variable]
    sel = (others == 0) & (n < x.size)
    out[sel] = x[n[sel]]
    return out


def product_modes(multi_indices: ArrayLike, factors: list[tuple[int, ArrayLike]]
                  ) -> FloatArray:
    r"""(P,) chaos coefficients of a product of functions of distinct germs,
    :math:`\prod_r \sum_n x^{(r)}_n \psi_n(\xi_{j_r})` (``factors``: (j_r, x^{(r)})): the
    product of the factors' coefficients at the mode whose multi-index is
    :math:`\sum_r n_r e_{j_r}`, 0 elsewhere (degrees the basis lacks are dropped).

    >>> product_modes([[0, 0], [1, 0], [0, 1], [1, 1]], [(0, [0.0, 2.0]), (1, [3.0, 1.0])]).tolist()
    [0.0, 6.0, 0.0, 2.0]
    """
    mi = np.atleast_2d(np.asarray(multi_indices, np.int64))
    js = [int(j) for j, _ in factors]
    xs = [np.asarray(x, np.float64) for _, x in factors]
    others = np.delete(mi, js, axis=1).sum(axis=1) if mi.shape[1] > len(js) else \
        np.zeros(mi.shape[0], np.int64)
    out = np.where(others == 0, 1.0, 0.0)
    for j, x in zip(js, xs):
        n = mi[:, j]
        ok = n < x.size
        out = out * np.where(ok, x[np.minimum(n, x.size - 1)], 0.0)
    return out


def germ_polynomials(family: str, xi: ArrayLike, order: int) -> FloatArray:
    """ψ_0 … ψ_order of a germ family at ``xi``: shape ``xi.shape + (order + 1,)``."""
    from sssph.uq.chaos.basis import hermite_he, legendre_p

    return (legendre_p if family == "legendre" else hermite_he)(xi, order)


def germ_rule(family: str, points: int) -> tuple[FloatArray, FloatArray]:
    """Gauss nodes and weights (summing to 1) of a germ: Gauss–Hermite for the standard
    normal, Gauss–Legendre for the uniform on [−1, 1]."""
    if family == "legendre":
        x, w = np.polynomial.legendre.leggauss(points)
        return x, w / 2.0
    x, w = np.polynomial.hermite_e.hermegauss(points)
    return x, w / math.sqrt(2.0 * math.pi)
