"""Benchmark: the mean-block preconditioner of the implicit step, sparse LU against the
multi-column AMG V-cycle, across N (where is the crossover?).

For the paper's Dirichlet plate (P = 15) and θ = Δt/2 = 0.25 s (the default implicit
step): setup time, the time of one application to all P columns, its memory, and one
block-PCG solve of V(M − θG) x = b for a random b to 1e-10 from x = 0 (iterations and
time). LU is skipped above ``--lu-max`` particles.

Usage:  PYTHONPATH=src python benchmarks/bench_preconditioner.py [--res 20 50 100 200 316]
        [--threads 2] [--lu-max 200000]
Writes benchmarks/out/bench_preconditioner.json and prints a table.
"""

from __future__ import annotations

import argparse
import time

import _common as C
import numba
import numpy as np

from sssph.config import load_case
from sssph.solvers.krylov import BlockPCG
from sssph.driver.problem import build_problem


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--res", type=int, nargs="+", default=[20, 50, 100, 200, 316, 1000])
    ap.add_argument("--threads", type=int, default=numba.config.NUMBA_NUM_THREADS)
    ap.add_argument("--lu-max", type=int, default=200_000)
    ap.add_argument("--repeats", type=int, default=5)
    a = ap.parse_args()
    numba.set_num_threads(a.threads)
    rows = []
    rng = np.random.default_rng(0)
    for res in a.res:
        op = build_problem(load_case("paper-dirichlet", [f"domain.resolution={res}",
                                                            *C.BENCH_KL])).operator
        for method in ("lu", "amg"):
            if method == "lu" and op.n > a.lu_max:
                continue
            t0 = time.perf_counter()
            pcg = BlockPCG(op, 0.25, 1e-10, method)
            setup = time.perf_counter() - t0
            pre = pcg.pre
            r = np.zeros((op.n, pcg.Pp))
            r[:, :op.P] = rng.standard_normal((op.n, op.P))
            z = np.zeros_like(r)
            ap_t = C.stats(C.repeat(lambda: pre.apply(r, z), a.repeats))["median"]
            b = 1e3 * r
            x = np.zeros_like(b)
            pcg.solve(b, x)                      # warm
            x[...] = 0.0
            t0 = time.perf_counter()
            pcg.solve(b, x)
            solve = time.perf_counter() - t0
            nbytes, levels = pre.nbytes, pre.levels
            rows.append({"res": res, "N": op.n, "method": method, "setup_s": setup,
                         "apply_ms": 1e3 * ap_t, "iterations": pcg.iterations[-1],
                         "solve_s": solve, "memory_MB": nbytes / 1e6, "levels": levels,
                         "threads": a.threads})
            print(f"N {op.n:8d} {method}: setup {setup:.2f} s, apply {1e3 * ap_t:.2f} ms, "
                  f"PCG {pcg.iterations[-1]} its in {solve:.3f} s, {nbytes / 1e6:.0f} MB",
                  flush=True)
    print()
    print(C.table(rows, [("N", "N", "d"), ("method", "method", ""), ("setup_s", "setup s", ".2f"),
                         ("apply_ms", "apply ms", ".2f"), ("iterations", "PCG its", "d"),
                         ("solve_s", "solve s", ".3f"), ("memory_MB", "MB", ".0f"),
                         ("levels", "levels", "d")]))
    print(f"wrote {C.write_json('bench_preconditioner', {'rows': rows})}")


if __name__ == "__main__":
    main()
