"""The health check of a run: the maximum principle's bounds on the temperature."""

from __future__ import annotations

import copy
import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from sssph.config import Case
from sssph.driver.checks import point_text
from sssph.driver.problem import Problem
from sssph.errors import RunError
from sssph.solvers.timestepping import get_integrator

__all__ = ["TemperatureGuard"]

FloatArray = NDArray[np.float64]


#: A random scalar's values beyond this many standard deviations of its germ are not
#: sampled (Monte Carlo clips normal draws at |ξ| <= 6.4, :data:`sssph.uq.quadrature.CLIP`).
GERM_REACH = 6.5


def _extent(value: Any) -> tuple[float, float]:
    """The range of a scalar key's values: the number itself, or a random input's range
    (gaussian: mean ± 6.5 std; uniform: mean ± √3 std; lognormal: its germ ± 6.5)."""
    from sssph.config.schema import Uncertain
    from sssph.uq.variables import RandomScalar

    if not isinstance(value, Uncertain):
        return float(value), float(value)
    x = RandomScalar("", value.mean, value.std, value.distribution)
    reach = 1.0 if value.distribution == "uniform" else GERM_REACH
    ends = x.value(np.array([-reach, reach]))
    return float(ends.min()), float(ends.max())



def wall_measures(case: Case) -> tuple[tuple[str, ...], dict[str, float], float]:
    """The boundary tables' names, each one's measure (an edge's length [m] in 2-D, a
    face's area [m²] in 3-D) and the domain's measure (area [m²] or volume [m³])."""
    d = case.domain
    labels = case.boundary_labels()
    if d.shape == "rectangle":
        box = d.box
        total = math.prod(box)
        return labels, {s: math.prod(x for j, x in enumerate(box) if j != k // 2)
                        for k, s in enumerate(labels)}, total
    geo = d.geometry()
    length = {lab: float(sum(geo.lengths[geo.piece(p)] for p in case.boundary.pieces(lab)))
              for lab in labels if lab not in ("back", "front") or d.thickness is None}
    if d.thickness is None:
        return labels, length, geo.area
    t = float(d.thickness)
    measure = {lab: x * t for lab, x in length.items()}
    measure.update({lab: geo.area for lab in labels if lab in ("back", "front")})
    return labels, measure, geo.area * t

class TemperatureGuard:
    r"""Stops a run whose mean temperature becomes non-finite or leaves the range that
    the maximum principle allows.

    Without heat sources the temperature stays within
    :math:`[\min(T_0, T_D), \max(T_0, T_D)]` (initial and Dirichlet temperatures). Edge
    fluxes add at most (i) the heat they bring in, spread over the plate,
    :math:`t \sum_s q_s^+ l_s / (\rho c\, L_x L_y)` (what an insulated plate keeps; a
    uniform volumetric source q adds :math:`t q^+ / \rho c`), plus
    (ii) the surface rise of a half-space, :math:`2 q \sqrt{t / (\pi k \rho c)}`, for the
    (at most two) heated edges that meet at a point, with a factor 1.5 on (ii); k is the
    smallest Galerkin conductivity; likewise for cooling fluxes on the lower bound. The
    check allows a slack of 5 % of the range (SPH is not exactly monotone) and one
    step's worth of flux into a row of particles, so it fires on an instability, a
    diverged solve or a ringing start, not on a physical solution.

    Parameters
    ----------
    case : Case
    problem : Problem
    dt : float
        Time step [s].
    """

    #: With a random heat capacity, the mean is U @ mean_weights of the integrated state
    #: U (the first row of its change of variables); None: column 0.
    mean_weights: FloatArray | None = None

    def __init__(self, case: Case, problem: Problem, dt: float) -> None:
        self._setup(case, problem.particles.positions, problem.particles.h,
                    problem.operator.well_posedness().minimum, dt)

    @classmethod
    def from_parts(cls, case: Case, positions: FloatArray, h: float, k_min: float,
                   dt: float) -> "TemperatureGuard":
        """The guard for particles at ``positions`` with smoothing length h and
        smallest conductivity k_min [W/(m K)] (e.g. a batch of samples)."""
        guard = cls.__new__(cls)
        guard._setup(case, positions, h, k_min, dt)
        return guard

    def with_conductivity(self, k_min: float) -> "TemperatureGuard":
        """A copy whose flux bound uses the smallest conductivity k_min."""
        guard = copy.copy(self)
        guard._rise = self._half_space_rise(k_min)
        return guard

    def _half_space_rise(self, k_min: float) -> float:
        return 2.0 / math.sqrt(math.pi * max(k_min, 1e-12) * self._rho_c)

    def _setup(self, case: Case, positions: FloatArray, h: float, k_min: float,
               dt: float) -> None:
        self.positions = positions
        self.explicit = get_integrator(case.time.integrator).explicit
        self._rho_c = rho_c = case.material.rho_c
        labels, length, area = wall_measures(case)
        temps = list(_extent(case.initial.temperature))
        heating: list[float] = []     # edge fluxes into the plate [W/m^2]
        cooling: list[float] = []     # edge fluxes out of it
        power_in = power_out = 0.0    # [W/m]
        for side in labels:
            b = case.boundary.side(side)
            if b.type == "dirichlet":
                temps.extend(_extent(b.temperature))
                continue
            if b.type == "convection":           # the ambient bounds like a wall value
                temps.extend(_extent(b.ambient_temperature))
                continue
            q_lo, q_hi = _extent(b.heat_flux or 0.0)
            if q_hi > 0:
                heating.append(q_hi)
                power_in += q_hi * length[side]
            if q_lo < 0:
                cooling.append(-q_lo)
                power_out -= q_lo * length[side]
        # a uniform source q heats (or cools) the plate by q/ρc per second at most:
        # T - t q/ρc is bounded by the maximum principle
        q_lo, q_hi = _extent(case.source.power_density)
        power_in += max(q_hi, 0.0) * area
        power_out += max(-q_lo, 0.0) * area
        # at most two edges (three faces in 3-D) meet at a point
        meet = case.domain.dim
        self.q_in = sum(sorted(heating, reverse=True)[:meet])
        self.q_out = sum(sorted(cooling, reverse=True)[:meet])
        # mean rise of an insulated plate per second [K/s]
        self._gain_in = power_in / (rho_c * area)
        self._gain_out = power_out / (rho_c * area)
        self._rise = self._half_space_rise(k_min)
        self.lo0, self.hi0 = float(min(temps)), float(max(temps))
        slack = 0.05 * (self.hi0 - self.lo0) + 1e-6 * max(1.0, abs(self.hi0), abs(self.lo0))
        jump = dt / (rho_c * h)
        self._lo_base = self.lo0 - slack - 2.0 * self.q_out * jump
        self._hi_base = self.hi0 + slack + 2.0 * self.q_in * jump

    def bounds(self, t: float) -> tuple[float, float]:
        """Allowed range of the mean temperature at time t [°C]."""
        t = max(t, 0.0)
        r = self._rise * math.sqrt(t)
        return (self._lo_base - 1.5 * self.q_out * r - self._gain_out * t,
                self._hi_base + 1.5 * self.q_in * r + self._gain_in * t)

    def check(self, step: int, t: float, T: FloatArray, full: bool = False) -> None:
        """Raise :class:`~sssph.errors.RunError` if the mean (column 0 of T, or every
        column with ``full``) is not finite or is out of bounds."""
        w = self.mean_weights
        mean = T[:, 0] if w is None else T[:, :w.size] @ w
        lo, hi = self.bounds(t)
        if not (float(mean.min()) >= lo and float(mean.max()) <= hi):
            i = self._worst(mean, lo, hi)
            self._fail(f"the mean temperature left the physical range at step {step}",
                       t, i, float(mean[i]), lo, hi)
        if full:
            bad = ~np.isfinite(T).all(axis=1)
            if bad.any():
                self._fail(f"a chaos coefficient left the physical range at step {step}",
                           t, int(np.argmax(bad)), float("nan"), lo, hi)

    def check_samples(self, t: float, values: FloatArray) -> None:
        """Raise :class:`~sssph.errors.RunError` if any sample (column of the (N, S)
        temperatures at time t) is non-finite or out of bounds."""
        lo, hi = self.bounds(t)
        if float(values.min()) >= lo and float(values.max()) <= hi:
            return
        i, j = np.unravel_index(self._worst(values, lo, hi), values.shape)
        self._fail(f"sample {j} of the batch left the physical range", t, int(i),
                   float(values[i, j]), lo, hi)

    @staticmethod
    def _worst(values: FloatArray, lo: float, hi: float) -> int:
        """Flat index of the value furthest outside [lo, hi] (a non-finite one first)."""
        off = np.where(np.isfinite(values), np.maximum(values - hi, lo - values), np.inf)
        return int(np.argmax(off))

    def _fail(self, what: str, t: float, i: int, value: float, lo: float, hi: float) -> None:
        if self.explicit:
            hint = ("most likely the explicit step is unstable: lower time.courant or "
                    "time.dt, or use time.integrator = \"crank-nicolson\"")
        else:
            hint = ("most likely the implicit solution rings after a jump (raise "
                    "time.startup_steps or lower time.dt) or the solve diverged; "
                    "time.integrator = \"backward-euler\" does not ring")
        raise RunError(f"{what} (t = {t:.6g} s): particle {i} ({point_text(self.positions[i])}"
                       f") has {value:.6g} °C, outside [{lo:.6g}, {hi:.6g}] °C "
                       f"(maximum principle); {hint}")
