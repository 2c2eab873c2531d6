"""Benchmark: the plain-loop lattice kernel against the intrinsic one (issue 13, item 6).

The question: does the 8-lane vector type with its LLVM intrinsics
(``sssph._kernels.simd``) still pay, or does LLVM vectorise plain loops as well? For the
paper's Dirichlet plate (M = 4 KL terms) at 10^5 and 10^6 particles (resolution 316,
1000), P = 5 and 15 (chaos order 1, 2), on 1 and 2 numba threads, one operator
application (``apply``: no sources, no X term; ``--stage``: the epilogue of an explicit
stage, cx = 1) timed **interleaved in one run** (one call of each per round) for:

- ``plain``: :func:`sssph.operator.backends.plain.render_plain_lattice_kernel` (scalar
  loops, the coupling and the tile shape compiled in),
- ``specialised``: the intrinsic kernel with the coupling compiled in (what a run uses
  for N >= 20 000, P <= 20; ``sssph.operator.backends.generated``),
- ``generic``: the intrinsic kernel reading the coupling at run time
  (``sssph.operator.backends.lattice_kernel``),

all three on the same plan (``op.plan()``: LatticeArrays, LatticeScratch) and checked to
agree before timing. The run first waits (up to 15 min) for the 1-minute load average
to fall to ``--max-load`` (0.5) and records it; each measurement then records the load
of everything but the benchmark itself (``_common.ExternalLoad``: the machine's busy CPU
time minus the benchmark's own, per second; the load average would count the
benchmark's own threads). The run is reported as *quiet* only when the starting load
and every measurement's external load are at most ``--max-load``: numbers from a busy
machine are printed, flagged, and do not decide anything. Printed: medians (best in the JSON), plain ÷ specialised and
plain ÷ generic, and the issue's criterion (plain within 1.2x of the faster intrinsic
kernel everywhere). ``--asm`` also counts the 512-bit (zmm) and 256-bit (ymm) register
mentions in each kernel's machine code: on Intel AVX-512 targets LLVM's tuning prefers
256-bit vectors for loops it vectorises itself (the intrinsic kernels always use 512
bits); ``--prefer-512`` sets numba's CPU features to the host's with that preference
switched off (``-prefer-256-bit``; every kernel then compiles afresh, minutes).

The first call of each rendered kernel compiles it (or loads it from the kernel
directory, ``SSSPH_KERNEL_DIR``); that time is recorded separately (``*_first_s``).
``--asm`` renders into a fresh temporary kernel directory (so both rendered kernels
compile in the run, about 20-60 s each).

Usage:  PYTHONPATH=src python benchmarks/bench_intrinsics.py [--res 316 1000]
        [--orders 1 2] [--threads 1 2] [--repeats 9] [--stage] [--asm] [--prefer-512]
        [--max-load 0.5] [--quick] [--tag SUFFIX]
``--quick``: resolution 100, 3 repeats (a smoke run; its numbers decide nothing).
Writes benchmarks/out/bench_intrinsics.json and prints a table.
"""

from __future__ import annotations

import os
import sys

if "--prefer-512" in sys.argv and "NUMBA_CPU_FEATURES" not in os.environ:
    # before numba is imported (by _common): the host's features, without LLVM's
    # preference for 256-bit vectors
    import llvmlite.binding as _llvm

    os.environ["NUMBA_CPU_FEATURES"] = (_llvm.get_host_cpu_features().flatten()
                                        + ",-prefer-256-bit")

if "--asm" in sys.argv:
    # machine code is only at hand for kernels compiled in this process: the rendered
    # kernels go to a fresh directory (the committed generic kernel stays cached: n/a)
    import tempfile

    os.environ["SSSPH_KERNEL_DIR"] = tempfile.mkdtemp(prefix="sssph_kernels_")

import argparse  # noqa: E402
import re  # noqa: E402
import time  # noqa: E402
from typing import Any, Callable  # noqa: E402

import _common as C  # noqa: E402
import numba  # noqa: E402
import numpy as np  # noqa: E402

from sssph.config import load_case  # noqa: E402
from sssph.driver.problem import build_problem  # noqa: E402
from sssph.operator.backends import lattice_kernel  # noqa: E402
from intrinsic_specialised import render_specialised  # noqa: E402
from sssph.operator.backends.generated import load_lattice_kernel  # noqa: E402
from sssph.operator.backends.plain import render_plain_lattice_kernel  # noqa: E402
from sssph.operator.galerkin import GalerkinOperator  # noqa: E402

KERNELS = ("plain", "specialised", "generic")


def problem(res: int, order: int) -> GalerkinOperator:
    ov = [f"domain.resolution={res}", f"chaos.order={order}", *C.BENCH_KL]
    return build_problem(load_case("paper-dirichlet", ov)).operator


epilogue = C.kernel_epilogue


def kernel_modules(op: GalerkinOperator) -> dict[str, tuple[str | None, Any]]:
    """Each kernel's rendered source (None: the committed generic module) and its
    ``run_lattice``."""
    K, P = op.kappa.shape[1], op.P
    plain_src = render_plain_lattice_kernel(op.entries, K, P, op.lattice_tile)
    spec_src = render_specialised(op.entries, K, P)
    return {"plain": (plain_src, load_lattice_kernel(plain_src)),
            "specialised": (spec_src, load_lattice_kernel(spec_src)),
            "generic": (None, lattice_kernel.run_lattice)}


def asm_counts(run_lattice: Any) -> dict[str, Any]:
    """zmm / ymm register mentions in the machine code of the parallel kernel (with its
    outlined parallel region and the functions it calls) of the module whose
    ``run_lattice`` this is; "n/a" for a kernel loaded from numba's cache."""
    mod = sys.modules[run_lattice.py_func.__module__]
    text = "".join(mod.apply_lattice.inspect_asm().values())
    if not text:
        return {"zmm": "n/a", "ymm": "n/a"}
    return {"zmm": len(re.findall(r"\bzmm\d", text)), "ymm": len(re.findall(r"\bymm\d", text))}


def loads() -> float:
    return float(os.getloadavg()[0])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--res", type=int, nargs="+", default=[316, 1000])
    ap.add_argument("--orders", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--repeats", type=int, default=9)
    ap.add_argument("--stage", action="store_true",
                    help="time the epilogue of an explicit stage instead of apply")
    ap.add_argument("--asm", action="store_true", help="count zmm/ymm in the machine code")
    ap.add_argument("--prefer-512", action="store_true",
                    help="compile with -prefer-256-bit (set before numba is imported)")
    ap.add_argument("--max-load", type=float, default=0.5,
                    help="1-minute load average above which the run is not quiet")
    ap.add_argument("--quick", action="store_true",
                    help="smoke run: resolution 100, 3 repeats")
    ap.add_argument("--tag", default="", help="suffix of the JSON file name")
    a = ap.parse_args()
    if a.quick:
        a.res, a.repeats = [100], 3
    import llvmlite.binding as llvm

    cpu = getattr(numba.config, "CPU_NAME", None) or llvm.get_host_cpu_name()
    start_load = C.wait_for_quiet(a.max_load) if not a.quick else loads()
    print(f"LLVM CPU {cpu} ({C.machine().get('Model name', '?')}); "
          f"NUMBA_CPU_FEATURES {'set' if os.environ.get('NUMBA_CPU_FEATURES') else 'unset'}; "
          f"load average at the start {start_load:.2f}", flush=True)
    rows: list[dict[str, Any]] = []
    asm: dict[str, dict[str, int]] = {}
    rng = np.random.default_rng(0)
    for res in a.res:
        for order in a.orders:
            op = problem(res, order)
            if not op.uses_stencil:
                print(f"res {res} order {order}: not a lattice stencil operator, skipped")
                continue
            plan = op.plan()
            T = rng.standard_normal((op.n, op.P))
            outs = {k: np.empty_like(T) for k in KERNELS}
            eps = {k: epilogue(op, T, outs[k], a.stage) for k in KERNELS}
            mods = kernel_modules(op)
            first: dict[str, float] = {}
            dots: dict[str, float] = {}
            for k, (_, fn) in mods.items():
                t0 = time.perf_counter()
                with numba.parallel_chunksize(1):
                    dots[k] = float(fn(plan.arrays, plan.coupling, eps[k], plan.scratch))
                first[k] = time.perf_counter() - t0
            ref = outs["specialised"]
            scale = float(np.abs(ref).max()) or 1.0
            diff = {k: float(np.abs(outs[k] - ref).max() / scale) for k in KERNELS}
            if max(diff.values()) > 1e-10:
                raise SystemExit(f"kernels disagree at res {res}, P {op.P}: {diff}")
            if a.asm and op.P not in {r["P"] for r in rows}:
                for k, (_, fn) in mods.items():
                    asm[f"{k} P={op.P}"] = asm_counts(fn)

            def call(k: str) -> Callable[[], None]:
                fn = mods[k][1]

                def run() -> None:
                    with numba.parallel_chunksize(1):
                        fn(plan.arrays, plan.coupling, eps[k], plan.scratch)
                return run
            for t in a.threads:
                numba.set_num_threads(t)
                before = loads()
                with C.ExternalLoad() as ext:
                    st = C.interleaved({k: call(k) for k in KERNELS}, a.repeats)
                after = loads()
                r: dict[str, Any] = {"res": res, "N": op.n, "P": op.P, "threads": t,
                                     "tile": list(op.lattice_tile),
                                     "stencil_rows": op.lattice.stencil_fraction
                                     if op.lattice else 0.0,
                                     "load_before": before, "load_after": after,
                                     "external_load": ext.cores,
                                     "quiet": ext.cores <= a.max_load
                                     and start_load <= a.max_load}
                for k in KERNELS:
                    r[f"{k}_ms"] = 1e3 * st[k]["median"]
                    r[f"{k}_min_ms"] = 1e3 * st[k]["min"]
                    r[f"{k}_first_s"] = first[k]
                    r[f"{k}_maxrel"] = diff[k]
                r["plain_vs_specialised"] = st["plain"]["median"] / st["specialised"]["median"]
                r["plain_vs_generic"] = st["plain"]["median"] / st["generic"]["median"]
                r["plain_vs_intrinsic"] = st["plain"]["median"] / min(
                    st["specialised"]["median"], st["generic"]["median"])
                rows.append(r)
                print(f"N {op.n:8d} P {op.P:2d} threads {t}: plain {r['plain_ms']:8.2f} ms, "
                      f"specialised {r['specialised_ms']:8.2f}, generic {r['generic_ms']:8.2f};"
                      f" plain / specialised {r['plain_vs_specialised']:.2f}; external load "
                      f"{ext.cores:.2f}{'' if r['quiet'] else ' (NOT QUIET)'}",
                      flush=True)
            numba.set_num_threads(max(a.threads))
            del op, plan
    if not rows:
        raise SystemExit("nothing measured")
    quiet = all(r["quiet"] for r in rows)
    worst = max(r["plain_vs_intrinsic"] for r in rows)
    cols = [("N", "N", "d"), ("P", "P", "d"), ("threads", "thr", "d"),
            ("plain_ms", "plain ms", ".2f"), ("specialised_ms", "specialised ms", ".2f"),
            ("generic_ms", "generic ms", ".2f"),
            ("plain_vs_specialised", "plain ÷ specialised", ".2f"),
            ("plain_vs_generic", "plain ÷ generic", ".2f"),
            ("external_load", "external load", ".2f")]
    print()
    print(C.table(rows, cols))
    peak = max(max(r["external_load"] for r in rows), start_load)
    print()
    if quiet:
        print(f"quiet run (load average {start_load:.2f} at the start, external load <= "
              f"{a.max_load} cores throughout).")
    else:
        print(f"NOT QUIET: the load reached {peak:.2f} (> {a.max_load}); these numbers do "
              "not decide anything — rerun on a quiet machine.")
    verdict = "within" if worst <= 1.2 else "NOT within"
    caveat = "" if quiet and not a.quick else \
        "; not a decision: " + ("quick run" if a.quick else "not quiet")
    print(f"worst plain ÷ faster intrinsic kernel: {worst:.2f} ({verdict} the issue's 1.2x "
          f"criterion{caveat})")
    if asm:
        print()
        print(C.table([{"kernel": k, **v} for k, v in asm.items()],
                      [("kernel", "kernel", ""), ("zmm", "zmm mentions", ""),
                       ("ymm", "ymm mentions", "")]))
    path = C.write_json("bench_intrinsics" + a.tag,
                        {"quiet": quiet, "max_load": a.max_load, "peak_load": peak,
                         "start_load": start_load,
                         "quick": a.quick, "stage": a.stage,
                         "llvm_cpu": cpu,
                         "cpu_features_env": os.environ.get("NUMBA_CPU_FEATURES"),
                         "worst_plain_vs_intrinsic": worst, "rows": rows, "asm": asm})
    print(f"wrote {path}")


if __name__ == "__main__":
    t0 = time.perf_counter()
    main()
    print(f"({time.perf_counter() - t0:.0f} s)")
