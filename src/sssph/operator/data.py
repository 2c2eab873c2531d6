r"""The data of the Galerkin operator: what depends on the particles and conductivity
only (:class:`OperatorData`, shared by every coupling), and what depends on the chaos
coupling too (:class:`CouplingData`).

Both are frozen; derived arrays that not every backend needs (tiles, the lattice plan,
the sparse matrices) are built on first use and kept with the data, so operators that
share the data (:meth:`sssph.operator.galerkin.GalerkinOperator.with_coupling`) build
them once.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from sssph._kernels.simd import LANES
from sssph.operator.backends.arguments import KernelCoupling
from sssph.operator.backends.csr import TileArrays, build_tiles, pair_sums
from sssph.operator.backends.lattice import LatticePlan, LatticeTiles, build_lattice_tiles, \
    plan_lattice
from sssph.operator.coupling import CouplingEntries, ModeCoupling, coupling_entries
from sssph.operator.choices import CONDUCTIVITY_FORMS
from sssph.sph.conduction import ConductionPattern, laplacian_matrix, robin_matrix

__all__ = ["OperatorData", "CouplingData", "ArtificialDiffusion", "InputSource", "InputTerm",
           "CONDUCTIVITY_FORMS"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class InputSource:
    """Where a random scalar input acts, per unit of its value: through ghost offsets
    (a wall temperature: ``offset`` (nnz,) [1], the pairs' a_p for a unit value) and/or
    as a volumetric source (a heat flux's levers, a heat source: ``volume`` (N,)
    [W/m^3 per unit]); an input that multiplies the temperature (a film coefficient)
    also has a ``matrix`` (N, N) [W/(m^3 K)], applied to the state and coupled across
    the modes by the coupling's ``input_couplings``; ``lever`` (nnz,) [W/(m K) per unit],
    where given, the per-pair levers c_p that ``volume`` (Σ_p w_p c_p) and ``matrix``
    (−w_p c_p at (i, j_p)) are made of (a film coefficient's; for the wall powers)."""

    offset: FloatArray | None = None
    volume: FloatArray | None = None
    matrix: sp.csr_matrix | None = None
    lever: FloatArray | None = None


@dataclass(frozen=True, eq=False)
class InputTerm:
    r"""An :class:`InputSource` on the conductivity terms: ``boundary`` (N, K) the pair
    sums :math:`b^r_{k,i} = \sum_p w_p \kappa_{k,p} a^r_p` of its offsets (None without),
    ``volume`` (N,) its volumetric source (None without), ``diffusion`` (N,) the
    artificial diffusion's share of its offsets (None without)."""

    boundary: FloatArray | None
    volume: FloatArray | None
    matrix: sp.csr_matrix | None = None
    diffusion: FloatArray | None = None


@dataclass(frozen=True, eq=False)
class ArtificialDiffusion:
    r"""The terms whose coefficient does not depend on the conductivity's germs: the
    artificial diffusion of the paper's eq. (18),
    :math:`\sum_j V_j |W'_{ij}|\, \rho c\,\alpha_u v_{sig} (T_j - T_i)`, and the
    convection walls' levers (:func:`sssph.sph.conduction.robin_matrix`).

    In the chaos variables such a term :math:`A T` projects to :math:`(A T) E` with E
    the (P, P) Galerkin matrix of its coefficient's random factor: diag E[Ψ²] for a
    deterministic coefficient (the levers; the artificial diffusion with the default
    signal velocity, whose ρc cancels), :math:`E[\rho c\, \Psi_\alpha\Psi_\beta] /
    \overline{\rho c}` for one proportional to a random heat capacity (the artificial
    diffusion with a given ``sph.signal_velocity``: ``scales``). Without a random heat
    capacity both are diag E[Ψ²] and the whole matrix is applied at once.

    indptr, indices, data : the off-diagonal part of the whole matrix in CSR;
    diagonal : (N,); matrix : the whole (N, N) csr_matrix [W/(m^3 K)]; source : (N,) its
    boundary source [W/m^3]; parts : the matrix and source of each of the two terms
    (diffusion, levers), None for an absent one; scales : True when the diffusion's
    coefficient is proportional to ρc.
    """

    indptr: NDArray[np.int64]
    indices: NDArray[np.int64]
    data: FloatArray
    diagonal: FloatArray
    matrix: sp.csr_matrix
    source: FloatArray
    parts: tuple[tuple[sp.csr_matrix, FloatArray] | None,
                 tuple[sp.csr_matrix, FloatArray] | None] = (None, None)
    scales: bool = False


@dataclass(frozen=True, eq=False)
class OperatorData:
    r"""Everything of the operator that does not depend on the chaos coupling.

    Attributes
    ----------
    pattern : ConductionPattern
        Pair pattern with geometric weights w_p, signs s_p, offsets a_p, flux levers.
    kappa : (N, K) float64
        Conductivity terms κ_{k,i} [W/(m K)] (k = 0 the mean).
    form : {"arithmetic", "neighbour"}
        Pair conductivity.
    rho_c, volumes : (N,) float64
        ρc [J/(m^3 K)] and V [m^d].
    flux_source : (N,) float64 or None
        Deterministic flux source [W/m^3] (mean mode only).
    diffusion : float
        ρc α_u v_sig [W/(m^2 K)] of the artificial diffusion (0: off).
    positions : (N, d) float64 or None; spacing : tuple or None
        Where the particles sit, to recognise a lattice.
    signed_weights : (nnz,) float64
        w_p s_p.
    pair_sums : (N, K) float64
        :math:`d_{k,i} = \sum_p w_p \kappa_{k,p}` (the diagonal coefficients).
    boundary_sums : (N, K) float64
        :math:`b_{k,i} = \sum_p w_p \kappa_{k,p} a_p` (the ghost offsets' sources).
    kdt : (2K, N) float64
        κᵀ over dᵀ (the kernels' column tables).
    half : (float, float)
        (½, ½) for the arithmetic form, (0, 1) for the neighbour form.
    artificial : ArtificialDiffusion or None
    inputs : tuple of InputTerm
        The random scalar inputs' sources per unit value (their chaos coefficients come
        with the coupling: :attr:`ModeCoupling.input_modes`).
    sources : tuple of InputSource
        The same inputs as given (to rebuild the data with other conductivity terms:
        :meth:`with_kappa`).
    """

    pattern: ConductionPattern
    kappa: FloatArray
    form: str
    rho_c: FloatArray
    volumes: FloatArray
    flux_source: FloatArray | None
    diffusion: float
    positions: FloatArray | None
    spacing: tuple[float, ...] | None
    signed_weights: FloatArray
    pair_sums: FloatArray
    boundary_sums: FloatArray
    kdt: FloatArray
    half: tuple[float, float]
    artificial: ArtificialDiffusion | None
    inputs: tuple[InputTerm, ...] = ()
    sources: tuple[InputSource, ...] = ()
    _tiles: dict[int, TileArrays] = field(default_factory=dict, repr=False)
    _lattice_tiles: dict[tuple[int, int], LatticeTiles] = field(default_factory=dict,
                                                                 repr=False)

    @classmethod
    def build(cls, pattern: ConductionPattern, kappa: FloatArray, rho_c: float | FloatArray,
              volumes: FloatArray, flux_source: FloatArray | None = None,
              form: str = "arithmetic", diffusion: float = 0.0,
              positions: FloatArray | None = None,
              spacing: tuple[float, ...] | None = None,
              inputs: tuple[InputSource, ...] = (),
              diffusion_scales: bool = False) -> "OperatorData":
        """The pair sums d, b (without storing the (nnz, K) pair conductivities), the
        signed weights and the artificial-diffusion matrix of a pattern and κ
        (``diffusion_scales``: the diffusion's coefficient is proportional to a random
        heat capacity, :class:`ArtificialDiffusion`)."""
        if form not in CONDUCTIVITY_FORMS:
            raise ValueError(f"unknown conductivity form {form!r}; allowed: "
                             f"{', '.join(CONDUCTIVITY_FORMS)}")
        n, K = kappa.shape
        dcoef = np.empty((n, K))
        bk = np.empty((n, K))
        pair_sums(pattern.indptr, pattern.col, pattern.weight, pattern.offset, kappa,
                  form == "arithmetic", dcoef, bk)
        art = None
        robin = robin_matrix(pattern)
        diff = (laplacian_matrix(pattern, np.full(pattern.nnz, diffusion),
                                 weight=pattern.diffusion_weight) if diffusion > 0.0 else None)
        if diff is not None or robin is not None:
            La, ba = sp.csr_matrix((pattern.n, pattern.n)), np.zeros(pattern.n)
            for part in (diff, robin):
                if part is not None:
                    La, ba = (La + part[0]).tocsr(), ba + part[1]
            off = La.copy()
            off.setdiag(0.0)
            off.eliminate_zeros()
            art = ArtificialDiffusion(off.indptr.astype(np.int64), off.indices.astype(np.int64),
                                      off.data.copy(), La.diagonal().copy(), La.tocsr(), ba,
                                      (diff, robin), bool(diffusion_scales and diff is not None))
        n_ = pattern.n
        terms = []
        for inp in inputs:
            b: FloatArray | None = None
            vol: FloatArray | None = None
            dvol: FloatArray | None = None
            if inp.offset is not None:
                off = np.ascontiguousarray(inp.offset, np.float64)
                b = np.empty((n, K))
                pair_sums(pattern.indptr, pattern.col, pattern.weight, off, kappa,
                          form == "arithmetic", np.empty((n, K)), b)
                if diffusion > 0.0:
                    dvol = np.bincount(pattern.rows(), weights=diffusion *
                                       pattern.diffusion_weight * off,
                                       minlength=n).astype(np.float64)
            if inp.volume is not None:
                vol = np.broadcast_to(np.asarray(inp.volume, np.float64), (n,)).copy()
            terms.append(InputTerm(b, vol, inp.matrix, dvol))
        return cls(pattern, kappa, form,
                   np.broadcast_to(np.asarray(rho_c, np.float64), (n_,)).copy(),
                   np.asarray(volumes, np.float64),
                   None if flux_source is None else np.asarray(flux_source, np.float64),
                   float(diffusion), positions, spacing,
                   np.ascontiguousarray(pattern.weight * pattern.sign), dcoef, bk,
                   np.ascontiguousarray(np.vstack([kappa.T, dcoef.T])),
                   (0.5, 0.5) if form == "arithmetic" else (0.0, 1.0), art, tuple(terms),
                   tuple(inputs))

    def with_kappa(self, kappa: FloatArray) -> "OperatorData":
        """The data of the same particles, sources and options with other conductivity
        terms κ (N, K')."""
        return OperatorData.build(self.pattern, kappa, self.rho_c, self.volumes,
                                  self.flux_source, self.form, self.diffusion, self.positions,
                                  self.spacing, self.sources,
                                  self.artificial is not None and self.artificial.scales)

    @property
    def n(self) -> int:
        """Number of particles N."""
        return self.pattern.n

    @property
    def n_terms(self) -> int:
        """Conductivity terms K = M + 1."""
        return int(self.kappa.shape[1])

    def tiles(self, size: int) -> TileArrays:
        """The pattern cut into tiles of ``size`` consecutive particles with their halos
        (:func:`sssph.operator.backends.csr.build_tiles`), built once per size."""
        if size not in self._tiles:
            hp, halo, lcol = build_tiles(self.pattern.indptr, self.pattern.col, size)
            self._tiles[size] = TileArrays(int(size), self.pattern.indptr, lcol,
                                           self.signed_weights, hp, halo, self.kappa, self.kdt)
        return self._tiles[size]

    @cached_property
    def lattice(self) -> LatticePlan | None:
        """The :class:`~sssph.operator.backends.lattice.LatticePlan` of the particles, or None
        when they are not a lattice with an interior stencil (or no positions were given)."""
        if self.positions is None or self.spacing is None:
            return None
        return plan_lattice(self.pattern, self.signed_weights, self.positions, self.spacing)

    def lattice_tiles(self, shape: tuple[int, int]) -> LatticeTiles | None:
        """The lattice cut into tiles of ``shape`` sites (None without a lattice), built
        once per shape."""
        plan = self.lattice
        if plan is None:
            return None
        key = (int(shape[0]), int(shape[1]))
        if key not in self._lattice_tiles:
            self._lattice_tiles[key] = build_lattice_tiles(plan, self.pattern,
                                                           self.signed_weights, self.kdt, *key)
        return self._lattice_tiles[key]

    @cached_property
    def far_pairs(self) -> tuple[NDArray[np.int64], list[sp.csr_matrix]] | None:
        r"""The lattice's far pairs (:attr:`LatticePlan.far`) as the rows R that hold them
        and, per conductivity term k, the (R, N) matrix of their off-diagonal part
        :math:`w_p s_p \kappa_{k,p}` (the diagonal is in the pair sums); None without.
        The lattice kernel adds :math:`\sum_k (W_k T) C_k` to those rows."""
        plan = self.lattice
        if plan is None or plan.far is None:
            return None
        far = np.flatnonzero(plan.far)
        r_all = self.pattern.rows()[far]
        rows, local = np.unique(r_all, return_inverse=True)
        col = self.pattern.col[far]
        a_half, b_half = self.half
        mats = []
        for k in range(self.n_terms):
            kp = a_half * self.kappa[r_all, k] + b_half * self.kappa[col, k]
            W = sp.csr_matrix((self.signed_weights[far] * kp, (local, col)),
                              shape=(rows.size, self.n))
            W.sum_duplicates()
            mats.append(W)
        return rows.astype(np.int64), mats

    @cached_property
    def pair_conductivities(self) -> FloatArray:
        """(nnz, K) pair conductivities κ_{k,p} (40 bytes per pair at K = 5; the compiled
        backends never form them)."""
        return self.pattern.pair_conductivity(self.kappa, self.form)

    @cached_property
    def matrices(self) -> list[sp.csr_matrix]:
        """The N x N SPH conduction matrices L_k, k = 0..M."""
        pk = self.pair_conductivities
        return [laplacian_matrix(self.pattern, pk[:, k])[0] for k in range(self.n_terms)]

    @cached_property
    def mean_matrix(self) -> sp.csr_matrix:
        """L_0 plus the artificial diffusion, (N, N) [W/(m^3 K)] (without building the
        other L_k unless they are built already)."""
        if "matrices" in self.__dict__:
            L0 = self.matrices[0]
        else:
            L0 = laplacian_matrix(self.pattern, self.pattern.pair_conductivity(
                self.kappa[:, 0], self.form))[0]
        if self.artificial is not None:
            L0 = (L0 + self.artificial.matrix).tocsr()
        return L0

    @cached_property
    def columns32(self) -> NDArray[np.uint32]:
        """The pattern's columns as uint32 (the P = 1 kernel's)."""
        return self.pattern.col.astype(np.uint32)


@dataclass(frozen=True, eq=False)
class CouplingData:
    r"""What the operator needs of one chaos coupling.

    Attributes
    ----------
    coupling : ModeCoupling
    entries : CouplingEntries
        The kernels' form of the coupling.
    kernel : KernelCoupling
        The entries with the pair form's halves, P and Pp.
    source_rows : (R,) int64
        Particles with a non-zero source.
    srow : (N,) int64
        Row of each particle in ``sval`` (R for those without a source: a zero row).
    sval : (R+1, P) float64
        The source rows and a zero row [W/m^3].
    svf : ((R+1) Pp,) float64
        ``sval`` padded to Pp lanes, flat.
    extras : tuple of (csr_matrix, (P, P) array)
        The inputs' matrices A and their mode couplings C: G T gains Σ (A T) C (with a
        change of variables, the artificial diffusion's and the levers' too).
    artificial : bool
        True when the operator's :class:`ArtificialDiffusion` is applied as
        :math:`(A T)\,\mathrm{diag}(E[\Psi^2])`; False without one, or when it is in
        ``extras``.
    input_extras : int
        How many of ``extras`` are the inputs' (the first ones).
    """

    coupling: ModeCoupling
    entries: CouplingEntries
    kernel: KernelCoupling
    source_rows: NDArray[np.int64]
    srow: NDArray[np.int64]
    sval: FloatArray
    svf: FloatArray
    extras: tuple[tuple[sp.csr_matrix, FloatArray], ...] = ()
    artificial: bool = False
    input_extras: int = 0

    @property
    def P(self) -> int:
        """Number of chaos terms."""
        return self.coupling.size

    @property
    def Pp(self) -> int:
        """P rounded up to whole 8-lane vectors."""
        return self.kernel.Pp

    @classmethod
    def build(cls, data: OperatorData, coupling: ModeCoupling) -> "CouplingData":
        r"""The sources of every mode and the kernels' coupling.

        Ghost offsets enter as :math:`s_{i\beta} = \sum_k \sum_\alpha c_{k\alpha\beta}
        u_\alpha b_{k,i}` with u the coefficients of the constant 1 (e_0, or a sample
        batch's ones), the flux and the artificial diffusion's boundary source as
        :math:`u_\beta E[\Psi_\beta^2]\, s_i`. A random scalar input r enters the same
        way with its fluctuation's coefficients :math:`u^r` (``coupling.input_modes``)
        and its own sums :math:`b^r`, :math:`s^r` (:class:`InputTerm`). Only the rows
        with a source are kept.
        """
        P = coupling.size
        source = np.zeros((data.n, P))
        target = coupling                       # whose entries the kernels use
        coupling = coupling.source_coupling or coupling
        Q = target.transform
        art = data.artificial
        D = np.diag(coupling.norms)
        # the mode matrix E of the artificial diffusion's coefficient (ArtificialDiffusion):
        # E[ρc Ψ_α Ψ_β]/ρc̄ = Q^{-T} D Q^{-1} when it scales with a random ρc, else D
        E_diff = D
        if Q is not None and art is not None and art.scales:
            Qi = np.linalg.inv(Q)
            E_diff = Qi.T @ D @ Qi

        def offsets(u: FloatArray, bk: FloatArray) -> None:
            m = u[coupling.alpha] != 0.0
            np.add.at(source.T, coupling.beta[m], (coupling.value[m] * u[coupling.alpha[m]])
                      [:, None] * bk[:, coupling.k[m]].T)

        u = coupling.constant
        offsets(u, data.boundary_sums)
        un = u * coupling.norms
        if data.flux_source is not None:
            source += data.flux_source[:, None] * un[None, :]
        if art is not None:
            diff, robin = art.parts
            if diff is not None:
                source += diff[1][:, None] * (u @ E_diff)[None, :]
            if robin is not None:
                source += robin[1][:, None] * un[None, :]
        modes = coupling.input_modes
        if data.inputs and modes is not None:
            if modes.shape != (len(data.inputs), P):
                raise ValueError(f"the coupling has input modes {modes.shape}, the operator "
                                 f"{len(data.inputs)} inputs and {P} modes")
            for term, ur in zip(data.inputs, modes):
                if term.boundary is not None:
                    offsets(ur, term.boundary)
                if term.volume is not None:
                    source += term.volume[:, None] * (ur * coupling.norms)[None, :]
                if term.diffusion is not None:
                    source += term.diffusion[:, None] * (ur @ E_diff)[None, :]
        if Q is not None:                       # T = U Qᵀ: the sources of U are S Q
            source = source @ Q
        coupling = target
        rows = np.flatnonzero(np.any(source != 0.0, axis=1))
        srow = np.full(data.n, rows.size, np.int64)
        srow[rows] = np.arange(rows.size)
        sval = np.ascontiguousarray(np.vstack([source[rows], np.zeros((1, P))]))
        Pp = LANES * (-(-P // LANES))
        svf = np.zeros((rows.size + 1) * Pp)
        svf.reshape(-1, Pp)[:, :P] = sval
        entries = coupling_entries(coupling)
        a_half, b_half = data.half
        kern = KernelCoupling(entries.k, entries.alpha, entries.beta, entries.value,
                              float(a_half), float(b_half), int(P), int(Pp))
        extras = []
        couplings = (coupling.source_coupling or coupling).input_couplings
        if couplings is not None:
            for term, C in zip(data.inputs, couplings):
                if term.matrix is None or not np.any(C):
                    continue
                if Q is not None:
                    C = Q.T @ C @ Q
                extras.append((term.matrix, np.ascontiguousarray(C)))
        n_inputs = len(extras)
        if art is not None and Q is not None:
            # in the variables U of T = U Qᵀ a term (A T) E becomes (A U) Qᵀ E Q: not
            # diagonal unless E is the mass's own B/ρc̄ (then D)
            for part, E in zip(art.parts, (E_diff, D)):
                if part is not None:
                    extras.append((part[0], np.ascontiguousarray(Q.T @ E @ Q)))
        return cls(coupling, entries, kern, rows, srow, sval, svf, tuple(extras),
                   art is not None and Q is None, n_inputs)

    @cached_property
    def extra_matrix(self) -> sp.csr_matrix | None:
        r"""``extras`` as one (NP, NP) sparse matrix on the row-major state (index
        i P + β), :math:`\sum_r A_r \otimes C_r^T` without its zeros, so that
        :math:`\sum_r (A_r T) C_r` is one sparse product (a film coefficient's lever
        matrices have entries in the wall rows only, and its couplings
        :math:`E[\psi_n \Psi_\alpha \Psi_\beta]` only where α and β differ in that germ
        alone); None without extras."""
        if not self.extras:
            return None
        K = sp.csr_matrix((self.srow.size * self.P, self.srow.size * self.P))
        for A, C in self.extras:
            A = sp.csr_matrix(A, copy=True)
            A.eliminate_zeros()
            K = K + sp.kron(A, sp.csr_matrix(C.T), format="csr")
        K = sp.csr_matrix(K)
        K.eliminate_zeros()
        return K

    @cached_property
    def source(self) -> FloatArray:
        """(N, P) dense sources [W/m^3]."""
        src = np.zeros((self.srow.size, self.P))
        src[self.source_rows] = self.sval[:-1]
        return src

    @cached_property
    def dense(self) -> FloatArray:
        """(K, P, P) dense coupling tensor."""
        return self.coupling.dense()
