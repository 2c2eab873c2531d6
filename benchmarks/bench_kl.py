"""Benchmark: time and peak memory of the numerical (Nyström) KL at 10^4, 10^5, 10^6
particles, and its eigenvalue / standard-deviation agreement with the analytic KL.

Case: cell-centred square lattice on the paper's 0.1 m x 0.1 m plate, exponential
covariance (std 5 W/(m K), b = 0.1 m in x and y), M = 10 terms, default quadrature
size 2500. Each size runs in its own subprocess so that its peak RSS (ru_maxrss) is
its own; the Python-side peak (tracemalloc, which sees numpy's buffers) comes from a
second, untimed run in the same process.

Targets: <= 60 s and <= 4 GiB at 10^6 particles on a 2-core machine.

The 1-minute load average before each run is recorded: on a shared 2-core machine,
other processes make the multithreaded BLAS calls (the eigensolver) much slower.

Usage:  PYTHONPATH=src python benchmarks/bench_kl.py [N ...]
Writes benchmarks/out/bench_kl.json and prints a table.
"""

from __future__ import annotations

import json
import os
import platform
import resource
import subprocess
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np

SIZES = (10**4, 10**5, 10**6)
LENGTH, STD, CORR, TERMS, QUAD = 0.1, 5.0, 0.1, 10, 2500


def lattice(n_side: int) -> tuple[np.ndarray, np.ndarray]:
    g = (np.arange(n_side) + 0.5) / n_side * LENGTH - LENGTH / 2
    xy = np.stack(np.meshgrid(g, g, indexing="ij"), -1).reshape(-1, 2)
    return xy, np.full(xy.shape[0], (LENGTH / n_side) ** 2)


def one(n: int) -> dict:
    from sssph.uq.randomfield.covariance import make_covariance
    from sssph.uq.randomfield.kl import analytic_kl, numerical_kl

    n_side = int(round(np.sqrt(n)))
    xy, vol = lattice(n_side)
    cov = make_covariance("exponential", STD, (CORR, CORR))
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    load = os.getloadavg()[0]
    t0 = time.perf_counter()
    kl = numerical_kl(cov, xy, vol, n_terms=TERMS, quadrature_size=QUAD)
    seconds = time.perf_counter() - t0
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    an = analytic_kl((LENGTH, LENGTH), STD, (CORR, CORR), xy, n_terms=TERMS)
    lam_err = np.abs(kl.eigenvalues / an.eigenvalues - 1)
    sigma_err = float(np.max(np.abs(kl.sigma() / an.sigma() - 1)))
    del kl, an
    tracemalloc.start()
    numerical_kl(cov, xy, vol, n_terms=TERMS, quadrature_size=QUAD)
    _, py_peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return {
        "n_particles": int(xy.shape[0]),
        "n_terms": TERMS,
        "quadrature_size": QUAD,
        "seconds": seconds,
        "peak_rss_mib": rss,
        "rss_before_mib": rss0,
        "tracemalloc_peak_mib": py_peak / 2**20,
        "eigenvalue_rel_err_max": float(lam_err.max()),
        "eigenvalue_rel_err": lam_err.tolist(),
        "sigma_rel_err_max": sigma_err,
        "load_average_1min_before": load,
    }


def main(sizes: list[int]) -> None:
    here = Path(__file__).resolve().parent
    rows = []
    for n in sizes:
        out = subprocess.run([sys.executable, __file__, "--one", str(n)], check=True,
                             capture_output=True, text=True, env=os.environ.copy())
        rows.append(json.loads(out.stdout.strip().splitlines()[-1]))
    head = (f"{'N':>9} {'time [s]':>9} {'peak RSS [MiB]':>15} {'py peak [MiB]':>14} "
            f"{'max |dλ/λ|':>11} {'max |dσ/σ|':>11} {'load':>5}")
    print(head)
    print("-" * len(head))
    for r in rows:
        print(f"{r['n_particles']:>9} {r['seconds']:>9.2f} {r['peak_rss_mib']:>15.0f} "
              f"{r['tracemalloc_peak_mib']:>14.0f} {r['eigenvalue_rel_err_max']:>11.2e} "
              f"{r['sigma_rel_err_max']:>11.2e} {r['load_average_1min_before']:>5.1f}")
    result = {
        "benchmark": "numerical KL (Nyström, quadrature subset + interpolation)",
        "case": {"domain_m": [LENGTH, LENGTH], "covariance": "exponential", "std": STD,
                 "correlation_length_m": [CORR, CORR], "n_terms": TERMS,
                 "quadrature_size": QUAD},
        "machine": {"cpus": os.cpu_count(), "python": platform.python_version(),
                    "numpy": np.__version__, "platform": platform.platform()},
        "targets": {"seconds_at_1e6": 60, "peak_rss_gib_at_1e6": 4},
        "rows": rows,
    }
    out_dir = here / "out"
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "bench_kl.json").write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {out_dir / 'bench_kl.json'}")


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1] == "--one":
        print(json.dumps(one(int(sys.argv[2]))))
    else:
        main([int(a) for a in sys.argv[1:]] or list(SIZES))
