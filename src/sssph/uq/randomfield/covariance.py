r"""Covariance functions of the random conductivity field.

Every covariance here is stationary and anisotropic through per-axis correlation
lengths :math:`b_d`; distances are measured in the scaled coordinates
:math:`\tilde x_d = x_d / b_d`. The variance :math:`C_0 = \sigma^2` multiplies a
correlation function :math:`\rho` with :math:`\rho(0) = 1`:

.. math:: C(x_1, x_2) = C_0\, \rho(x_1 - x_2).

Registered families (:data:`COVARIANCES`):

``exponential``
    the paper's separable kernel, eq. (8):
    :math:`\rho = \exp(-\sum_d |\Delta x_d| / b_d)`.
``squared_exponential``
    :math:`\rho = \exp(-\sum_d (\Delta x_d / b_d)^2)` (no factor ½: ``b`` is the
    distance at which the correlation drops to :math:`e^{-1}` along an axis).
``matern``
    :math:`r = \sqrt{\sum_d (\Delta x_d / b_d)^2}`;
    :math:`\nu = 3/2`: :math:`\rho = (1 + \sqrt3 r)\, e^{-\sqrt3 r}`;
    :math:`\nu = 5/2`: :math:`\rho = (1 + \sqrt5 r + 5 r^2/3)\, e^{-\sqrt5 r}`.

All three are positive semidefinite in any dimension (the exponential one as a
product of 1-D exponential kernels).

Examples
--------
>>> import numpy as np
>>> cov = make_covariance("exponential", std=2.0, correlation_length=(0.1, 0.2))
>>> cov.variance
4.0
>>> x = np.array([[0.0, 0.0], [0.1, 0.2]])
>>> np.round(cov(x, x), 6)
array([[4.      , 0.541341],
       [0.541341, 4.      ]])
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "Covariance",
    "COVARIANCES",
    "MATERN_NU",
    "make_covariance",
]

FloatArray = NDArray[np.float64]

#: Matérn smoothness values with a closed form implemented here.
MATERN_NU: tuple[float, ...] = (1.5, 2.5)


def _exponential(xs1: FloatArray, xs2: FloatArray, nu: float) -> FloatArray:
    """exp(-sum_d |dx_d|) of scaled coordinates, (n, m)."""
    from scipy.spatial.distance import cdist

    out = cdist(xs1, xs2, "cityblock")
    np.negative(out, out=out)
    return np.exp(out, out=out)


def _squared_exponential(xs1: FloatArray, xs2: FloatArray, nu: float) -> FloatArray:
    """exp(-sum_d dx_d^2) of scaled coordinates, (n, m)."""
    from scipy.spatial.distance import cdist

    out = cdist(xs1, xs2, "sqeuclidean")
    np.negative(out, out=out)
    return np.exp(out, out=out)


def _matern(xs1: FloatArray, xs2: FloatArray, nu: float) -> FloatArray:
    """Matérn correlation of scaled Euclidean distance r, nu in {3/2, 5/2}, (n, m)."""
    from scipy.spatial.distance import cdist

    r = cdist(xs1, xs2, "euclidean")
    if nu == 1.5:
        r *= np.sqrt(3.0)
        poly = 1.0 + r
    elif nu == 2.5:
        r *= np.sqrt(5.0)
        poly = 1.0 + r + r * r / 3.0
    else:  # pragma: no cover - guarded by make_covariance
        raise ValueError(f"Matérn nu must be one of {MATERN_NU}, got {nu!r}")
    np.negative(r, out=r)
    np.exp(r, out=r)
    r *= poly
    return r


#: Correlation functions by name. Each takes scaled coordinates ``x / b`` of
#: shapes (n, d) and (m, d) and the Matérn smoothness ``nu`` (ignored by the
#: others) and returns the (n, m) correlation matrix.
COVARIANCES: dict[str, Callable[[FloatArray, FloatArray, float], FloatArray]] = {
    "exponential": _exponential,
    "squared_exponential": _squared_exponential,
    "matern": _matern,
}


@dataclass(frozen=True)
class Covariance:
    r"""A stationary anisotropic covariance :math:`C(x_1, x_2) = C_0 \rho(x_1 - x_2)`.

    Attributes
    ----------
    name : str
        Registry name (a key of :data:`COVARIANCES`).
    std : float
        Standard deviation :math:`\sigma` of the field [field units, e.g. W/(m K)].
    correlation_length : tuple of float
        :math:`(b_1, \dots, b_d)` [m], one per spatial dimension, all > 0.
    nu : float
        Matérn smoothness (used only by ``matern``).

    Calling the object with positions ``x1`` (n, d) and ``x2`` (m, d) [m] returns the
    (n, m) covariance matrix [field units²].
    """

    name: str
    std: float
    correlation_length: tuple[float, ...]
    nu: float = 1.5

    @property
    def variance(self) -> float:
        """:math:`C_0 = \\sigma^2`, the point variance C(x, x)."""
        return float(self.std) ** 2

    @property
    def dim(self) -> int:
        """Spatial dimension d (the number of correlation lengths)."""
        return len(self.correlation_length)

    def _scaled(self, x: ArrayLike) -> FloatArray:
        arr = np.asarray(x, dtype=np.float64)
        if arr.ndim == 1 and self.dim == 1:
            arr = arr[:, None]
        if arr.ndim != 2 or arr.shape[1] != self.dim:
            raise ValueError(f"positions must have shape (n, {self.dim}), got {arr.shape}")
        return arr / np.asarray(self.correlation_length, dtype=np.float64)

    def correlation(self, x1: ArrayLike, x2: ArrayLike) -> FloatArray:
        r"""Correlation matrix :math:`\rho(x_{1,i} - x_{2,j})`, shape (n, m), in [0, 1]."""
        return COVARIANCES[self.name](self._scaled(x1), self._scaled(x2), self.nu)

    def __call__(self, x1: ArrayLike, x2: ArrayLike) -> FloatArray:
        r"""Covariance matrix :math:`C_0 \rho(x_{1,i} - x_{2,j})`, shape (n, m)."""
        out = self.correlation(x1, x2)
        out *= self.variance
        return out


def make_covariance(name: str, std: float, correlation_length: Sequence[float],
                    nu: float = 1.5) -> Covariance:
    """Build a registered covariance.

    Parameters
    ----------
    name : str
        One of :data:`COVARIANCES` (``exponential``, ``squared_exponential``, ``matern``).
    std : float
        Standard deviation (>= 0); the variance is ``std**2``.
    correlation_length : sequence of float
        One positive length per spatial dimension (1, 2 or 3 of them) [m].
    nu : float
        Matérn smoothness, one of :data:`MATERN_NU` (only checked for ``matern``).

    Raises
    ------
    ValueError
        For an unknown name (the message lists the valid ones), a bad length or nu.

    Examples
    --------
    >>> cov = make_covariance("matern", 1.0, [0.5], nu=2.5)
    >>> float(cov([[0.0]], [[0.0]])[0, 0])
    1.0
    >>> make_covariance("gaussian", 1.0, [0.5])
    Traceback (most recent call last):
    ...
    ValueError: unknown covariance 'gaussian'; valid names: exponential, matern, squared_exponential
    """
    if name not in COVARIANCES:
        raise ValueError(f"unknown covariance {name!r}; valid names: "
                         f"{', '.join(sorted(COVARIANCES))}")
    lengths = tuple(float(b) for b in np.atleast_1d(np.asarray(correlation_length, float)))
    if not 1 <= len(lengths) <= 3:
        raise ValueError(f"need 1 to 3 correlation lengths (one per dimension), got "
                         f"{len(lengths)}")
    if not all(np.isfinite(b) and b > 0 for b in lengths):
        raise ValueError(f"correlation lengths must be positive and finite, got {lengths}")
    if not (np.isfinite(std) and std >= 0):
        raise ValueError(f"std must be finite and >= 0, got {std!r}")
    if name == "matern" and float(nu) not in MATERN_NU:
        raise ValueError(f"Matérn nu must be one of {', '.join(map(str, MATERN_NU))}, "
                         f"got {nu!r}")
    return Covariance(name, float(std), lengths, float(nu))
