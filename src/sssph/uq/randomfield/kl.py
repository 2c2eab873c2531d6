r"""Karhunen–Loève expansions of the conductivity field at the particles.

The Gaussian field is truncated after M terms (paper eqs. 6–7):

.. math:: k(x, \xi) = \bar k(x) + \sum_{m=1}^{M} \sqrt{\lambda_m}\, \phi_m(x)\, \xi_m ,
          \qquad \int_\Omega C(x, y)\, \phi_m(y)\, dy = \lambda_m \phi_m(x),

with :math:`\phi_m` orthonormal in :math:`L^2(\Omega)` and :math:`\xi_m` independent
standard normal. Two ways to get the eigenpairs (:data:`KL_METHODS`):

``analytic``
    exact eigenpairs of the separable exponential covariance (eq. 8) on the rectangle
    :math:`[-L_x/2, L_x/2] \times [-L_y/2, L_y/2]`, from the 1-D transcendental
    equations as corrected in docs/theory.md section 1 (the paper's eq. 10 is misprinted).
``numerical``
    Nyström on the particles themselves with the particle volumes as quadrature weights
    (any registered covariance, any particle cloud), with a bounded quadrature subset and
    the Nyström interpolation formula for large particle counts.

The result crossing into the rest of the package is the frozen :class:`KLExpansion`.

Eigenvalue clusters
-------------------
Consecutive sorted eigenvalues whose relative gap
:math:`(\lambda_m - \lambda_{m+1})/\lambda_m` is below a tolerance
(:data:`CLUSTER_TOLERANCE`, 1e-8 by default) form a *cluster*: numerically one
eigenvalue with a multi-dimensional eigenspace (e.g. :math:`\lambda(i, j) = \lambda(j, i)`
of the separable covariance on a square with :math:`b_x = b_y`). Only the whole
eigenspace is defined; a truncation inside it keeps an arbitrary part of it (a
tie-break, or a round-off mix that changes with particle order and resolution). So a
truncation never splits a cluster: ``n_terms`` inside one is refused
(:class:`KLTruncationError` with the admissible values), and an ``energy`` target is
extended to the end of the cluster it lands in (:attr:`KLExpansion.cluster_extended_from`,
:attr:`KLExpansion.truncation`).

Examples
--------
>>> import numpy as np
>>> x = np.array([[0.0, 0.0], [0.02, -0.01]])
>>> kl = analytic_kl((0.1, 0.1), std=5.0, correlation_length=(0.1, 0.1),
...                  positions=x, n_terms=5)
>>> kl.n_terms, kl.terms.shape
(5, (2, 5))
>>> bool(kl.eigenvalues[0] > kl.eigenvalues[-1] > 0)
True
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Callable, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

# scipy.linalg and scipy.spatial are imported where they are used, so that the case
# validation (which checks an analytic truncation) loads only numpy

from sssph.uq.randomfield.covariance import Covariance, make_covariance

__all__ = [
    "KLExpansion",
    "KLTruncationError",
    "CLUSTER_TOLERANCE",
    "admissible_truncations",
    "cluster_end",
    "check_cluster_split",
    "AnalyticKL1D",
    "AnalyticKLProduct",
    "NystromKL",
    "QuadratureSubset",
    "exponential_kl_roots",
    "analytic_eigenpairs",
    "analytic_product_eigenvalues",
    "analytic_kl",
    "numerical_kl",
    "quadrature_subset",
    "compute_kl",
    "KL_METHODS",
]

FloatArray = NDArray[np.float64]

#: Largest number of KL terms that an ``energy`` target may select.
MAX_TERMS = 10_000
#: Entries of one covariance block C(x_chunk, x_q) in the Nyström extension (32 MiB).
_CHUNK_ENTRIES = 1 << 22
#: Default relative gap (λ_m − λ_{m+1}) / λ_m below which two consecutive sorted
#: eigenvalues belong to one cluster (case key ``conductivity.kl_cluster_tolerance``).
CLUSTER_TOLERANCE = 1e-8
#: Eigenvalues computed beyond a requested M, to detect a cluster split at M and to
#: list the admissible truncations in the refusal.
CLUSTER_LOOKAHEAD = 16


class TermEvaluator(Protocol):
    """Anything that evaluates the KL terms sqrt(lambda_m) phi_m at arbitrary points."""

    def terms(self, points: ArrayLike) -> FloatArray:  # pragma: no cover - protocol
        """(n, M) terms at ``points`` (n, d)."""
        ...


# --------------------------------------------------------------------------- result
@dataclass(frozen=True, eq=False)
class KLExpansion:
    r"""A truncated KL expansion evaluated at N points (the particles).

    Attributes
    ----------
    eigenvalues : (M,) float64
        :math:`\lambda_m` of the covariance integral operator, variance :math:`C_0`
        included, descending [field units² · m^d].
    terms : (N, M) float64
        :math:`\sqrt{\lambda_m}\,\phi_m(x_i)` at the points [field units]; the field is
        :math:`\bar k(x_i) + \sum_m \mathrm{terms}_{im}\, \xi_m`.
    captured_fraction : float
        :math:`\sum_{m \le M} \lambda_m / (C_0 |\Omega|)`, in [0, 1].
    total_variance : float
        The trace :math:`C_0 |\Omega|` [field units² · m^d].
    method : str
        ``"analytic"``, ``"numerical"`` or ``"none"`` (deterministic, M = 0).
    evaluator : TermEvaluator or None
        Evaluates the same terms at other points (e.g. ghost particles); see
        :meth:`terms_at`.
    truncation : str
        One sentence saying how M was chosen (requested, or reached by an energy
        target, and whether it was extended to the end of an eigenvalue cluster);
        empty for the deterministic expansion.
    cluster_extended_from : int or None
        With an energy target whose smallest M lies inside a cluster of tied
        eigenvalues: that M (the truncation was extended to the cluster's end,
        :attr:`n_terms`); otherwise None.
    """

    eigenvalues: FloatArray
    terms: FloatArray
    captured_fraction: float
    total_variance: float
    method: str
    evaluator: TermEvaluator | None = field(default=None, repr=False)
    truncation: str = ""
    cluster_extended_from: int | None = None

    @property
    def n_terms(self) -> int:
        """M, the number of KL terms kept."""
        return int(self.eigenvalues.shape[0])

    @property
    def n_points(self) -> int:
        """N, the number of points the terms are evaluated at."""
        return int(self.terms.shape[0])

    def sigma(self) -> FloatArray:
        r"""Standard deviation of the truncated field at each point, (N,).

        .. math:: \sigma_M(x_i) = \Big(\sum_{m=1}^{M} \lambda_m \phi_m(x_i)^2\Big)^{1/2}
        """
        return np.sqrt(np.einsum("im,im->i", self.terms, self.terms))

    def sample(self, xi: ArrayLike) -> FloatArray:
        r"""Field fluctuations :math:`\sum_m \sqrt{\lambda_m}\phi_m(x_i)\,\xi_{sm}`.

        Parameters
        ----------
        xi : (n_samples, M) or (M,) array
            Standard normal samples of the KL variables.

        Returns
        -------
        (n_samples, N) or (N,) float64 array [field units] (add the mean field).
        """
        xi_arr = np.asarray(xi, dtype=np.float64)
        if xi_arr.shape[-1:] != (self.n_terms,) or xi_arr.ndim > 2:
            raise ValueError(f"xi must have shape (n_samples, {self.n_terms}) or "
                             f"({self.n_terms},), got {xi_arr.shape}")
        return xi_arr @ self.terms.T

    def terms_at(self, points: ArrayLike) -> FloatArray:
        r"""The same KL terms evaluated at other points (n, d) -> (n, M).

        Analytic method: the closed-form eigenfunctions, continued as cos/sin beyond
        the rectangle (e.g. for ghost particles). Numerical method: the Nyström
        interpolation formula, which reproduces :attr:`terms` at the particles and
        outside the domain equals :math:`\lambda^{-1}\int_\Omega C(x, y)\phi(y)\,dy`
        (the two continuations differ outside the domain).
        """
        pts = np.asarray(points, dtype=np.float64)
        if self.n_terms == 0:
            return np.zeros((pts.shape[0], 0))
        if self.evaluator is None:
            raise ValueError("this expansion has no evaluator for other points")
        return self.evaluator.terms(pts)

    @classmethod
    def empty(cls, n_points: int) -> KLExpansion:
        """The deterministic expansion with M = 0 terms at ``n_points`` points."""
        return cls(np.zeros(0), np.zeros((n_points, 0)), 1.0, 0.0, "none")


def _check_truncation(n_terms: int | None, energy: float | None,
                      cluster_tolerance: float = CLUSTER_TOLERANCE) -> None:
    if (n_terms is None) == (energy is None):
        raise ValueError("give exactly one of n_terms and energy")
    if n_terms is not None and (int(n_terms) != n_terms or n_terms < 1):
        raise ValueError(f"n_terms must be a positive integer, got {n_terms!r}")
    if energy is not None and not 0.0 < energy <= 1.0:
        raise ValueError(f"energy must be in (0, 1], got {energy!r}")
    if not 0.0 <= cluster_tolerance < 1.0:
        raise ValueError(f"cluster_tolerance must be in [0, 1), got {cluster_tolerance!r}")


# --------------------------------------------------------------------------- clusters
class KLTruncationError(ValueError):
    """A requested truncation is not admissible (e.g. it splits an eigenvalue cluster).

    Parameters
    ----------
    key : str
        The case key the user should change (``"conductivity.kl_terms"``).
    message : str
        One line: what is wrong and what is admissible.
    """

    def __init__(self, key: str, message: str) -> None:
        self.key = key
        super().__init__(message)


def _split_after(eigenvalues: FloatArray, tolerance: float) -> NDArray[np.bool_]:
    """(K - 1,) bool: entry m - 1 is True when terms m and m + 1 are tied, i.e.
    (λ_m − λ_{m+1}) / λ_m < tolerance (a truncation at M = m would split them)."""
    lam = np.asarray(eigenvalues, dtype=np.float64)
    if lam.size < 2:
        return np.zeros(0, dtype=bool)
    gap = lam[:-1] - lam[1:]
    return np.asarray(gap < tolerance * np.abs(lam[:-1]), dtype=bool)


def admissible_truncations(eigenvalues: ArrayLike,
                           tolerance: float = CLUSTER_TOLERANCE) -> list[int]:
    r"""The truncations M = 1 … K − 1 that split no cluster of the K sorted eigenvalues.

    M is admissible when :math:`(\lambda_M - \lambda_{M+1})/\lambda_M \ge` ``tolerance``;
    M = K is not listed (λ_{K+1} is not known).

    Parameters
    ----------
    eigenvalues : (K,) array
        Descending eigenvalues.
    tolerance : float
        Relative gap below which consecutive eigenvalues are tied (0: no ties).

    Returns
    -------
    list of int, increasing.

    Examples
    --------
    >>> admissible_truncations([4.0, 2.0, 2.0, 1.0, 1.0, 0.5, 0.1])
    [1, 3, 5, 6]
    """
    tied = _split_after(np.asarray(eigenvalues, dtype=np.float64), tolerance)
    return [int(m) + 1 for m in np.flatnonzero(~tied)]


def cluster_end(eigenvalues: ArrayLike, m: int, tolerance: float = CLUSTER_TOLERANCE) -> int | None:
    r"""The smallest admissible truncation M' >= m: the end of the cluster holding term m.

    Parameters
    ----------
    eigenvalues : (K,) array
        Descending eigenvalues, K >= m.
    m : int
        A truncation, 1 <= m <= K.
    tolerance : float
        Relative gap below which consecutive eigenvalues are tied.

    Returns
    -------
    int or None
        M' in [m, K − 1], or None when the cluster may continue beyond the K eigenvalues
        given (all of terms m … K are tied). With m = K, None unless the caller knows
        that K is the full spectrum.

    Examples
    --------
    >>> cluster_end([4.0, 2.0, 2.0, 1.0], 2), cluster_end([4.0, 2.0, 2.0, 1.0], 1)
    (3, 1)
    >>> cluster_end([4.0, 2.0, 2.0], 2) is None
    True
    """
    tied = _split_after(np.asarray(eigenvalues, dtype=np.float64), tolerance)
    for k in range(int(m), tied.size + 1):
        if not tied[k - 1]:
            return k
    return None


def _cluster_start(tied: NDArray[np.bool_], m: int) -> int:
    start = int(m)
    while start > 1 and tied[start - 2]:
        start -= 1
    return start


def check_cluster_split(eigenvalues: ArrayLike, m: int, tolerance: float = CLUSTER_TOLERANCE,
                        *, key: str = "conductivity.kl_terms",
                        complete: bool = False) -> None:
    r"""Refuse a truncation at M = ``m`` that splits a cluster of tied eigenvalues.

    Parameters
    ----------
    eigenvalues : (K,) array
        Descending eigenvalues, K > m (at least λ_{m+1}); the more are given, the more
        admissible values the message lists.
    m : int
        The requested number of terms.
    tolerance : float
        Relative gap (λ_m − λ_{m+1}) / λ_m below which two eigenvalues are tied; 0 turns
        the check off.
    key : str
        The case key named by the error.
    complete : bool
        True when ``eigenvalues`` is the whole discrete spectrum (then M = K is
        admissible too).

    Raises
    ------
    KLTruncationError
        One line: the cluster (its terms and their eigenvalue), the tolerance, the
        nearest admissible values below and above M, and the admissible values up to
        K − 1 (K with ``complete``; the first few and those around M when there are
        many).

    Examples
    --------
    >>> check_cluster_split([4.0, 2.0, 2.0, 1.0], 3)
    >>> try:
    ...     check_cluster_split([4.0, 2.0, 2.0, 1.0, 0.5], 2)
    ... except KLTruncationError as err:
    ...     print(err)                                        # doctest: +NORMALIZE_WHITESPACE
    M = 2 splits the cluster of tied KL eigenvalues λ_2 = λ_3 = 2 (relative gap < 1e-08,
    conductivity.kl_cluster_tolerance); use 1 or 3 (admissible values up to 4: 1, 3, 4),
    or conductivity.kl_energy, which keeps clusters whole
    """
    lam = np.asarray(eigenvalues, dtype=np.float64)
    m = int(m)
    tied = _split_after(lam, tolerance)
    if m >= lam.size or not tied[m - 1]:
        return
    start = _cluster_start(tied, m)
    end = cluster_end(lam, m, tolerance)
    if end is None:
        names = f"λ_{start} = … = λ_{lam.size} (and maybe beyond)"
    else:
        names = " = ".join(f"λ_{k}" for k in range(start, end + 1)) if end - start < 3 \
            else f"λ_{start} = … = λ_{end}"
    ok = admissible_truncations(lam, tolerance) + ([lam.size] if complete else [])
    bound = lam.size if complete else lam.size - 1
    below = [k for k in ok if k < m]
    above = [k for k in ok if k > m]
    near = " or ".join(str(k[0]) for k in ([below[-1:]] if below else []) +
                       ([above[:1]] if above else []))
    if len(ok) > 12:     # the first few and those around m
        keep = sorted(set(ok[:5]) | set(below[-3:]) | set(above[:3]))
        shown = []
        for i, k in enumerate(keep):
            if i and ok.index(k) != ok.index(keep[i - 1]) + 1:
                shown.append("…")
            shown.append(str(k))
        if keep[-1] != ok[-1]:
            shown.append("…")
        listed = ", ".join(shown)
    else:
        listed = ", ".join(str(k) for k in ok)
    use = f"use {near} " if near else "use "
    raise KLTruncationError(key, f"M = {m} splits the cluster of tied KL eigenvalues "
                            f"{names} = {lam[m - 1]:.6g} (relative gap < {tolerance:g}, "
                            f"conductivity.kl_cluster_tolerance); {use}(admissible values "
                            f"up to {bound}: {listed or 'none'}), or "
                            f"conductivity.kl_energy, which keeps clusters whole")


def _truncation_note(m: int, energy: float | None, extended_from: int | None,
                     lam: FloatArray, tolerance: float) -> str:
    """The sentence of :attr:`KLExpansion.truncation` (``lam``: at least M eigenvalues)."""
    if energy is None:
        return f"M = {m} terms as requested"
    if extended_from is None:
        return (f"M = {m} terms: the fewest whose captured variance fraction reaches "
                f"{energy:g}")
    return (f"M = {m} terms: {extended_from} reach the captured variance fraction "
            f"{energy:g}, extended to {m} so as not to split the cluster of tied KL "
            f"eigenvalues {_cluster_start(_split_after(lam[:m], tolerance), extended_from)}"
            f"-{m} (λ = {lam[m - 1]:.6g})")


# --------------------------------------------------------------------------- analytic 1-D
def _cos_residual(theta: FloatArray, ca: FloatArray) -> FloatArray:
    # cos(theta) * (c a - theta tan(theta)): same roots as c - w tan(w a) on
    # (k pi, k pi + pi/2), where cos has no zero, but without the poles of tan.
    return ca * np.cos(theta) - theta * np.sin(theta)


def _sin_residual(theta: FloatArray, ca: FloatArray) -> FloatArray:
    # cos(theta) * (theta + c a tan(theta)) = a cos(w a) (w + c tan(w a)).
    return theta * np.cos(theta) + ca * np.sin(theta)


def exponential_kl_roots(half_length: float, correlation_length: float, n_roots: int,
                         family: str) -> FloatArray:
    r"""First ``n_roots`` frequencies :math:`\omega_k` of one family for
    :math:`\exp(-|x_1 - x_2|/b)` on :math:`[-a, a]`, with :math:`c = 1/b` (docs/theory.md, section 1).

    ``"cosine"``: :math:`c - \omega \tan(\omega a) = 0`, one root in each
    :math:`(k\pi/a, (k+\tfrac12)\pi/a)`, k = 0, 1, ...;
    ``"sine"``: :math:`\omega + c \tan(\omega a) = 0`, one root in each
    :math:`((k+\tfrac12)\pi/a, (k+1)\pi/a)`.

    Each root is bracketed by its interval and solved to adjacent floats by bisection
    (vectorised over k) of the equation times :math:`\cos(\omega a)`, which has the
    same roots in the bracket and no poles.

    Returns
    -------
    (n_roots,) float64, increasing [1/m].

    Examples
    --------
    >>> w = exponential_kl_roots(1.0, 1.0, 2, "cosine")
    >>> bool(abs(1.0 - w[0] * np.tan(w[0])) < 1e-14)
    True
    """
    a, c = float(half_length), 1.0 / float(correlation_length)
    if not (a > 0 and c > 0 and np.isfinite(a) and np.isfinite(c)):
        raise ValueError("half_length and correlation_length must be positive")
    k = np.arange(int(n_roots), dtype=np.float64)
    families = {"cosine": (_cos_residual, k * np.pi, (k + 0.5) * np.pi),
                "sine": (_sin_residual, (k + 0.5) * np.pi, (k + 1.0) * np.pi)}
    if family not in families:
        raise ValueError(f"unknown family {family!r}; valid names: "
                         f"{', '.join(sorted(families))}")
    if n_roots == 0:
        return np.zeros(0)
    fun, lo, hi = families[family]
    return _bisect(fun, lo, hi, np.float64(c * a)) / a


def _bisect(fun: Callable[..., FloatArray], lo: FloatArray, hi: FloatArray,
            arg: np.float64) -> FloatArray:
    """Roots of ``fun(theta, arg)`` in the brackets [lo, hi] (a sign change in each),
    vectorised, by bisection down to adjacent floats (at most about 1100 halvings;
    about 55 here); of the last bracket, the end with the smaller residual. Bisection
    rather than :func:`scipy.optimize.elementwise.find_root`, whose import (0.3 s) the
    case validation would otherwise pay on every ``sssph show``."""
    lo, hi = np.array(lo, dtype=np.float64), np.array(hi, dtype=np.float64)
    flo = fun(lo, arg)
    for _ in range(1100):
        mid = 0.5 * (lo + hi)
        open_ = (mid > lo) & (mid < hi)
        if not open_.any():
            break
        fm = fun(mid, arg)
        left = (np.sign(fm) == np.sign(flo)) & open_
        right = ~left & open_
        lo = np.where(left, mid, lo)
        flo = np.where(left, fm, flo)
        hi = np.where(right, mid, hi)
    fhi = fun(hi, arg)
    return np.where(np.abs(flo) <= np.abs(fhi), lo, hi)


@dataclass(frozen=True, eq=False)
class AnalyticKL1D:
    r"""Eigenpairs of the unit-variance 1-D kernel :math:`\exp(-|x_1-x_2|/b)` on [−a, a].

    .. math:: \lambda_k = \frac{2c}{\omega_k^2 + c^2},\quad
              \phi_k(x) = \begin{cases} \cos(\omega_k x)/\sqrt{a + \sin(2\omega_k a)/(2\omega_k)}
              & \text{cosine family}\\
              \sin(\omega_k x)/\sqrt{a - \sin(2\omega_k a)/(2\omega_k)} & \text{sine family}
              \end{cases}

    with c = 1/b (the corrected eq. 10, docs/theory.md section 1). Sorted by descending eigenvalue, the
    families alternate (cosine first).

    Attributes
    ----------
    half_length : float
        a [m].
    correlation_length : float
        b [m].
    omega : (K,) float64
        Frequencies [1/m], increasing.
    parity : (K,) int64
        0 for the cosine family (even), 1 for the sine family (odd).
    eigenvalues : (K,) float64
        :math:`\lambda_k` [m], descending.
    scale : (K,) float64
        Normalisation :math:`1/\sqrt{a \pm \sin(2\omega a)/(2\omega)}` [m^-1/2].
    """

    half_length: float
    correlation_length: float
    omega: FloatArray
    parity: NDArray[np.int64]
    eigenvalues: FloatArray
    scale: FloatArray

    @property
    def n_terms(self) -> int:
        """K, the number of eigenpairs held."""
        return int(self.omega.shape[0])

    def eigenfunctions(self, x: ArrayLike) -> FloatArray:
        """Orthonormal eigenfunctions at points ``x`` (n,) [m] -> (n, K) [m^-1/2]."""
        xa = np.asarray(x, dtype=np.float64).reshape(-1, 1)
        arg = xa * self.omega[None, :]
        out = np.where(self.parity[None, :] == 0, np.cos(arg), np.sin(arg))
        return out * self.scale[None, :]


def analytic_eigenpairs(half_length: float, correlation_length: float,
                        n_terms: int) -> AnalyticKL1D:
    """The ``n_terms`` largest eigenpairs of exp(-|x1-x2|/b) on [-a, a] (unit variance).

    Solves :func:`exponential_kl_roots` for both families and merges them by eigenvalue.

    Examples
    --------
    >>> e = analytic_eigenpairs(0.05, 0.1, 4)
    >>> e.parity.tolist()
    [0, 1, 0, 1]
    >>> bool(np.all(np.diff(e.eigenvalues) < 0))
    True
    """
    a, b = float(half_length), float(correlation_length)
    n = int(n_terms)
    n_cos, n_sin = (n + 1) // 2, n // 2
    w = np.concatenate([exponential_kl_roots(a, b, n_cos, "cosine"),
                        exponential_kl_roots(a, b, n_sin, "sine")])
    parity = np.concatenate([np.zeros(n_cos, np.int64), np.ones(n_sin, np.int64)])
    order = np.argsort(w, kind="stable")
    w, parity = w[order], parity[order]
    c = 1.0 / b
    lam = 2.0 * c / (w * w + c * c)
    sign = np.where(parity == 0, 1.0, -1.0)
    scale = 1.0 / np.sqrt(a + sign * np.sin(2.0 * w * a) / (2.0 * w))
    return AnalyticKL1D(a, b, w, parity, lam, scale)


# --------------------------------------------------------------------------- analytic 2-D
@dataclass(frozen=True, eq=False)
class AnalyticKLProduct:
    r"""Separable eigenpairs on a centred rectangle or box: products of 1-D ones,
    :math:`\lambda = C_0 \prod_a \lambda^{(a)}_{i_a}`,
    :math:`\phi(x) = \prod_a \phi^{(a)}_{i_a}(x_a)` (paper eq. 9), sorted by λ.

    Attributes
    ----------
    factors : tuple of AnalyticKL1D
        The 1-D factors along x, y (and z).
    index : (M, d) int64
        (i, j[, k]): the 1-D eigenpairs of term m.
    variance : float
        :math:`C_0` [field units²].
    eigenvalues : (M,) float64
        :math:`C_0 \prod_a \lambda^{(a)}_{i_a}`, descending [field units² m^d].
    """

    factors: tuple[AnalyticKL1D, ...]
    index: NDArray[np.int64]
    variance: float
    eigenvalues: FloatArray

    @property
    def dim(self) -> int:
        """Spatial dimension d."""
        return len(self.factors)

    def eigenfunctions(self, points: ArrayLike) -> FloatArray:
        """Orthonormal eigenfunctions at ``points`` (n, d) [m] -> (n, M) [m^(-d/2)]."""
        pts = np.asarray(points, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != self.dim:
            raise ValueError(f"points must have shape (n, {self.dim}), got {pts.shape}")
        out = np.ones((pts.shape[0], self.index.shape[0]))
        for a, f in enumerate(self.factors):
            out = out * f.eigenfunctions(pts[:, a])[:, self.index[:, a]]
        return out

    def terms(self, points: ArrayLike) -> FloatArray:
        r""":math:`\sqrt{\lambda_m}\phi_m` at ``points`` (n, d) -> (n, M) [field units]."""
        return self.eigenfunctions(points) * np.sqrt(self.eigenvalues)[None, :]


def _sorted_products(*values: FloatArray, cross: int | None = None
                     ) -> tuple[FloatArray, NDArray[np.int64]]:
    """All products values[0][i] values[1][j] (…), descending (ties: smaller i first,
    then smaller j, …), with their indices (i, j, …).

    ``cross`` = n forms only the index tuples with (i + 1)(j + 1)(…) ≤ n (the hyperbolic
    cross): each 1-D list descending, a tuple is preceded by the (i + 1)(j + 1)(…) tuples
    of smaller or equal indices, whose products are at least its own and which come
    first in a tie, so the n leading products are the same as from the full grid."""
    if cross is None:
        prod = values[0]
        for v in values[1:]:
            prod = np.multiply.outer(prod, v)
        prod = np.asarray(prod).ravel()
        idx = np.unravel_index(np.arange(prod.size), tuple(v.size for v in values))
    else:
        tuples = _hyperbolic_cross(int(cross), tuple(v.size for v in values))
        idx = tuple(tuples[:, a] for a in range(tuples.shape[1]))
        prod = np.ones(tuples.shape[0])
        for a, v in enumerate(values):
            prod = prod * v[idx[a]]
    order = np.lexsort(tuple(reversed(idx)) + (-prod,))
    return prod[order], np.stack([i[order] for i in idx], axis=1).astype(np.int64)


def _hyperbolic_cross(n: int, sizes: tuple[int, ...]) -> NDArray[np.int64]:
    """The index tuples (i, j, …), i < sizes[0], …, with (i + 1)(j + 1)(…) ≤ n, in
    lexicographic order: (about n ln(n)^(d−1)/(d−1)! of them)."""
    rows: list[NDArray[np.int64]] = []

    def grow(prefix: tuple[int, ...], budget: int) -> None:
        axis = len(prefix)
        top = min(sizes[axis], budget)
        if axis == len(sizes) - 1:
            last = np.arange(top, dtype=np.int64)
            rows.append(np.column_stack([np.full((top, axis), prefix, np.int64)
                                         .reshape(top, axis), last]))
            return
        for i in range(top):
            grow(prefix + (i,), budget // (i + 1))

    grow((), n)
    return np.concatenate(rows) if rows else np.zeros((0, len(sizes)), np.int64)


def analytic_product_eigenvalues(size: tuple[float, ...], std: float,
                                 correlation_length: tuple[float, ...],
                                 n_values: int) -> FloatArray:
    r"""The ``n_values`` largest eigenvalues :math:`C_0 \prod_a \lambda^{(a)}_{i_a}` on
    the rectangle (two lengths) or box (three).

    The same values, in the same order, as :attr:`KLExpansion.eigenvalues` of
    :func:`analytic_kl` with ``n_terms = n_values``, without evaluating any
    eigenfunction (cheap: a set of 1-D roots per axis). Used to check a truncation
    before any particle is built.

    Returns
    -------
    (n_values,) float64, descending [field units² m^d].

    Examples
    --------
    >>> lam = analytic_product_eigenvalues((0.1, 0.1), 5.0, (0.1, 0.1), 6)
    >>> admissible_truncations(lam)
    [1, 3, 5]
    >>> lam = analytic_product_eigenvalues((0.1, 0.1, 0.1), 5.0, (0.1, 0.1, 0.1), 8)
    >>> admissible_truncations(lam)     # the cube's ties come in threes
    [1, 4, 7]
    """
    n = int(n_values)
    ev = [analytic_eigenpairs(float(length) / 2, float(b), n).eigenvalues
          for length, b in _axes(size, correlation_length)]
    prod, _ = _sorted_products(*ev, cross=n if len(ev) == 3 else None)
    return float(std) ** 2 * prod[:n]


def _axes(size: tuple[float, ...], correlation_length: tuple[float, ...]
          ) -> list[tuple[float, float]]:
    """(L_a, b_a) per axis; one correlation length per side length (2 or 3 of them)."""
    if len(size) not in (2, 3) or len(correlation_length) != len(size):
        raise ValueError(f"need 2 or 3 side lengths and one correlation length each, got "
                         f"size {tuple(size)} and correlation_length "
                         f"{tuple(correlation_length)}")
    return [(float(length), float(b)) for length, b in zip(size, correlation_length)]


def analytic_kl(size: tuple[float, ...], std: float, correlation_length: tuple[float, ...],
                positions: ArrayLike, n_terms: int | None = None,
                energy: float | None = None,
                cluster_tolerance: float = CLUSTER_TOLERANCE) -> KLExpansion:
    r"""Exact KL of :math:`C_0 \exp(-\sum_a |\Delta x_a|/b_a)` on a centred rectangle or box.

    The domain is :math:`\prod_a [-L_a/2, L_a/2]` (two or three axes); the eigenpairs
    are products of the 1-D ones (:func:`analytic_eigenpairs`), sorted by the product
    eigenvalue :math:`C_0 \prod_a \lambda^{(a)}_{i_a}` and truncated at M
    (docs/theory.md, section 1). The trace is :math:`C_0 \prod_a L_a`. A truncation never
    splits a cluster of tied eigenvalues (e.g. :math:`\lambda(i, j) = \lambda(j, i)` on
    a square with :math:`b_x = b_y`, the permutations of (i, j, k) on a cube):
    ``n_terms`` inside one is refused, an ``energy`` target is extended to the
    cluster's end (see the module docstring).

    Parameters
    ----------
    size : (Lx, Ly) or (Lx, Ly, Lz) [m]
    std : float
        :math:`\sqrt{C_0}` > 0 [field units].
    correlation_length : (bx, by) or (bx, by, bz) [m], one per axis of ``size``
    positions : (N, d) array [m]
        Where to evaluate the terms (need not lie inside the domain, e.g. ghosts).
    n_terms : int, optional
        M.
    energy : float, optional
        Instead of M: the smallest M with captured fraction >= energy (< 1), extended
        to the end of its eigenvalue cluster.
    cluster_tolerance : float
        Relative gap :math:`(\lambda_m - \lambda_{m+1})/\lambda_m` below which two
        consecutive eigenvalues are tied (:data:`CLUSTER_TOLERANCE`; 0 turns the cluster
        rule off).

    Returns
    -------
    KLExpansion
        With ``method="analytic"`` and an :class:`AnalyticKLProduct` evaluator;
        :attr:`~KLExpansion.truncation` and :attr:`~KLExpansion.cluster_extended_from`
        say how M was chosen.

    Raises
    ------
    KLTruncationError
        ``n_terms`` splits a cluster of tied eigenvalues (the message lists the
        admissible values), or ``energy`` needs more than :data:`MAX_TERMS` terms.
    """
    _check_truncation(n_terms, energy, cluster_tolerance)
    axes = _axes(size, correlation_length)
    dim = len(axes)
    if not (std > 0 and np.isfinite(std)):
        raise ValueError(f"std must be positive and finite, got {std!r}")
    pts = np.asarray(positions, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != dim:
        raise ValueError(f"positions must have shape (N, {dim}), got {pts.shape}")
    c0 = float(std) ** 2
    volume = float(np.prod([length for length, _ in axes]))
    total = c0
    for length, _ in axes:
        total *= length
    extended_from: int | None = None
    if n_terms is not None:
        m = int(n_terms)
        # The n largest products use 1-D indices below n (their product of (i + 1)
        # is at most n); n - m more than asked show whether term m + 1 is tied to term m.
        n = m + CLUSTER_LOOKAHEAD
        factors = [analytic_eigenpairs(length / 2, b, n) for length, b in axes]
        # (in 3-D the full n³ grid is too large for large M: the hyperbolic cross holds
        # the n leading products; the 2-D grid is kept as it was)
        prod, idx = _sorted_products(*(f.eigenvalues for f in factors),
                                     cross=n if dim == 3 else None)
        check_cluster_split(c0 * prod[:n], m, cluster_tolerance)
    else:
        assert energy is not None
        if energy >= 1.0:
            raise ValueError("energy 1 needs infinitely many analytic KL terms; "
                             "give energy < 1 or n_terms")
        k = 16 if dim == 2 else 8
        while True:
            factors = [analytic_eigenpairs(length / 2, b, k + 1) for length, b in axes]
            prod, idx = _sorted_products(*(f.eigenvalues[:k] for f in factors))
            # Every product not formed has some index >= k, so is at most `bound`: the
            # formed products above it are the true leading ones, in order.
            bound = max(factors[a].eigenvalues[k]
                        * float(np.prod([f.eigenvalues[0] for j, f in enumerate(factors)
                                         if j != a])) for a in range(dim))
            n_exact = int(np.count_nonzero(prod > bound))
            frac = np.cumsum(prod[:n_exact]) / volume
            hit = np.flatnonzero(frac >= energy)
            if hit.size:
                m0 = int(hit[0]) + 1
                end = cluster_end(prod[:n_exact], m0, cluster_tolerance)
                if end is not None:     # else the cluster may go on beyond n_exact
                    m = end
                    extended_from = m0 if end > m0 else None
                    break
            if n_exact >= MAX_TERMS or (dim == 3 and k >= 128):     # (128³ products)
                raise KLTruncationError("conductivity.kl_energy",
                                        f"energy {energy} needs more than "
                                        f"{min(n_exact, MAX_TERMS)} KL "
                                        f"terms (captured {frac[-1]:.6f} with {n_exact}); "
                                        f"lower it")
            k *= 2
    lam = c0 * prod[:m]
    model = AnalyticKLProduct(tuple(factors), idx[:m], c0, lam)
    return KLExpansion(lam, model.terms(pts), float(lam.sum() / total), total, "analytic",
                       model, _truncation_note(m, energy, extended_from, lam,
                                               cluster_tolerance), extended_from)


# --------------------------------------------------------------------------- numerical
@dataclass(frozen=True, eq=False)
class QuadratureSubset:
    """A bounded quadrature rule that stands for all N particles.

    Attributes
    ----------
    points : (Q, d) float64
        Quadrature nodes [m]: volume-weighted centroids of the particles they own.
    weights : (Q,) float64
        Summed volume of the particles each node owns [m^d]; they add up to the total
        particle volume.
    owner : (N,) int64
        The node owning each particle (its nearest node).
    """

    points: FloatArray
    weights: FloatArray
    owner: NDArray[np.int64]


def _centroids(positions: FloatArray, volumes: FloatArray, labels: NDArray[np.int64],
               n: int) -> tuple[FloatArray, FloatArray]:
    w = np.bincount(labels, weights=volumes, minlength=n).astype(np.float64)
    pts = np.stack([np.bincount(labels, weights=volumes * positions[:, d], minlength=n)
                    for d in range(positions.shape[1])], axis=1).astype(np.float64)
    keep = w > 0
    return pts[keep] / w[keep, None], w[keep]


def quadrature_subset(positions: ArrayLike, volumes: ArrayLike, size: int,
                      iterations: int = 2) -> QuadratureSubset:
    r"""A well-spread quadrature rule of at most ``size`` nodes for a particle cloud.

    The bounding box is cut into cubic cells of side :math:`s \ge (|\Omega|/Q)^{1/d}`
    (enlarged until at most ``size`` cells hold particles); each occupied cell gives a
    node at the volume-weighted centroid of its particles. A few Lloyd iterations then
    re-assign every particle to its nearest node (:class:`scipy.spatial.cKDTree`) and
    move each node to the centroid of the particles it owns, so the cells become the
    Voronoi cells of the nodes. The weight of a node is the summed volume of its
    particles, so the weights add up to :math:`|\Omega| = \sum_i V_i` (to round-off)
    and the rule integrates linear functions exactly over each cell.

    Parameters
    ----------
    positions : (N, d) array [m]
    volumes : (N,) array [m^d], > 0
    size : int
        Largest number of nodes Q (>= 1).
    iterations : int
        Lloyd iterations (0 keeps the cell centroids).

    Examples
    --------
    >>> g = (np.arange(40) + 0.5) / 40
    >>> xy = np.stack(np.meshgrid(g, g, indexing="ij"), -1).reshape(-1, 2)
    >>> q = quadrature_subset(xy, np.full(1600, 1 / 1600), 100)
    >>> q.points.shape, round(float(q.weights.sum()), 12)
    ((100, 2), 1.0)
    """
    pos = np.asarray(positions, dtype=np.float64)
    vol = np.asarray(volumes, dtype=np.float64)
    if pos.ndim != 2 or vol.shape != (pos.shape[0],):
        raise ValueError(f"positions (N, d) and volumes (N,) do not match: {pos.shape}, "
                         f"{vol.shape}")
    if size < 1:
        raise ValueError(f"size must be >= 1, got {size}")
    n, d = pos.shape
    lo, hi = pos.min(axis=0), pos.max(axis=0)
    measure = float(vol.sum())
    cell = (measure / size) ** (1.0 / d)
    while True:
        nbin = np.floor((hi - lo) / cell).astype(np.int64) + 1
        # Centre the cell grid on the bounding box: for a lattice whose spacing divides
        # the cell, cell faces then fall midway between particle rows, never on them.
        origin = 0.5 * (lo + hi) - 0.5 * nbin * cell
        ijk = np.clip(np.floor((pos - origin) / cell).astype(np.int64), 0, nbin - 1)
        keys = np.ravel_multi_index(tuple(ijk.T), tuple(nbin))
        uniq, labels = np.unique(keys, return_inverse=True)
        if uniq.size <= size:
            break
        cell *= max(1.02, (uniq.size / size) ** (1.0 / d))
    labels = labels.astype(np.int64).ravel()
    pts, w = _centroids(pos, vol, labels, uniq.size)
    from scipy.spatial import cKDTree

    for _ in range(int(iterations)):
        _, near = cKDTree(pts).query(pos, workers=-1)
        labels = np.asarray(near, dtype=np.int64)
        pts, w = _centroids(pos, vol, labels, pts.shape[0])
    if iterations:
        _, near = cKDTree(pts).query(pos, workers=-1)
        labels = np.asarray(near, dtype=np.int64)
        w = np.bincount(labels, weights=vol, minlength=pts.shape[0]).astype(np.float64)
        keep = w > 0
        if not np.all(keep):  # a node that lost all its particles: drop and relabel
            remap = np.cumsum(keep) - 1
            pts, w, labels = pts[keep], w[keep], remap[labels]
    return QuadratureSubset(pts, w, labels)


@dataclass(frozen=True, eq=False)
class NystromKL:
    r"""Nyström eigenfunctions on a quadrature rule, extendable to any point.

    With nodes :math:`x_q`, weights :math:`w_q` and the eigenvectors :math:`v_m` of
    :math:`W^{1/2} C W^{1/2}` (eigenvalues :math:`\lambda_m`),
    :math:`\phi_m(x_q) = v_{qm}/\sqrt{w_q}` and the interpolation formula

    .. math:: \sqrt{\lambda_m}\,\phi_m(x) = \frac{1}{\sqrt{\lambda_m}} \sum_q w_q\,
              C(x, x_q)\, \phi_m(x_q) = \sum_q C(x, x_q)\, B_{qm},\qquad
              B_{qm} = \sqrt{w_q}\, v_{qm} / \sqrt{\lambda_m}.

    Attributes
    ----------
    covariance : Covariance
    points : (Q, d) float64
        Quadrature nodes [m].
    weights : (Q,) float64
        Quadrature weights [m^d].
    coefficients : (Q, M) float64
        :math:`B_{qm}` [1/(field units · m^d)].
    """

    covariance: Covariance
    points: FloatArray
    weights: FloatArray
    coefficients: FloatArray

    def terms(self, points: ArrayLike, workers: int | None = None) -> FloatArray:
        """KL terms at ``points`` (n, d) -> (n, M).

        Evaluated in row chunks of about 4·10^6 covariance entries (32 MiB) each, on
        ``workers`` threads (default: the CPU count; the covariance and BLAS kernels
        release the GIL). Each chunk is computed independently, so the result does not
        depend on the number of threads.
        """
        pts = np.asarray(points, dtype=np.float64)
        n, q = pts.shape[0], self.points.shape[0]
        out = np.empty((n, self.coefficients.shape[1]))
        step = max(1, _CHUNK_ENTRIES // max(q, 1))
        starts = range(0, n, step)

        def chunk(start: int) -> None:
            block = self.covariance(pts[start:start + step], self.points)
            np.matmul(block, self.coefficients, out=out[start:start + step])

        n_workers = min(len(starts), workers or os.cpu_count() or 1)
        if n_workers <= 1:
            for start in starts:
                chunk(start)
        else:
            with ThreadPoolExecutor(n_workers) as pool:
                for _ in pool.map(chunk, starts):
                    pass
        return out


def numerical_kl(covariance: Covariance, positions: ArrayLike, volumes: ArrayLike,
                 n_terms: int | None = None, energy: float | None = None,
                 quadrature_size: int = 2500,
                 cluster_tolerance: float = CLUSTER_TOLERANCE) -> KLExpansion:
    r"""KL by the Nyström method on a particle cloud, particle volumes as weights.

    Discretising the eigenproblem with a quadrature rule :math:`(x_q, w_q)`:

    .. math:: \sum_q w_q\, C(x_p, x_q)\, \phi(x_q) = \lambda \phi(x_p)
              \;\Longleftrightarrow\;
              W^{1/2} C W^{1/2} v = \lambda v,\quad v = W^{1/2}\phi .

    For N <= ``quadrature_size`` the rule is the particles themselves; otherwise it is
    :func:`quadrature_subset` of at most ``quadrature_size`` nodes and every eigenfunction
    is extended to the particles by the Nyström interpolation formula (:class:`NystromKL`),
    evaluated in chunks so that no N×N (nor N×Q) matrix is stored. The captured fraction
    uses the trace :math:`C_0 |\Omega|`, :math:`|\Omega| = \sum_i V_i`, which equals the
    sum of all discrete eigenvalues.

    The truncation never splits a cluster of tied eigenvalues (module docstring): with
    ``n_terms`` the eigenproblem is solved for up to 16 more eigenvalues than asked
    (:func:`scipy.linalg.eigh` with ``subset_by_index``), and M inside a cluster is
    refused; an ``energy`` target is extended to the end of its cluster. On a square
    lattice with :math:`b_x = b_y` the discrete eigenvalues of a mirror pair agree to
    about 1e-15 relative, far below the default tolerance 1e-8.

    Parameters
    ----------
    covariance : Covariance
        Any registered covariance (:func:`~sssph.uq.randomfield.covariance.make_covariance`),
        with std > 0 and as many correlation lengths as ``positions`` has columns.
    positions : (N, d) array [m]
    volumes : (N,) array [m^d], > 0
    n_terms, energy
        Exactly one: M, or the smallest M whose captured fraction is >= energy
        (extended to the end of its eigenvalue cluster).
    quadrature_size : int
        Largest quadrature set Q (an eigenproblem of size Q×Q is solved).
    cluster_tolerance : float
        Relative gap :math:`(\lambda_m - \lambda_{m+1})/\lambda_m` below which two
        consecutive eigenvalues are tied (:data:`CLUSTER_TOLERANCE`; 0 turns the cluster
        rule off).

    Returns
    -------
    KLExpansion
        ``method="numerical"``; eigenfunction signs are fixed so that each one's
        largest-magnitude nodal value is positive; :attr:`~KLExpansion.truncation` and
        :attr:`~KLExpansion.cluster_extended_from` say how M was chosen.

    Raises
    ------
    KLTruncationError
        ``n_terms`` splits a cluster of tied eigenvalues (the message lists the
        admissible values), exceeds the quadrature points, or asks for eigenvalues that
        are numerically zero.

    Examples
    --------
    >>> g = (np.arange(20) + 0.5) / 20 - 0.5
    >>> xy = np.stack(np.meshgrid(g, g, indexing="ij"), -1).reshape(-1, 2)
    >>> cov = make_covariance("exponential", 1.0, (0.5, 0.5))
    >>> kl = numerical_kl(cov, xy, np.full(400, 1 / 400), energy=0.5)
    >>> bool(kl.captured_fraction >= 0.5), kl.terms.shape[0]
    (True, 400)
    """
    _check_truncation(n_terms, energy, cluster_tolerance)
    pos = np.asarray(positions, dtype=np.float64)
    vol = np.asarray(volumes, dtype=np.float64)
    if pos.ndim != 2 or pos.shape[1] != covariance.dim:
        raise ValueError(f"positions must have shape (N, {covariance.dim}), got {pos.shape}")
    if vol.shape != (pos.shape[0],) or not np.all(vol > 0):
        raise ValueError("volumes must have shape (N,) and be positive")
    if not covariance.std > 0:
        raise ValueError("covariance.std must be positive (use KLExpansion.empty for a "
                         "deterministic field)")
    if quadrature_size < 1:
        raise ValueError(f"quadrature_size must be >= 1, got {quadrature_size}")
    n = pos.shape[0]
    direct = n <= quadrature_size
    if direct:
        qpts, w = pos, vol
    else:
        sub = quadrature_subset(pos, vol, quadrature_size)
        qpts, w = sub.points, sub.weights
    from scipy.linalg import eigh

    q = qpts.shape[0]
    total = covariance.variance * float(vol.sum())
    sw = np.sqrt(w)
    a = covariance(qpts, qpts)
    a *= sw[:, None]
    a *= sw[None, :]
    extended_from: int | None = None
    if n_terms is not None:
        m = int(n_terms)
        if m > q:
            raise KLTruncationError("conductivity.kl_terms",
                                    f"n_terms = {m} exceeds the {q} quadrature points; "
                                    f"raise quadrature_size or lower n_terms")
        k = min(q, m + CLUSTER_LOOKAHEAD)       # a few more, to see whether term m + 1 ties m
        lam, vec = eigh(a, subset_by_index=[q - k, q - 1], overwrite_a=True)
        lam, vec = lam[::-1], vec[:, ::-1]
        nonzero = lam > 1e-13 * lam[0]   # compare only numerically non-zero eigenvalues
        if m < k and nonzero[m]:
            check_cluster_split(lam[:int(np.count_nonzero(nonzero))], m, cluster_tolerance,
                                complete=bool(np.all(nonzero)) and k == q)
        lam, vec = lam[:m], vec[:, :m]
    else:
        assert energy is not None
        lam, vec = eigh(a, overwrite_a=True)
        lam, vec = lam[::-1], vec[:, ::-1]
        frac = np.cumsum(lam) / total
        # min(.., q): energy = 1 may miss the full trace by round-off; then keep all.
        m0 = min(int(np.searchsorted(frac, energy)) + 1, q)
        m = cluster_end(lam, m0, cluster_tolerance) or q
        extended_from = m0 if m > m0 else None
        if m > MAX_TERMS:
            raise KLTruncationError("conductivity.kl_energy",
                                    f"energy {energy} needs {m} > {MAX_TERMS} KL terms; "
                                    f"lower it")
        lam, vec = lam[:m], vec[:, :m]
    if not lam[-1] > 1e-13 * lam[0]:
        raise KLTruncationError("conductivity.kl_terms" if n_terms is not None
                                else "conductivity.kl_energy",
                                f"only {int(np.count_nonzero(lam > 1e-13 * lam[0]))} of the "
                                f"{m} requested eigenvalues are numerically non-zero for "
                                f"this covariance and point set; lower the number of KL "
                                f"terms")
    big = np.argmax(np.abs(vec), axis=0)
    vec = vec * np.sign(vec[big, np.arange(m)])[None, :]
    model = NystromKL(covariance, qpts, w, vec * (sw[:, None] / np.sqrt(lam)[None, :]))
    terms = vec * (np.sqrt(lam)[None, :] / sw[:, None]) if direct else model.terms(pos)
    return KLExpansion(np.ascontiguousarray(lam), np.ascontiguousarray(terms),
                       float(lam.sum() / total), total, "numerical", model,
                       _truncation_note(m, energy, extended_from, lam, cluster_tolerance),
                       extended_from)


# --------------------------------------------------------------------------- dispatch
def _analytic_method(covariance: str, std: float, correlation_length: tuple[float, ...],
                     nu: float, positions: FloatArray, volumes: FloatArray,
                     size: tuple[float, ...], n_terms: int | None, energy: float | None,
                     quadrature_size: int, cluster_tolerance: float) -> KLExpansion:
    if covariance != "exponential":
        raise ValueError(f"kl_method 'analytic' exists only for the separable "
                         f"'exponential' covariance, not {covariance!r}; "
                         f"use kl_method 'numerical'")
    return analytic_kl(size, std, correlation_length, positions, n_terms=n_terms,
                       energy=energy, cluster_tolerance=cluster_tolerance)


def _numerical_method(covariance: str, std: float, correlation_length: tuple[float, ...],
                      nu: float, positions: FloatArray, volumes: FloatArray,
                      size: tuple[float, ...], n_terms: int | None, energy: float | None,
                      quadrature_size: int, cluster_tolerance: float) -> KLExpansion:
    cov = make_covariance(covariance, std, correlation_length, nu)
    return numerical_kl(cov, positions, volumes, n_terms=n_terms, energy=energy,
                        quadrature_size=quadrature_size, cluster_tolerance=cluster_tolerance)


#: KL methods by name (``conductivity.kl_method``); each takes the keyword arguments of
#: :func:`compute_kl` and returns a :class:`KLExpansion`.
KL_METHODS: dict[str, Callable[..., KLExpansion]] = {
    "analytic": _analytic_method,
    "numerical": _numerical_method,
}


def compute_kl(method: str, *, covariance: str, std: float,
               correlation_length: tuple[float, ...], positions: ArrayLike,
               volumes: ArrayLike, size: tuple[float, ...], nu: float = 1.5,
               n_terms: int | None = None, energy: float | None = None,
               quadrature_size: int = 2500,
               cluster_tolerance: float = CLUSTER_TOLERANCE) -> KLExpansion:
    """KL expansion of a Gaussian field by the method named ``method``.

    Parameters
    ----------
    method : str
        A name of :data:`KL_METHODS`: ``analytic`` (:func:`analytic_kl`, the
        exponential covariance on the rectangle) or ``numerical`` (:func:`numerical_kl`).
    covariance, std, correlation_length, nu
        The covariance family (:func:`~sssph.uq.randomfield.covariance.make_covariance`),
        its standard deviation (0: deterministic), correlation lengths [m] and Matérn
        smoothness.
    positions : (N, d) array [m]
        Where to evaluate the terms (the particles; the rectangle or box is centred at
        the origin).
    volumes : (N,) array [m^d]
        Quadrature weights of the numerical method (the particle volumes).
    size : (Lx, Ly) or (Lx, Ly, Lz) [m]
        The rectangle or box (used by the analytic method).
    n_terms, energy
        Exactly one: M, or the smallest M whose captured variance fraction reaches it.
    quadrature_size : int
        Largest Nyström set of the numerical method.
    cluster_tolerance : float
        Relative eigenvalue gap below which terms are tied (never split).

    Returns
    -------
    KLExpansion
        ``KLExpansion.empty(N)`` (M = 0) when ``std == 0``.

    Raises
    ------
    ValueError
        Unknown ``method`` (the message lists the valid ones), or ``analytic`` with a
        covariance other than ``exponential``.
    KLTruncationError
        (a ValueError whose ``key`` names the case key) ``n_terms`` splits a cluster
        of tied eigenvalues, or is otherwise not admissible.
    """
    pos = np.asarray(positions, dtype=np.float64)
    vol = np.asarray(volumes, dtype=np.float64)
    if method not in KL_METHODS:
        raise ValueError(f"unknown kl_method {method!r}; valid names: "
                         f"{', '.join(sorted(KL_METHODS))}")
    if std == 0:
        return KLExpansion.empty(pos.shape[0])
    return KL_METHODS[method](covariance, std, tuple(correlation_length), nu, pos, vol,
                              tuple(float(x) for x in size), n_terms, energy,
                              quadrature_size, cluster_tolerance)
