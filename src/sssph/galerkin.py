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
a :class:`~sssph.conduction.ConductionPattern`. The operator is applied to an (N, P)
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
mean mode only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable

import numba
import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from .conduction import ConductionPattern, laplacian_matrix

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
        """From a :class:`sssph.chaos.tensors.SparseTensor3` (fields k, alpha, beta,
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


# ----------------------------------------------------------------------------- kernels
_BLOCK = 256


@numba.njit(parallel=True, cache=True, fastmath=False, boundscheck=False)
def _apply_compiled(indptr, col, ws, kappa, dcoef, ck, ca, cb, cv, a_half, b_half,
                    T, Y, out):  # pragma: no cover - compiled
    n, P = T.shape
    nnzc = ck.size
    for i in numba.prange(n):
        for b in range(P):
            Y[i, b] = 0.0
        for e in range(nnzc):
            Y[i, cb[e]] += kappa[i, ck[e]] * cv[e] * T[i, ca[e]]
    nblk = (n + _BLOCK - 1) // _BLOCK
    for blk in numba.prange(nblk):
        A = np.empty(P)
        B = np.empty(P)
        stop = min(n, (blk + 1) * _BLOCK)
        for i in range(blk * _BLOCK, stop):
            for a in range(P):
                A[a] = 0.0
                B[a] = 0.0
            for p in range(indptr[i], indptr[i + 1]):
                j = col[p]
                w = ws[p]
                for a in range(P):
                    A[a] += w * T[j, a]
                    B[a] += w * Y[j, a]
            for b in range(P):
                out[i, b] = b_half * B[b]
            for e in range(nnzc):
                k = ck[e]
                out[i, cb[e]] += cv[e] * (a_half * kappa[i, k] * A[ca[e]]
                                          - dcoef[i, k] * T[i, ca[e]])


@numba.njit(parallel=True, cache=True, boundscheck=False)
def _spmm_add(indptr, col, val, diag, norms, T, out):  # pragma: no cover - compiled
    """out += norms * (A T) for a CSR matrix with separate diagonal."""
    n, P = T.shape
    for i in numba.prange(n):
        for a in range(P):
            acc = diag[i] * T[i, a]
            for p in range(indptr[i], indptr[i + 1]):
                acc += val[p] * T[col[p], a]
            out[i, a] += norms[a] * acc


def _precompute(pattern: ConductionPattern, kappa: FloatArray, form: str,
                diffusion: float) -> dict[str, Any]:
    """Coupling-independent pair data: pair conductivities, diagonal coefficients
    d_{k,i} = Σ_p w_p κ_{k,p}, boundary sums b_{k,i} = Σ_p w_p κ_{k,p} a_p, and the
    artificial-diffusion matrix."""
    n, K = kappa.shape
    rows = pattern.rows()
    pair_k = pattern.pair_conductivity(kappa, form)               # (nnz, K)
    wk = pattern.weight[:, None] * pair_k
    dcoef = np.ascontiguousarray(np.stack(
        [np.bincount(rows, weights=wk[:, k], minlength=n) for k in range(K)], axis=1))
    bk = np.stack([np.bincount(rows, weights=wk[:, k] * pattern.offset, minlength=n)
                   for k in range(K)], axis=1)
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
    return {"pair_k": pair_k, "dcoef": dcoef, "bk": bk, "art": art, "matrices": None}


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
    backend : {"compiled", "scipy"}
        numba kernel or the scipy reference.

    Examples
    --------
    >>> from sssph.case import load_case
    >>> from sssph.simulation import build_problem
    >>> prob = build_problem(load_case("paper-dirichlet", ["domain.resolution=12"]))
    >>> T = np.full((prob.operator.n, prob.operator.P), 0.0); T[:, 0] = 20.0
    >>> bool(np.all(prob.operator.rhs(T)[:, 0] >= -1e-9))   # the hot edge only heats
    True
    """

    def __init__(self, pattern: ConductionPattern, kappa: FloatArray, coupling: ModeCoupling,
                 rho_c: float | FloatArray, volumes: FloatArray,
                 flux_source: FloatArray | None = None, form: str = "arithmetic",
                 diffusion: float = 0.0, backend: str = "compiled") -> None:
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
        self._pair_k = self._shared["pair_k"]
        self._dcoef = self._shared["dcoef"]
        self._art = self._shared["art"]
        self._ws = np.ascontiguousarray(pattern.weight * pattern.sign)
        self._half = (0.5, 0.5) if form == "arithmetic" else (0.0, 1.0)
        self._setup_coupling(coupling)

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
        self.source = source
        self._Y = np.empty((self.n, self.P))
        self._Cdense_cache: FloatArray | None = None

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
                             if k not in ("_Y", "_Cdense_cache", "source")})
        new._setup_coupling(coupling)
        return new

    # ------------------------------------------------------------------ application
    def apply(self, T: FloatArray, out: FloatArray | None = None) -> FloatArray:
        """Galerkin operator without sources, (GT)_{iβ} [W/m^3], for T of shape (N, P)."""
        T = np.ascontiguousarray(T, dtype=np.float64)
        if T.shape != (self.n, self.P):
            raise ValueError(f"state has shape {T.shape}, expected ({self.n}, {self.P})")
        if out is None:
            out = np.empty_like(T)
        if self.backend == "scipy":
            out[...] = self._apply_reference(T)
            return out
        c = self.coupling
        _apply_compiled(self.pattern.indptr, self.pattern.col, self._ws, self.kappa,
                        self._dcoef, c.k, c.alpha, c.beta, c.value, self._half[0],
                        self._half[1], T, self._Y, out)
        if self._art is not None:
            ip, ix, val, d = self._art[:4]
            _spmm_add(ip, ix, val, d, self.norms, T, out)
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
        out = self.apply(T, out)
        out += self.source
        return out

    def time_derivative(self, T: FloatArray, out: FloatArray | None = None) -> FloatArray:
        """dT/dt = (G T + s) / (ρc E[Ψ²]) [K/s]."""
        out = self.rhs(T, out)
        out /= self.rho_c[:, None] * self.norms[None, :]
        return out

    # ------------------------------------------------------------------ matrices
    def matrices(self) -> list[sp.csr_matrix]:
        """The N x N SPH conduction matrices L_k, k = 0..M (built on first use)."""
        if self._shared["matrices"] is None:
            self._shared["matrices"] = [laplacian_matrix(self.pattern, self._pair_k[:, k])[0]
                                        for k in range(self.kappa.shape[1])]
        return self._shared["matrices"]  # type: ignore[no-any-return]

    def mean_matrix(self) -> sp.csr_matrix:
        """The deterministic part acting on each mode (per unit E[Ψ²]): L_0 plus the
        artificial diffusion, (N, N) [W/(m^3 K)]."""
        L0 = self.matrices()[0]
        if self._art is not None:
            L0 = (L0 + self._art[4]).tocsr()
        return L0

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
        k0 = self._pair_k[:, 0]
        sig = np.sqrt(np.sum(self._pair_k[:, 1:] ** 2, axis=1)) if self._pair_k.shape[1] > 1 \
            else np.zeros_like(k0)
        rows = self.pattern.rows()
        if self.coupling.samples is not None:
            # a batch of deterministic samples: the extreme sampled pair conductivities
            xi = self.coupling.samples
            full = np.column_stack([np.ones(xi.shape[0]), xi])
            kp = self._pair_k @ full.T                                   # (nnz, S)
            lo, hi = kp.min(axis=1), kp.max(axis=1)
            p = int(np.argmin(lo))
            return WellPosedness(float(lo[p]), float(hi.max()), int(rows[p]) if rows.size else 0,
                                 0.0, float(np.inf))
        lo = k0 - r * sig
        hi = k0 + r * sig
        p = int(np.argmin(lo))
        with np.errstate(divide="ignore"):
            factor = float(np.min(np.where(sig > 0, k0 / (r * sig + 1e-300), np.inf)))
        return WellPosedness(float(lo[p]), float(hi.max()), int(rows[p]) if rows.size else 0,
                             r, factor)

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
    "compiled": lambda *a, **kw: GalerkinOperator(*a, backend="compiled", **kw),
    "scipy": lambda *a, **kw: GalerkinOperator(*a, backend="scipy", **kw),
}
