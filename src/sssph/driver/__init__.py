"""Runs: the only layer that turns a case into numerics (problem building), the
Galerkin and sampling drivers, Dask execution, checkpoints, runtime (progress, signals,
locks), memory estimates and the method comparison."""
