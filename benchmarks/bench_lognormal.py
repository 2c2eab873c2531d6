"""Benchmark: one operator application of a lognormal conductivity against the Gaussian
one at the same P and N (issue 15).

M = 4 KL terms, chaos order 2 (P = 15): the Gaussian field couples its K = M + 1 = 5
terms, the lognormal field its chaos to order 2p = 4, K = 70 terms (the operator's shape
is the same: one pair pattern, per-particle coefficients; more coupling entries). N about
10^5 (resolution 316), the compiled backend. The applications are interleaved (one of
each per round, after a warm-up round); the table gives the median time per application
and the ratio to the Gaussian's.

Usage:  PYTHONPATH=src python benchmarks/bench_lognormal.py [--resolution 316] [--repeats 7]
Writes benchmarks/out/bench_lognormal.json and prints a table.
"""

from __future__ import annotations

import argparse
import time

import _common as C

from sssph.driver.problem import build_problem


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--resolution", type=int, default=316)
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--applications", type=int, default=10)
    args = ap.parse_args()
    base = [f"domain.resolution={args.resolution}", "conductivity.kl_terms=4",
            "conductivity.kl_cluster_tolerance=0", "chaos.order=2", "conductivity.std=5.0"]
    ops, setup = {}, {}
    for name in ("gaussian", "lognormal"):
        t0 = time.perf_counter()
        prob = build_problem("paper-dirichlet", base + [f"conductivity.distribution={name}"])
        ops[name] = prob.operator
        setup[name] = time.perf_counter() - t0
    res = C.interleaved_passes(ops, args.repeats, args.applications, "apply")
    ref = res["gaussian"]["median"]
    rows = [{"field": k, "N": ops[k].n, "P": ops[k].P, "K": ops[k].kappa.shape[1],
             "entries": int(ops[k].entries.value.size),
             "ms": 1e3 * v["median"] / args.applications,
             "ratio": v["median"] / ref, "setup_s": setup[k]} for k, v in res.items()]
    print(C.table(rows, [("field", "field", ""), ("N", "N", "d"), ("P", "P", "d"),
                         ("K", "K", "d"), ("entries", "coupling entries", "d"),
                         ("ms", "ms / apply (median)", ".2f"), ("ratio", "÷ gaussian", ".2f"),
                         ("setup_s", "set-up s", ".1f")]))
    print(f"wrote {C.write_json('bench_lognormal', {'rows': rows, 'repeats': args.repeats})}")


if __name__ == "__main__":
    main()
