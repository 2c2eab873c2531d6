r"""The stochastic Galerkin conduction operator on fixed particles.

With the conductivity :math:`k(x,\xi) = \sum_{k=0}^{M} \kappa_k(x)\,\xi_k` (ξ_0 = 1,
κ_0 the mean, κ_m = √λ_m φ_m the KL terms) and the temperature
:math:`T = \sum_\alpha T_\alpha \Psi_\alpha(\xi)`, projecting the SPH conduction
equation onto Ψ_β gives (DESIGN.md, "The problem in one line")

.. math::

    \rho c\, E[\Psi_\beta^2]\, \frac{dT_{i\beta}}{dt}
    = \sum_{k=0}^{M} \sum_\alpha c_{k\alpha\beta} (L_k T_\alpha)_i + s_{i\beta},
    \qquad c_{k\alpha\beta} = E[\xi_k \Psi_\alpha \Psi_\beta],

with :math:`(L_k T)_i = \sum_p w_p \kappa_{k,p} (s_p T_{j_p} - T_i)` over the pairs of
a :class:`~sssph.sph.conduction.ConductionPattern`. The operator is applied to an (N, P)
state in one pass over the pairs, for all modes at once (DESIGN.md, "Performance
shape"): with the per-particle Galerkin conductivity :math:`K_i = \sum_k \kappa_{k,i} C_k`,
:math:`Y_j = K_j T_j`, and, for the arithmetic pair mean
:math:`\kappa_{k,p} = (\kappa_{k,i} + \kappa_{k,j})/2`,

.. math::

    (\mathcal{G}T)_i = \tfrac12 K_i \sum_p w_p s_p T_{j_p}
                     + \tfrac12 \sum_p w_p s_p Y_{j_p} - D_i T_i,
    \qquad D_i = \sum_k \Big(\sum_p w_p \kappa_{k,p}\Big) C_k,

so a pair costs 2P multiply-adds instead of (M+1)P. For the paper's neighbour form
(κ_{k,p} = κ_{k,j}) the first term drops and the second has weight 1. A plain scipy
path (:math:`\sum_k (L_k T) C_k`) is kept as the reference.

Boundary sources: ghost offsets a_p enter as :math:`s_{i\beta} = \sum_k c_{k0\beta}
\sum_p w_p \kappa_{k,p} a_p` (a deterministic wall temperature times a random
conductivity feeds the mean and the first-order modes) and edge fluxes enter the
mean mode only; only the rows that have a source are stored.

Implementation (``benchmarks/README.md`` has the measurements). The compiled kernel
works on tiles of consecutive particles (Morton order makes them compact): each tile
copies its rows and its halo (the outside columns its pairs reach) into a buffer that
stays in cache, so the 2P-lane gathers of every pair hit L1/L2, with the pair list
stored as tile-local uint32 columns and the signed weights w_p s_p. Its three parts:
Y = K T for the tile and halo, the pair sums A, B with 8-lane fused multiply-adds (a
small SIMD vector type for numba, below), and ½ K_i A_i + ½ B_i − D_i T_i; the two
chaos contractions run eight particles per vector after 8 x 8 register transposes. An
epilogue fuses sources, the mass matrix and the integrators' updates
(:meth:`GalerkinOperator.fused`), so an explicit stage or a CG product is one pass.
P = 1 is a plain CSR product with the pair coefficients formed once. The kernels
compile once per installation (``cache=True``); index arithmetic is unsigned, so numba
drops its negative-index checks, which otherwise prevent vectorisation.
"""

from __future__ import annotations

import functools
import math
import os
from dataclasses import dataclass
from typing import Any, Callable

import numba
import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from sssph._kernels.simd import LANES
from sssph.operator.backends.csr import (apply_scalar, apply_tiles, build_tiles, pair_range,
                                         pair_range_samples, pair_sums, spmm_add, tile_size)
from sssph.sph.conduction import ConductionPattern, laplacian_matrix

__all__ = [
    "ModeCoupling",
    "GalerkinOperator",
    "WellPosedness",
    "OPERATOR_BACKENDS",
    "deterministic_coupling",
]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class ModeCoupling:
    r"""Sparse Galerkin tensor c[k, α, β] = E[ξ_k Ψ_α Ψ_β] in coordinate form.

    Attributes
    ----------
    k, alpha, beta : (nnz,) int64
        Indices (k = 0 is the mean, ξ_0 = 1).
    value : (nnz,) float64
        Entries.
    norms : (P,) float64
        E[Ψ_β^2].
    n_terms : int
        K = M + 1 conductivity terms.
    radius : float
        r_{p+1}, the spectral radius of the normalised first-order coupling per unit
        ‖a‖ (largest root of He_{p+1}; 0 for a deterministic run).
    unit : (P,) float64 or None
        Coefficients of the constant function 1 (default e_0): deterministic boundary
        data enter through it.
    samples : (S, M) float64 or None
        For a batch of deterministic samples (:meth:`batch`), their ξ.
    """

    k: NDArray[np.int64]
    alpha: NDArray[np.int64]
    beta: NDArray[np.int64]
    value: FloatArray
    norms: FloatArray
    n_terms: int
    radius: float
    unit: FloatArray | None = None
    samples: FloatArray | None = None

    @property
    def constant(self) -> FloatArray:
        """(P,) coefficients of the constant 1."""
        if self.unit is not None:
            return self.unit
        u = np.zeros(self.size)
        u[0] = 1.0
        return u

    @classmethod
    def batch(cls, xi: FloatArray) -> "ModeCoupling":
        r"""S independent deterministic samples as "modes": c[k, s, s] = ξ_{s,k}
        (ξ_{s,0} = 1), norms 1, so column s of the state is the run with the
        conductivity :math:`\sum_k \kappa_k \xi_{s,k}` (Monte Carlo, collocation)."""
        xi = np.atleast_2d(np.asarray(xi, np.float64))
        S, M = xi.shape
        full = np.column_stack([np.ones(S), xi])                 # (S, K)
        kk, ss = np.meshgrid(np.arange(M + 1), np.arange(S), indexing="ij")
        keep = full.T != 0.0
        return cls(kk[keep].astype(np.int64), ss[keep].astype(np.int64),
                   ss[keep].astype(np.int64), full.T[keep], np.ones(S), M + 1, 0.0,
                   unit=np.ones(S), samples=xi)

    @property
    def size(self) -> int:
        """Number of chaos terms P."""
        return int(self.norms.size)

    @classmethod
    def from_tensor(cls, tensor: Any, norms: FloatArray, radius: float) -> "ModeCoupling":
        """From a :class:`sssph.uq.chaos.tensors.SparseTensor3` (fields k, alpha, beta,
        value, shape)."""
        return cls(np.asarray(tensor.k, np.int64), np.asarray(tensor.alpha, np.int64),
                   np.asarray(tensor.beta, np.int64), np.asarray(tensor.value, np.float64),
                   np.asarray(norms, np.float64), int(tensor.shape[0]), float(radius))

    def dense(self) -> FloatArray:
        """(K, P, P) dense tensor."""
        out = np.zeros((self.n_terms, self.size, self.size))
        np.add.at(out, (self.k, self.alpha, self.beta), self.value)
        return out


def deterministic_coupling() -> ModeCoupling:
    """The P = 1, K = 1 coupling of a deterministic run (c[0,0,0] = 1)."""
    z = np.zeros(1, np.int64)
    return ModeCoupling(z, z, z, np.ones(1), np.ones(1), 1, 0.0)


@dataclass(frozen=True)
class WellPosedness:
    """Range of the Galerkin pair conductivity k_p ∓ r_{p+1} ‖κ_{1:M,p}‖.

    minimum, maximum [W/(m K)]; argmin : particle (row) of the worst pair;
    radius : r_{p+1}; std_limit_factor : by how much the conductivity std can be
    scaled before the minimum reaches 0 (> 1 when well posed).
    """

    minimum: float
    maximum: float
    argmin: int
    radius: float
    std_limit_factor: float

    @property
    def ok(self) -> bool:
        """True when every pair's Galerkin conductivity is positive definite."""
        return self.minimum > 0.0


def _default_specialize(n: int, P: int, entries: int) -> bool:
    """Whether the lattice kernel gets the coupling compiled in (see
    :attr:`GalerkinOperator.specialize`): ``SSSPH_SPECIALIZE`` = off / on, else large
    runs (N >= 20 000) with 2 <= P <= 20 and at most 128 coupling entries (measured:
    -20 % per application at P = 15; none at P = 35, whose 2P vectors do not fit in the
    32 registers)."""
    env = os.environ.get("SSSPH_SPECIALIZE", "").strip().lower()
    if env in ("off", "0", "no", "false"):
        return False
    if env in ("on", "1", "yes", "true"):
        return True
    return n >= 20_000 and 2 <= P <= 20 and entries <= 128


def _coupling_entries(coupling: ModeCoupling) -> tuple[NDArray[Any], ...]:
    """(k, α, β, value) of the coupling for the tiled kernel: duplicates and zeros
    dropped, sorted by output β then (k, α), with an explicit zero entry for any β that
    has none (so that every output is written)."""
    P, K = coupling.size, coupling.n_terms
    key = (coupling.beta * K + coupling.k) * P + coupling.alpha
    uk, inv = np.unique(key, return_inverse=True)
    val = np.bincount(inv.ravel(), weights=coupling.value, minlength=uk.size)
    keep = val != 0.0
    uk, val = uk[keep], val[keep]
    missing = np.setdiff1d(np.arange(P), uk // (K * P))
    uk = np.concatenate([uk, missing * K * P + missing])        # (β, k = 0, α = β), 0
    val = np.concatenate([val, np.zeros(missing.size)])
    order = np.argsort(uk, kind="stable")
    uk, val = uk[order], val[order]
    b, rest = np.divmod(uk, K * P)
    k, a = np.divmod(rest, P)
    return (k.astype(np.uint32), a.astype(np.uint32), b.astype(np.uint32),
            np.ascontiguousarray(val, np.float64))


def _precompute(pattern: ConductionPattern, kappa: FloatArray, form: str,
                diffusion: float) -> dict[str, Any]:
    """Coupling-independent pair data: diagonal coefficients d_{k,i} = Σ_p w_p κ_{k,p},
    boundary sums b_{k,i} = Σ_p w_p κ_{k,p} a_p (both without storing the (nnz, K)
    pair conductivities), and the artificial-diffusion matrix."""
    if form not in ("arithmetic", "neighbour"):
        raise ValueError(f"unknown conductivity form {form!r}; allowed: arithmetic, neighbour")
    n, K = kappa.shape
    dcoef = np.empty((n, K))
    bk = np.empty((n, K))
    pair_sums(pattern.indptr, pattern.col, pattern.weight, pattern.offset, kappa,
               form == "arithmetic", dcoef, bk)
    art = None
    if diffusion > 0.0:
        La, ba = laplacian_matrix(pattern, np.full(pattern.nnz, diffusion),
                                  weight=pattern.diffusion_weight)
        d = La.diagonal().copy()
        off = La.copy()
        off.setdiag(0.0)
        off.eliminate_zeros()
        art = (off.indptr.astype(np.int64), off.indices.astype(np.int64), off.data.copy(), d,
               La.tocsr(), ba)
    kdt = np.ascontiguousarray(np.vstack([kappa.T, dcoef.T]))
    return {"pair_k": None, "dcoef": dcoef, "bk": bk, "art": art, "matrices": None,
            "mean": None, "tiles": {}, "kdt": kdt}


class GalerkinOperator:
    r"""Apply the stochastic Galerkin conduction operator to (N, P) states.

    Parameters
    ----------
    pattern : ConductionPattern
        Pair pattern with geometric weights.
    kappa : (N, K) array
        Per-particle conductivity terms [W/(m K)]: column 0 the mean k̄(x_i), columns
        1..M the KL terms √λ_m φ_m(x_i).
    coupling : ModeCoupling
        c[k, α, β] = E[ξ_k Ψ_α Ψ_β] and the norms E[Ψ_β²].
    rho_c : float or (N,) array
        Volumetric heat capacity ρc [J/(m^3 K)].
    volumes : (N,) array
        Particle volumes [m^d].
    flux_source : (N,) array, optional
        Deterministic volumetric source [W/m^3] (Neumann fluxes), mean mode only.
    form : {"arithmetic", "neighbour"}
        Pair conductivity (k_i + k_j)/2 or the paper's k_j.
    diffusion : float
        Artificial-diffusion coefficient ρc α_u v_sig [W/(m^2 K)] of eq. (18) (0 = off):
        adds :math:`\sum_j V_j |W'_{ij}|\, \rho c\,\alpha_u v_{sig} (T_j - T_i)` to every
        chaos mode.
    backend : {"compiled", "tiled", "scipy"}
        numba kernels (on a lattice, the stencil kernel of :mod:`sssph.operator.backends.lattice` for
        P > 1), the CSR-tile kernel alone, or the scipy sparse matrices (a second backend, not an
        independent reference: it shares the pattern and sources).
    positions : (N, 2) array, optional
        Particle positions [m]; with ``spacing``, lets the compiled backend recognise a
        lattice and use the stencil kernel (:func:`sssph.operator.backends.lattice.plan_lattice`).
    spacing : tuple of float, optional
        Lattice spacing (dx, dy) [m].

    Examples
    --------
    >>> from sssph.config.case import load_case
    >>> from sssph.driver.galerkin import build_problem
    >>> prob = build_problem(load_case("paper-dirichlet", ["domain.resolution=12"]))
    >>> T = np.full((prob.operator.n, prob.operator.P), 0.0); T[:, 0] = 20.0
    >>> r = prob.operator.rhs(T)[:, 0]
    >>> bool(np.all(r >= -1e-12 * np.abs(r).max()))   # the hot edge only heats
    True
    """

    def __init__(self, pattern: ConductionPattern, kappa: FloatArray, coupling: ModeCoupling,
                 rho_c: float | FloatArray, volumes: FloatArray,
                 flux_source: FloatArray | None = None, form: str = "arithmetic",
                 diffusion: float = 0.0, backend: str = "compiled",
                 positions: FloatArray | None = None,
                 spacing: tuple[float, ...] | None = None) -> None:
        kappa = np.ascontiguousarray(np.atleast_2d(np.asarray(kappa, np.float64).T).T)
        if kappa.shape != (pattern.n, coupling.n_terms):
            raise ValueError(f"kappa has shape {kappa.shape}, expected "
                             f"({pattern.n}, {coupling.n_terms})")
        if backend not in OPERATOR_BACKENDS:
            raise ValueError(f"unknown operator backend {backend!r}; allowed: "
                             f"{', '.join(sorted(OPERATOR_BACKENDS))}")
        self.pattern = pattern
        self.kappa = kappa
        self.form = form
        self.backend = backend
        self.n = pattern.n
        self.volumes = np.asarray(volumes, np.float64)
        self.rho_c = np.broadcast_to(np.asarray(rho_c, np.float64), (self.n,)).copy()
        self.diffusion = float(diffusion)

        self.flux_source = None if flux_source is None else np.asarray(flux_source, np.float64)
        self._shared = _precompute(pattern, kappa, form, self.diffusion)
        self._shared["lattice_in"] = (positions, spacing)
        self._dcoef = self._shared["dcoef"]
        self._art = self._shared["art"]
        self._ws = np.ascontiguousarray(pattern.weight * pattern.sign)
        self._half = (0.5, 0.5) if form == "arithmetic" else (0.0, 1.0)
        self._ones_n = np.ones(self.n)
        self._setup_coupling(coupling)

    @property
    def _pair_k(self) -> FloatArray:
        """(nnz, K) pair conductivities κ_{k,p}, built on first use (not needed by the
        compiled operator; 40 bytes per pair at K = 5)."""
        if self._shared["pair_k"] is None:
            self._shared["pair_k"] = self.pattern.pair_conductivity(self.kappa, self.form)
        return self._shared["pair_k"]

    def _setup_coupling(self, coupling: ModeCoupling) -> None:
        self.coupling = coupling
        self.P = coupling.size
        self.norms = coupling.norms
        bk = self._shared["bk"]                                   # (N, K)
        u = coupling.constant
        source = np.zeros((self.n, self.P))
        m = u[coupling.alpha] != 0.0
        np.add.at(source.T, coupling.beta[m],
                  (coupling.value[m] * u[coupling.alpha[m]])[:, None] * bk[:, coupling.k[m]].T)
        un = u * coupling.norms
        if self.flux_source is not None:
            source += self.flux_source[:, None] * un[None, :]
        if self._art is not None:
            source += self._art[5][:, None] * un[None, :]
        # boundary sources live near the walls: keep only the rows that have one
        rows = np.flatnonzero(np.any(source != 0.0, axis=1))
        self._srow = np.full(self.n, rows.size, np.int64)
        self._srow[rows] = np.arange(rows.size)
        self._sval = np.ascontiguousarray(np.vstack([source[rows], np.zeros((1, self.P))]))
        Pp = LANES * (-(-self.P // LANES))
        self._svf = np.zeros((rows.size + 1) * Pp)
        self._svf.reshape(-1, Pp)[:, :self.P] = self._sval
        self._source_rows = rows
        self._source_cache: FloatArray | None = None
        self._entries = _coupling_entries(coupling)
        self._ones_p = np.ones(self.P)
        self._inv_m: FloatArray | None = None
        self._width = 2 * LANES * (-(-self.P // LANES))
        #: particles per tile of the compiled kernel (results do not depend on it)
        self.tile_size = tile_size(self._width)
        self._scratch: tuple[FloatArray, ...] | None = None
        self._scalar: tuple[Any, ...] | None = None
        self._phases = 63                  # all parts of the kernel (profiling switch)
        from sssph.operator.backends.lattice import lattice_tile_shape
        #: lattice tile (sites along x, y) of the stencil kernel (results do not depend on it)
        self.lattice_tile = lattice_tile_shape(self._width // 2)
        self._lattice_scratch: tuple[FloatArray, ...] | None = None
        #: use the lattice kernel with this coupling compiled in
        #: (:func:`sssph.operator.backends.specialise.specialized_kernel`): by default for N >= 20 000,
        #: P <= 20 (each structure compiles once per installation, ≈ 20 s);
        #: ``SSSPH_SPECIALIZE=off`` / ``on`` overrides the default.
        self.specialize = (coupling.samples is None      # sample batches change values
                           and _default_specialize(self.n, self.P, self._entries[3].size))
        self._lattice_fns: dict[bool, Any] = {}
        self._Cdense_cache: FloatArray | None = None

    @property
    def source(self) -> FloatArray:
        """(N, P) boundary and flux sources s [W/m^3] (dense view, built on first use)."""
        if self._source_cache is None:
            src = np.zeros((self.n, self.P))
            src[self._source_rows] = self._sval[:-1]
            self._source_cache = src
        return self._source_cache

    @property
    def _Cdense(self) -> FloatArray:
        if self._Cdense_cache is None:
            self._Cdense_cache = self.coupling.dense()
        return self._Cdense_cache

    def with_coupling(self, coupling: ModeCoupling) -> "GalerkinOperator":
        """The same particles and conductivity terms with another coupling (e.g. a batch
        of deterministic samples, :meth:`ModeCoupling.batch`); pair data are shared,
        not rebuilt."""
        new = object.__new__(GalerkinOperator)
        new.__dict__.update({k: v for k, v in self.__dict__.items()
                             if k not in ("_scratch", "_Cdense_cache", "_source_cache",
                                          "_sval", "_srow", "_scalar", "_lattice_scratch",
                                          "_lattice_fns")})
        new._setup_coupling(coupling)
        return new

    # ------------------------------------------------------------------ application
    def tiles(self, size: int | None = None) -> tuple[int, NDArray[np.int64], NDArray[np.int64],
                                                      NDArray[np.uint32]]:
        """(size, halo_ptr, halo, local columns) of the tiled kernel: rows cut into tiles
        of ``size`` consecutive particles (default for this P), each with its halo of
        outside columns (shared between couplings of the same size)."""
        size = self.tile_size if size is None else int(size)
        cache = self._shared["tiles"]
        if size not in cache:
            cache[size] = build_tiles(self.pattern.indptr, self.pattern.col, size)
        return (size, *cache[size])

    @property
    def lattice(self) -> Any:
        """The :class:`sssph.operator.backends.lattice.LatticePlan` of the particles (None when they are
        not a lattice with an interior stencil, or no positions were given); built on
        first use and shared between couplings."""
        if "lattice" not in self._shared:
            from sssph.operator.backends.lattice import plan_lattice

            pos, spacing = self._shared["lattice_in"]
            plan = None
            if pos is not None and spacing is not None:
                plan = plan_lattice(self.pattern, self._ws, pos, spacing)
            self._shared["lattice"] = plan
        return self._shared["lattice"]

    def lattice_tiles(self, shape: tuple[int, int] | None = None) -> Any:
        """The :class:`sssph.operator.backends.lattice.LatticeTiles` for ``shape`` (default
        :attr:`lattice_tile`), or None without a lattice (cached per shape)."""
        plan = self.lattice
        if plan is None:
            return None
        shape = self.lattice_tile if shape is None else (int(shape[0]), int(shape[1]))
        key = f"lattice_tiles_{shape[0]}x{shape[1]}"
        if key not in self._shared:
            from sssph.operator.backends.lattice import build_lattice_tiles

            self._shared[key] = build_lattice_tiles(plan, self.pattern, self._ws,
                                                    self._shared["kdt"], *shape)
        return self._shared[key]

    @property
    def uses_stencil(self) -> bool:
        """True when :meth:`fused` runs the lattice stencil kernel."""
        return self.backend == "compiled" and self.P > 1 and self.lattice is not None

    def _lattice_kernel(self) -> Any:
        """The lattice kernel for the current :attr:`specialize` (chosen once each)."""
        from sssph.operator.backends.specialise import specialized_kernel
        from sssph.operator.backends.lattice import apply_lattice

        kern = apply_lattice
        if self.specialize:
            ek, ea, eb, ev = self._entries
            kern = specialized_kernel(ek, ea, eb, ev, self.kappa.shape[1],
                                      self.P) or apply_lattice
        self._lattice_fns[self.specialize] = kern
        return kern

    def warm_up(self) -> bool:
        """Compile the kernel that :meth:`fused` will use, if that takes long (the
        lattice kernel with this coupling compiled in, not yet in numba's cache): one
        application to zeros. Returns True when it compiled (callers may say so first:
        :meth:`needs_compile`)."""
        if not self.needs_compile():
            return False
        z = np.zeros((self.n, self.P))
        self.fused(z, np.empty_like(z))
        return True

    def needs_compile(self) -> bool:
        """True when the first application will compile a generated kernel (≈ 20 s)."""
        if not (self.uses_stencil and self.specialize) or True in self._lattice_fns:
            return False
        from sssph.operator.backends.specialise import specialized_kernel_compiled

        ek, ea, eb, ev = self._entries
        return not specialized_kernel_compiled(ek, ea, eb, ev, self.kappa.shape[1], self.P)

    def _buffers(self) -> tuple[Any, ...]:
        """Per-thread work space of the tiled kernel (a few hundred KiB per thread)."""
        if self._scratch is None:
            size, hp, _, _ = self.tiles()
            counts = np.minimum(size, self.n - size * np.arange(hp.size - 1)) + np.diff(hp)
            # strides of the transposed tables: whole vectors, plus one cache line so
            # that consecutive table rows do not fall into the same L1 set
            L8 = LANES * (-(-int(counts.max() if counts.size else 1) // LANES)) + LANES
            S8 = LANES * (-(-size // LANES)) + LANES
            nth = int(getattr(numba.config, "NUMBA_NUM_THREADS"))
            W = self._width
            Pp, K = W // 2, self.kappa.shape[1]
            slack = 2 * LANES
            self._scratch = (np.zeros((nth, L8 * W + slack)), np.zeros((nth, S8 * W + slack)),
                             np.zeros((nth, Pp * L8)), np.zeros((nth, 2 * K * L8)),
                             np.zeros((nth, max(Pp * L8, W * S8))), np.zeros((nth, Pp * S8)),
                             np.zeros((nth, LANES)))
        return self._scratch

    def fused(self, T: FloatArray, out: FloatArray, *, cx: float = 0.0,
              X: FloatArray | None = None, xs: FloatArray | None = None,
              xp: FloatArray | None = None, gs: FloatArray | None = None,
              gp: FloatArray | None = None, cs: float = 0.0) -> float:
        r"""One pass of the operator with an epilogue, for the integrators:

        .. math:: out_{iβ} = c_x\, x_i\, x_β\, X_{iβ} + g_i\, g_β\,((G T)_{iβ} + c_s s_{iβ}),

        and returns :math:`\sum_{iβ} X_{iβ}\, out_{iβ}` when cx ≠ 0, else 0 (X defaults
        to T; the scalings
        xs, gs (N,) and xp, gp (P,) default to 1). T, X and out are (N, ≥P) C arrays
        (rows may be padded: the first P columns are the state; of a padded out, columns
        P up to P rounded to 8 are set to 0 and later ones are not touched).
        Examples: ``rhs`` is cs = 1; ``time_derivative`` is cs = 1, g = 1/(ρc E[Ψ²]);
        an explicit stage T + h f(U) is fused(U, out, cx=1, X=T, cs=1, gs=h/ρc, gp=1/E[Ψ²]).
        """
        n, P = self.n, self.P
        X = T if X is None else X
        xs = self._ones_n if xs is None else xs
        gs = self._ones_n if gs is None else gs
        xp = self._ones_p if xp is None else xp
        gp = self._ones_p if gp is None else gp
        for name, arr in (("T", T), ("out", out), ("X", X)):
            if arr.ndim != 2 or arr.shape[0] != n or arr.shape[1] < P \
                    or not arr.flags.c_contiguous or arr.dtype != np.float64:
                raise ValueError(f"{name} must be a C-contiguous float64 array of shape "
                                 f"({n}, >= {P}), got {arr.shape}")
        if self.backend == "scipy" or self._art is not None:
            Tv = T[:, :P]
            if self.backend == "scipy":
                g = self._apply_reference(np.ascontiguousarray(Tv))
            else:
                g = np.empty((n, P))
                self._fused_compiled(T, g, 0.0, g, self._ones_n, self._ones_p, self._ones_n,
                                     self._ones_p, 0.0)
                ip, ix, val, d = self._art[:4]
                spmm_add(ip, ix, val, d, self.norms, np.ascontiguousarray(Tv), g)
            if cs != 0.0:
                g += cs * self.source
            g *= gs[:, None] * gp[None, :]
            if cx != 0.0:
                g += cx * xs[:, None] * xp[None, :] * X[:, :P]
            out[:, :P] = g
            return float(np.sum(X[:, :P] * g)) if cx != 0.0 else 0.0
        return self._fused_compiled(T, out, cx, X, xs, xp, gs, gp, cs)

    def _scalar_pairs(self) -> tuple[NDArray[np.uint32], FloatArray, FloatArray]:
        """P = 1: column indices (uint32), pair coefficients w_p s_p Σ_k c_k κ_{k,p} and the
        diagonal −Σ_k c_k d_{k,i} (built on first use)."""
        if self._scalar is None:
            c = self.coupling
            ck = np.zeros(self.kappa.shape[1])
            np.add.at(ck, c.k, c.value)
            kc = self.kappa @ ck                                 # Σ_k c_k κ_{k,i}
            pat = self.pattern
            a = self._ws * pat.pair_conductivity(kc, self.form)
            col = self._shared.get("col32")
            if col is None:
                col = self._shared["col32"] = pat.col.astype(np.uint32)
            self._scalar = (col, np.ascontiguousarray(a), -(self._dcoef @ ck))
        return self._scalar

    def _fused_compiled(self, T: FloatArray, out: FloatArray, cx: float, X: FloatArray,
                        xs: FloatArray, xp: FloatArray, gs: FloatArray, gp: FloatArray,
                        cs: float) -> float:
        if self.P == 1 and self._phases == 63:
            col, a, diag = self._scalar_pairs()
            return float(apply_scalar(self.pattern.indptr, col, a, diag, T.reshape(-1),
                                       T.shape[1], out.reshape(-1), out.shape[1], float(cx),
                                       X.reshape(-1), X.shape[1], xs, float(xp[0]), gs,
                                       float(gp[0]), float(cs), self._srow, self._svf))
        ek, ea, eb, ev = self._entries
        Pp = self._width // 2
        xpp = np.zeros(Pp)
        xpp[:self.P] = xp
        gpp = np.zeros(Pp)
        gpp[:self.P] = gp
        if self.uses_stencil:
            kern = self._lattice_fns.get(self.specialize) or self._lattice_kernel()
            lt = self.lattice_tiles()
            if self._lattice_scratch is None or self._lattice_scratch[0].shape[1] \
                    < Pp * lt.stride:
                from sssph.operator.backends.lattice import lattice_buffers

                nth = int(getattr(numba.config, "NUMBA_NUM_THREADS"))
                self._lattice_scratch = lattice_buffers(lt, Pp, nth)
            with numba.parallel_chunksize(1):
                return float(kern(  # type: ignore[call-arg]
                    lt.tx, lt.ty, lt.nxl, lt.stride, lt.kts, self.lattice.weights.ravel(),
                    lt.bptr, lt.bsite, lt.bpp, lt.bcol, lt.bw, lt.yptr, lt.ych, lt.aptr,
                    lt.ag, lt.al, lt.optr, lt.og, lt.ol, lt.eptr, lt.el, ek, ea, eb, ev,
                    self._half[0], self._half[1], self.P, Pp, T.reshape(-1), T.shape[1],
                    out.reshape(-1), out.shape[1], float(cx), X.reshape(-1), X.shape[1], xs,
                    xpp, gs, gpp, float(cs), self._srow, self._svf, *self._lattice_scratch,
                    self._phases))
        size, hp, halo, lcol = self.tiles()
        with numba.parallel_chunksize(1):
            return float(apply_tiles(  # type: ignore[call-arg]
                size, self.pattern.indptr, lcol, self._ws, hp, halo, self.kappa,
                self._shared["kdt"], ek, ea, eb, ev, self._half[0], self._half[1], self.P,
                self._width, T.reshape(-1), T.shape[1], out.reshape(-1), out.shape[1],
                float(cx), X.reshape(-1), X.shape[1], xs, xpp, gs, gpp, float(cs), self._srow,
                self._svf, *self._buffers(), self._phases))

    def _check_state(self, T: FloatArray, out: FloatArray | None) -> tuple[FloatArray, FloatArray]:
        T = np.ascontiguousarray(T, dtype=np.float64)
        if T.shape != (self.n, self.P):
            raise ValueError(f"state has shape {T.shape}, expected ({self.n}, {self.P})")
        if out is None:
            out = np.empty_like(T)
        return T, out

    def apply(self, T: FloatArray, out: FloatArray | None = None) -> FloatArray:
        """Galerkin operator without sources, (GT)_{iβ} [W/m^3], for T of shape (N, P)."""
        T, out = self._check_state(T, out)
        if self.backend == "scipy":
            out[...] = self._apply_reference(T)
            return out
        self.fused(T, out)
        return out

    def _apply_reference(self, T: FloatArray) -> FloatArray:
        out = np.zeros_like(T)
        for k, L in enumerate(self.matrices()):
            out += (L @ T) @ self._Cdense[k]
        if self._art is not None:
            out += (self._art[4] @ T) * self.norms
        return out

    def rhs(self, T: FloatArray, out: FloatArray | None = None) -> FloatArray:
        """Right-hand side G T + s [W/m^3]."""
        T, out = self._check_state(T, out)
        self.fused(T, out, cs=1.0)
        return out

    @property
    def inverse_mass(self) -> tuple[FloatArray, FloatArray]:
        """(1/ρc (N,), 1/E[Ψ²] (P,)): the factors of M⁻¹ = 1/(ρc E[Ψ²])."""
        if self._inv_m is None:
            self._inv_m = 1.0 / self.rho_c
        return self._inv_m, 1.0 / self.norms

    def time_derivative(self, T: FloatArray, out: FloatArray | None = None) -> FloatArray:
        """dT/dt = (G T + s) / (ρc E[Ψ²]) [K/s]."""
        T, out = self._check_state(T, out)
        gs, gp = self.inverse_mass
        self.fused(T, out, cs=1.0, gs=gs, gp=gp)
        return out

    # ------------------------------------------------------------------ matrices
    def matrices(self) -> list[sp.csr_matrix]:
        """The N x N SPH conduction matrices L_k, k = 0..M (built on first use)."""
        if self._shared["matrices"] is None:
            self._shared["matrices"] = [laplacian_matrix(self.pattern, self._pair_k[:, k])[0]
                                        for k in range(self.kappa.shape[1])]
        return self._shared["matrices"]

    def mean_matrix(self) -> sp.csr_matrix:
        """The deterministic part acting on each mode (per unit E[Ψ²]): L_0 plus the
        artificial diffusion, (N, N) [W/(m^3 K)] (built on first use, without the other
        L_k)."""
        if self._shared["mean"] is None:
            if self._shared["matrices"] is not None:
                L0 = self._shared["matrices"][0]
            else:
                L0 = laplacian_matrix(self.pattern, self.pattern.pair_conductivity(
                    self.kappa[:, 0], self.form))[0]
            if self._art is not None:
                L0 = (L0 + self._art[4]).tocsr()
            self._shared["mean"] = L0
        return self._shared["mean"]

    def assembled(self) -> sp.csr_matrix:
        r"""The full (NP, NP) matrix of G in row-major order (index i P + β):
        :math:`\sum_k L_k \otimes C_k^T` (plus the artificial diffusion). For small N."""
        A = sum(sp.kron(L, sp.csr_matrix(self._Cdense[k].T))
                for k, L in enumerate(self.matrices()))
        if self._art is not None:
            A = A + sp.kron(self._art[4], sp.diags(self.norms))
        return sp.csr_matrix(A)

    def steady_state(self) -> FloatArray:
        """Solve G T + s = 0 for the steady chaos coefficients (N, P) (direct solve)."""
        import scipy.sparse.linalg as spla

        x = spla.spsolve(self.assembled().tocsc(), -self.source.ravel())
        return np.asarray(x).reshape(self.n, self.P)

    @property
    def symmetric(self) -> bool:
        """True when V·G is symmetric (arithmetic form), so CG applies."""
        return self.form == "arithmetic"

    # ------------------------------------------------------------------ bounds
    def well_posedness(self) -> WellPosedness:
        r"""Range of the pair Galerkin conductivities
        :math:`\kappa_{0,p} \mp r_{p+1} \|\kappa_{1:M,p}\|_2` (ERRATA.md)."""
        r = self.coupling.radius
        pat = self.pattern
        arith = self.form == "arithmetic"
        if self.coupling.samples is not None:
            # a batch of deterministic samples: the extreme sampled pair conductivities
            xi = self.coupling.samples
            full = np.ascontiguousarray(np.column_stack([np.ones(xi.shape[0]), xi]))
            lo, hi = pair_range_samples(pat.indptr, pat.col, self.kappa, arith, full)
            p = int(np.argmin(lo))
            return WellPosedness(float(lo[p]), float(hi.max()), p, 0.0, float(np.inf))
        lo, hi, fac = pair_range(pat.indptr, pat.col, self.kappa, arith, float(r))
        p = int(np.argmin(lo))
        return WellPosedness(float(lo[p]), float(hi.max()), p, r, float(fac.min()))

    def max_conductivity(self) -> float:
        """Largest Galerkin pair conductivity plus the artificial diffusion's equivalent
        [W/(m K)] (for the explicit time-step bound)."""
        k = self.well_posedness().maximum
        if self._art is not None:
            # V_j |W'| rho c alpha v  vs  2 V_j |F| k: equivalent k ~ (r^2+eta^2)/(2 r) * D
            pw = self.pattern.weight
            ratio = np.where(pw > 0, self.pattern.diffusion_weight / np.maximum(pw, 1e-300), 0)
            k += float(np.max(ratio)) * self.diffusion
        return k

    def spectral_radius(self, iterations: int = 60, seed: int = 0) -> float:
        """Estimate of the largest |eigenvalue| of dT/dt = G T / (ρc E[Ψ²]) [1/s]
        by power iteration (a Rayleigh quotient in the V ρc E[Ψ²] inner product)."""
        rng = np.random.default_rng(seed)
        x = rng.standard_normal((self.n, self.P))
        m = self.rho_c[:, None] * self.norms[None, :] * self.volumes[:, None]
        lam = 0.0
        y = np.empty_like(x)
        for _ in range(iterations):
            self.apply(x, y)
            y /= self.rho_c[:, None] * self.norms[None, :]
            lam = abs(float(np.sum(m * x * y)) / float(np.sum(m * x * x)))
            nrm = math.sqrt(float(np.sum(y * y)))
            if nrm == 0.0:
                return 0.0
            x = y / nrm
        return lam * 1.02

    def flops_per_apply(self) -> int:
        """Multiply-adds of one compiled application (pairs and per-particle terms)."""
        nnzc = self.coupling.k.size
        return int(2 * self.P * self.pattern.nnz + 3 * nnzc * self.n)


#: Operator implementations by name (``sph.operator``).
OPERATOR_BACKENDS: dict[str, Callable[..., GalerkinOperator]] = {
    "compiled": functools.partial(GalerkinOperator, backend="compiled"),
    "tiled": functools.partial(GalerkinOperator, backend="tiled"),
    "scipy": functools.partial(GalerkinOperator, backend="scipy"),
}
