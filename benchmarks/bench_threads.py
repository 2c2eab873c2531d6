"""Benchmark: the thread team on a quiet and on a busy machine (issue 32, item 2).

For each load (quiet; busy: one process spinning on a core) and each team (1 thread, 2
threads, the default policy of :mod:`sssph.driver.threads`), interleaved round by
round, the medians of:

* ``default``: the run phase (``timings["integrate"]``) of the default case
  (paper-dirichlet, N = 2 500, P = 21, 1 340 explicit steps);
* ``1e5``: the run phase of 230 explicit steps at N ≈ 10⁵ (resolution 316, P = 15);
* ``1e6``: 5 fused operator passes at N = 10⁶ (resolution 1000, P = 15), on the team
  the policy chooses at that moment.

Usage:  PYTHONPATH=src python benchmarks/bench_threads.py [--repeats 5] [--sizes default 1e5 1e6]
Writes benchmarks/out/bench_threads.json and prints a table.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time

import _common as C

import numba

import sssph
from sssph.driver.problem import build_problem
from sssph.driver.threads import choose_threads

TEAMS = ("1", "2", "policy")
RUNS = {
    "default": ("paper-dirichlet", ["output.formats=[]"]),
    "1e5": ("paper-dirichlet", ["domain.resolution=316", "time.end=0.3",
                                "time.output_interval=0.3", "output.formats=[]"]
            + C.BENCH_KL),
}


def _set_team(team: str) -> None:
    if team == "policy":
        os.environ.pop("SSSPH_THREADS", None)
    else:
        os.environ["SSSPH_THREADS"] = team


def _run_phase(size: str, team: str) -> tuple[float, int]:
    case, keys = RUNS[size]
    _set_team(team)
    res = sssph.run(case, keys, progress=False)
    return res.timings["integrate"], int(res.dataset.attrs["threads"])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--sizes", nargs="+", default=["default", "1e5", "1e6"])
    args = ap.parse_args()
    op = None
    if "1e6" in args.sizes:
        op = build_problem("paper-dirichlet", ["domain.resolution=1000"] + C.BENCH_KL).operator
        T = __import__("numpy").random.default_rng(0).standard_normal((op.n, op.P))
        out = T.copy()
        op.fused(T, out)
    for size in args.sizes:                  # compile and warm every path first
        if size in RUNS:
            _run_phase(size, "1")
    rows = []
    for load in ("quiet", "busy"):
        spin = None
        if load == "busy":
            spin = subprocess.Popen([sys.executable, "-c", "while True: pass"])
            time.sleep(1.0)
        try:
            times: dict[tuple[str, str], list[float]] = {}
            chosen: dict[tuple[str, str], list[int]] = {}
            with C.ExternalLoad() as ext:
                for _ in range(args.repeats):
                    for size in args.sizes:
                        for team in TEAMS:
                            if size in RUNS:
                                t, n = _run_phase(size, team)
                            else:
                                assert op is not None
                                n = (choose_threads().threads if team == "policy"
                                     else int(team))
                                before = numba.get_num_threads()
                                numba.set_num_threads(n)
                                t0 = time.perf_counter()
                                for _ in range(5):
                                    op.fused(T, out)
                                t = time.perf_counter() - t0
                                numba.set_num_threads(before)
                            times.setdefault((size, team), []).append(t)
                            chosen.setdefault((size, team), []).append(n)
            for size in args.sizes:
                one = C.stats(times[(size, "1")])["median"]
                for team in TEAMS:
                    st = C.stats(times[(size, team)])
                    rows.append({"load": load, "size": size, "team": team,
                                 "threads": "/".join(str(x) for x in sorted(set(
                                     chosen[(size, team)]))),
                                 "median_s": st["median"], "vs_one": st["median"] / one,
                                 "external_load": ext.cores})
        finally:
            if spin is not None:
                spin.kill()
                spin.wait()
    os.environ.pop("SSSPH_THREADS", None)
    print(C.table(rows, [("load", "load", ""), ("size", "size", ""), ("team", "team", ""),
                         ("threads", "threads used", ""), ("median_s", "median s", ".3f"),
                         ("vs_one", "÷ 1 thread", ".2f"),
                         ("external_load", "other load [cores]", ".2f")]))
    print(f"wrote {C.write_json('bench_threads', {'rows': rows, 'repeats': args.repeats})}")


if __name__ == "__main__":
    main()
