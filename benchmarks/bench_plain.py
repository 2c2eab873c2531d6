"""Benchmark: plain-loop kernels against the intrinsic ones, for every remaining use of the
8-lane vector type (issue 13, item 6: can ``sssph._kernels.simd`` be deleted?).

Three sections, each timing a plain-loop kernel (scalar loops, unsigned indices,
``fastmath={"contract"}``, contiguous inner loops that LLVM vectorises by itself) and
the intrinsic kernel it would replace **interleaved in one run** (one call of each per
round), on the same plan and inputs, after checking that they agree (to 1e-10
relative; the tests check 1e-12), on 1 and 2 numba threads:

- ``lattice``: the generic lattice kernel (the coupling read at run time: small runs,
  P = 35, sample batches, the tests), the generic rendering of
  ``sssph.operator.backends.plain`` (``load_plain_generic_kernel``) against
  ``sssph.operator.backends.lattice_kernel`` (production's generic kernel), for the paper's Dirichlet plate
  (M = 4 KL terms) at resolution 50 (N = 2 500, the default case's size), 100 (10^4, the
  tests' size), 316 (10^5) and 1000 (10^6), P = 5, 15, 35 (chaos order 1, 2, 3);
- ``tiled``: the CSR-tile kernel (``sph.operator = "tiled"``, and the operator on
  particle sets that are not a lattice), ``benchmarks/plain_csr.py`` against
  ``sssph.operator.backends.csr``, at 10^5 and 10^6, P = 1 (the plain CSR product both
  ways: ``run_scalar``), 5, 15, 35;
- ``amg``: one application of the mean-block preconditioner's AMG V-cycle
  (``AMGCycle.top``, θ = 0.25 s) at 10^5 and 10^6, P = 15, with the plain
  ``csr_block`` / ``tile_spmm`` of ``benchmarks/plain_smoothers.py`` swapped into
  ``sssph.solvers.preconditioners`` (as production would) against the intrinsic ones.

One operator application is timed as ``apply`` (no sources, no X term) or, with
``--stage``, as the epilogue of an explicit stage (cx = 1). The run first waits (up to
15 min) for the 1-minute load average to fall to ``--max-load`` (0.5) and records it;
each measurement records the load of everything but the benchmark
(``_common.ExternalLoad``). The run is *quiet* only when the starting load and every
measurement's external load are at most ``--max-load``; numbers from a busy machine
are printed, flagged, and decide nothing. Printed: medians (best in the JSON),
plain ÷ intrinsic, the worst ratio per section against the issue's 1.2x criterion.
``--compile`` also times each kernel's numba compilation in a fresh interpreter with an
empty cache directory (first call minus second call).

Usage:  PYTHONPATH=src python benchmarks/bench_plain.py [--sections lattice tiled amg]
        [--lattice-res 50 100 316 1000] [--tiled-res 316 1000] [--amg-res 316 1000]
        [--orders 1 2 3] [--tiled-orders 0 1 2 3] [--threads 1 2] [--repeats 9]
        [--stage] [--compile] [--max-load 0.5] [--quick] [--tag SUFFIX]
``--quick``: resolution 50 and 100 (lattice) and 100 (tiled, amg), 3 repeats, no wait
for a quiet machine (a smoke run; its numbers decide nothing).
Writes benchmarks/out/bench_plain.json and prints tables.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import subprocess
import sys
import tempfile
import time
from typing import Any, Callable, Iterator

import _common as C
import numba
import numpy as np
import scipy.sparse as sp

from sssph.config import load_case
from sssph.driver.problem import build_problem
import plain_csr
import plain_smoothers
from sssph.operator.backends import csr, lattice_kernel
from plain_generic import load_plain_generic_kernel
from sssph.operator.galerkin import GalerkinOperator
from sssph.solvers import preconditioners
from sssph.solvers.preconditioners import AMGCycle

KERNELS = ("plain", "intrinsic")
#: θ of the preconditioner's mean block (Δt/2 of the default implicit step, as in
#: bench_preconditioner.py).
THETA = 0.25
#: The V-cycle's kernels (csr_block, tile_spmm) of each side.
SMOOTHERS = {"plain": (plain_smoothers.csr_block, plain_smoothers.tile_spmm),
             "intrinsic": (preconditioners.csr_block, preconditioners.tile_spmm)}


def problem(res: int, order: int, tiled: bool = False) -> GalerkinOperator:
    ov = [f"domain.resolution={res}", f"chaos.order={order}", *C.BENCH_KL]
    if tiled:
        ov.append("sph.operator=tiled")
    return build_problem(load_case("paper-dirichlet", ov)).operator


epilogue = C.kernel_epilogue


def mean_block_cycle(op: GalerkinOperator, theta: float = THETA) -> AMGCycle:
    """The AMG V-cycle of ``MeanBlockPreconditioner(op, theta, "amg")``: its mean block
    V(ρc − θ L_0), symmetrised, with the finest level on the operator's tiles."""
    V = op.volumes
    K0 = (sp.diags(V * op.rho_c) - theta * sp.diags(V) @ op.mean_matrix()).tocsr()
    K0 = (0.5 * (K0 + K0.T)).tocsr()
    Pp = op.cdata.Pp
    scale = np.zeros(Pp)
    scale[:op.P] = 1.0 / op.norms
    return AMGCycle(K0, Pp, scale, op.mean_block(theta))


@contextlib.contextmanager
def smoothers(kind: str) -> Iterator[None]:
    """The V-cycle's kernels of ``kind`` (:data:`SMOOTHERS`) swapped into
    sssph.solvers.preconditioners (whose AMGCycle looks them up at each call)."""
    old = preconditioners.csr_block, preconditioners.tile_spmm
    preconditioners.csr_block, preconditioners.tile_spmm = SMOOTHERS[kind]
    try:
        yield
    finally:
        preconditioners.csr_block, preconditioners.tile_spmm = old


def _maxrel(a: np.ndarray, ref: np.ndarray) -> float:
    return float(np.abs(a - ref).max() / (np.abs(ref).max() or 1.0))


def measure(section: str, info: dict[str, Any], calls: dict[str, Callable[[], float]],
            outs: dict[str, np.ndarray], a: argparse.Namespace,
            start_load: float) -> list[dict[str, Any]]:
    """First call of each kernel (agreement check), then interleaved timing per thread
    count; one row per thread count."""
    first: dict[str, float] = {}
    dots: dict[str, float] = {}
    for k, fn in calls.items():
        t0 = time.perf_counter()
        dots[k] = float(fn())
        first[k] = time.perf_counter() - t0
    diff = _maxrel(outs["plain"], outs["intrinsic"])
    ddot = abs(dots["plain"] - dots["intrinsic"]) / (abs(dots["intrinsic"]) or 1.0)
    if diff > 1e-10 or ddot > 1e-10:
        raise SystemExit(f"{section} {info}: plain and intrinsic disagree: {diff:.2e}, "
                         f"returned value {ddot:.2e}")
    rows = []
    for t in a.threads:
        numba.set_num_threads(t)
        before = float(os.getloadavg()[0])
        with C.ExternalLoad() as ext:
            st = C.interleaved(calls, a.repeats)
        r: dict[str, Any] = {"section": section, **info, "threads": t,
                             "load_before": before, "load_after": float(os.getloadavg()[0]),
                             "external_load": ext.cores,
                             "quiet": ext.cores <= a.max_load and start_load <= a.max_load,
                             "maxrel": diff, "dot_rel": ddot}
        for k in KERNELS:
            r[f"{k}_ms"] = 1e3 * st[k]["median"]
            r[f"{k}_min_ms"] = 1e3 * st[k]["min"]
            r[f"{k}_first_s"] = first[k]
        r["ratio"] = st["plain"]["median"] / st["intrinsic"]["median"]
        rows.append(r)
        print(f"{section:7s} N {info['N']:8d} P {info['P']:2d} threads {t}: plain "
              f"{r['plain_ms']:8.3f} ms, intrinsic {r['intrinsic_ms']:8.3f} ms, plain ÷ "
              f"intrinsic {r['ratio']:.2f}; external load {ext.cores:.2f}"
              f"{'' if r['quiet'] else ' (NOT QUIET)'}", flush=True)
    numba.set_num_threads(max(a.threads))
    return rows


def lattice_section(a: argparse.Namespace, start_load: float) -> list[dict[str, Any]]:
    rows: list[dict[str, Any]] = []
    rng = np.random.default_rng(0)
    fns = {"plain": load_plain_generic_kernel(), "intrinsic": lattice_kernel.run_lattice}
    for res in a.lattice_res:
        for order in a.orders:
            op = problem(res, order)
            if not op.uses_stencil:
                print(f"lattice res {res} order {order}: no stencil operator, skipped")
                continue
            op.specialize = False                 # the plan of the generic kernel
            plan = op.plan()
            T = rng.standard_normal((op.n, op.P))
            outs = {k: np.empty_like(T) for k in KERNELS}
            eps = {k: epilogue(op, T, outs[k], a.stage) for k in KERNELS}

            def call(k: str) -> Callable[[], float]:
                fn, e = fns[k], eps[k]

                def run() -> float:
                    with numba.parallel_chunksize(1):
                        return float(fn(plan.arrays, plan.coupling, e, plan.scratch))
                return run
            info = {"res": res, "N": op.n, "P": op.P, "tile": list(op.lattice_tile)}
            rows += measure("lattice", info, {k: call(k) for k in KERNELS}, outs, a,
                            start_load)
            del op, plan
    return rows


def tiled_section(a: argparse.Namespace, start_load: float) -> list[dict[str, Any]]:
    rows: list[dict[str, Any]] = []
    rng = np.random.default_rng(1)
    for res in a.tiled_res:
        for order in a.tiled_orders:
            op = problem(res, order, tiled=True)
            plan = op.plan()
            T = rng.standard_normal((op.n, op.P))
            outs = {k: np.empty_like(T) for k in KERNELS}
            eps = {k: epilogue(op, T, outs[k], a.stage) for k in KERNELS}
            scalar = op.P == 1

            def call(k: str) -> Callable[[], float]:
                mod = plain_csr if k == "plain" else csr
                e = eps[k]
                if scalar:
                    return lambda: float(mod.run_scalar(plan.pairs, e))

                def run() -> float:
                    with numba.parallel_chunksize(1):
                        return float(mod.run_tiles(plan.tiles, plan.coupling, e,
                                                   plan.scratch))
                return run
            info = {"res": res, "N": op.n, "P": op.P,
                    "tile": op.tile_size if not scalar else 0}
            rows += measure("tiled", info, {k: call(k) for k in KERNELS}, outs, a,
                            start_load)
            del op, plan
    return rows


def amg_section(a: argparse.Namespace, start_load: float) -> list[dict[str, Any]]:
    rows: list[dict[str, Any]] = []
    rng = np.random.default_rng(2)
    for res in a.amg_res:
        op = problem(res, a.amg_order)
        t0 = time.perf_counter()
        amg = mean_block_cycle(op)
        setup = time.perf_counter() - t0
        n, P, Pp = op.n, op.P, amg.Pp
        b = np.zeros((n, Pp))
        b[:, :P] = rng.standard_normal((n, P))
        b = b.reshape(-1)
        outs = {k: np.zeros(n * Pp) for k in KERNELS}

        def call(k: str) -> Callable[[], float]:
            z = outs[k]

            def run() -> float:
                with smoothers(k):
                    return float(amg.top(b, z))
            return run
        info = {"res": res, "N": n, "P": P, "levels": len(amg.levels),
                "operator_complexity": amg.operator_complexity, "setup_s": setup}
        rows += measure("amg", info, {k: call(k) for k in KERNELS}, outs, a, start_load)
        del op, amg
    return rows


# ----------------------------------------------------------------------------- compile
def probe(which: str) -> None:
    """In a fresh interpreter (``--probe``): the first and second call of one kernel on
    a small problem; prints both times [s]."""
    kind, _, variant = which.partition(":")
    plain = variant == "plain"
    op = problem(24, 1, tiled=kind == "tiled")
    T = np.zeros((op.n, op.P))
    out = np.empty_like(T)
    e = epilogue(op, T, out, False)
    if kind == "lattice":
        op.specialize = False
        plan = op.plan()
        fn = load_plain_generic_kernel() if plain else lattice_kernel.run_lattice

        def run() -> None:
            fn(plan.arrays, plan.coupling, e, plan.scratch)
    elif kind == "tiled":
        plan = op.plan()
        mod = plain_csr if plain else csr

        def run() -> None:
            mod.run_tiles(plan.tiles, plan.coupling, e, plan.scratch)
    else:
        amg = mean_block_cycle(op)
        bb = np.zeros(op.n * amg.Pp)
        zz = np.zeros_like(bb)
        def run() -> None:
            with smoothers(variant):
                amg.top(bb, zz)
    t0 = time.perf_counter()
    run()
    t1 = time.perf_counter()
    run()
    print(t1 - t0, time.perf_counter() - t1)


def compile_times() -> dict[str, dict[str, float]]:
    """Each kernel's compile time (first call minus second, in a fresh interpreter with
    an empty NUMBA_CACHE_DIR) and its load from the cache (the same in a second fresh
    interpreter)."""
    res: dict[str, dict[str, float]] = {}
    for kind in ("lattice", "tiled", "amg"):
        for variant in KERNELS:
            which = f"{kind}:{variant}"
            r: dict[str, float] = {}
            with tempfile.TemporaryDirectory() as cache:
                env = dict(os.environ, NUMBA_CACHE_DIR=cache)
                for label in ("compile", "cache_load"):
                    out = subprocess.run([sys.executable, __file__, "--probe", which],
                                         env=env, capture_output=True, text=True,
                                         check=True).stdout.split()
                    first, second = float(out[-2]), float(out[-1])
                    r[f"{label}_s"] = first - second
            res[which] = r
            print(f"compile {which:20s} {r['compile_s']:6.1f} s (from the cache "
                  f"{r['cache_load_s']:.2f} s)", flush=True)
    return res


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sections", nargs="+", default=["lattice", "tiled", "amg"],
                    choices=["lattice", "tiled", "amg"])
    ap.add_argument("--lattice-res", type=int, nargs="+", default=[50, 100, 316, 1000])
    ap.add_argument("--tiled-res", type=int, nargs="+", default=[316, 1000])
    ap.add_argument("--amg-res", type=int, nargs="+", default=[316, 1000])
    ap.add_argument("--orders", type=int, nargs="+", default=[1, 2, 3],
                    help="chaos orders of the lattice section (P = 5, 15, 35)")
    ap.add_argument("--tiled-orders", type=int, nargs="+", default=[0, 1, 2, 3],
                    help="chaos orders of the tiled section (P = 1, 5, 15, 35)")
    ap.add_argument("--amg-order", type=int, default=2, help="chaos order of the AMG section")
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--repeats", type=int, default=9)
    ap.add_argument("--stage", action="store_true",
                    help="time the epilogue of an explicit stage instead of apply")
    ap.add_argument("--compile", action="store_true",
                    help="also time each kernel's compilation (fresh interpreters)")
    ap.add_argument("--max-load", type=float, default=0.5,
                    help="load (cores) above which the run is not quiet")
    ap.add_argument("--quick", action="store_true",
                    help="smoke run: small sizes, 3 repeats, no wait for a quiet machine")
    ap.add_argument("--tag", default="", help="suffix of the JSON file name")
    ap.add_argument("--probe", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.probe:
        probe(a.probe)
        return
    if a.quick:
        a.lattice_res, a.tiled_res, a.amg_res, a.repeats = [50, 100], [100], [100], 3
    import llvmlite.binding as llvm

    cpu = getattr(numba.config, "CPU_NAME", None) or llvm.get_host_cpu_name()
    start_load = C.wait_for_quiet(a.max_load) if not a.quick else float(os.getloadavg()[0])
    print(f"LLVM CPU {cpu} ({C.machine().get('Model name', '?')}); load average at the "
          f"start {start_load:.2f}", flush=True)
    rows: list[dict[str, Any]] = []
    sections = {"lattice": lattice_section, "tiled": tiled_section, "amg": amg_section}
    for name in a.sections:
        rows += sections[name](a, start_load)
    if not rows:
        raise SystemExit("nothing measured")
    comp = compile_times() if a.compile else {}
    quiet = all(r["quiet"] for r in rows)
    peak = max(max(r["external_load"] for r in rows), start_load)
    cols = [("section", "kernel", ""), ("N", "N", "d"), ("P", "P", "d"),
            ("threads", "thr", "d"), ("plain_ms", "plain ms", ".3f"),
            ("intrinsic_ms", "intrinsic ms", ".3f"), ("ratio", "plain ÷ intrinsic", ".2f"),
            ("plain_min_ms", "plain best", ".3f"), ("intrinsic_min_ms", "intrinsic best",
                                                    ".3f"),
            ("maxrel", "max rel diff", ".1e"), ("external_load", "external load", ".2f")]
    print()
    print(C.table(rows, cols))
    print()
    worst = {s: max(r["ratio"] for r in rows if r["section"] == s)
             for s in a.sections if any(r["section"] == s for r in rows)}
    if quiet:
        print(f"quiet run (load average {start_load:.2f} at the start, external load <= "
              f"{a.max_load} cores throughout).")
    else:
        print(f"NOT QUIET: the load reached {peak:.2f} (> {a.max_load}); these numbers do "
              "not decide anything — rerun on a quiet machine.")
    caveat = "" if quiet and not a.quick else \
        " (not a decision: " + ("quick run" if a.quick else "not quiet") + ")"
    for s, w in worst.items():
        verdict = "within" if w <= 1.2 else "NOT within"
        print(f"{s}: worst plain ÷ intrinsic {w:.2f}, {verdict} the issue's 1.2x{caveat}")
    if comp:
        print()
        print(C.table([{"kernel": k, **v} for k, v in comp.items()],
                      [("kernel", "kernel", ""), ("compile_s", "compile s", ".1f"),
                       ("cache_load_s", "cache load s", ".2f")]))
    path = C.write_json("bench_plain" + a.tag,
                        {"quiet": quiet, "max_load": a.max_load, "peak_load": peak,
                         "start_load": start_load, "quick": a.quick, "stage": a.stage,
                         "llvm_cpu": cpu, "worst": worst, "rows": rows, "compile": comp})
    print(f"wrote {path}")


if __name__ == "__main__":
    t0 = time.perf_counter()
    main()
    if "--probe" not in sys.argv:
        print(f"({time.perf_counter() - t0:.0f} s)")
