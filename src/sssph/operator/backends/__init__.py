"""Ways to apply the Galerkin operator: the scipy sparse matrices, the compiled CSR-tile
kernel, the lattice stencil kernel and its generated specialisation."""
