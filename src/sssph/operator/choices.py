"""Names of the operator's choices, without numerics, so that the case schema can offer
them without importing the operator (and numba)."""

__all__ = ["CONDUCTIVITY_FORMS", "OPERATOR_BACKEND_NAMES"]

#: Pair conductivity forms: (k_i + k_j)/2 (symmetric, conservative) or the paper's k_j.
CONDUCTIVITY_FORMS = ("arithmetic", "neighbour")

#: ``sph.operator``: the compiled kernels (the lattice stencil or the CSR tiles, chosen by
#: the operator), the CSR-tile kernel on every row, or the scipy sparse matrices
#: (:data:`sssph.operator.galerkin.OPERATOR_BACKENDS` implements them).
OPERATOR_BACKEND_NAMES = ("compiled", "tiled", "scipy")
