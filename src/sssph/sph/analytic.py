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

:func:`hot_face_box` is the 3-D hot-edge problem: the box [-Lx/2, Lx/2] x [-Ly/2, Ly/2]
x [-Lz/2, Lz/2] with T = T_hot on the face x = -Lx/2, T_cold on the five others and
T(t=0) = T_cold. With ζ = z + Lz/2, l_p = pπ/Lz and γ_np² = k_n² + l_p²,

.. math::

    u = \sum_{n,p\ \mathrm{odd}} \frac{16\Delta T}{n p \pi^2}
        \sin(k_n\eta)\sin(l_p\zeta)\Big[\frac{\sinh(\gamma_{np}(L_x-\xi))}
        {\sinh(\gamma_{np} L_x)} - \sum_{m\ge1} \frac{2}{L_x}
        \frac{\mu_m}{\gamma_{np}^2+\mu_m^2} \sin(\mu_m\xi)\,
        e^{-a(\mu_m^2+\gamma_{np}^2)t}\Big].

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

__all__ = ["hot_edge_plate", "heated_slab", "hot_face_box"]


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


def hot_face_box(positions: NDArray[np.float64], t: float, size: tuple[float, float, float],
                 diffusivity: float, t_hot: float, t_cold: float,
                 tolerance: float = 1e-13) -> NDArray[np.float64]:
    r"""Temperature (N,) of the hot-face box at time ``t`` [s] (see the module docstring).

    Every series is cut where its terms fall below ``tolerance`` × ΔT: the steady
    sinh terms decay as :math:`e^{-\gamma_{np}\xi}` (a point at ξ > 0 needs
    :math:`\gamma < -\ln(\mathrm{tol})/\xi`), the transient ones as
    :math:`e^{-a(\mu^2+\gamma^2)t}`. Points of equal ξ are summed together, so a
    lattice costs one (n, p) matrix product per layer.

    Parameters
    ----------
    positions : (N, 3) array [m], strictly inside the box along x
    t : float
        Time [s] > 0; ``np.inf`` gives the steady state.
    size : (Lx, Ly, Lz) [m]
    diffusivity : float
        a = k / (ρ c) [m^2/s].
    t_hot, t_cold : float
        Face temperatures [°C] (x = -Lx/2 and the rest).

    Examples
    --------
    >>> T = hot_face_box(np.array([[0.0, 0.0, 0.0]]), np.inf, (0.1, 0.1, 0.1), 1.3e-5,
    ...                  100.0, 40.0)
    >>> round(float(T[0]), 6)   # steady centre of a cube: the mean of the six faces
    50.0
    """
    pos = np.asarray(positions, dtype=np.float64)
    lx, ly, lz = (float(v) for v in size)
    xi = pos[:, 0] + lx / 2
    eta = pos[:, 1] + ly / 2
    zeta = pos[:, 2] + lz / 2
    if np.any(xi <= 0) or np.any(xi >= lx):
        raise ValueError("hot_face_box needs points strictly inside the box along x")
    dT = t_hot - t_cold
    cut = -np.log(tolerance)
    u = np.zeros(pos.shape[0])
    keys, groups = np.unique(np.round(xi / lx, 12), return_inverse=True)
    for g in range(keys.size):
        rows = np.flatnonzero(groups == g)
        x = float(xi[rows].mean())
        # the odd n, p with gamma < cut / x (the steady terms), and the transient's
        gmax = cut / x
        n = np.arange(1, int(gmax * ly / np.pi) + 2, 2, dtype=np.float64)
        p = np.arange(1, int(gmax * lz / np.pi) + 2, 2, dtype=np.float64)
        k, lp = n * np.pi / ly, p * np.pi / lz
        gam = np.sqrt(k[:, None] ** 2 + lp[None, :] ** 2)
        amp = 16.0 * dT / (np.pi ** 2 * n[:, None] * p[None, :])
        ratio = np.exp(-gam * x) * (1.0 - np.exp(-2.0 * gam * (lx - x))) \
            / (1.0 - np.exp(-2.0 * gam * lx))
        coef = np.where(gam < gmax, amp * ratio, 0.0)
        if np.isfinite(t):
            mmax = int(np.sqrt(cut / (diffusivity * t)) * lx / np.pi) + 1
            mu = np.arange(1, mmax + 1, dtype=np.float64) * np.pi / lx
            decay = np.exp(-diffusivity * (mu[:, None, None] ** 2 + gam[None] ** 2) * t)
            trans = (2.0 / lx) * mu[:, None, None] / (gam[None] ** 2 + mu[:, None, None] ** 2) \
                * decay * np.sin(mu * x)[:, None, None]
            coef = coef - amp * trans.sum(axis=0)
        sy = np.sin(np.outer(eta[rows], k))
        sz = np.sin(np.outer(zeta[rows], lp))
        u[rows] = np.einsum("in,np,ip->i", sy, coef, sz)
    return t_cold + u
