"""Deterministic SPH discretisation on fixed particles (no randomness, no case files).

``domain`` (the rectangle and its edges), ``smoothing`` (kernels W), ``particles``
(lattice, ghosts), ``neighbors``, ``conduction`` (pair weights, correction, sources),
``analytic`` (exact solutions for verification). Takes plain parameters.
"""
