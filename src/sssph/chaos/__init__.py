"""Hermite polynomial chaos: multi-indices, norms and Galerkin tensors."""
