"""sssph: stochastic spectral smoothed particle hydrodynamics for heat conduction."""

__version__ = "0.1.0"
