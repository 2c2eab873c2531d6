"""Hermite polynomial chaos: multi-indices, norms, Galerkin tensors and the
definiteness bound of the Galerkin conductivity.

:mod:`.basis` (:class:`ChaosBasis`), :mod:`.tensors` (:func:`linear_tensor`,
:func:`triple_tensor`, :class:`SparseTensor3`), :mod:`.bounds`
(:func:`galerkin_conductivity_bounds`).
"""

from sssph.uq.chaos.basis import ChaosBasis, make_basis, total_degree_indices
from sssph.uq.chaos.bounds import ConductivityBounds, galerkin_conductivity_bounds, galerkin_radius
from sssph.uq.chaos.tensors import (
    SparseTensor3,
    hermite_max_root,
    hermite_triple,
    linear_tensor,
    triple_tensor,
)

__all__ = [
    "ChaosBasis",
    "make_basis",
    "total_degree_indices",
    "SparseTensor3",
    "hermite_triple",
    "hermite_max_root",
    "linear_tensor",
    "triple_tensor",
    "ConductivityBounds",
    "galerkin_radius",
    "galerkin_conductivity_bounds",
]
