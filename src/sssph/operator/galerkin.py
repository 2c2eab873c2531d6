r"""The stochastic Galerkin conduction operator on fixed particles.

With the conductivity :math:`k(x,\xi) = \sum_{k=0}^{M} \kappa_k(x)\,\xi_k` (ξ_0 = 1,
κ_0 the mean, κ_m = √λ_m φ_m the KL terms) and the temperature
:math:`T = \sum_\alpha T_\alpha \Psi_\alpha(\xi)`, projecting the SPH conduction
equation onto Ψ_β gives (docs/theory.md, section 2)

.. math::

    \rho c\, E[\Psi_\beta^2]\, \frac{dT_{i\beta}}{dt}
    = \sum_{k=0}^{M} \sum_\alpha c_{k\alpha\beta} (L_k T_\alpha)_i + s_{i\beta},
    \qquad c_{k\alpha\beta} = E[\xi_k \Psi_\alpha \Psi_\beta],

with :math:`(L_k T)_i = \sum_p w_p \kappa_{k,p} (s_p T_{j_p} - T_i)` over the pairs of
a :class:`~sssph.sph.conduction.ConductionPattern`. The operator is applied to an (N, P)
state in one pass over the pairs, for all modes at once (docs/theory.md, section 3,
"How the operator is applied"): with the per-particle Galerkin conductivity :math:`K_i = \sum_k \kappa_{k,i} C_k`,
:math:`Y_j = K_j T_j`, and, for the arithmetic pair mean
:math:`\kappa_{k,p} = (\kappa_{k,i} + \kappa_{k,j})/2`,

.. math::

    (\mathcal{G}T)_i = \tfrac12 K_i \sum_p w_p s_p T_{j_p}
                     + \tfrac12 \sum_p w_p s_p Y_{j_p} - D_i T_i,
    \qquad D_i = \sum_k \Big(\sum_p w_p \kappa_{k,p}\Big) C_k,

so a pair costs 2P multiply-adds instead of (M+1)P. For the paper's neighbour form
(κ_{k,p} = κ_{k,j}) the first term drops and the second has weight 1. A plain scipy
path (:math:`\sum_k (L_k T) C_k`) is kept as a second backend.

Boundary sources: ghost offsets a_p enter as :math:`s_{i\beta} = \sum_k c_{k0\beta}
\sum_p w_p \kappa_{k,p} a_p` (a deterministic wall temperature times a random
conductivity feeds the mean and the first-order modes) and edge fluxes enter the
mean mode only; only the rows that have a source are stored.

The operator is a facade over backends that share one protocol (:class:`Backend`:
``plan(data, coupling)`` once, ``apply(plan, epilogue)`` per pass), chosen once:
``scipy`` (the sparse matrices, :mod:`sssph.operator.backends.reference`), ``tiled``
(the CSR-tile kernel, :mod:`sssph.operator.backends.csr`), and ``compiled`` (on a
lattice with P > 1 the stencil kernel, :mod:`sssph.operator.backends.lattice`, with the
coupling compiled in for large runs, :mod:`sssph.operator.backends.generated`; else the
tiles). Every compiled pass fuses an epilogue (sources, the mass matrix and the
integrators' updates, :meth:`GalerkinOperator.fused`), so an explicit stage or a CG
product is one pass. Measurements: ``benchmarks/README.md``.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any, Callable, NamedTuple, Protocol

import numba
import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from sssph.operator.backends import lattice_kernel
from sssph.operator.backends.arguments import Epilogue
from sssph.operator.backends.csr import (ScalarPairs, TileArrays, TileScratch, pair_range,
                                         pair_range_samples, run_scalar, run_tiles, spmm_add,
                                         tile_buffers, tile_size)
from sssph.operator.backends.generated import (default_specialize,
                                               lattice_kernel_compiled, load_lattice_kernel,
                                               render_lattice_kernel)
from sssph.operator.backends.reference import ReferencePlan, apply_reference, epilogue_numpy
from sssph.operator.backends.lattice import (LatticeArrays, LatticePlan, LatticeScratch,
                                             LatticeTiles, lattice_arrays, lattice_buffers,
                                             lattice_tile_shape)
from sssph.operator.backends.plain import render_plain_lattice_kernel
from sssph.operator.choices import OPERATOR_BACKEND_NAMES
from sssph.operator.coupling import CouplingEntries, ModeCoupling
from sssph.operator.data import CouplingData, InputSource, OperatorData
from sssph.sph.conduction import ConductionPattern
from sssph.uq.chaos.bounds import expansion_bounds

__all__ = ["GalerkinOperator", "WellPosedness", "MeanBlock", "Backend", "OPERATOR_BACKENDS"]

FloatArray = NDArray[np.float64]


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


@dataclass(frozen=True, eq=False)
class MeanBlock:
    r"""The mean block :math:`V(\rho c - \theta L_0)` on the operator's tiles, for the
    finest level of the preconditioner's V-cycle: diagonal
    :math:`V_i(\rho c + \theta d_{0,i})` and pair values :math:`-\theta V_i w_p s_p
    \kappa_{0,p}` with the tiles' local columns."""

    tiles: TileArrays
    values: FloatArray
    diagonal: FloatArray


class Backend(Protocol):
    """How the operator is applied: ``plan`` once per (data, coupling), ``apply`` per pass
    (returns Σ X ⊙ out, 0 when cx = 0)."""

    name: str

    def plan(self, data: OperatorData, coupling: CouplingData) -> Any: ...

    def apply(self, plan: Any, epilogue: Epilogue) -> float: ...


def _threads() -> int:
    return int(getattr(numba.config, "NUMBA_NUM_THREADS"))


@dataclass(frozen=True, eq=False)
class _TilePlan:
    tiles: TileArrays
    scratch: TileScratch
    coupling: Any


@dataclass(frozen=True, eq=False)
class _ScalarPlan:
    pairs: ScalarPairs


class TiledBackend:
    """The CSR-tile kernel (:mod:`sssph.operator.backends.csr`); P = 1 as a plain CSR
    product with the pair coefficients formed once."""

    name = "tiled"

    def __init__(self, size: int | None = None) -> None:
        self.size = size

    def plan(self, data: OperatorData, coupling: CouplingData) -> _TilePlan | _ScalarPlan:
        if coupling.P == 1:
            c = coupling.coupling
            ck = np.zeros(data.n_terms)
            np.add.at(ck, c.k, c.value)
            kc = data.kappa @ ck                                 # Σ_k c_k κ_{k,i}
            a = data.signed_weights * data.pattern.pair_conductivity(kc, data.form)
            return _ScalarPlan(ScalarPairs(data.pattern.indptr, data.columns32,
                                           np.ascontiguousarray(a), -(data.pair_sums @ ck)))
        width = 2 * coupling.Pp
        tiles = data.tiles(self.size or tile_size(width))
        return _TilePlan(tiles, tile_buffers(tiles, width, _threads()), coupling.kernel)

    def apply(self, plan: _TilePlan | _ScalarPlan, epilogue: Epilogue) -> float:
        if isinstance(plan, _ScalarPlan):
            return float(run_scalar(plan.pairs, epilogue))
        with numba.parallel_chunksize(1):
            return float(run_tiles(plan.tiles, plan.coupling, epilogue, plan.scratch))


class _FarPairs(NamedTuple):
    """The far pairs of a lattice plan (:attr:`OperatorData.far_pairs`) as the kernel's
    per-pass source: their rows, the (R, N) matrices W_k, the dense coupling C (K, P, P),
    the rows' source slots in ``svf`` (a copy of the coupling's with a slot for every far
    row), that ``srow``, P and Pp."""

    rows: NDArray[np.int64]
    mats: list[sp.csr_matrix]
    dense: FloatArray
    slots: NDArray[np.int64]
    srow: NDArray[np.int64]
    svf: FloatArray
    P: int
    Pp: int


@dataclass(frozen=True, eq=False)
class _LatticePlan:
    arrays: LatticeArrays
    scratch: LatticeScratch
    coupling: Any
    kernel: Any
    far: _FarPairs | None = None


class LatticeBackend:
    """The lattice stencil kernel (:mod:`sssph.operator.backends.lattice`): the generic
    intrinsic kernel (:mod:`~sssph.operator.backends.lattice_kernel`), or the plain-loop
    kernel with the coupling and the tile shape compiled in (``specialize``:
    :mod:`sssph.operator.backends.plain`; falls back to the generic kernel when no
    kernel directory can be written). Why these two: benchmarks/README.md, "Intrinsics
    or plain loops". Given ``parts`` (a subset of
    :data:`~sssph.operator.backends.generated.PARTS`: profiling), the kernel is the
    generic intrinsic template's rendering with those parts."""

    name = "lattice"

    def __init__(self, specialize: bool, shape: tuple[int, int] | None = None,
                 parts: tuple[str, ...] | None = None) -> None:
        self.specialize = specialize
        self.shape = shape
        self.parts = None if parts is None else tuple(parts)

    def source(self, data: OperatorData, coupling: CouplingData) -> str | None:
        """The rendered kernel module of this plan (None: the committed generic kernel)."""
        if self.parts is None:
            if not self.specialize:
                return None
            return render_plain_lattice_kernel(coupling.entries, data.n_terms, coupling.P,
                                               self.tile_shape(coupling))
        return render_lattice_kernel(parts=self.parts)

    def tile_shape(self, coupling: CouplingData) -> tuple[int, int]:
        """The lattice tile shape (tx, ty) of the plan."""
        return self.shape or lattice_tile_shape(coupling.Pp)

    def plan(self, data: OperatorData, coupling: CouplingData) -> _LatticePlan:
        plan = data.lattice
        assert plan is not None
        tiles = data.lattice_tiles(self.tile_shape(coupling))
        assert tiles is not None
        src = self.source(data, coupling)
        kernel = (load_lattice_kernel(src) if src is not None else None) \
            or lattice_kernel.run_lattice
        far = None
        if data.far_pairs is not None:
            rows, mats = data.far_pairs
            # a source slot for every far row (after the coupling's rows, before its
            # zero row, which stays last)
            srow = coupling.srow.copy()
            nsrc = coupling.source_rows.size
            new = rows[srow[rows] == nsrc]
            srow[srow == nsrc] = nsrc + new.size
            srow[new] = nsrc + np.arange(new.size)
            Pp = coupling.Pp
            svf = np.zeros((nsrc + new.size + 1) * Pp)
            svf[:nsrc * Pp] = coupling.svf[:nsrc * Pp]
            far = _FarPairs(rows, mats, np.ascontiguousarray(coupling.dense), srow[rows],
                            srow, svf, coupling.P, Pp)
        return _LatticePlan(lattice_arrays(tiles, plan),
                            lattice_buffers(tiles, coupling.Pp, _threads()), coupling.kernel,
                            kernel, far)

    def apply(self, plan: _LatticePlan, epilogue: Epilogue) -> float:
        if plan.far is not None:
            # the far pairs (a shape's interpolated ghosts), which the tiles do not reach:
            # F = Σ_k (W_k T) C_k on their rows, given to the kernel as a source
            f = plan.far
            n = epilogue.srow.size
            T = epilogue.Tf.reshape(n, epilogue.ldt)[:, :f.P]
            F = np.zeros((f.rows.size, f.P))
            for W, C in zip(f.mats, f.dense):
                F += (W @ T) @ C
            svf = f.svf * epilogue.cs
            svf.reshape(-1, f.Pp)[f.slots, :f.P] += F
            epilogue = epilogue._replace(cs=1.0, srow=f.srow, svf=svf)
        with numba.parallel_chunksize(1):
            return float(plan.kernel(plan.arrays, plan.coupling, epilogue, plan.scratch))


class ReferenceBackend:
    """The scipy sparse matrices (:mod:`sssph.operator.backends.reference`)."""

    name = "scipy"

    def plan(self, data: OperatorData, coupling: CouplingData) -> ReferencePlan:
        art = (data.artificial.matrix if coupling.artificial and data.artificial is not None
               else None)
        return ReferencePlan(data.matrices, coupling.dense, art, coupling.coupling.norms,
                             coupling.source, coupling.extras)

    def apply(self, plan: ReferencePlan, epilogue: Epilogue) -> float:
        n, P = plan.source.shape
        T = np.ascontiguousarray(epilogue.Tf.reshape(n, epilogue.ldt)[:, :P])
        return epilogue_numpy(apply_reference(plan, T), plan.source, epilogue)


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
        numba kernels (on a lattice, the stencil kernel for P > 1), the CSR-tile kernel
        alone, or the scipy sparse matrices (a second backend, not an independent
        reference: it shares the pattern and sources).
    positions : (N, 2) array, optional
        Particle positions [m]; with ``spacing``, lets the compiled backend recognise a
        lattice and use the stencil kernel
        (:func:`sssph.operator.backends.lattice.plan_lattice`).
    spacing : tuple of float, optional
        Lattice spacing (dx, dy) [m].
    inputs : tuple of InputSource, optional
        Random scalar inputs (wall temperatures, fluxes, a heat source) per unit value;
        their chaos coefficients come with the coupling
        (:attr:`~sssph.operator.coupling.ModeCoupling.input_modes`).
    diffusion_scales : bool
        The artificial diffusion's coefficient is proportional to the (random) heat
        capacity (a given signal velocity), rather than deterministic
        (:class:`~sssph.operator.data.ArtificialDiffusion`).

    Examples
    --------
    >>> from sssph.config import load_case
    >>> from sssph.driver.problem import build_problem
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
                 spacing: tuple[float, ...] | None = None,
                 inputs: tuple[InputSource, ...] = (),
                 diffusion_scales: bool = False) -> None:
        kappa = np.ascontiguousarray(np.atleast_2d(np.asarray(kappa, np.float64).T).T)
        if kappa.shape != (pattern.n, coupling.n_terms):
            raise ValueError(f"kappa has shape {kappa.shape}, expected "
                             f"({pattern.n}, {coupling.n_terms})")
        data = OperatorData.build(pattern, kappa, rho_c, volumes, flux_source, form,
                                  diffusion, positions, spacing, tuple(inputs),
                                  diffusion_scales)
        self._init(data, coupling, backend)

    @classmethod
    def from_data(cls, data: OperatorData, coupling: ModeCoupling,
                  backend: str = "compiled") -> "GalerkinOperator":
        """An operator on existing :class:`OperatorData` (shared, not copied)."""
        op = cls.__new__(cls)
        op._init(data, coupling, backend)
        return op

    def _init(self, data: OperatorData, coupling: ModeCoupling, backend: str) -> None:
        if backend not in OPERATOR_BACKENDS:
            raise ValueError(f"unknown operator backend {backend!r}; allowed: "
                             f"{', '.join(sorted(OPERATOR_BACKENDS))}")
        if coupling.n_terms > data.n_terms:
            raise ValueError(f"the coupling has {coupling.n_terms} conductivity terms, "
                             f"kappa {data.n_terms}")
        #: the coupling-independent data (shared by :meth:`with_coupling`)
        self.data = data
        #: the coupling's data
        self.cdata = CouplingData.build(data, coupling)
        #: the backend name (``sph.operator``)
        self.backend = backend
        self._tile_size = tile_size(2 * self.cdata.Pp)
        self._lattice_tile = lattice_tile_shape(self.cdata.Pp)
        self._ones_n = np.ones(self.n)
        self._ones_p = np.ones(self.P)
        self._ones_pp = np.zeros(self.cdata.Pp)      # _ones_p padded to the Pp lanes
        self._ones_pp[:self.P] = 1.0
        self._specialize = (coupling.samples is None      # sample batches change values
                            and default_specialize(self.n, self.P, self.cdata.entries.value.size))
        self._parts: tuple[str, ...] | None = None
        self._plans: dict[tuple[Any, ...], Any] = {}     # plan of each backend choice
        self._choose()

    # ------------------------------------------------------------------ attributes
    @property
    def n(self) -> int:
        """Number of particles N."""
        return self.data.n

    @property
    def P(self) -> int:
        """Number of chaos terms P."""
        return self.cdata.P

    @property
    def coupling(self) -> ModeCoupling:
        """The chaos coupling."""
        return self.cdata.coupling

    @property
    def norms(self) -> FloatArray:
        """(P,) E[Ψ_β²]."""
        return self.cdata.coupling.norms

    @property
    def pattern(self) -> ConductionPattern:
        """The pair pattern."""
        return self.data.pattern

    @property
    def kappa(self) -> FloatArray:
        """(N, K) conductivity terms [W/(m K)]."""
        return self.data.kappa

    @property
    def form(self) -> str:
        """Pair conductivity form."""
        return self.data.form

    @property
    def volumes(self) -> FloatArray:
        """(N,) particle volumes [m^d]."""
        return self.data.volumes

    @property
    def rho_c(self) -> FloatArray:
        """(N,) ρc [J/(m^3 K)]."""
        return self.data.rho_c

    @property
    def diffusion(self) -> float:
        """ρc α_u v_sig of the artificial diffusion [W/(m^2 K)] (0: off)."""
        return self.data.diffusion

    @property
    def flux_source(self) -> FloatArray | None:
        """(N,) flux source [W/m^3] or None."""
        return self.data.flux_source

    @property
    def entries(self) -> CouplingEntries:
        """The coupling entries as the kernels read them."""
        return self.cdata.entries

    @property
    def source(self) -> FloatArray:
        """(N, P) boundary and flux sources s [W/m^3]."""
        return self.cdata.source

    def with_conductivity(self, kappa: FloatArray, coupling: ModeCoupling) -> "GalerkinOperator":
        """The same particles and sources with other conductivity terms κ (N, K) and
        their coupling (e.g. sampled fields of a non-linear conductivity law); the pair
        pattern is shared, the pair sums are rebuilt."""
        kappa = np.ascontiguousarray(np.atleast_2d(np.asarray(kappa, np.float64).T).T)
        return GalerkinOperator.from_data(self.data.with_kappa(kappa), coupling, self.backend)

    def with_coupling(self, coupling: ModeCoupling) -> "GalerkinOperator":
        """The same particles and conductivity terms with another coupling (e.g. a batch
        of deterministic samples, :meth:`ModeCoupling.batch`); pair data are shared,
        not rebuilt."""
        return GalerkinOperator.from_data(self.data, coupling, self.backend)

    # ------------------------------------------------------------------ backend
    def _choose(self) -> None:
        """Choose the backend once (and again when :attr:`specialize` or a tile size
        changes); a plan built before for the same choice is reused, so that switching
        back and forth costs nothing."""
        backend: Backend
        if self.backend == "scipy":
            backend = ReferenceBackend()
            key: tuple[Any, ...] = ("scipy",)
        elif self.backend == "compiled" and self.P > 1 and self.data.lattice is not None:
            backend = LatticeBackend(self._specialize, self._lattice_tile, self._parts)
            key = ("lattice", self._specialize, self._lattice_tile, self._parts)
        else:
            backend = TiledBackend(self._tile_size)
            key = ("tiled", self._tile_size)
        self._backend = backend
        self._plan_key = key

    @property
    def tile_size(self) -> int:
        """Particles per tile of the CSR-tile kernel (results do not depend on it)."""
        return self._tile_size

    @tile_size.setter
    def tile_size(self, value: int) -> None:
        self._tile_size = int(value)
        self._choose()

    @property
    def lattice_tile(self) -> tuple[int, int]:
        """Lattice tile (sites along x, y) of the stencil kernel (results do not depend
        on it)."""
        return self._lattice_tile

    @lattice_tile.setter
    def lattice_tile(self, value: tuple[int, int]) -> None:
        self._lattice_tile = (int(value[0]), int(value[1]))
        self._choose()

    @property
    def specialize(self) -> bool:
        """Use the lattice kernel with this coupling compiled in
        (:mod:`sssph.operator.backends.generated`): by default for N >= 20 000 and
        2 <= P <= 20 (each structure compiles once per installation, about 20 s);
        ``SSSPH_SPECIALIZE=off`` / ``on`` overrides the default."""
        return self._specialize

    @specialize.setter
    def specialize(self, value: bool) -> None:
        if bool(value) != self._specialize:
            self._specialize = bool(value)
            self._choose()

    @property
    def uses_stencil(self) -> bool:
        """True when :meth:`fused` runs the lattice stencil kernel."""
        return isinstance(self._backend, LatticeBackend)

    @property
    def lattice(self) -> LatticePlan | None:
        """The lattice plan of the particles (None when they are not a lattice with an
        interior stencil, or no positions were given)."""
        return self.data.lattice

    def lattice_tiles(self, shape: tuple[int, int] | None = None) -> LatticeTiles | None:
        """The lattice cut into tiles of ``shape`` (default :attr:`lattice_tile`)."""
        return self.data.lattice_tiles(self._lattice_tile if shape is None else shape)

    def tiles(self, size: int | None = None) -> TileArrays:
        """The pattern cut into tiles of ``size`` particles (default :attr:`tile_size`)."""
        return self.data.tiles(self._tile_size if size is None else int(size))

    def plan(self) -> Any:
        """The chosen backend's plan (built on first use)."""
        plan = self._plans.get(self._plan_key)
        if plan is None:
            plan = self._plans[self._plan_key] = self._backend.plan(self.data, self.cdata)
        return plan

    @property
    def lattice_kernel(self) -> Any:
        """The lattice kernel the plan uses (None off the lattice backend)."""
        return self.plan().kernel if self.uses_stencil else None

    def profiling_variant(self, parts: tuple[str, ...]) -> "GalerkinOperator":
        """The same operator whose lattice kernel is the generic intrinsic template
        rendered with only ``parts`` of :data:`~sssph.operator.backends.generated.PARTS`
        (with fewer than all of them its results are wrong: for timing the parts,
        ``benchmarks/bench_profile.py``)."""
        op = GalerkinOperator.from_data(self.data, self.coupling, self.backend)
        op._specialize = self._specialize
        op._parts = tuple(parts)
        op._choose()
        return op

    def needs_compile(self) -> bool:
        """True when the first application will compile a rendered kernel (about 20 s)."""
        if not (self.uses_stencil and self._specialize) or self._plan_key in self._plans:
            return False
        assert isinstance(self._backend, LatticeBackend)
        src = self._backend.source(self.data, self.cdata)
        return src is not None and not lattice_kernel_compiled(src)

    def warm_up(self) -> bool:
        """Compile the kernel that :meth:`fused` will use, if that takes long (a rendered
        lattice kernel not yet in numba's cache): one application to zeros. Returns True
        when it compiled (callers may say so first: :meth:`needs_compile`)."""
        if not self.needs_compile():
            return False
        self.prime()
        return True

    def prime(self) -> None:
        """Compile (or load from numba's cache) the kernel of :meth:`fused`: one
        application to zeros, whose result is discarded."""
        z = np.zeros((self.n, self.P))
        self.fused(z, np.empty_like(z))

    def mean_block(self, theta: float) -> MeanBlock | None:
        r"""The mean block :math:`V(\rho c - \theta L_0)` on the tiles (None with
        artificial diffusion, whose extra matrix is not in the pattern)."""
        d = self.data
        if d.artificial is not None:
            return None
        pat = d.pattern
        tiles = self.tiles()
        vrow = np.repeat(d.volumes, np.diff(pat.indptr))
        a = -theta * vrow * d.signed_weights * pat.pair_conductivity(d.kappa[:, 0], d.form)
        diag = d.volumes * (d.rho_c + theta * d.pair_sums[:, 0])
        return MeanBlock(tiles, np.ascontiguousarray(a), diag)

    def pair_conductivities(self) -> FloatArray:
        """(nnz, K) pair conductivities κ_{k,p} (built on first use)."""
        return self.data.pair_conductivities

    # ------------------------------------------------------------------ application
    def fused(self, T: FloatArray, out: FloatArray, *, cx: float = 0.0,
              X: FloatArray | None = None, xs: FloatArray | None = None,
              xp: FloatArray | None = None, gs: FloatArray | None = None,
              gp: FloatArray | None = None, cs: float = 0.0) -> float:
        r"""One pass of the operator with an epilogue, for the integrators:

        .. math:: out_{iβ} = c_x\, x_i\, x_β\, X_{iβ} + g_i\, g_β\,((G T)_{iβ} + c_s s_{iβ}),

        and returns :math:`\sum_{iβ} X_{iβ}\, out_{iβ}` when cx ≠ 0, else 0 (X defaults
        to T; the scalings xs, gs (N,) and xp, gp (P,) default to 1). T, X and out are
        (N, ≥P) C arrays (rows may be padded: the first P columns are the state; of a
        padded out, columns P up to P rounded to 8 are set to 0 and later ones are not
        touched). Examples: ``rhs`` is cs = 1; ``time_derivative`` is cs = 1,
        g = 1/(ρc E[Ψ²]); an explicit stage T + h f(U) is fused(U, out, cx=1, X=T, cs=1,
        gs=h/ρc, gp=1/E[Ψ²]).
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
        art = self.data.artificial
        if (art is not None or self.cdata.extras) and self.backend != "scipy":
            # the compiled pass without epilogue, the artificial diffusion and the
            # inputs' matrices, then the epilogue in numpy
            g = np.empty((n, P))
            self._pass(T, g, 0.0, g, self._ones_n, self._ones_p, self._ones_n,
                       self._ones_p, 0.0)
            Tc = np.ascontiguousarray(T[:, :P])
            if art is not None and self.cdata.artificial:
                spmm_add(art.indptr, art.indices, art.data, art.diagonal, self.norms, Tc, g)
            K = self.cdata.extra_matrix
            if K is not None:
                g.reshape(-1)[:] += K @ Tc.reshape(-1)
            return epilogue_numpy(g, self.source, self._epilogue(T, out, cx, X, xs, xp, gs,
                                                                  gp, cs))
        return self._pass(T, out, cx, X, xs, xp, gs, gp, cs)

    def _epilogue(self, T: FloatArray, out: FloatArray, cx: float, X: FloatArray,
                  xs: FloatArray, xp: FloatArray, gs: FloatArray, gp: FloatArray,
                  cs: float) -> Epilogue:
        xpp = self._ones_pp if xp is self._ones_p else self._padded(xp)
        gpp = self._ones_pp if gp is self._ones_p else self._padded(gp)
        return Epilogue(T.reshape(-1), T.shape[1], out.reshape(-1), out.shape[1], float(cx),
                        X.reshape(-1), X.shape[1], xs, xpp, gs, gpp, float(cs),
                        self.cdata.srow, self.cdata.svf)

    def _padded(self, v: FloatArray) -> FloatArray:
        """A mode scaling (P,) padded with zeros to the kernels' Pp lanes."""
        out = np.zeros(self.cdata.Pp)
        out[:self.P] = v
        return out

    def _pass(self, T: FloatArray, out: FloatArray, cx: float, X: FloatArray, xs: FloatArray,
              xp: FloatArray, gs: FloatArray, gp: FloatArray, cs: float) -> float:
        """One pass through the chosen backend."""
        return self._backend.apply(self.plan(),
                                   self._epilogue(T, out, cx, X, xs, xp, gs, gp, cs))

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
        plan = self.plan() if self.backend == "scipy" else ReferenceBackend().plan(
            self.data, self.cdata)
        return apply_reference(plan, T)

    def rhs(self, T: FloatArray, out: FloatArray | None = None) -> FloatArray:
        """Right-hand side G T + s [W/m^3]."""
        T, out = self._check_state(T, out)
        self.fused(T, out, cs=1.0)
        return out

    @property
    def inverse_mass(self) -> tuple[FloatArray, FloatArray]:
        """(1/ρc (N,), 1/E[Ψ²] (P,)): the factors of M⁻¹ = 1/(ρc E[Ψ²])."""
        return 1.0 / self.rho_c, 1.0 / self.norms

    def time_derivative(self, T: FloatArray, out: FloatArray | None = None) -> FloatArray:
        """dT/dt = (G T + s) / (ρc E[Ψ²]) [K/s]."""
        T, out = self._check_state(T, out)
        gs, gp = self.inverse_mass
        self.fused(T, out, cs=1.0, gs=gs, gp=gp)
        return out

    # ------------------------------------------------------------------ matrices
    def matrices(self) -> list[sp.csr_matrix]:
        """The N x N SPH conduction matrices L_k, k = 0..M (built on first use)."""
        return self.data.matrices

    def mean_matrix(self) -> sp.csr_matrix:
        """The deterministic part acting on each mode (per unit E[Ψ²]): L_0 plus the
        artificial diffusion, (N, N) [W/(m^3 K)] (built on first use, without the other
        L_k)."""
        return self.data.mean_matrix

    def assembled(self) -> sp.csr_matrix:
        r"""The full (NP, NP) matrix of G in row-major order (index i P + β):
        :math:`\sum_k L_k \otimes C_k^T` (plus the artificial diffusion). For small N."""
        C = self.cdata.dense
        A = sum(sp.kron(L, sp.csr_matrix(C[k].T)) for k, L in enumerate(self.matrices()))
        if self.cdata.artificial and self.data.artificial is not None:
            A = A + sp.kron(self.data.artificial.matrix, sp.diags(self.norms))
        for R, C in self.cdata.extras:
            A = A + sp.kron(R, sp.csr_matrix(C.T))
        return sp.csr_matrix(A)

    def steady_state(self) -> FloatArray:
        """Solve G T + s = 0 for the steady chaos coefficients (N, P) (direct solve)."""
        import scipy.sparse.linalg as spla

        x = spla.spsolve(self.assembled().tocsc(), -self.source.ravel())
        return np.asarray(x).reshape(self.n, self.P)

    @property
    def symmetric(self) -> bool:
        """True when V·G is symmetric (arithmetic form, no convection wall: a convection
        ghost's lever depends on its own source's distance to the wall; mirror ghosts, not
        a shape's interpolated ones), so CG applies;
        else the implicit solves use GMRES."""
        return (self.form == "arithmetic" and self.pattern.robin is None
                and self.pattern.symmetric)

    @property
    def nearly_symmetric(self) -> bool:
        """True when V·G is not symmetric only through its wall rows' folding (a shape's
        interpolated ghosts) or the consistent weights of jittered particles, with the
        arithmetic form and no convection wall: the implicit solves try CG first."""
        return (self.form == "arithmetic" and self.pattern.robin is None
                and not self.pattern.symmetric)

    # ------------------------------------------------------------------ bounds
    def well_posedness(self) -> WellPosedness:
        r"""Range of the pair Galerkin conductivities
        :math:`\kappa_{0,p} \mp r_{p+1} \|\kappa_{1:M,p}\|_2` (docs/theory.md, section 2)."""
        r = self.coupling.radius
        pat = self.pattern
        arith = self.form == "arithmetic"
        if self.coupling.expansion or (self.coupling.transform is not None
                                       and self.coupling.samples is None):
            # exact eigenvalue bounds per particle (with a random heat capacity, of the
            # transformed coupling: relative to the mean ρc); a pair's lies within its
            # two particles'
            lo, hi = expansion_bounds(self.kappa, self.cdata.dense, self.norms)
            p = int(np.argmin(lo))
            return WellPosedness(float(lo[p]), float(hi.max()), p, 0.0, float(np.inf))
        if self.coupling.samples is not None:
            # a batch of deterministic samples: the extreme sampled pair conductivities
            xi = self.coupling.samples
            full = np.ascontiguousarray(np.column_stack([np.ones(xi.shape[0]), xi]))
            lo, hi = pair_range_samples(pat.indptr, pat.col, self.kappa, arith, full)
            Q = self.coupling.transform
            if Q is not None:
                # each sample's own ρc, relative to the mean (Q = diag(√(ρc̄/ρc_s)))
                q2 = np.diag(Q) ** 2
                lo, hi = lo * float(q2.min()), hi * float(q2.max())
            p = int(np.argmin(lo))
            return WellPosedness(float(lo[p]), float(hi.max()), p, 0.0, float(np.inf))
        lo, hi, fac = pair_range(pat.indptr, pat.col, self.kappa, arith, float(r))
        p = int(np.argmin(lo))
        return WellPosedness(float(lo[p]), float(hi.max()), p, r, float(fac.min()))

    def max_conductivity(self) -> float:
        """Largest Galerkin pair conductivity plus the artificial diffusion's equivalent
        [W/(m K)] (for the explicit time-step bound)."""
        k = self.well_posedness().maximum
        if self.data.artificial is not None:
            # V_j |W'| rho c alpha v  vs  2 V_j |F| k: equivalent k ~ (r^2+eta^2)/(2 r) * D
            pw = self.pattern.weight
            ratio = np.where(pw > 0, self.pattern.diffusion_weight / np.maximum(pw, 1e-300), 0)
            k += float(np.max(ratio)) * self.diffusion
        if self.pattern.robin is not None:
            # a convection lever w_p c_p on the pair weights: c_p adds to k_p, times its
            # mode coupling's largest relative eigenvalue (1, or with a random heat
            # capacity that of Qᵀ D Q), plus a random film coefficient's terms: each
            # sub-input n's lever c_{p,n} (relative to c_p, by the matrices' row sums)
            # times its mode coupling's largest relative eigenvalue, summed (a bound by
            # the triangle inequality; the smooth lever's c_{p,n} fall fast, while the
            # couplings of high degrees grow)
            d = 1.0 / np.sqrt(self.norms)

            def relative(C: FloatArray) -> float:
                return float(np.abs(np.linalg.eigvalsh(0.5 * (C + C.T) * d[:, None]
                                                       * d[None, :])).max())

            def row_norm(A: sp.csr_matrix) -> float:
                return float(np.abs(A).sum(axis=1).max()) if A.nnz else 0.0

            extras = self.cdata.extras
            ni = self.cdata.input_extras
            art = self.data.artificial
            levers = art.parts[1] if art is not None else None
            scale = row_norm(levers[0]) if levers is not None else 0.0
            spread = sum(row_norm(A) / scale * relative(C) for A, C in extras[:ni]) \
                if scale > 0 else 0.0
            base = 1.0 if self.cdata.artificial else relative(extras[-1][1])
            k += float(np.max(np.abs(self.pattern.robin))) * (base + spread)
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
assert tuple(OPERATOR_BACKENDS) == OPERATOR_BACKEND_NAMES
