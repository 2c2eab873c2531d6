"""Benchmark: peak memory of whole runs against the estimate printed before them.

Each run (``sssph.run`` and writing all output files) is a fresh process; its peak
resident memory (``getrusage``) is compared with :func:`sssph.driver.memory.estimate_memory`.
Explicit runs at large N are cut to a few steps (memory does not depend on the number of
steps, only on the output times, which are kept).

Usage:  PYTHONPATH=src python benchmarks/bench_memory.py [--res 100 316 1000]
Writes benchmarks/out/bench_memory.json and prints a table.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys

import _common as C

CHILD = r"""
import json, resource, sys, tempfile, time
from sssph.config import load_case
from sssph.driver.memory import estimate_memory
from sssph.driver.dispatch import run
ov = json.loads(sys.argv[1])
case = load_case("paper-dirichlet", ov)
est = estimate_memory(case)
t0 = time.perf_counter()
r = run(case, progress=False)
after_run = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
with tempfile.TemporaryDirectory() as d:
    r.write(d)
print(json.dumps({"estimate": est.total, "phases": est.phases, "parts": est.parts,
                  "peak_run": after_run, "wall_s": time.perf_counter() - t0,
                  "peak": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024,
                  "N": est.n_particles, "nnz_estimate": est.n_pairs}))
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--res", type=int, nargs="+", default=[100, 316, 1000])
    a = ap.parse_args()
    rows = []
    for res in a.res:
        for integ in ("crank-nicolson", "predictor-corrector"):
            ov = [f"domain.resolution={res}", f'time.integrator="{integ}"', *C.BENCH_KL]
            if integ == "predictor-corrector" and res > 100:
                if res > 400:
                    continue
                ov += ["time.dt=1e-4", "time.end=0.004", "time.output_interval=0.001"]
            out = subprocess.run([sys.executable, "-c", CHILD, json.dumps(ov)],
                                 capture_output=True, text=True, check=True,
                                 env=dict(os.environ))
            d = json.loads(out.stdout.strip().splitlines()[-1])
            row = {"res": res, "N": d["N"], "integrator": integ,
                   "estimate_GiB": d["estimate"] / 2**30, "peak_GiB": d["peak"] / 2**30,
                   "peak_run_GiB": d["peak_run"] / 2**30,
                   "ratio": d["peak"] / d["estimate"], "wall_s": d["wall_s"], "parts": d["parts"]}
            rows.append(row)
            print(f"N {d['N']:8d} {integ:20s}: estimate {row['estimate_GiB']:.2f} GiB, "
                  f"peak {row['peak_GiB']:.2f} GiB (after the run {row['peak_run_GiB']:.2f})",
                  flush=True)
    print()
    print(C.table(rows, [("N", "N", "d"), ("integrator", "integrator", ""),
                         ("estimate_GiB", "estimate GiB", ".2f"),
                         ("peak_run_GiB", "peak (run) GiB", ".2f"),
                         ("peak_GiB", "peak (with files) GiB", ".2f"),
                         ("ratio", "peak ÷ estimate", ".2f")]))
    print(f"wrote {C.write_json('bench_memory', {'rows': rows})}")


if __name__ == "__main__":
    main()
