"""Random conductivity fields: covariance functions and Karhunen–Loève expansions.

:mod:`.covariance` holds the covariance families (registry :data:`COVARIANCES`);
:mod:`.kl` the analytic and numerical KL expansions (registry :data:`KL_METHODS`,
dispatcher :func:`compute_kl`, result :class:`KLExpansion`).
"""

from sssph.uq.randomfield.covariance import COVARIANCES, Covariance, make_covariance
from sssph.uq.randomfield.kl import KL_METHODS, KLExpansion, analytic_kl, compute_kl, numerical_kl

__all__ = [
    "COVARIANCES",
    "Covariance",
    "make_covariance",
    "KL_METHODS",
    "KLExpansion",
    "analytic_kl",
    "numerical_kl",
    "compute_kl",
]
