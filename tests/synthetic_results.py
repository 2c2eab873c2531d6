"""Synthetic result datasets shared by the output tests (test_io, test_plots)."""

from __future__ import annotations

import itertools
import math

import numpy as np
import xarray as xr
from scipy import special

LX, LY = 0.1, 0.075
TIMES = (0.0, 15.0, 30.0, 45.0, 60.0)
CASE_TOML = 'name = "synthetic"\n\n[domain]\nsize = [0.1, 0.075]\nresolution = 20\n'


def _multi_indices(n_kl: int, order: int) -> np.ndarray:
    """Total-degree multi-indices in graded reverse-lexicographic order, shape (P, M)."""
    alphas = [a for a in itertools.product(range(order + 1), repeat=n_kl) if sum(a) <= order]
    alphas.sort(key=lambda a: (sum(a), tuple(-v for v in a)))
    return np.array(alphas, dtype=np.int64).reshape(len(alphas), n_kl)


def _cloud(kind: str, seed: int) -> tuple[np.ndarray, np.ndarray]:
    if kind == "lattice":
        nx, ny = 20, 15
        dx = LX / nx
        xs = (np.arange(nx) + 0.5) * dx - LX / 2
        ys = (np.arange(ny) + 0.5) * dx - LY / 2
        x, y = np.meshgrid(xs, ys)
        return np.column_stack([x.ravel(), y.ravel()]), np.full(nx * ny, dx * dx)
    if kind in ("fin", "tall"):  # a 60 x 5 mm fin (or the same stood upright), dx = 1.25 mm
        dx, n_long, n_short = 0.00125, 48, 4
        long = (np.arange(n_long) + 0.5) * dx - n_long * dx / 2
        short = (np.arange(n_short) + 0.5) * dx - n_short * dx / 2
        a, b = np.meshgrid(long, short)
        pts = np.column_stack([a.ravel(), b.ravel()])
        return (pts if kind == "fin" else pts[:, ::-1]), np.full(pts.shape[0], dx * dx)
    if kind == "disk":  # jittered lattice clipped to a disk, in random order
        rng = np.random.default_rng(seed)
        radius, dx = 0.05, 0.005
        axis = np.arange(-radius + dx / 2, radius, dx)
        x, y = (a.ravel() for a in np.meshgrid(axis, axis))
        pts = np.column_stack([x, y]) + rng.uniform(-0.3 * dx, 0.3 * dx, size=(x.size, 2))
        pts = rng.permutation(pts[np.hypot(pts[:, 0], pts[:, 1]) < radius])
        return pts, np.full(len(pts), np.pi * radius**2 / len(pts))
    raise ValueError(kind)


def make_results(
    cloud: str = "lattice",
    n_kl: int = 4,
    order: int = 2,
    times: tuple[float, ...] = TIMES,
    optional: bool = True,
    seed: int = 0,
) -> xr.Dataset:
    """Analytic stand-in for a solver result with the public Dataset layout.

    P = 15 modes for M = 4, order 2; all chaos coefficients vanish at t = 0 (so std = 0
    and the Sobol indices are NaN there). ``n_kl=0`` gives a deterministic run.
    """
    pos, vol = _cloud(cloud, seed)
    x, y = pos[:, 0], pos[:, 1]
    n = len(x)
    t = np.asarray(times, dtype=float)
    growth = 1.0 - np.exp(-t / 20.0)  # (time,)
    multi = _multi_indices(n_kl, order)
    n_modes = multi.shape[0]
    degree = multi.sum(axis=1)
    norm = np.prod([[math.factorial(int(a)) for a in row] for row in multi], axis=1).astype(float)
    norm = norm.reshape(n_modes)
    coeff = np.zeros((len(t), n, n_modes))
    coeff[:, :, 0] = 20.0 + 80.0 * growth[:, None] * (0.5 - x / LX)[None, :]
    for beta in range(1, n_modes):
        shape = np.sin(np.pi * (beta + 1) * (x / LX + 0.5)) * np.cos(np.pi * degree[beta] * y / LY)
        coeff[:, :, beta] = growth[:, None] * (6.0 / beta) * shape[None, :]
    weighted = coeff[:, :, 1:] ** 2 * norm[1:]
    variance = weighted.sum(axis=2)
    mean = coeff[:, :, 0]
    std = np.sqrt(variance)
    kl = np.arange(1, n_kl + 1)
    eigen = 0.5 ** np.arange(n_kl)
    kl_terms = np.sqrt(eigen)[None, :] * np.cos(np.pi * kl[None, :] * (x[:, None] / LX + 0.5)) * 0.1
    ds = xr.Dataset(
        {
            "position": (("particle", "dim"), pos, {"units": "m", "long_name": "particle position"}),
            "volume": ("particle", vol, {"units": "m^2", "long_name": "particle volume"}),
            "coefficients": (("time", "particle", "mode"), coeff,
                             {"units": "degC", "long_name": "chaos coefficients"}),
            "mean": (("time", "particle"), mean, {"units": "degC", "long_name": "mean temperature"}),
            "std": (("time", "particle"), std,
                    {"units": "degC", "long_name": "standard deviation of temperature"}),
            "multi_index": (("mode", "kl"), multi, {"long_name": "chaos multi-indices"}),
            "mode_norm": ("mode", norm, {"long_name": "E[Psi^2]"}),
            "mode_degree": ("mode", degree, {"long_name": "total degree"}),
            "kl_eigenvalues": ("kl", eigen, {"units": "W2/(m2 K2)", "long_name": "KL eigenvalues"}),
            "kl_terms": (("particle", "kl"), kl_terms, {"units": "W/(m K)", "long_name": "KL terms"}),
            "conductivity_mean": ("particle", 1.0 + 0.2 * x / LX,
                                  {"units": "W/(m K)", "long_name": "mean conductivity"}),
            "conductivity_std": ("particle", np.sqrt((kl_terms**2).sum(axis=1)),
                                 {"units": "W/(m K)", "long_name": "conductivity std"}),
        },
        coords={
            "time": ("time", t, {"units": "s", "long_name": "time"}),
            "particle": np.arange(n),
            "dim": ["x", "y"],
            "mode": np.arange(n_modes),
            "kl": kl,
        },
        attrs={
            "case": CASE_TOML, "case_name": "synthetic", "sssph_version": "0.1.0",
            "method": "galerkin", "integrator": "predictor-corrector", "dt": 0.25,
            "n_steps": 240, "wall_time_s": 1.5, "kl_captured_fraction": 0.93,
            "stochastic": n_kl > 0, "seed": None,
        },
    )
    if optional and n_kl > 0:
        first = np.full((len(t), n, n_kl), np.nan)
        total = np.full((len(t), n, n_kl), np.nan)
        positive = variance > 0
        for m in range(n_kl):
            only_m = (multi[1:, m] > 0) & (multi[1:].sum(axis=1) == multi[1:, m])
            has_m = multi[1:, m] > 0
            first[..., m][positive] = weighted[..., only_m].sum(axis=2)[positive] / variance[positive]
            total[..., m][positive] = weighted[..., has_m].sum(axis=2)[positive] / variance[positive]
        sd = np.where(std > 0, std, 1.0)
        prob = np.where(std > 0, 0.5 * special.erfc((50.0 - mean) / (sd * np.sqrt(2))), (mean > 50.0) * 1.0)
        ds["sobol_first"] = (("time", "particle", "kl"), first, {"units": "1", "long_name": "first-order Sobol index"})
        ds["sobol_total"] = (("time", "particle", "kl"), total, {"units": "1", "long_name": "total Sobol index"})
        ds["exceedance"] = (("time", "particle"), prob, {
            "units": "1", "long_name": "probability that T > 50 degC",
            "threshold": 50.0, "samples": 20000, "standard_error": 0.0035})
        ds["cg_iterations"] = ("step", np.arange(240) % 7 + 3, {"long_name": "CG iterations per step"})
    return ds
