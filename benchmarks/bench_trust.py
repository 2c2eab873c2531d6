"""Benchmark: what the trust outputs of a run cost (issue 16).

The default case (``paper-dirichlet``, resolution 50, P = 21, netCDF only), run plain and
with each of: the chaos truncation estimate (``chaos.error_estimate``), the quantile map
(``output.quantile_map``, 20 000 samples), three probes recorded at every step
(``output.probes``). The runs are interleaved (one of each per round, after a warm-up
round) so that a change of the machine's load hits all alike; the table gives the
median wall time of ``sssph.run`` and its ratio to the plain run's median.

Usage:  PYTHONPATH=src python benchmarks/bench_trust.py [--repeats 5]
Writes benchmarks/out/bench_trust.json and prints a table.
"""

from __future__ import annotations

import argparse

import _common as C

import sssph

VARIANTS = {
    "plain": [],
    "chaos.error_estimate": ["chaos.error_estimate=true"],
    "output.quantile_map": ["output.quantile_map=true"],
    "3 probes": ["output.probes=[[0.0, 0.0], [-0.045, 0.0], [0.02, 0.02]]"],
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    base = ["output.formats=['netcdf']"]
    fns = {k: (lambda ov=ov: sssph.run("paper-dirichlet", base + ov, progress=False))
           for k, ov in VARIANTS.items()}
    res = C.interleaved(fns, args.repeats)
    plain = res["plain"]["median"]
    rows = [{"variant": k, "median_s": v["median"], "min_s": v["min"],
             "ratio": v["median"] / plain} for k, v in res.items()]
    print(C.table(rows, [("variant", "variant", ""), ("median_s", "median s", ".2f"),
                         ("min_s", "best s", ".2f"), ("ratio", "÷ plain", ".2f")]))
    print(f"wrote {C.write_json('bench_trust', {'rows': rows, 'repeats': args.repeats})}")


if __name__ == "__main__":
    main()
