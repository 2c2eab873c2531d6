"""The stochastic Galerkin operator: the mode coupling, the operator facade and its
backends (reference, CSR tiles, lattice stencil, generated kernels)."""
