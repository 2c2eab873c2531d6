"""Benchmark: whole runs of the paper's Dirichlet case, explicit and implicit.

Part 1 (the Galerkin-solver question): resolution 50 (the default case), 200 and 400,
``predictor-corrector`` and ``crank-nicolson``, the Galerkin run (M = 4, p = 2, P = 15)
and the deterministic run (chaos.order = 0) at the same resolution, and their ratio
(target <= 10). Wall time of :func:`sssph.run` (setup, KL, assembly, 60 s simulated,
post-processing; no files) after the numba cache is warm.

Part 2 (the targets): resolution 316 (10^5 particles), M = 4, p = 2, 60 s simulated:
implicit (target <= 30 s) and explicit; resolution 1000 (10^6 particles): the whole
``sssph run`` (setup, KL, assembly, 60 s, all output files) in a fresh process, its
phases, peak memory (targets <= 10 min, <= 8 GiB, setup <= 10 %).

Explicit runs whose step count exceeds ``--max-steps`` are run over a shorter simulated
time (the same step) and projected to 60 s from their time per step (marked
``projected``): every explicit step costs the same.

Usage:  PYTHONPATH=src python benchmarks/bench_end_to_end.py [--part 1 2] [--threads 2]
        [--max-steps 30000] [--skip-1e6]
Writes benchmarks/out/bench_end_to_end.json and prints tables.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time

import _common as C
import numba
import numpy as np

from sssph.config import load_case
from sssph.driver.problem import build_problem
from sssph.driver.schedule import time_step
from sssph.driver.dispatch import run


def one_run(res: int, integrator: str, order: int, max_steps: int) -> dict:
    ov = [f"domain.resolution={res}", f'time.integrator="{integrator}"', f"chaos.order={order}",
          *C.BENCH_KL]
    case = load_case("paper-dirichlet", ov)
    row = {"res": res, "integrator": integrator, "order": order}
    factor = 1
    if integrator == "predictor-corrector":
        dt = time_step(build_problem(case))
        steps = math.ceil(case.time.end / dt)
        if steps > max_steps:
            factor = math.ceil(steps / max_steps)
            interval = case.time.output_interval / factor
            ov = ov + [f"time.end={case.time.end / factor!r}",
                       f"time.output_interval={interval!r}"]
    t0 = time.perf_counter()
    r = run("paper-dirichlet", ov, progress=False)
    wall = time.perf_counter() - t0
    tm = r.timings
    ds = r.dataset
    setup = sum(tm.get(k, 0.0) for k in ("neighbours", "kl", "tensors", "operator"))
    integ = tm["integrate"] * factor
    post = tm.get("postprocess", 0.0)
    it = ds["cg_iterations"].values if "cg_iterations" in ds else np.zeros(0)
    row.update({"N": int(ds.sizes["particle"]), "P": int(ds.sizes["mode"]),
                "steps": int(ds.attrs["n_steps"]) * factor, "dt": float(ds.attrs["dt"]),
                "setup_s": setup, "integrate_s": integ, "wall_s": setup + integ + post
                if factor > 1 else wall, "projected": factor > 1, "factor": factor,
                "per_step_ms": 1e3 * tm["integrate"] / max(int(ds.attrs["n_steps"]), 1),
                "cg_mean": float(it.mean()) if it.size else float("nan"),
                "cg_max": int(it.max()) if it.size else 0})
    return row


def part1(args: argparse.Namespace) -> list[dict]:
    rows = []
    for res in args.res:
        for integ in ("predictor-corrector", "crank-nicolson"):
            pair = {}
            for order in (2, 0):
                r = one_run(res, integ, order, args.max_steps)
                pair[order] = r
                rows.append(r)
                print(f"res {res:4d} {integ:20s} order {order}: {r['wall_s']:8.2f} s"
                      f"{' (projected)' if r['projected'] else ''}, {r['steps']} steps, "
                      f"{r['per_step_ms']:.3f} ms/step, CG {r['cg_mean']:.1f}", flush=True)
            pair[2]["ratio_to_deterministic"] = pair[2]["wall_s"] / pair[0]["wall_s"]
            pair[2]["ratio_integrate"] = pair[2]["integrate_s"] / pair[0]["integrate_s"]
    return rows


CHILD = r"""
import json, os, resource, sys, tempfile, time
t00 = time.perf_counter()
from sssph.driver.dispatch import run
from sssph.driver.memory import estimate_memory
from sssph.config import load_case
ov = json.loads(sys.argv[1])
case = load_case("paper-dirichlet", ov)
est = estimate_memory(case)
t0 = time.perf_counter()
r = run(case, progress=False)
t1 = time.perf_counter()
rss_run = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
with tempfile.TemporaryDirectory() as d:
    paths = r.write(d)
    t2 = time.perf_counter()
    nbytes = sum(os.path.getsize(p) for p in paths)
it = r.dataset["cg_iterations"].values if "cg_iterations" in r.dataset else []
print(json.dumps({"timings": r.timings, "run_s": t1 - t0, "write_s": t2 - t1,
                  "import_s": t0 - t00, "total_s": t2 - t00,
                  "peak_rss_run": rss_run,
                  "peak_rss": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024,
                  "estimate": est.total, "estimate_phases": est.phases,
                  "files": len(paths), "output_bytes": nbytes,
                  "cg_mean": float(sum(it) / max(len(it), 1)),
                  "steps": int(r.dataset.attrs["n_steps"]),
                  "N": int(r.dataset.sizes["particle"])}))
"""


def whole(res: int, integrator: str, threads: int) -> dict:
    ov = [f"domain.resolution={res}", f'time.integrator="{integrator}"', *C.BENCH_KL]
    env = dict(os.environ, NUMBA_NUM_THREADS=str(threads))
    out = subprocess.run([sys.executable, "-c", CHILD, json.dumps(ov)], env=env,
                         capture_output=True, text=True, check=True)
    d = json.loads(out.stdout.strip().splitlines()[-1])
    tm = d["timings"]
    setup = sum(tm.get(k, 0.0) for k in ("neighbours", "kl", "tensors", "operator"))
    d.update({"res": res, "integrator": integrator, "threads": threads, "setup_s": setup,
              "setup_fraction": setup / d["total_s"]})
    return d


def part2(args: argparse.Namespace) -> tuple[list[dict], list[dict]]:
    rows = []
    for integ in ("crank-nicolson", "predictor-corrector"):
        r = one_run(316, integ, 2, args.max_steps)
        rows.append(r)
        print(f"res 316 {integ}: {r['wall_s']:.1f} s{' (projected)' if r['projected'] else ''}"
              f", {r['steps']} steps, {r['per_step_ms']:.2f} ms/step, CG {r['cg_mean']:.1f}",
              flush=True)
    big = []
    if not args.skip_1e6:
        d = whole(1000, "crank-nicolson", args.threads)
        big.append(d)
        print(f"res 1000 crank-nicolson, whole run: {d['total_s']:.0f} s (run {d['run_s']:.0f},"
              f" files {d['write_s']:.0f}), setup {d['setup_s']:.1f} s "
              f"({100 * d['setup_fraction']:.1f} %), peak {d['peak_rss'] / 2**30:.2f} GiB "
              f"(estimate {d['estimate'] / 2**30:.2f} GiB)", flush=True)
    return rows, big


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--part", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--res", type=int, nargs="+", default=[50, 200, 400])
    ap.add_argument("--threads", type=int, default=numba.config.NUMBA_NUM_THREADS)
    ap.add_argument("--max-steps", type=int, default=30000)
    ap.add_argument("--skip-1e6", action="store_true")
    ap.add_argument("--tag", default="", help="suffix of the JSON file name")
    a = ap.parse_args()
    numba.set_num_threads(a.threads)
    # warm the numba cache (and load every kernel) outside the timings
    for integ in ("predictor-corrector", "crank-nicolson"):
        for order in (0, 2):
            run("paper-dirichlet", ["domain.resolution=50", f'time.integrator="{integ}"', *C.BENCH_KL,
                                    f"chaos.order={order}", "time.end=1", "time.output_interval=1"],
                progress=False)
    payload: dict = {"threads": a.threads}
    cols = [("res", "res", "d"), ("N", "N", "d"), ("integrator", "integrator", ""),
            ("P", "P", "d"), ("steps", "steps", "d"), ("wall_s", "wall s", ".2f"),
            ("projected", "projected", ""), ("setup_s", "setup s", ".2f"),
            ("per_step_ms", "ms/step", ".3f"), ("cg_mean", "CG its", ".1f"),
            ("ratio_to_deterministic", "÷ det.", ".2f")]
    if 1 in a.part:
        rows = part1(a)
        payload["part1"] = rows
        print()
        print(C.table(rows, cols))
    if 2 in a.part:
        rows, big = part2(a)
        payload["part2"] = rows
        payload["whole_1e6"] = big
        print()
        print(C.table(rows, cols[:-1]))
        if big:
            print()
            print(C.table(big, [("N", "N", "d"), ("integrator", "integrator", ""),
                                ("threads", "thr", "d"), ("total_s", "whole s", ".0f"),
                                ("run_s", "run s", ".0f"), ("write_s", "files s", ".0f"),
                                ("setup_s", "setup s", ".1f"),
                                ("setup_fraction", "setup share", ".3f"),
                                ("cg_mean", "CG its", ".1f")]))
            for d in big:
                print(f"peak RSS {d['peak_rss'] / 2**30:.2f} GiB, estimate "
                      f"{d['estimate'] / 2**30:.2f} GiB; phases {d['timings']}")
    print(f"wrote {C.write_json('bench_end_to_end' + a.tag, payload)}")


if __name__ == "__main__":
    t0 = time.perf_counter()
    main()
    print(f"({time.perf_counter() - t0:.0f} s)")
