"""Small cases shared by the tests of the non-intrusive methods (Monte Carlo and
collocation against the Galerkin solver, and their execution on Dask).

All runs use the same particles, KL terms, operators and time step (``time.dt``), so
what differs is only how the random dimension is treated.
"""

from sssph.config import load_case
from sssph.driver.sampling import run_sampling

# M = 2 keeps one half of the tied pair λ2 = λ3 of the square (refused by default); every
# method here sees the same truncated field, so the cluster rule is turned off.
BASE = ["domain.resolution=16", "conductivity.kl_terms=2", "time.end=30",
        "time.output_interval=15", "chaos.order=3", "time.dt=0.3",
        "conductivity.kl_cluster_tolerance=0"]


def sampling(*extra, **kw):
    """The dataset of run_sampling on paper-dirichlet with BASE and ``extra`` (no cache,
    no progress unless given)."""
    kw.setdefault("cache_dir", False)
    kw.setdefault("progress", False)
    return run_sampling(load_case("paper-dirichlet", BASE + list(extra)), **kw).dataset
