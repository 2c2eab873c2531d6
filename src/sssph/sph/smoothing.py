r"""SPH smoothing kernels, chosen by name through :data:`KERNELS`.

A kernel is W(r, h) = alpha_d / h^d * f(r / h) with compact support ``support * h``.
The paper uses the cubic B-spline (its eq. 4).

Examples
--------
>>> k = get_kernel("cubic_spline")
>>> float(k.w(0.0, 1.0, dim=2))  # 15/(7 pi) * 2/3
0.4547284088339867
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["Kernel", "KERNELS", "get_kernel", "cubic_spline", "wendland_c2"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Kernel:
    """A radial smoothing kernel.

    Attributes
    ----------
    name : str
        Registry name.
    support : float
        Support radius in units of h (W = 0 for r >= support * h).
    norm : dict[int, float]
        alpha_d * h^d for d = 1, 2, 3 (the normalisation constant at h = 1).
    shape : callable
        f(q) for q = r / h (vectorised).
    dshape : callable
        f'(q).
    """

    name: str
    support: float
    norm: dict[int, float]
    shape: Callable[[FloatArray], FloatArray]
    dshape: Callable[[FloatArray], FloatArray]

    def _alpha(self, h: float, dim: int) -> float:
        if dim not in self.norm:
            raise ValueError(f"kernel {self.name!r} has no normalisation for dim={dim}; "
                             f"allowed: {sorted(self.norm)}")
        return self.norm[dim] / h**dim

    def w(self, r: ArrayLike, h: float, dim: int) -> FloatArray:
        r"""Kernel value :math:`W(r,h) = \alpha_d f(r/h)` [1/m^d]."""
        q = np.asarray(r, dtype=np.float64) / h
        return self._alpha(h, dim) * self.shape(q)

    def dwdr(self, r: ArrayLike, h: float, dim: int) -> FloatArray:
        r"""Radial derivative :math:`\partial W/\partial r = \alpha_d f'(r/h)/h` [1/m^(d+1)],
        <= 0 for a kernel that decreases with r."""
        q = np.asarray(r, dtype=np.float64) / h
        return self._alpha(h, dim) * self.dshape(q) / h


def _cubic_f(q: FloatArray) -> FloatArray:
    q = np.asarray(q, dtype=np.float64)
    return np.where(q < 1.0, 2.0 / 3.0 - q**2 + 0.5 * q**3,
                    np.where(q < 2.0, (2.0 - q) ** 3 / 6.0, 0.0))


def _cubic_df(q: FloatArray) -> FloatArray:
    q = np.asarray(q, dtype=np.float64)
    return np.where(q < 1.0, -2.0 * q + 1.5 * q**2,
                    np.where(q < 2.0, -0.5 * (2.0 - q) ** 2, 0.0))


#: Cubic B-spline, eq. (4) of the paper: alpha_1 = 1/h, alpha_2 = 15/(7 pi h^2),
#: alpha_3 = 3/(2 pi h^3); support 2h.
cubic_spline = Kernel(
    name="cubic_spline",
    support=2.0,
    norm={1: 1.0, 2: 15.0 / (7.0 * math.pi), 3: 3.0 / (2.0 * math.pi)},
    shape=_cubic_f,
    dshape=_cubic_df,
)


def _wendland_f(q: FloatArray) -> FloatArray:
    s = np.clip(1.0 - 0.5 * np.asarray(q, dtype=np.float64), 0.0, None)
    return s**4 * (2.0 * q + 1.0)


def _wendland_df(q: FloatArray) -> FloatArray:
    q = np.asarray(q, dtype=np.float64)
    s = np.clip(1.0 - 0.5 * q, 0.0, None)
    return -5.0 * q * s**3


#: Wendland C2 (2-D and 3-D form), f = (1 - q/2)^4 (2q + 1), support 2h;
#: alpha_2 = 7/(4 pi h^2), alpha_3 = 21/(16 pi h^3).
wendland_c2 = Kernel(
    name="wendland_c2",
    support=2.0,
    norm={2: 7.0 / (4.0 * math.pi), 3: 21.0 / (16.0 * math.pi)},
    shape=_wendland_f,
    dshape=_wendland_df,
)

#: Kernels by name.
KERNELS: dict[str, Kernel] = {k.name: k for k in (cubic_spline, wendland_c2)}


def get_kernel(name: str) -> Kernel:
    """The kernel registered as ``name``; an unknown name lists the valid ones."""
    try:
        return KERNELS[name]
    except KeyError:
        raise ValueError(f"unknown kernel {name!r}; allowed: {', '.join(sorted(KERNELS))}") \
            from None
