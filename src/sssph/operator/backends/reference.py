r"""The scipy backend of the Galerkin operator: the sparse matrices one by one,

.. math:: (G T) = \sum_{k=0}^{M} (L_k T)\, C_k \;(+\; A_{art} T\, \mathrm{diag}(E[\Psi^2])),

with the epilogue of :class:`~sssph.operator.backends.arguments.Epilogue` in numpy. It
shares the pattern and the sources with the compiled backends, so it checks them against
each other, not against an independent discretisation
(``tests/validation/test_operator_reference.py`` does that).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from sssph.operator.backends.arguments import Epilogue

__all__ = ["ReferencePlan", "apply_reference", "epilogue_numpy"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class ReferencePlan:
    """matrices : the L_k; dense : (K, P, P) coupling; artificial : the artificial
    diffusion's matrix or None; norms : (P,) E[Ψ²]; source : (N, P) sources; extras :
    the inputs' matrices and mode couplings (Σ (A T) C)."""

    matrices: list[sp.csr_matrix]
    dense: FloatArray
    artificial: sp.csr_matrix | None
    norms: FloatArray
    source: FloatArray
    extras: tuple[tuple[sp.csr_matrix, FloatArray], ...] = ()


def apply_reference(plan: ReferencePlan, T: FloatArray) -> FloatArray:
    """G T for T of shape (N, P), without sources."""
    out = np.zeros_like(T)
    for k, L in enumerate(plan.matrices):
        out += (L @ T) @ plan.dense[k]
    if plan.artificial is not None:
        out += (plan.artificial @ T) * plan.norms
    for A, C in plan.extras:
        out += (A @ T) @ C
    return out


def epilogue_numpy(g: FloatArray, source: FloatArray, e: Epilogue) -> float:
    """The epilogue on a computed G T (N, P), written into ``e.outf``; returns Σ X ⊙ out
    when cx ≠ 0 (else 0)."""
    n, P = g.shape
    if e.cs != 0.0:
        g = g + e.cs * source
    g = g * (e.gs[:, None] * e.gp[None, :P])
    X = e.Xf.reshape(n, e.ldx)[:, :P]
    if e.cx != 0.0:
        g = g + e.cx * e.xs[:, None] * e.xp[None, :P] * X
    e.outf.reshape(n, e.ldo)[:, :P] = g
    return float(np.sum(X * g)) if e.cx != 0.0 else 0.0
