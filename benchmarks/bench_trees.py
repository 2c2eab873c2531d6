"""Benchmark: the same benchmarks in two source trees, interleaved (before/after a change).

Each round runs ``bench_operator.py`` and ``bench_end_to_end.py`` of tree A, then of
tree B (the order alternates from round to round), each in a fresh process with
``PYTHONPATH=<tree>/src`` and the tree's own benchmark script, so that a change of the
machine's load hits both trees alike. The JSON of each run (``--tag _treeK_rR``) is read
back; per measurement (operator: N, P, threads; whole runs: resolution, integrator, P)
the median over the rounds of each tree's median, and B ÷ A. The numba caches are each
tree's own (``__pycache__`` next to its sources); rendered kernels share the kernel
directory (named by the hash of their source, so they do not collide). One warm-up run
of each tree first fills the caches; it is not counted. Before the first round the run
waits for the load average to fall to ``--max-load``; each run records the external
load (``_common.ExternalLoad``).

Usage:  python benchmarks/bench_trees.py A_ROOT B_ROOT [--rounds 3]
        [--benches operator end-to-end] [--operator-args ...] [--end-to-end-args ...]
Writes benchmarks/out/bench_trees.json and prints tables.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import _common as C
import numpy as np

OPERATOR_ARGS = "--res 316 1000 --orders 1 2 --threads 1 2 --repeats 9 --no-compile --no-order"
END_TO_END_ARGS = "--part 1 2 --res 50 200 --max-steps 2000 --skip-1e6"


def run_bench(root: Path, script: str, args: str, tag: str) -> tuple[dict[str, Any], float]:
    """Run ``root/benchmarks/script`` with ``--tag tag``; its JSON and the external load."""
    env = dict(os.environ, PYTHONPATH=str(root / "src"))
    cmd = [sys.executable, str(root / "benchmarks" / script), *shlex.split(args), "--tag", tag]
    with C.ExternalLoad() as ext:
        subprocess.run(cmd, env=env, cwd=root / "benchmarks", check=True,
                       stdout=subprocess.DEVNULL)
    name = script.removesuffix(".py") + tag + ".json"
    return json.loads((root / "benchmarks" / "out" / name).read_text()), ext.cores


def operator_rows(d: dict[str, Any]) -> dict[tuple, float]:
    return {("operator", r["N"], r["P"], r["threads"]): r["compiled_ms"] for r in d["rows"]}


def end_to_end_rows(d: dict[str, Any]) -> dict[tuple, float]:
    out = {}
    for part in ("part1", "part2"):
        for r in d.get(part, []):
            key = (r["res"], r["integrator"], "P", r["P"])
            out[("run ms/step",) + key] = r["per_step_ms"]
            out[("run wall ms",) + key] = 1e3 * r["wall_s"]
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("a", type=Path, help="tree A (before)")
    ap.add_argument("b", type=Path, help="tree B (after)")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--operator-args", default=OPERATOR_ARGS)
    ap.add_argument("--end-to-end-args", default=END_TO_END_ARGS)
    ap.add_argument("--max-load", type=float, default=0.5)
    ap.add_argument("--benches", nargs="+", default=["operator", "end-to-end"],
                    choices=["operator", "end-to-end"])
    a = ap.parse_args()
    trees = [a.a.resolve(), a.b.resolve()]
    benches = [b for name, b in
               (("operator", ("bench_operator.py", a.operator_args, operator_rows)),
                ("end-to-end", ("bench_end_to_end.py", a.end_to_end_args, end_to_end_rows)))
               if name in a.benches]
    for k, root in enumerate(trees):                       # warm-up: fills the caches
        for script, args, _ in benches:
            run_bench(root, script, args.replace("--repeats 9", "--repeats 1"),
                      f"_tree{k}_warm")
    start = C.wait_for_quiet(a.max_load)
    print(f"load average at the start {start:.2f}", flush=True)
    samples: dict[tuple, list[list[float]]] = {}
    loads: list[float] = []
    for rnd in range(a.rounds):
        order = [0, 1] if rnd % 2 == 0 else [1, 0]
        for k in order:
            for script, args, rows in benches:
                t0 = time.perf_counter()
                d, ext = run_bench(trees[k], script, args, f"_tree{k}_r{rnd}")
                loads.append(ext)
                for key, v in rows(d).items():
                    samples.setdefault(key, [[], []])[k].append(v)
                print(f"round {rnd} tree {'AB'[k]} {script}: {time.perf_counter() - t0:.0f} s,"
                      f" external load {ext:.2f}", flush=True)
    table = []
    for key, (va, vb) in sorted(samples.items(), key=lambda kv: str(kv[0])):
        if not va or not vb:
            continue
        ma, mb = float(np.median(va)), float(np.median(vb))
        table.append({"what": " ".join(str(x) for x in key), "A_ms": ma, "B_ms": mb,
                      "ratio": mb / ma, "A_all": va, "B_all": vb})
    print()
    print(C.table(table, [("what", "measurement", ""), ("A_ms", "A ms", ".3f"),
                          ("B_ms", "B ms", ".3f"), ("ratio", "B ÷ A", ".3f")]))
    worst = max(r["ratio"] for r in table)
    print(f"\nworst B ÷ A {worst:.3f}; load average at the start {start:.2f}, external load "
          f"per run {min(loads):.2f}-{max(loads):.2f} cores")
    path = C.write_json("bench_trees", {"a": str(trees[0]), "b": str(trees[1]),
                                        "start_load": start, "external_loads": loads,
                                        "rows": table, "worst": worst})
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
