r"""The polynomial-chaos surrogate of a finished run, from its results alone.

A Galerkin run's ``results.nc`` holds the whole expansion

.. math::

    T(x_i, t, \xi) = \sum_{\alpha} T_\alpha(x_i, t)\, \Psi_\alpha(\xi), \qquad
    \Psi_\alpha(\xi) = \prod_{m=1}^{M} \mathrm{He}_{\alpha_m}(\xi_m),

with ``coefficients(time, particle, mode)`` the :math:`T_\alpha`, ``multi_index(mode,
kl)`` the :math:`\alpha` and independent standard normal germs :math:`\xi_m` (the KL
variables). :class:`Surrogate` evaluates it at any germ values, samples it, gives its
moments and quantiles, and converts it to a chaospy polynomial, without the case's
particles or operators being rebuilt.

Examples
--------
>>> import numpy as np, sssph
>>> res = sssph.run("paper-dirichlet", ["domain.resolution=12", "time.end=15"],
...                 progress=False)
>>> sur = res.surrogate
>>> sur.variables
('xi_1', 'xi_2', 'xi_3', 'xi_4', 'xi_5')
>>> t = sur.evaluate(np.zeros((1, 5)), time=15.0)       # the run at the mean input
>>> t.dims
('sample', 'particle')
>>> bool(np.allclose(sur.mean(time=15.0), res.mean.sel(time=15.0)))
True
"""

from __future__ import annotations

import os
from typing import TYPE_CHECKING, Any

import numpy as np
import xarray as xr

from sssph._typing import FloatArray, IntArray
from sssph.errors import SssphError
from sssph.output.modes import basis_of
from sssph.uq.statistics import moments, surrogate_quantiles

if TYPE_CHECKING:
    import numpoly

__all__ = ["Surrogate", "SurrogateError"]


class SurrogateError(SssphError):
    """A results file or dataset that holds no usable chaos expansion, or bad input to
    a :class:`Surrogate` method."""


class Surrogate:
    r"""The chaos expansion of a run's temperature, :math:`T(x_i, t, \xi)`.

    Build it with :meth:`open` (a ``results.nc``), :meth:`from_dataset` or
    :attr:`sssph.Result.surrogate`.

    Attributes
    ----------
    dataset : xarray.Dataset
        The results it was read from (the coefficients are read per time, on demand).
    multi_index : (P, M) int array
        :math:`\alpha` of each chaos term.
    norms : (P,) float array
        :math:`E[\Psi_\alpha^2] = \prod_m \alpha_m!`.
    variables : tuple of str
        The germ names, ``xi_1`` … ``xi_M`` (the KL variables, in the order of ``kl``).
    times : (T,) float array
        The output times [s].
    positions : (N, d) float array
        The particle positions [m].
    """

    def __init__(self, dataset: xr.Dataset) -> None:
        if "coefficients" not in dataset or "multi_index" not in dataset:
            method = dataset.attrs.get("method", "?")
            raise SurrogateError(f"these results hold no chaos coefficients (method "
                                 f"{method}); a surrogate needs a galerkin run")
        self.dataset = dataset
        self._basis = basis_of(dataset)
        mi = self._basis.multi_indices
        self.multi_index: IntArray = self._basis.multi_indices
        self.norms: FloatArray = self._basis.norms
        if "variable" in dataset.coords and dataset.sizes.get("variable", 0) == mi.shape[1]:
            names = [str(v) for v in dataset["variable"].values]
            self.variables: tuple[str, ...] = tuple(
                f"xi_{n[2:]}" if n.startswith("kl") and n[2:].isdigit() else n for n in names)
        else:
            kl = dataset["kl"].values if "kl" in dataset.coords else np.arange(1, mi.shape[1] + 1)
            self.variables = tuple(f"xi_{int(k)}" for k in kl)
        self.times: FloatArray = np.asarray(dataset["time"].values, np.float64)
        self.positions: FloatArray = np.asarray(dataset["position"].values, np.float64)

    # ------------------------------------------------------------------ construction
    @classmethod
    def open(cls, path: str | os.PathLike[str]) -> Surrogate:
        """The surrogate of the results file ``path`` (a run directory is accepted for
        its ``results.nc``)."""
        p = os.fspath(path)
        if os.path.isdir(p):
            p = os.path.join(p, "results.nc")
        if not os.path.isfile(p):
            raise SurrogateError(f"no results file at {p}")
        try:
            ds = xr.open_dataset(p)
        except (OSError, ValueError) as exc:
            raise SurrogateError(f"{p} is not a results file sssph can read ({exc})") from None
        return cls(ds)

    @classmethod
    def from_dataset(cls, dataset: xr.Dataset) -> Surrogate:
        """The surrogate of a results dataset (:attr:`sssph.Result.dataset`)."""
        return cls(dataset)

    # ------------------------------------------------------------------ description
    @property
    def dim(self) -> int:
        """M, the number of germs."""
        return int(self.multi_index.shape[1])

    @property
    def size(self) -> int:
        """P, the number of chaos terms."""
        return int(self.multi_index.shape[0])

    @property
    def families(self) -> tuple[str, ...]:
        """The polynomial family of each germ: ``"hermite"`` (a standard normal germ)
        or ``"legendre"`` (a germ uniform on [−1, 1])."""
        return self._basis.family

    @property
    def distributions(self) -> tuple[Any, ...]:
        """The germs' own laws, the ones :meth:`evaluate` expects, as frozen
        :mod:`scipy.stats` distributions (one per variable, independent): N(0, 1) for a
        Hermite germ, U(−1, 1) for a Legendre one."""
        from scipy import stats

        return tuple(stats.uniform(-1.0, 2.0) if f == "legendre" else stats.norm(0.0, 1.0)
                     for f in self.families)

    def _time_index(self, time: float | None) -> slice | int:
        if time is None:
            return slice(None)
        hit = np.flatnonzero(np.isclose(self.times, float(time), rtol=1e-12, atol=1e-12))
        if hit.size == 0:
            raise SurrogateError(f"time {time:g} s is not an output time; the results "
                                 f"have {', '.join(f'{t:g}' for t in self.times)} s")
        return int(hit[0])

    def coefficients(self, time: float | None = None) -> FloatArray:
        """The chaos coefficients T_α [°C]: (particle, mode) at ``time``, or (time,
        particle, mode) for all output times."""
        return np.asarray(self.dataset["coefficients"][self._time_index(time)].values,
                          np.float64)

    def _xi(self, xi: Any) -> FloatArray:
        x = np.asarray(xi, np.float64)
        if x.ndim == 1 and x.size == self.dim:
            x = x.reshape(1, -1)
        if x.ndim != 2 or x.shape[1] != self.dim:
            raise SurrogateError(f"xi must have shape (n, {self.dim}) (one column per "
                                 f"variable: {', '.join(self.variables)}), got "
                                 f"{np.shape(xi)}")
        if not np.isfinite(x).all():
            raise SurrogateError("xi must be finite")
        return x

    def _wrap(self, values: FloatArray, time: float | None, name: str,
              extra: tuple[str, ...] = (), coords: dict[str, Any] | None = None
              ) -> xr.DataArray:
        dims = extra + (("particle",) if time is not None else ("time", "particle"))
        c: dict[str, Any] = {"particle": self.dataset["particle"].values}
        if time is None:
            c["time"] = self.times
        c.update(coords or {})
        return xr.DataArray(values, dims=dims, coords=c, name=name,
                            attrs={"units": "degC"})

    # ------------------------------------------------------------------ evaluation
    def evaluate(self, xi: Any, time: float | None = None) -> xr.DataArray:
        r"""The temperature of every particle at the germ values ``xi`` (n, M):
        :math:`T(x_i, t, \xi_s) = \sum_\alpha T_\alpha(x_i, t) \Psi_\alpha(\xi_s)`.

        Returns (sample, particle) at ``time``, or (sample, time, particle) [°C].
        """
        x = self._xi(xi)
        psi = self._basis.evaluate(x)                     # (n, P)
        c = self.coefficients(time)
        values = np.einsum("...ip,sp->s...i", c, psi)
        return self._wrap(values, time, "temperature", ("sample",))

    def sample(self, n: int, seed: int = 0, time: float | None = None
               ) -> tuple[FloatArray, xr.DataArray]:
        """``n`` seeded draws of the germs ξ (standard normal for Hermite variables,
        uniform on [−1, 1] for Legendre ones: :meth:`ChaosBasis.from_normal` of
        :func:`numpy.random.default_rng` normal draws) and the surrogate's temperatures
        there (:meth:`evaluate`)."""
        if int(n) < 1:
            raise SurrogateError(f"n must be at least 1, got {n}")
        xi = self._draw(int(n), seed)
        return xi, self.evaluate(xi, time)

    def draw(self, n: int, seed: int = 0) -> FloatArray:
        """``n`` seeded germ values (n, M), as :meth:`sample` draws them."""
        return self._draw(int(n), seed)

    def _draw(self, n: int, seed: int) -> FloatArray:
        z = np.random.default_rng(seed).standard_normal((n, self.dim))
        return self._basis.from_normal(z)

    def mean(self, time: float | None = None) -> xr.DataArray:
        """E[T] = T_0 [°C] per particle (at ``time``, or over time)."""
        m, _ = moments(self.coefficients(time), self.norms)
        return self._wrap(m, time, "mean")

    def std(self, time: float | None = None) -> xr.DataArray:
        r"""Standard deviation :math:`\sqrt{\sum_{\alpha \ne 0} T_\alpha^2 \alpha!}` [°C]."""
        _, s = moments(self.coefficients(time), self.norms)
        return self._wrap(s, time, "std")

    def quantile(self, q: float | Any, time: float | None = None, samples: int = 20000,
                 seed: int = 12345) -> xr.DataArray:
        """Quantiles at the levels ``q`` per particle, from ``samples`` seeded draws of
        the surrogate (:func:`~sssph.uq.statistics.surrogate_quantiles`): (particle,
        quantile) at ``time`` or (time, particle, quantile) [°C]."""
        levels = np.atleast_1d(np.asarray(q, np.float64))
        if levels.ndim != 1 or not ((levels >= 0) & (levels <= 1)).all():
            raise SurrogateError(f"quantile levels must lie in [0, 1], got {q}")
        if int(samples) < 2:
            raise SurrogateError(f"samples must be at least 2, got {samples}")
        xi = self._draw(int(samples), seed)
        vals, _ = surrogate_quantiles(self.coefficients(time), self._basis.evaluate(xi),
                                      levels)
        dims = ("particle", "q") if time is not None else ("time", "particle", "q")
        coords: dict[str, Any] = {"particle": self.dataset["particle"].values, "q": levels}
        if time is None:
            coords["time"] = self.times
        return xr.DataArray(vals, dims=dims, coords=coords, name="quantile",
                            attrs={"units": "degC", "samples": int(samples),
                                   "seed": int(seed)})

    # ------------------------------------------------------------------ chaospy
    def to_chaospy(self, time: float, particles: Any = None) -> tuple[numpoly.ndpoly, Any]:
        r"""The expansion at ``time`` as a chaospy polynomial and its distribution.

        Returns ``(poly, dist)``: ``poly`` a :class:`numpoly.ndpoly` of shape (n,) in the
        variables q0 … q{M-1} (one polynomial per particle of ``particles``, default all),
        built from the families' own recurrences (Hermite
        :math:`\mathrm{He}_{k+1} = q\,\mathrm{He}_k - k\,\mathrm{He}_{k-1}`, Legendre
        :math:`(k+1) P_{k+1} = (2k+1)\, q\, P_k - k P_{k-1}`), and ``dist`` the joint law
        of the germs (:attr:`distributions`: ``chaospy.Normal(0, 1)`` or
        ``chaospy.Uniform(-1, 1)`` each, independent); so ``chaospy.E(poly, dist)`` is
        the mean, ``chaospy.Std(poly, dist)`` the std and ``poly(*xi.T)`` equals
        :meth:`evaluate`.
        """
        import chaospy

        c = self.coefficients(time)
        if particles is not None:
            c = c[np.asarray(particles)]
        q = chaospy.variable(self.dim) if self.dim > 1 else [chaospy.variable(1)]
        order = int(self.multi_index.max(initial=0))
        he: list[list[Any]] = []
        for m, family in enumerate(self.families):
            h = [1 + 0 * q[m], q[m]]
            for k in range(1, order):
                if family == "legendre":
                    h.append(((2 * k + 1) * q[m] * h[k] - k * h[k - 1]) / (k + 1))
                else:
                    h.append(q[m] * h[k] - k * h[k - 1])
            he.append(h[: order + 1])
        terms = []
        for row in self.multi_index:
            term = 1 + 0 * q[0] if self.dim else chaospy.polynomial(1.0)
            for m, a in enumerate(row):
                if a:
                    term = term * he[m][int(a)]
            terms.append(term)
        basis = chaospy.polynomial(terms)                      # (P,)
        poly = chaospy.sum(basis[None, :] * c, axis=-1)       # (n,)
        laws = [chaospy.Uniform(-1, 1) if f == "legendre" else chaospy.Normal(0, 1)
                for f in self.families] or [chaospy.Normal(0, 1)]
        return poly, chaospy.J(*laws)
