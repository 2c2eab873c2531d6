"""Benchmark: what a random heat capacity adds to an explicit step (issue 15).

Two Galerkin problems with the same P (M = 4 KL terms plus one random scalar, chaos
order 2, P = 21) and N: one whose fifth variable is the initial temperature (the mass
stays diagonal), one whose fifth variable is the specific heat (the mass E[ρc Ψ Ψ] is not
diagonal; the run uses the coupling Qᵀ C_k Q of the change of variables T = U Qᵀ, which
has more entries). One explicit predictor-corrector step is two operator passes, so the
table gives the median time of one pass, interleaved, and the ratio.

Usage:  PYTHONPATH=src python benchmarks/bench_heat_capacity.py [--resolution 316]
Writes benchmarks/out/bench_heat_capacity.json and prints a table.
"""

from __future__ import annotations

import argparse
import time

import _common as C

from sssph.driver.problem import build_problem

VARIANTS = {
    "diagonal mass (random initial T)": "initial.temperature={mean=20.0,std=2.0}",
    "random specific heat": "material.specific_heat={mean=490.0,std=49.0}",
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--resolution", type=int, default=316)
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--applications", type=int, default=10)
    args = ap.parse_args()
    base = [f"domain.resolution={args.resolution}", "conductivity.kl_terms=4",
            "conductivity.kl_cluster_tolerance=0", "chaos.order=2", "conductivity.std=5.0"]
    ops, setup = {}, {}
    for name, key in VARIANTS.items():
        t0 = time.perf_counter()
        ops[name] = build_problem("paper-dirichlet", base + [key]).operator
        setup[name] = time.perf_counter() - t0
    res = C.interleaved_passes(ops, args.repeats, args.applications, "fused")
    ref = res[next(iter(VARIANTS))]["median"]
    rows = [{"variant": k, "N": ops[k].n, "P": ops[k].P,
             "entries": int(ops[k].entries.value.size),
             "ms": 1e3 * v["median"] / args.applications, "ratio": v["median"] / ref,
             "setup_s": setup[k]} for k, v in res.items()]
    print(C.table(rows, [("variant", "variant", ""), ("N", "N", "d"), ("P", "P", "d"),
                         ("entries", "coupling entries", "d"),
                         ("ms", "ms / pass (median)", ".2f"), ("ratio", "÷ diagonal", ".2f"),
                         ("setup_s", "set-up s", ".1f")]))
    print(f"wrote {C.write_json('bench_heat_capacity', {'rows': rows, 'repeats': args.repeats})}")


if __name__ == "__main__":
    main()
