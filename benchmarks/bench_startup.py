"""Benchmark: what a newcomer waits for. Start-up of the command line and the output phase.

1. ``startup``: wall time of ``sssph --version``, ``--help``, ``cases`` and ``show
   paper-dirichlet`` in fresh interpreters (median of ``--repeats``), and which of numba,
   xarray, dask, matplotlib and scipy.optimize each one imported (``python -X
   importtime``). The issue's target: ≤ 0.5 s each, none of the heavy ones loaded.
2. ``output``: the output phase of the default case (resolution 50, the paper's
   Dirichlet plate, P = 21): one run, then :meth:`Result.write` of netCDF, VTK and the
   figures separately, median of ``--repeats``.

Usage:  PYTHONPATH=src python benchmarks/bench_startup.py [--parts startup output]
        [--repeats 5]
Writes benchmarks/out/bench_startup.json and prints tables.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from typing import Any

import _common as C
import numpy as np

COMMANDS = (["--version"], ["--help"], ["cases"], ["show", "paper-dirichlet"])
HEAVY = ("numba", "xarray", "dask", "matplotlib", "scipy.optimize", "scipy.sparse")


def startup(repeats: int) -> list[dict[str, Any]]:
    rows = []
    env = dict(os.environ)
    for args in COMMANDS:
        cmd = [sys.executable, "-m", "sssph", *args]
        ts = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            subprocess.run(cmd, env=env, check=True, capture_output=True)
            ts.append(time.perf_counter() - t0)
        err = subprocess.run([sys.executable, "-X", "importtime", "-m", "sssph", *args],
                             env=env, check=True, capture_output=True, text=True).stderr
        names = {line.split("|")[-1].strip() for line in err.splitlines()
                 if line.startswith("import time:")}
        loaded = sorted(h for h in HEAVY if h in names)
        r = {"command": "sssph " + " ".join(args), "median_s": float(np.median(ts)),
             "min_s": float(np.min(ts)), "heavy_imports": ", ".join(loaded) or "none"}
        rows.append(r)
        print(f"{r['command']:28s} {r['median_s']:.3f} s (best {r['min_s']:.3f}); heavy "
              f"imports: {r['heavy_imports']}", flush=True)
    return rows


def output(repeats: int) -> list[dict[str, Any]]:
    import sssph

    res = sssph.run("paper-dirichlet", progress=False)
    rows = []
    for fmt in ("netcdf", "vtk", "png"):
        ts = []
        for _ in range(repeats):
            with tempfile.TemporaryDirectory() as d:
                t0 = time.perf_counter()
                res.write(d, (fmt,))
                ts.append(time.perf_counter() - t0)
        r = {"format": fmt, "median_s": float(np.median(ts)), "min_s": float(np.min(ts))}
        rows.append(r)
        print(f"write {fmt:8s} {r['median_s']:.2f} s (best {r['min_s']:.2f})", flush=True)
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--parts", nargs="+", default=["startup", "output"],
                    choices=["startup", "output"])
    ap.add_argument("--repeats", type=int, default=5)
    a = ap.parse_args()
    payload: dict[str, Any] = {"load_start": float(os.getloadavg()[0])}
    if "startup" in a.parts:
        payload["startup"] = rows = startup(a.repeats)
        print(C.table(rows, [("command", "command", ""), ("median_s", "median s", ".3f"),
                             ("min_s", "best s", ".3f"),
                             ("heavy_imports", "heavy imports", "")]))
    if "output" in a.parts:
        payload["output"] = rows = output(a.repeats)
        print(C.table(rows, [("format", "output", ""), ("median_s", "median s", ".2f"),
                             ("min_s", "best s", ".2f")]))
    print(f"wrote {C.write_json('bench_startup', payload)}")


if __name__ == "__main__":
    main()
