"""Benchmark: a shape against the rectangle (issue 14).

A disk and the square plate with about the same number of particles N, both at P = 15
(M = 4 KL terms, chaos order 2): one operator application each, interleaved, median,
and the ratio. The disk's rows within 2h of its curved wall have interpolated ghosts
(the far pairs are added outside the stencil kernel); every other row runs the
stencil. With ``--run``, a 60 s Crank–Nicolson run of the disk (dt = 1 s) gives the
share of its set-up (particles, ghosts, neighbours, interpolation rows, pair pattern:
the "neighbours" phase of ``build_problem``) in the whole run.

Usage:  PYTHONPATH=src python benchmarks/bench_shapes.py [--resolution 1000] [--run]
Writes benchmarks/out/bench_shapes.json and prints a table.
"""

from __future__ import annotations

import argparse
import math
import time

import _common as C

import sssph
from sssph.driver.problem import build_problem

COMMON = ["conductivity.kl_terms=4", "conductivity.kl_cluster_tolerance=0", "chaos.order=2",
          "conductivity.std=5.0", "conductivity.kl_method='numerical'"]


def disk_case(resolution: int) -> dict:
    return {"name": "bench-disk",
            "domain": {"shape": "disk", "radius": 0.05, "resolution": resolution},
            "conductivity": {"std": 5.0, "kl_method": "numerical",
                             "correlation_length": [0.1, 0.1]},
            "boundary": {"outer": {"type": "dirichlet", "temperature": 100.0}},
            "time": {"end": 60.0, "output_interval": 15.0,
                     "integrator": "crank-nicolson", "dt": 1.0},
            "output": {"formats": ["netcdf"]}}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--resolution", type=int, default=1000,
                    help="particles across the square; the disk gets the same N")
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--applications", type=int, default=5)
    ap.add_argument("--run", action="store_true", help="also time a 60 s CN run of the disk")
    args = ap.parse_args()
    r_disk = int(round(args.resolution * 2 / math.sqrt(math.pi)))
    t0 = time.perf_counter()
    rect = build_problem("paper-dirichlet", [f"domain.resolution={args.resolution}",
                                             *COMMON[:-1]])
    t_rect = time.perf_counter() - t0
    t0 = time.perf_counter()
    disk = build_problem(sssph.load_case(disk_case(r_disk), COMMON))
    t_disk = time.perf_counter() - t0
    ops = {"rectangle": rect.operator, "disk": disk.operator}
    res = C.interleaved_passes(ops, args.repeats, args.applications, "fused")
    ref = res["rectangle"]["median"]
    plans = {k: op.data.lattice for k, op in ops.items()}
    rows = []
    for k, v in res.items():
        prob = rect if k == "rectangle" else disk
        plan = plans[k]
        rows.append({"shape": k, "N": ops[k].n, "P": ops[k].P,
                     "stencil": float(plan.is_stencil.mean()) if plan is not None else 0.0,
                     "ms": 1e3 * v["median"] / args.applications, "ratio": v["median"] / ref,
                     "setup_s": (t_rect if k == "rectangle" else t_disk),
                     "geometry_s": prob.timings["neighbours"]})
    print(C.table(rows, [("shape", "shape", ""), ("N", "N", "d"), ("P", "P", "d"),
                         ("stencil", "stencil rows", ".3f"),
                         ("ms", "ms / application (median)", ".2f"),
                         ("ratio", "÷ rectangle", ".2f"),
                         ("geometry_s", "particles+ghosts+pairs s", ".1f"),
                         ("setup_s", "whole set-up s", ".1f")]))
    out = {"rows": rows, "repeats": args.repeats, "resolution": args.resolution,
           "disk_resolution": r_disk}
    if args.run:
        del ops, rect, disk
        t0 = time.perf_counter()
        result = sssph.run(disk_case(r_disk), COMMON, progress=False)
        total = time.perf_counter() - t0
        geo = float(result.timings["neighbours"])
        out["run"] = {"wall_s": total, "geometry_s": geo, "share": geo / total,
                      "N": int(result.dataset.sizes["particle"])}
        print(f"60 s Crank-Nicolson run of the disk: {total:.1f} s wall, particles + ghosts "
              f"+ pairs {geo:.1f} s ({100 * geo / total:.1f} %)")
    print(f"wrote {C.write_json('bench_shapes', out)}")


if __name__ == "__main__":
    main()
