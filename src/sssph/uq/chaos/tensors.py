r"""Galerkin tensors of the Hermite chaos, from closed forms (no quadrature).

``linear_tensor``
    :math:`c_{k\alpha\beta} = E[\xi_k \Psi_\alpha \Psi_\beta]`, k = 0..M with
    :math:`\xi_0 = 1`: the tensor of a conductivity that is linear in ξ (docs/theory.md section 2,
    "Polynomial chaos and Galerkin projection").
``triple_tensor``
    :math:`E[\Psi_a \Psi_\alpha \Psi_\beta] = \prod_m E[He_{a_m} He_{\alpha_m} He_{\beta_m}]`,
    from the corrected eq. (14) (:func:`hermite_triple`), for inputs expanded in chaos
    (e.g. a lognormal conductivity).

Both are returned as a :class:`SparseTensor3` in coordinate form.

Examples
--------
>>> from sssph.uq.chaos.basis import make_basis
>>> c = linear_tensor(make_basis(1, 2))
>>> c.to_dense()[1].tolist()
[[0.0, 1.0, 0.0], [1.0, 0.0, 2.0], [0.0, 2.0, 0.0]]
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray
from scipy.linalg import eigvalsh_tridiagonal

from sssph.uq.chaos.basis import ChaosBasis

__all__ = [
    "SparseTensor3",
    "hermite_triple",
    "hermite_triple_table",
    "hermite_max_root",
    "linear_tensor",
    "triple_tensor",
    "lookup_indices",
]


def hermite_triple(a: int, b: int, c: int) -> float:
    r""":math:`E[He_a He_b He_c]` for a standard normal variable (the corrected eq. 14, docs/theory.md section 2).

    .. math:: E[He_a He_b He_c] = \frac{a!\, b!\, c!}{(s-a)!\,(s-b)!\,(s-c)!},
              \qquad s = \frac{a+b+c}{2},

    when s is an integer and :math:`|a-b| \le c \le a+b`; otherwise 0. Computed in exact
    integer arithmetic, then rounded once to float.

    Examples
    --------
    >>> hermite_triple(1, 1, 2), hermite_triple(2, 2, 2), hermite_triple(1, 1, 1)
    (2.0, 8.0, 0.0)
    """
    a, b, c = int(a), int(b), int(c)
    if min(a, b, c) < 0:
        raise ValueError(f"degrees must be >= 0, got {(a, b, c)}")
    twice = a + b + c
    if twice % 2 or c < abs(a - b) or c > a + b:
        return 0.0
    s = twice // 2
    num = math.factorial(a) * math.factorial(b) * math.factorial(c)
    den = math.factorial(s - a) * math.factorial(s - b) * math.factorial(s - c)
    return float(num // den)


@lru_cache(maxsize=16)
def _triple_table(order: int) -> NDArray[np.float64]:
    n = order + 1
    table = np.array([[[hermite_triple(i, j, k) for k in range(n)] for j in range(n)]
                      for i in range(n)], dtype=np.float64)
    table.setflags(write=False)
    return table


def hermite_triple_table(order: int) -> NDArray[np.float64]:
    """(p+1, p+1, p+1) table T[a, b, c] = :func:`hermite_triple` (a, b, c), read-only."""
    return _triple_table(int(order))


def hermite_max_root(n: int) -> float:
    r"""Largest root of :math:`He_n` (0 for :math:`He_1 = x`).

    The roots of :math:`He_n` are the eigenvalues of the n×n symmetric tridiagonal Jacobi
    matrix with zero diagonal and off-diagonal :math:`\sqrt{1}, \dots, \sqrt{n-1}` (the
    recurrence :math:`x He_k = He_{k+1} + k He_{k-1}`, symmetrised).

    Examples
    --------
    >>> round(hermite_max_root(3) ** 2, 12)
    3.0
    """
    n = int(n)
    if n < 1:
        raise ValueError(f"He_{n} has no roots; n must be >= 1")
    if n == 1:
        return 0.0
    off = np.sqrt(np.arange(1, n, dtype=np.float64))
    top = eigvalsh_tridiagonal(np.zeros(n), off, select="i", select_range=(n - 1, n - 1))
    return float(top[0])


@dataclass(frozen=True, eq=False)
class SparseTensor3:
    """A 3-index tensor T[k, alpha, beta] in coordinate form (no duplicate entries).

    Attributes
    ----------
    k, alpha, beta : (nnz,) int64
        Indices of the non-zero entries.
    value : (nnz,) float64
        Their values (dimensionless expectations).
    shape : (K, P, P)
    """

    k: NDArray[np.int64]
    alpha: NDArray[np.int64]
    beta: NDArray[np.int64]
    value: NDArray[np.float64]
    shape: tuple[int, int, int]

    @property
    def nnz(self) -> int:
        """Number of stored entries."""
        return int(self.value.shape[0])

    def to_dense(self) -> NDArray[np.float64]:
        """The dense (K, P, P) array."""
        out = np.zeros(self.shape)
        out[self.k, self.alpha, self.beta] = self.value
        return out

    def matrices(self) -> list[sp.csr_matrix]:
        """One (P, P) CSR matrix per k, entry (alpha, beta)."""
        _, p, q = self.shape
        out = []
        order = np.argsort(self.k, kind="stable")
        bounds = np.searchsorted(self.k[order], np.arange(self.shape[0] + 1))
        for kk in range(self.shape[0]):
            sel = order[bounds[kk]:bounds[kk + 1]]
            out.append(sp.csr_matrix((self.value[sel], (self.alpha[sel], self.beta[sel])),
                                     shape=(p, q)))
        return out


def lookup_indices(multi_indices: NDArray[np.int64],
                   queries: NDArray[np.int64]) -> NDArray[np.int64]:
    """Row of ``multi_indices`` (P, M) equal to each row of ``queries`` (n, M); -1 if none.

    Examples
    --------
    >>> mi = np.array([[0, 0], [1, 0], [0, 1]])
    >>> lookup_indices(mi, np.array([[0, 1], [2, 0]])).tolist()
    [2, -1]
    """
    p = multi_indices.shape[0]
    if queries.shape[0] == 0:
        return np.zeros(0, dtype=np.int64)
    _, inverse = np.unique(np.concatenate([multi_indices, queries]), axis=0,
                           return_inverse=True)
    inverse = inverse.ravel()
    where = np.full(int(inverse.max()) + 1, -1, dtype=np.int64)
    where[inverse[:p]] = np.arange(p)
    return where[inverse[p:]]


def linear_tensor(basis: ChaosBasis, variables: int | None = None) -> SparseTensor3:
    r""":math:`c_{k\alpha\beta} = E[\xi_k \Psi_\alpha \Psi_\beta]`, k = 0..K, :math:`\xi_0 = 1`.

    :math:`c_0 = \mathrm{diag}(E[\Psi_\alpha^2])`. For k >= 1, by independence and the
    three-term recurrence of variable k's family, the entry is non-zero only when
    :math:`\beta = \alpha \pm e_k`: with :math:`a = \alpha_k`,
    :math:`c_{k,\alpha,\alpha+e_k} = c_{k,\alpha+e_k,\alpha} = E[\Psi_{\alpha+e_k}^2]\,r(a)`,
    r = 1 for Hermite (:math:`\xi He_a = He_{a+1} + a He_{a-1}`, so
    :math:`E[\xi He_a He_{a+1}] = (a+1)!`) and r = (a+1)/(2a+1) for Legendre
    (:math:`\xi P_a = ((a+1) P_{a+1} + a P_{a-1})/(2a+1)`).

    Any index set works (total degree or anisotropic): the pairs are those with both
    α and α + e_k in the basis.

    Parameters
    ----------
    basis : ChaosBasis
    variables : int, optional
        Only the first ``variables`` germs multiply (default all): the KL terms of the
        conductivity, when the basis also holds other random inputs.

    Returns
    -------
    SparseTensor3 of shape (K+1, P, P), symmetric in (alpha, beta) for every k.
    """
    mi = basis.multi_indices
    p = basis.size
    m = basis.dim if variables is None else int(variables)
    fam = basis.family
    ks, al, be, va = [np.zeros(p, np.int64)], [np.arange(p)], [np.arange(p)], [basis.norms]
    for k in range(m):
        up = mi.copy()
        up[:, k] += 1
        found = lookup_indices(mi, up)
        low = np.flatnonzero(found >= 0)           # alpha + e_k is in the basis
        hi = found[low]
        vals = basis.norms[hi]
        if fam[k] == "legendre":
            a = mi[low, k].astype(np.float64)
            vals = vals * (a + 1.0) / (2.0 * a + 1.0)
        kk = np.full(low.size, k + 1, np.int64)
        ks += [kk, kk]
        al += [low, hi]
        be += [hi, low]
        va += [vals, vals]
    return SparseTensor3(np.concatenate(ks), np.concatenate(al).astype(np.int64),
                         np.concatenate(be).astype(np.int64),
                         np.concatenate(va).astype(np.float64), (m + 1, p, p))


@lru_cache(maxsize=16)
def _legendre_table(order: int) -> NDArray[np.float64]:
    """E[P_a P_b P_c] for a uniform germ on [−1, 1], a, b, c <= order (Gauss–Legendre,
    exact for the degree 3·order integrand)."""
    from sssph.uq.chaos.basis import legendre_p

    x, w = np.polynomial.legendre.leggauss(3 * order // 2 + 2)
    v = legendre_p(x, order)                                 # (q, order+1)
    t = np.einsum("q,qa,qb,qc->abc", w / 2.0, v, v, v)
    t[np.abs(t) < 1e-15] = 0.0
    t.setflags(write=False)
    return t


def triple_tensor(basis: ChaosBasis, input_basis: ChaosBasis | None = None) -> SparseTensor3:
    r""":math:`t_{a\alpha\beta} = E[\Psi_a \Psi_\alpha \Psi_\beta]
    = \prod_m E[\psi_{a_m} \psi_{\alpha_m} \psi_{\beta_m}]`: :func:`hermite_triple` for
    a Hermite variable, Gauss–Legendre quadrature (exact) for a Legendre one.

    Parameters
    ----------
    basis : ChaosBasis
        The solution basis (α, β).
    input_basis : ChaosBasis, optional
        The basis of the expanded input (a); default ``basis``. It must have the same
        ``dim``; a higher order (e.g. 2p for a lognormal input) is allowed.

    Returns
    -------
    SparseTensor3 of shape (K, P, P), K = input_basis.size. For each a the (α, β) pairs
    are pruned one variable at a time, so the work is about K·P² for the first variable
    and proportional to the surviving pairs after that.

    Examples
    --------
    >>> from sssph.uq.chaos.basis import make_basis
    >>> t = triple_tensor(make_basis(1, 2))
    >>> t.to_dense()[2].tolist()
    [[0.0, 0.0, 2.0], [0.0, 2.0, 0.0], [2.0, 0.0, 8.0]]
    """
    inp = basis if input_basis is None else input_basis
    if inp.dim != basis.dim:
        raise ValueError(f"input_basis has dim {inp.dim}, basis has dim {basis.dim}")
    mi, ai = basis.multi_indices, inp.multi_indices
    p, m = basis.size, basis.dim
    top = max(basis.order, inp.order)
    tables = {"hermite": hermite_triple_table(top), "legendre": _legendre_table(top)}
    alpha0 = np.repeat(np.arange(p), p)
    beta0 = np.tile(np.arange(p), p)
    ks, al, be, va = [], [], [], []
    for a in range(inp.size):
        alpha, beta = alpha0, beta0
        val = np.ones(alpha.size)
        for d in range(m):
            f = tables[basis.family[d]][ai[a, d], mi[alpha, d], mi[beta, d]]
            keep = f != 0
            alpha, beta, val = alpha[keep], beta[keep], val[keep] * f[keep]
        ks.append(np.full(alpha.size, a, np.int64))
        al.append(alpha)
        be.append(beta)
        va.append(val)
    return SparseTensor3(np.concatenate(ks), np.concatenate(al).astype(np.int64),
                         np.concatenate(be).astype(np.int64),
                         np.concatenate(va).astype(np.float64), (inp.size, p, p))
