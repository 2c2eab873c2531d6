"""Benchmark: the 3-D box (issue 17), operator and a 10⁶-particle implicit run.

A cube [−0.05, 0.05]³ m on a lattice of R³ particles (R = 46: N ≈ 10⁵; R = 100: N =
10⁶), with a random conductivity (analytic 3-D KL, M = 4) at chaos order 1 (P = 5) and 2
(P = 15). For each: one operator application (the CSR-tile kernel on every row, ``fused``,
median of ``--repeats``, one problem at a time), the memory floor (the bytes the application must
move at least, :func:`bench_operator.minimal_bytes`, over the triad bandwidth measured in
this run on the same threads) and the ratio. With ``--run``, a 60 s Crank–Nicolson run of
the R = 100 cube at P = 15 (dt = 1 s, two hot and cold faces, the rest insulated) through
``sssph.run``: the memory estimate printed before it, the measured peak (``ru_maxrss``),
their ratio, the wall time and the CG iterations (the run goes first, so that the peak
is its own).

Usage:  PYTHONPATH=src python benchmarks/bench_3d.py [--sizes 46 100] [--run]
Writes benchmarks/out/bench_3d.json and prints a table.
"""

from __future__ import annotations

import argparse
import time

import _common as C
import numba

import sssph
from bench_operator import minimal_bytes
from sssph.driver.memory import estimate_memory, peak_rss
from sssph.driver.problem import build_problem


def cube_case(resolution: int, order: int) -> dict:
    return {"name": f"bench-cube-{resolution}",
            "domain": {"size": [0.1, 0.1, 0.1], "resolution": resolution},
            "conductivity": {"std": 5.0, "kl_terms": 4, "kl_cluster_tolerance": 0,
                             "correlation_length": [0.1, 0.1, 0.1]},
            "chaos": {"order": order},
            "boundary": {"left": {"type": "dirichlet", "temperature": 100.0},
                         "right": {"type": "dirichlet", "temperature": 20.0}},
            "time": {"end": 60.0, "output_interval": 15.0,
                     "integrator": "crank-nicolson", "dt": 1.0},
            "output": {"formats": ["netcdf"]}}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[46, 100],
                    help="particles along each axis of the cube")
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--applications", type=int, default=3)
    ap.add_argument("--run", action="store_true",
                    help="also the 60 s CN run of the 100³ cube at P = 15")
    args = ap.parse_args()
    payload: dict = {}
    if args.run:
        case = sssph.load_case(cube_case(100, 2))
        est = estimate_memory(case)
        print(f"memory estimate before the run: {est.total / 2**30:.2f} GiB "
              f"({', '.join(f'{k} {v / 2**30:.2f}' for k, v in est.phases.items())})",
              flush=True)
        t0 = time.perf_counter()
        result = sssph.run(case, progress=True)
        wall = time.perf_counter() - t0
        peak = peak_rss()
        cg = result.dataset["cg_iterations"].values
        run = {"N": result.dataset.sizes["particle"], "wall_s": wall,
               "estimate_GiB": est.total / 2**30, "peak_GiB": peak / 2**30,
               "estimate_over_peak": est.total / peak, "cg_first": int(cg[0]),
               "cg_last": int(cg[-1]), "cg_total": int(cg.sum()), "solves": int(cg.size)}
        print(f"60 s CN run, N = {run['N']}, P = 15: {wall:.0f} s wall, peak "
              f"{run['peak_GiB']:.2f} GiB, estimate {run['estimate_GiB']:.2f} GiB "
              f"({100 * (run['estimate_over_peak'] - 1):+.1f} %), CG iterations "
              f"{run['cg_first']} … {run['cg_last']} ({run['cg_total']} in {run['solves']} "
              "solves)")
        payload["run"] = run
    threads = numba.get_num_threads()
    bw = C.bandwidth(threads)
    rows = []
    for res in args.sizes:
        for order in (1, 2):        # one at a time: two 10⁶-particle problems need 12 GiB
            t0 = time.perf_counter()
            prob = build_problem(sssph.load_case(cube_case(res, order)))
            op = prob.operator
            print(f"R = {res}, order {order}: N = {prob.particles.n}, "
                  f"pairs {prob.pattern.nnz}, set-up {time.perf_counter() - t0:.1f} s",
                  flush=True)
            timing = C.interleaved_passes({order: op}, args.repeats, args.applications,
                                          "fused")
            mb = minimal_bytes(op) / 1e6
            floor = mb * 1e6 / (bw["triad"] * 1e9)
            t = timing[order]["median"] / args.applications
            rows.append({"R": res, "N": op.n, "P": op.P, "pairs_per_row": op.pattern.nnz / op.n,
                         "threads": threads, "minimal_MB": mb, "floor_ms": 1e3 * floor,
                         "ms": 1e3 * t, "ratio": t / floor, "stencil": op.uses_stencil})
            del prob, op
    print(C.table(rows, [("N", "N", "d"), ("P", "P", "d"), ("pairs_per_row", "pairs/row", ".1f"),
                         ("threads", "thr", "d"), ("minimal_MB", "min. MB", ".0f"),
                         ("floor_ms", "floor ms", ".2f"), ("ms", "tiled ms", ".2f"),
                         ("ratio", "÷ floor", ".1f")]))
    payload.update({"bandwidth_GBs": bw, "operator": rows})
    print(C.write_json("bench_3d", payload))


if __name__ == "__main__":
    main()
