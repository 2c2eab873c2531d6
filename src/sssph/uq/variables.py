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

__all__ = ["RandomScalar", "RandomVariable", "FAMILY_OF", "univariate_modes"]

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
