"""Benchmark: what random film coefficients add to an operator pass (issue 32, item 3).

Two Galerkin problems with the same N and P on the issue's fin (60 x 5 mm aluminium,
resolution 120, N = 1 200, chaos order 2): one with a random conductivity of M = 4 KL
terms and three convection edges with lognormal film coefficients and Gaussian ambient
temperatures (6 scalar germs: P = 66, each film coefficient's lever expanded in its
germ's polynomials), one with 10 KL terms and deterministic walls (P = 66). One explicit
predictor-corrector step is two operator passes; the table gives the median time of one
fused pass (the explicit stage), interleaved, and the ratio.

Usage:  PYTHONPATH=src python benchmarks/bench_film.py [--repeats 7]
Writes benchmarks/out/bench_film.json and prints a table.
"""

from __future__ import annotations

import argparse

import _common as C

from sssph.driver.problem import build_problem

FIN = ["domain.size=[0.06, 0.005]", "domain.resolution=120", "material.conductivity=200.0",
       "material.density=2700.0", "material.specific_heat=900.0", "conductivity.std=20.0",
       "conductivity.kl_cluster_tolerance=0", "chaos.order=2", "time.end=600",
       "time.output_interval=150", "boundary.left={type='dirichlet',temperature=100.0}"]
RANDOM = ("{type='convection',heat_transfer_coefficient={mean=25.0,std=5.0,"
          "distribution='lognormal'},ambient_temperature={mean=20.0,std=2.0}}")
FIXED = "{type='convection',heat_transfer_coefficient=25.0,ambient_temperature=20.0}"

VARIANTS = {
    "3 random film coefficients + 3 ambient, M = 4":
        ["conductivity.kl_terms=4"] + [f"boundary.{s}={RANDOM}" for s in
                                        ("right", "bottom", "top")],
    "deterministic walls, M = 10":
        ["conductivity.kl_terms=10"] + [f"boundary.{s}={FIXED}" for s in
                                         ("right", "bottom", "top")],
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--applications", type=int, default=20)
    args = ap.parse_args()
    ops = {name: build_problem("paper-dirichlet", FIN + keys).operator
           for name, keys in VARIANTS.items()}
    res = C.interleaved_passes(ops, args.repeats, args.applications, "fused")
    ref = res[list(VARIANTS)[1]]["median"]
    rows = [{"variant": k, "N": ops[k].n, "P": ops[k].P,
             "ms": 1e3 * v["median"] / args.applications, "ratio": v["median"] / ref}
            for k, v in res.items()]
    print(C.table(rows, [("variant", "variant", ""), ("N", "N", "d"), ("P", "P", "d"),
                         ("ms", "ms / pass (median)", ".3f"),
                         ("ratio", "÷ deterministic walls", ".2f")]))
    print(f"wrote {C.write_json('bench_film', {'rows': rows, 'repeats': args.repeats})}")


if __name__ == "__main__":
    main()
