r"""Exact solutions used for verification.

:func:`hot_edge_plate` is the Fourier-series solution of the deterministic
hot-edge problem (the paper's problem 1): :math:`\partial_t T = a \nabla^2 T` on
[-Lx/2, Lx/2] x [-Ly/2, Ly/2], T = T_hot on x = -Lx/2, T = T_cold on the other three
edges, T(t=0) = T_cold. With ξ = x + Lx/2, η = y + Ly/2, u = T - T_cold and
ΔT = T_hot - T_cold,

.. math::

    u = \sum_{n\ \mathrm{odd}} \frac{4\Delta T}{n\pi} \sin\frac{n\pi\eta}{L_y}
        \frac{\sinh(k_n (L_x-\xi))}{\sinh(k_n L_x)}
      - \sum_{m\ge1}\sum_{n\ \mathrm{odd}} \frac{4\Delta T}{n\pi}\frac{2}{L_x}
        \frac{\mu_m}{k_n^2+\mu_m^2} \sin(\mu_m\xi)\sin(k_n\eta)\,
        e^{-a(\mu_m^2+k_n^2)t},

with k_n = nπ/Ly and μ_m = mπ/Lx (the second sum removes the steady part at t = 0).

:func:`heated_slab` is the 1-D solution of a slab heated through one face: heat flux q
into the slab at ξ = 0 (−k ∂u/∂ξ = q), the far face ξ = L held at the initial
temperature (``far = "dirichlet"``) or insulated (``far = "insulated"``), u(ξ, 0) = 0:

.. math::

    u_D = \frac{q}{k}\Big[(L - \xi) - \sum_{n \ge 0} \frac{2}{L\mu_n^2}
          \cos(\mu_n \xi)\, e^{-a\mu_n^2 t}\Big],\quad \mu_n = (n + \tfrac12)\pi/L,

    u_N = \frac{q}{k}\Big[\frac{a t}{L} + \frac{(L-\xi)^2}{2L} - \frac{L}{6}
          - \sum_{n \ge 1} \frac{2L}{n^2\pi^2} \cos\frac{n\pi\xi}{L}\,
          e^{-a n^2\pi^2 t / L^2}\Big].

Sums of such slabs along x and y solve plates heated through two edges whose other
edges are insulated, corners included.

Examples
--------
>>> import numpy as np
>>> T = hot_edge_plate(np.array([[0.0, 0.0]]), 1e6, (0.1, 0.1), 1.3e-5, 100.0, 20.0)
>>> round(float(T[0]), 6)   # steady centre value 20 + 80/4
40.0
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["hot_edge_plate", "heated_slab"]


def hot_edge_plate(positions: NDArray[np.float64], t: float, size: tuple[float, float],
                   diffusivity: float, t_hot: float, t_cold: float,
                   n_max: int = 4001) -> NDArray[np.float64]:
    """Temperature (N,) of the hot-edge plate at time ``t`` [s] (see module docstring).

    Parameters
    ----------
    positions : (N, 2) array [m]
    t : float
        Time [s]; ``np.inf`` gives the steady state.
    size : (Lx, Ly) [m]
    diffusivity : float
        a = k / (ρ c) [m^2/s].
    t_hot, t_cold : float
        Edge temperatures [°C] (x = -Lx/2 and the rest).
    n_max : int
        Largest Fourier index of the steady series (odd terms only).
    """
    lx, ly = size
    xi = positions[:, 0] + lx / 2
    eta = positions[:, 1] + ly / 2
    dT = t_hot - t_cold
    n = np.arange(1, n_max + 1, 2, dtype=np.float64)
    k = n * np.pi / ly
    amp = 4.0 * dT / (n * np.pi)
    # steady: sinh(k (Lx - xi)) / sinh(k Lx) in overflow-free form
    e1 = np.exp(-np.outer(xi, k))
    e2 = np.exp(-2.0 * np.outer(lx - xi, k))
    ratio = e1 * (1.0 - e2) / (1.0 - np.exp(-2.0 * k * lx))
    u = (np.sin(np.outer(eta, k)) * ratio) @ amp
    if np.isfinite(t):
        nt = n[:400]
        kt = k[:400]
        m = np.arange(1, 401, dtype=np.float64)
        mu = m * np.pi / lx
        decay = np.exp(-diffusivity * (mu[:, None] ** 2 + kt[None, :] ** 2) * t)   # (m, n)
        coef = (4.0 * dT / (nt * np.pi))[None, :] * (2.0 / lx) * mu[:, None] \
            / (kt[None, :] ** 2 + mu[:, None] ** 2) * decay
        sx = np.sin(np.outer(xi, mu))        # (N, m)
        sy = np.sin(np.outer(eta, kt))       # (N, n)
        u -= np.einsum("im,mn,in->i", sx, coef, sy)
    return t_cold + u


def heated_slab(xi: NDArray[np.float64], t: float, length: float, conductivity: float,
                diffusivity: float, heat_flux: float, far: str = "dirichlet",
                n_max: int = 2000) -> NDArray[np.float64]:
    """Temperature rise u(ξ, t) [K] of a slab heated through the face ξ = 0.

    See the module docstring for the series.

    Parameters
    ----------
    xi : array [m]
        Distance from the heated face, in [0, L].
    t : float
        Time [s] (> 0; ``np.inf`` gives the steady state of the Dirichlet case).
    length : float
        L [m].
    conductivity : float
        k [W/(m K)].
    diffusivity : float
        a = k / (ρ c) [m^2/s].
    heat_flux : float
        q [W/m^2] into the slab.
    far : {"dirichlet", "insulated"}
        The face ξ = L: held at u = 0, or insulated.
    n_max : int
        Number of series terms.

    Examples
    --------
    >>> u = heated_slab(np.array([0.0, 0.1]), np.inf, 0.1, 50.0, 1.3e-5, 1e5)
    >>> [round(float(v), 9) for v in u]      # steady: q L / k at the heated face
    [200.0, 0.0]
    """
    x = np.asarray(xi, dtype=np.float64)
    L, g = float(length), float(heat_flux) / float(conductivity)
    if far == "dirichlet":
        steady = g * (L - x)
        if not np.isfinite(t):
            return steady
        mu = (np.arange(n_max) + 0.5) * np.pi / L
        coef = 2.0 / (L * mu**2) * np.exp(-diffusivity * mu**2 * t)
        return steady - g * (np.cos(np.outer(x, mu)) @ coef)
    if far == "insulated":
        n = np.arange(1, n_max + 1, dtype=np.float64)
        mu = n * np.pi / L
        coef = 2.0 * L / (n * np.pi) ** 2 * np.exp(-diffusivity * mu**2 * t)
        return g * (diffusivity * t / L + (L - x) ** 2 / (2 * L) - L / 6
                    - np.cos(np.outer(x, mu)) @ coef)
    raise ValueError(f"unknown far face {far!r}; allowed: dirichlet, insulated")
