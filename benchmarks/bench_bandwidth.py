"""Benchmark: STREAM-like memory bandwidth of this machine (the operator's floor).

Copy (16 B/element), triad a = b + s c (24 B/element, STREAM's count) and a read-only
sum (8 B/element) over arrays of 4e7 doubles (3 x 320 MB, ten times the L3), on 1 and 2
numba threads; best and median of the repeats.

Usage:  PYTHONPATH=src python benchmarks/bench_bandwidth.py [--n 40000000] [--repeats 10]
Writes benchmarks/out/bench_bandwidth.json and prints a table.
"""

from __future__ import annotations

import argparse

import _common as C


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=40_000_000)
    ap.add_argument("--repeats", type=int, default=10)
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    a = ap.parse_args()
    rows = []
    for t in a.threads:
        bw = C.bandwidth(t, a.n, a.repeats)
        rows.append({"threads": t, **bw})
    print(C.table(rows, [("threads", "threads", "d"), ("copy", "copy GB/s", ".1f"),
                         ("triad", "triad GB/s", ".1f"), ("read", "read GB/s", ".1f"),
                         ("triad_median", "triad median", ".1f")]))
    print(f"wrote {C.write_json('bench_bandwidth', {'n': a.n, 'rows': rows})}")


if __name__ == "__main__":
    main()
