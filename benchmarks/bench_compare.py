"""Benchmark: what does each stochastic method cost to reach 1 % and 0.1 % error in the
std field, and how does a Monte Carlo ensemble scale on a Dask cluster?

1. ``compare`` (default): :func:`sssph.driver.compare.run_comparison` on ``paper-dirichlet``
   (resolution 50 unless given): Galerkin orders 1-4, tensor and Smolyak collocation
   levels 1-4, Monte Carlo 10^2-10^4 samples, all with Crank-Nicolson dt = 2.5 s,
   against tensor Gauss-Hermite with 6 points per variable (direct quadrature), one
   numba thread. About 15 min on one core of the 2-core reference machine. The run
   directory keeps each run's moments (``runs/*.npz``), so an interrupted benchmark
   resumes where it stopped.
2. ``scaling``: one Monte Carlo run of ``--samples`` samples, in-process (1 worker) and
   on a ``distributed.LocalCluster`` of 1 and 2 single-threaded worker processes:
   wall time, samples per second and speed-up (cluster start-up excluded; operator
   scatter included).

Usage::

    OMP_NUM_THREADS=1 PYTHONPATH=src python benchmarks/bench_compare.py compare [--resolution 50]
    OMP_NUM_THREADS=1 PYTHONPATH=src python benchmarks/bench_compare.py scaling [--samples 512]

Writes benchmarks/out/bench_compare.json (or bench_compare_scaling.json) and prints a
table; ``compare`` also writes results/compare-<case>/comparison.{png,csv,json,md}.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

OUT = Path(__file__).resolve().parent / "out"


def compare(resolution: int, out_dir: Path, quick: bool) -> None:
    from sssph.config import load_case
    from sssph.driver.compare import run_comparison

    case = load_case("paper-dirichlet", [f"domain.resolution={resolution}"])
    comp = run_comparison(case, out_dir, quick=quick)
    print(comp.table())
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / "bench_compare.json").write_text(comp.paths["json"].read_text())
    print(f"wrote {OUT / 'bench_compare.json'} and {comp.paths['png']}")


def scaling(samples: int, resolution: int) -> None:
    from distributed import Client

    from sssph.config import load_case
    from sssph.driver.distributed import local_cluster
    from sssph.driver.sampling import run_sampling

    base = ["method.name=monte-carlo", f"method.samples={samples}", "method.batch_size=32",
            f"domain.resolution={resolution}", "time.integrator=crank-nicolson", "time.dt=2.5"]
    rows = []
    import numba

    numba.set_num_threads(1)
    case = load_case("paper-dirichlet", base + ["method.workers=1"])
    run_sampling(case, progress=False, cache_dir=False)        # warm-up (JIT, imports)
    t0 = time.perf_counter()
    ref = run_sampling(case, progress=False, cache_dir=False).dataset
    rows.append({"workers": 1, "where": "in-process", "wall_s": time.perf_counter() - t0})
    for n in (1, 2):
        with local_cluster(n) as cl, Client(cl) as client:
            run_sampling(load_case(case, ["method.samples=8", "method.batch_size=4"]),
                         client=client, progress=False, cache_dir=False)   # warm workers
            t0 = time.perf_counter()
            ds = run_sampling(case, client=client, progress=False, cache_dir=False).dataset
            rows.append({"workers": n, "where": "LocalCluster",
                         "wall_s": time.perf_counter() - t0,
                         "same_numbers": bool((ds["std"] == ref["std"]).all())})
    base_wall = rows[0]["wall_s"]
    print(f"Monte Carlo, {samples} samples, resolution {resolution}, batches of 32")
    print(f"{'where':>14s} {'workers':>7s} {'wall [s]':>9s} {'samples/s':>10s} {'speed-up':>8s}")
    for r in rows:
        r["samples_per_s"] = samples / r["wall_s"]
        r["speedup"] = base_wall / r["wall_s"]
        print(f"{r['where']:>14s} {r['workers']:7d} {r['wall_s']:9.2f} {r['samples_per_s']:10.1f} "
              f"{r['speedup']:8.2f}")
    OUT.mkdir(parents=True, exist_ok=True)
    path = OUT / "bench_compare_scaling.json"
    path.write_text(json.dumps({"samples": samples, "resolution": resolution, "rows": rows,
                                "machine": f"{platform.machine()}, {os.cpu_count()} cores",
                                "OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS")},
                               indent=2) + "\n")
    print(f"wrote {path}")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("what", nargs="?", default="compare", choices=["compare", "scaling"])
    p.add_argument("--resolution", type=int, default=50)
    p.add_argument("--samples", type=int, default=512)
    p.add_argument("--quick", action="store_true")
    p.add_argument("--out", default="results/compare-paper-dirichlet")
    a = p.parse_args()
    if a.what == "compare":
        compare(a.resolution, Path(a.out), a.quick)
    else:
        scaling(a.samples, a.resolution)


if __name__ == "__main__":
    main()
