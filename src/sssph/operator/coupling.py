r"""The chaos coupling of the Galerkin operator: c[k, α, β] = E[ξ_k Ψ_α Ψ_β].

:class:`ModeCoupling` holds the sparse tensor in coordinate form with the norms
E[Ψ_β²] (or, for a batch of deterministic samples, the samples themselves: then
c[k, s, s] = ξ_{s,k}); :func:`coupling_entries` gives the kernels' form of it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

__all__ = ["ModeCoupling", "deterministic_coupling", "CouplingEntries", "coupling_entries"]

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
    input_couplings : (R, P, P) float64 or None
        For the inputs with a matrix (a random film coefficient), the mode coupling C of
        their fluctuation: G T gains (A T) C (zeros for the other inputs).
    transform : (P, P) float64 or None
        A change of chaos variables T = U Qᵀ that turns a non-diagonal mass (a random
        heat capacity) into E[Ψ²] ρc̄ (:meth:`transformed`): the entries are then those of
        Qᵀ C_k Q, and the sources are those of ``source_coupling`` times Q.
    source_coupling : ModeCoupling or None
        With a transform: the untransformed coupling the sources are computed from.
    expansion : bool
        True when the conductivity terms are the chaos modes of an input that is not
        linear in ξ (a lognormal field: c[k, α, β] = E[Ψ_k Ψ_α Ψ_β]); its bounds are
        then exact eigenvalues, not the linear radius.
    input_modes : (R, P) float64 or None
        For each random scalar input (after the conductivity), the chaos coefficients
        of its fluctuation X_r − E[X_r] in these modes (for a batch: its value minus
        its mean at each sample); None: the inputs are at their means.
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
    input_modes: FloatArray | None = None
    expansion: bool = False
    input_couplings: FloatArray | None = None
    transform: FloatArray | None = None
    source_coupling: "ModeCoupling | None" = None

    def transformed(self, Q: FloatArray) -> "ModeCoupling":
        r"""The coupling of the state U with T = U Qᵀ: entries :math:`Q^T C_k Q` (dense
        within the chains Q mixes; values below 1e-14 of the largest dropped), sources
        (computed from this coupling) times Q. With :math:`Q^T B Q = \rho\bar c\, D` for
        a mass B, the equations of U have the diagonal mass the integrators use."""
        import dataclasses

        Q = np.asarray(Q, np.float64)
        dense = np.einsum("ap,kab,bq->kpq", Q, self.dense(), Q)
        keep = np.abs(dense) > 1e-14 * max(float(np.abs(dense).max()), 1e-300)
        k, a, b = np.nonzero(keep)
        return dataclasses.replace(self, k=k.astype(np.int64), alpha=a.astype(np.int64),
                                   beta=b.astype(np.int64), value=dense[keep],
                                   transform=Q, source_coupling=self)

    def with_inputs(self, input_modes: FloatArray | None,
                    input_couplings: FloatArray | None = None) -> "ModeCoupling":
        """The same coupling with these random inputs' coefficients (R, P) and, for the
        inputs with a matrix, their mode couplings (R, P, P)."""
        import dataclasses

        im = None if input_modes is None else np.asarray(input_modes, np.float64)
        if im is not None and (im.ndim != 2 or im.shape[1] != self.size):
            raise ValueError(f"input_modes must be (R, {self.size}), got {im.shape}")
        ic = None if input_couplings is None else np.asarray(input_couplings, np.float64)
        return dataclasses.replace(self, input_modes=im, input_couplings=ic)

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
    def from_tensor(cls, tensor: Any, norms: FloatArray, radius: float,
                    expansion: bool = False) -> "ModeCoupling":
        """From a :class:`sssph.uq.chaos.tensors.SparseTensor3` (fields k, alpha, beta,
        value, shape)."""
        return cls(np.asarray(tensor.k, np.int64), np.asarray(tensor.alpha, np.int64),
                   np.asarray(tensor.beta, np.int64), np.asarray(tensor.value, np.float64),
                   np.asarray(norms, np.float64), int(tensor.shape[0]), float(radius),
                   expansion=bool(expansion))

    def dense(self) -> FloatArray:
        """(K, P, P) dense tensor."""
        out = np.zeros((self.n_terms, self.size, self.size))
        np.add.at(out, (self.k, self.alpha, self.beta), self.value)
        return out


def deterministic_coupling() -> ModeCoupling:
    """The P = 1, K = 1 coupling of a deterministic run (c[0,0,0] = 1)."""
    z = np.zeros(1, np.int64)
    return ModeCoupling(z, z, z, np.ones(1), np.ones(1), 1, 0.0)


class CouplingEntries(NamedTuple):
    """The coupling entries as the kernels read them: (k, α, β, value) without duplicates
    or zeros, sorted by output β then (k, α), with an explicit zero entry for any β that
    has none (so that every output is written).

    k, alpha, beta : (E,) uint32; value : (E,) float64.
    """

    k: NDArray[np.uint32]
    alpha: NDArray[np.uint32]
    beta: NDArray[np.uint32]
    value: FloatArray


def coupling_entries(coupling: ModeCoupling) -> CouplingEntries:
    """The :class:`CouplingEntries` of ``coupling``."""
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
    return CouplingEntries(k.astype(np.uint32), a.astype(np.uint32), b.astype(np.uint32),
                           np.ascontiguousarray(val, np.float64))
