r"""Total-degree polynomial chaos bases (Wiener–Askey): Hermite polynomials of standard
normal germs, Legendre polynomials of uniform germs on [−1, 1], mixed in one basis.

.. math:: \Psi_\alpha(\xi) = \prod_{m=1}^{M} \psi^{(m)}_{\alpha_m}(\xi_m),\qquad
          |\alpha| \le p, \qquad E[\Psi_\alpha \Psi_\beta] = \delta_{\alpha\beta}
          \prod_m E[(\psi^{(m)}_{\alpha_m})^2]

with, per variable, the probabilists' Hermite polynomials He (unnormalised:
:math:`E[He_n^2] = n!`; :math:`He_{n+1} = x He_n - n He_{n-1}`) or the Legendre
polynomials :math:`P_n` of a uniform germ on [−1, 1] (:math:`E[P_n^2] = 1/(2n+1)`;
:math:`(n+1) P_{n+1} = (2n+1) x P_n - n P_{n-1}`). There are
:math:`P = (M+p)!/(M!\,p!)` basis functions (docs/theory.md, section 2). A basis without
``families`` is all Hermite.

Examples
--------
>>> basis = make_basis(2, 2)
>>> basis.size
6
>>> basis.multi_indices.tolist()
[[0, 0], [1, 0], [0, 1], [2, 0], [1, 1], [0, 2]]
>>> basis.norms.tolist()
[1.0, 1.0, 1.0, 2.0, 1.0, 2.0]
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["ChaosBasis", "make_basis", "total_degree_indices", "hermite_he", "legendre_p",
           "FAMILIES", "family_norms"]

#: Orthogonal polynomial families by name, with the germ they are orthogonal for.
FAMILIES = {"hermite": "standard normal", "legendre": "uniform on [-1, 1]"}


def total_degree_indices(dim: int, order: int) -> NDArray[np.int64]:
    r"""All multi-indices :math:`\alpha \in \mathbb{N}^M` with :math:`|\alpha| \le p`.

    Graded order: by total degree, and within one degree in decreasing lexicographic
    order of :math:`(\alpha_1, \dots, \alpha_M)`. So degree 1 is
    :math:`e_1, \dots, e_M` in the order of the variables, and degree 2 starts
    :math:`2e_1, e_1+e_2, \dots, e_1+e_M, 2e_2, \dots`.

    Parameters
    ----------
    dim : int
        M >= 0 (0: only the constant).
    order : int
        p >= 0.

    Returns
    -------
    (P, M) int64 array, P = (M+p)!/(M! p!).

    Examples
    --------
    >>> total_degree_indices(3, 1).tolist()
    [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]]
    >>> total_degree_indices(0, 3).shape
    (1, 0)
    """
    if dim < 0 or order < 0:
        raise ValueError(f"dim and order must be >= 0, got {dim}, {order}")
    rows: list[NDArray[np.int64]] = [np.zeros((1, dim), dtype=np.int64)]
    if dim > 0:
        for degree in range(1, order + 1):
            # Multisets {m_1 <= ... <= m_d} in lexicographic order are exactly the
            # exponent vectors of degree d in decreasing lexicographic order.
            combos = np.array(list(itertools.combinations_with_replacement(range(dim), degree)),
                              dtype=np.int64)
            block = np.zeros((combos.shape[0], dim), dtype=np.int64)
            np.add.at(block, (np.repeat(np.arange(combos.shape[0]), degree), combos.ravel()), 1)
            rows.append(block)
    return np.concatenate(rows, axis=0)


def graded(multi_indices: ArrayLike) -> NDArray[np.int64]:
    """The rows of ``multi_indices`` (P, M), without repeats, in the graded order of
    :func:`total_degree_indices` (by total degree, then decreasing lexicographic).

    Examples
    --------
    >>> graded([[0, 2], [1, 0], [0, 0], [0, 1], [1, 0]]).tolist()
    [[0, 0], [1, 0], [0, 1], [0, 2]]
    """
    mi = np.unique(np.atleast_2d(np.asarray(multi_indices, np.int64)), axis=0)
    keys = [-mi[:, m] for m in range(mi.shape[1] - 1, -1, -1)] + [mi.sum(axis=1)]
    return np.ascontiguousarray(mi[np.lexsort(keys)]) if mi.size else mi


def is_downward_closed(multi_indices: ArrayLike) -> bool:
    """True when every α − e_m (α_m > 0) of the set is in the set, and it holds 0."""
    mi = np.atleast_2d(np.asarray(multi_indices, np.int64))
    have = {tuple(r) for r in mi}
    if tuple(np.zeros(mi.shape[1], np.int64)) not in have:
        return False
    for r in mi:
        for m in np.flatnonzero(r):
            b = r.copy()
            b[m] -= 1
            if tuple(b) not in have:
                return False
    return True


def reduced_margin(multi_indices: ArrayLike) -> NDArray[np.int64]:
    r"""The reduced margin of a downward-closed set Λ: the β ∉ Λ whose every backward
    neighbour :math:`\beta - e_m` (β_m > 0) is in Λ, in graded order; adding any of
    them keeps Λ downward closed. For the total-degree set of order p it is every index
    of degree p + 1.

    Examples
    --------
    >>> reduced_margin([[0, 0], [1, 0], [2, 0], [0, 1]]).tolist()
    [[1, 1], [0, 2], [3, 0]]
    """
    mi = np.atleast_2d(np.asarray(multi_indices, np.int64))
    have = {tuple(r) for r in mi}
    out = []
    for r in mi:
        for m in range(mi.shape[1]):
            b = r.copy()
            b[m] += 1
            if tuple(b) in have:
                continue
            back = [b - np.eye(mi.shape[1], dtype=np.int64)[j] for j in np.flatnonzero(b)]
            if all(tuple(x) in have for x in back):
                out.append(b)
    if not out:
        return np.zeros((0, mi.shape[1]), np.int64)
    return graded(np.array(out))


def hermite_he(x: ArrayLike, order: int) -> NDArray[np.float64]:
    r"""Probabilists' Hermite polynomials :math:`He_0, \dots, He_p` at ``x``.

    Three-term recurrence :math:`He_{n+1}(x) = x He_n(x) - n He_{n-1}(x)`.

    Returns
    -------
    array of shape ``x.shape + (p + 1,)``.

    Examples
    --------
    >>> hermite_he(2.0, 3).tolist()
    [1.0, 2.0, 3.0, 2.0]
    """
    return _three_term(x, order, lambda n: 1.0, lambda n: float(n))


def _three_term(x: ArrayLike, order: int, a: Any, b: Any) -> NDArray[np.float64]:
    """ψ_0 = 1, ψ_1 = x, ψ_{n+1} = a(n) x ψ_n − b(n) ψ_{n−1}: (x.shape + (order+1,))."""
    xa = np.asarray(x, dtype=np.float64)
    out = np.empty(xa.shape + (order + 1,))
    out[..., 0] = 1.0
    if order >= 1:
        out[..., 1] = xa
    for n in range(1, order):
        out[..., n + 1] = a(n) * xa * out[..., n] - b(n) * out[..., n - 1]
    return out


def legendre_p(x: ArrayLike, order: int) -> NDArray[np.float64]:
    r"""Legendre polynomials :math:`P_0, \dots, P_p` at ``x``.

    Bonnet's recurrence :math:`(n+1) P_{n+1} = (2n+1) x P_n - n P_{n-1}`; orthogonal for
    the uniform germ on [−1, 1] with :math:`E[P_n^2] = 1/(2n+1)`.

    Returns
    -------
    array of shape ``x.shape + (p + 1,)``.

    Examples
    --------
    >>> legendre_p(0.5, 2).tolist()
    [1.0, 0.5, -0.125]
    """
    return _three_term(x, order, lambda n: (2 * n + 1) / (n + 1), lambda n: n / (n + 1))


def family_norms(family: str, order: int) -> NDArray[np.float64]:
    r""":math:`E[\psi_n^2]`, n = 0..order, of one family: n! (Hermite), 1/(2n+1) (Legendre).

    >>> family_norms("legendre", 2).tolist()
    [1.0, 0.3333333333333333, 0.2]
    """
    n = np.arange(int(order) + 1)
    if family == "hermite":
        return np.array([math.factorial(int(k)) for k in n], dtype=np.float64)
    if family == "legendre":
        return np.asarray(1.0 / (2.0 * n + 1.0), np.float64)
    raise ValueError(f"unknown polynomial family {family!r}; allowed: {', '.join(FAMILIES)}")


def _families(families: tuple[str, ...] | None, dim: int) -> tuple[str, ...]:
    fam = ("hermite",) * dim if families is None else tuple(str(f) for f in families)
    if len(fam) != dim:
        raise ValueError(f"{len(fam)} polynomial families for {dim} variables")
    for f in fam:
        if f not in FAMILIES:
            raise ValueError(f"unknown polynomial family {f!r}; allowed: {', '.join(FAMILIES)}")
    return fam


@dataclass(frozen=True, eq=False)
class ChaosBasis:
    r"""Chaos basis :math:`\{\Psi_\alpha : \alpha \in \Lambda\}` (total degree p by default).

    Attributes
    ----------
    dim : int
        M, the number of random variables (germs).
    order : int
        p, the total degree.
    multi_indices : (P, M) int64
        :math:`\alpha` of each basis function, in the graded order of
        :func:`total_degree_indices` (row 0 is the constant).
    norms : (P,) float64
        :math:`E[\Psi_\alpha^2] = \prod_m E[(\psi_{\alpha_m})^2]` (dimensionless;
        :math:`\prod_m \alpha_m!` for Hermite variables).
    families : tuple of str or None
        The polynomial family of each variable (:data:`FAMILIES`); None: all Hermite.
    """

    dim: int
    order: int
    multi_indices: NDArray[np.int64]
    norms: NDArray[np.float64]
    families: tuple[str, ...] | None = None

    @classmethod
    def create(cls, dim: int, order: int,
               families: tuple[str, ...] | None = None) -> ChaosBasis:
        """The total-degree basis of degree ``order`` in ``dim`` variables."""
        basis = cls.of(total_degree_indices(int(dim), int(order)), families)
        return cls(int(dim), int(order), basis.multi_indices, basis.norms, basis.families)

    @classmethod
    def of(cls, multi_indices: ArrayLike,
           families: tuple[str, ...] | None = None) -> ChaosBasis:
        """The basis of exactly these multi-indices (P, M), in the order given (no
        check: e.g. a set read back from results, or a set and its margin); the norms
        (:func:`family_norms` per variable) and ``order`` (the largest total degree)
        follow."""
        mi = np.array(np.atleast_2d(np.asarray(multi_indices, np.int64)), copy=True)
        fam = _families(families, mi.shape[1])
        top = int(mi.max(initial=0))
        norms = np.ones(mi.shape[0])
        for m, f in enumerate(fam):
            norms = norms * family_norms(f, top)[mi[:, m]]
        mi.setflags(write=False)
        norms.setflags(write=False)
        keep = None if all(f == "hermite" for f in fam) else fam
        return cls(int(mi.shape[1]), int(mi.sum(axis=1).max(initial=0)), mi, norms, keep)

    @classmethod
    def from_indices(cls, multi_indices: ArrayLike,
                     families: tuple[str, ...] | None = None) -> ChaosBasis:
        """The basis of a downward-closed index set (e.g. anisotropic), in graded order;
        ``order`` is its largest total degree."""
        mi = graded(multi_indices)
        if not is_downward_closed(mi):
            raise ValueError("the chaos index set is not downward closed (it must hold "
                             "every alpha - e_m of its members)")
        return cls.of(mi, families)

    @property
    def family(self) -> tuple[str, ...]:
        """The polynomial family of each variable (``"hermite"`` or ``"legendre"``)."""
        return _families(self.families, self.dim)

    def from_normal(self, z: ArrayLike) -> NDArray[np.float64]:
        r"""Germs ξ (n, M) from standard normal draws z (n, M): ξ = z for a Hermite
        variable, :math:`\xi = 2\Phi(z) - 1` (uniform on [−1, 1]) for a Legendre one,
        so that one normal stream samples every basis (and an all-Hermite basis draws
        exactly what it always drew)."""
        x = np.array(z, dtype=np.float64, copy=True)
        if self.families is None:
            return x
        from scipy.special import ndtr

        for m, f in enumerate(self.family):
            if f == "legendre":
                x[..., m] = 2.0 * ndtr(x[..., m]) - 1.0
        return x

    @property
    def size(self) -> int:
        """P, the number of basis functions ((M+p)!/(M! p!) for total degree p)."""
        return int(self.multi_indices.shape[0])

    @property
    def degree(self) -> NDArray[np.int64]:
        r"""Total degree :math:`|\alpha|` of each basis function, (P,)."""
        return self.multi_indices.sum(axis=1)

    def first_order_modes(self) -> NDArray[np.int64]:
        """Index of :math:`\\Psi_{e_k} = \\xi_k` for k = 1..M, (M,) (empty if p = 0)."""
        if self.order < 1:
            return np.zeros(0, dtype=np.int64)
        where = {tuple(r): i for i, r in enumerate(self.multi_indices)}
        eye = np.eye(self.dim, dtype=np.int64)
        if not all(tuple(e) in where for e in eye):
            raise ValueError("the index set lacks a first-order term xi_k")
        return np.array([where[tuple(e)] for e in eye], dtype=np.int64)

    def evaluate(self, xi: ArrayLike) -> NDArray[np.float64]:
        r""":math:`\Psi_\alpha(\xi_s)` for samples ``xi`` (n, M) -> (n, P).

        Each factor comes from the He recurrence (:func:`hermite_he`); a 1-D ``xi`` of
        length M is one sample and gives (P,).

        Examples
        --------
        >>> make_basis(2, 2).evaluate([1.0, 2.0]).tolist()
        [1.0, 1.0, 2.0, 0.0, 2.0, 3.0]
        """
        x = np.asarray(xi, dtype=np.float64)
        single = x.ndim == 1
        x2 = x.reshape(1, -1) if single else x
        if x2.ndim != 2 or x2.shape[1] != self.dim:
            raise ValueError(f"xi must have shape (n, {self.dim}), got {x.shape}")
        out = np.ones((x2.shape[0], self.size))
        for m, f in enumerate(self.family):
            poly = legendre_p if f == "legendre" else hermite_he
            out *= poly(x2[:, m], self.order)[:, self.multi_indices[:, m]]
        return out[0] if single else out


def make_basis(dim: int, order: int, families: tuple[str, ...] | None = None) -> ChaosBasis:
    """Same as :meth:`ChaosBasis.create`."""
    return ChaosBasis.create(dim, order, families)
