"""Stochastic mathematics without SPH: chaos bases and tensors, random fields and their
KL expansions, quadrature rules and sample points, statistics of chaos expansions and
of sample batches. Takes plain parameters."""
