"""Benchmark: one application of the Galerkin operator against this machine's memory floor.

For the paper's Dirichlet plate at N = 10^4, 10^5, 10^6 particles (resolution 100, 316,
1000) and P = 1, 5, 15, 35 (M = 4 KL terms, chaos order 0..3), on 1 and 2 threads:

- ``compiled``: :meth:`GalerkinOperator.apply` as a run uses it (on the lattice, for
  P > 1, the stencil kernel of :mod:`sssph.operator.backends.lattice`; for N >= 20 000 and P <= 20 with
  the coupling compiled in), median and best of the repeats; ``generic stencil``: the
  stencil kernel without the coupling compiled in (where that differs);
  ``tiled``: the CSR-tile kernel (backend ``tiled``, the compiled operator before the
  stencil kernel), timed interleaved with it; ``two-pass``: the first fused kernel (kept
  as ``baselines.apply_two_pass``); ``scipy``: the sparse matrices Σ_k (L_k T) C_kᵀ (N <= 10^5);
- minimal bytes (the issue's count: CSR pattern with int32 columns and int64 row
  pointers, pair weights, per-particle mode conductivities, T read once, result written
  once) and the floor = minimal bytes / triad bandwidth measured in this run on the same
  number of threads; the ratio time / floor; useful multiply-adds per second.
- the numba compile time of the operator kernels (fresh cache directory, in a
  subprocess) separately from the run time, and the time to load them from the cache;
- the particle order (Morton, Hilbert, row-major lattice, random permutation) at 10^5,
  P = 15: the tiles' halo (outside neighbours per particle) and the time, for both
  kernels;
- ``--lattice-tiles``: the stencil kernel's tile shape at 10^5 (P = 5, 15, 35).

Usage:  PYTHONPATH=src python benchmarks/bench_operator.py [--res 100 316 1000]
        [--orders 0 1 2 3] [--threads 1 2] [--repeats 9] [--no-compile] [--no-order]
        [--lattice-tiles]
Writes benchmarks/out/bench_operator.json and prints tables.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time

import _common as C
import numba
import numpy as np

from sssph.config import load_case
from sssph.sph.conduction import build_pattern
from baselines import apply_two_pass
from sssph.operator.galerkin import GalerkinOperator
from sssph.sph.particles import ORDERINGS, lattice, mirror_ghosts
from sssph.driver.problem import build_problem


def minimal_bytes(op: GalerkinOperator) -> int:
    n, nnz, K, P = op.n, op.pattern.nnz, op.kappa.shape[1], op.P
    return 8 * (n + 1) + 4 * nnz + 8 * nnz + 8 * n * K + 2 * 8 * n * P


def kernel_bytes(op: GalerkinOperator) -> int:
    """Bytes the tiled kernel streams: row pointers, local columns (uint32), signed
    weights, halo lists, κ and d (N x K each), T once, out written (+ its write-allocate
    read), boundary-source rows."""
    n, nnz, K, P = op.n, op.pattern.nnz, op.kappa.shape[1], op.P
    nh = int(op.tiles().halo_ptr[-1])
    return (8 * (n + 1) + 4 * nnz + 8 * nnz + 8 * nh + 2 * 8 * n * K + 3 * 8 * n * P
            + 8 * n + op.cdata.sval.nbytes)


def stencil_bytes(op: GalerkinOperator) -> int:
    """Bytes the lattice kernel streams: κ and −d at every local site of every tile,
    the rows of T each tile reads (its own and its halo), out written (+ write-allocate),
    the site lists, the CSR pairs of the rows near walls, boundary-source rows."""
    lt = op.lattice_tiles()
    if lt is None or not op.uses_stencil:
        return 0
    return int(lt.kts.nbytes + 8 * op.P * lt.ag.size + 2 * 8 * op.n * op.P
               + lt.ag.nbytes + lt.al.nbytes + lt.og.nbytes + lt.ol.nbytes
               + lt.bcol.nbytes + lt.bw.nbytes + op.cdata.sval.nbytes)


def two_pass(op: GalerkinOperator):  # type: ignore[no-untyped-def]
    c = op.coupling
    Y = np.empty((op.n, op.P))
    out = np.empty((op.n, op.P))
    k, a, b = (np.asarray(x, np.int64) for x in (c.k, c.alpha, c.beta))

    def run(T: np.ndarray) -> None:
        apply_two_pass(op.pattern.indptr, op.pattern.col, op.data.signed_weights, op.kappa,
                       op.data.pair_sums, k, a, b, c.value, op.data.half[0], op.data.half[1],
                       T, Y, out)
    return run


def problem(res: int, order: int) -> GalerkinOperator:
    ov = [f"domain.resolution={res}", f"chaos.order={order}", *C.BENCH_KL]
    return build_problem(load_case("paper-dirichlet", ov)).operator


def ordered_operator(res: int, order_name: str, template: GalerkinOperator,
                     backend: str = "compiled") -> GalerkinOperator:
    """The P = 15 operator on a lattice in another particle order (the KL terms and the
    boundary maps follow the particles)."""
    from sssph.uq.randomfield.kl import compute_kl

    case = load_case("paper-dirichlet", [f"domain.resolution={res}", *C.BENCH_KL])
    d = case.domain
    p = lattice(d.size, d.resolution, d.smoothing_ratio, order=order_name)
    g = mirror_ghosts(p, d.size, case.boundary.walls(), depth=2 * p.h * (1 + 1e-9))
    pat = build_pattern(p, g)
    c = case.conductivity
    kl = compute_kl(c.kl_method, covariance=c.covariance, std=c.std,
                    correlation_length=c.correlation_length, positions=p.positions,
                    volumes=p.volumes, size=d.size, n_terms=c.kl_terms,
                    cluster_tolerance=c.kl_cluster_tolerance)
    kappa = np.column_stack([np.full(p.n, case.material.conductivity), kl.terms])
    return GalerkinOperator(pat, kappa, template.coupling, template.rho_c[0], p.volumes,
                            backend=backend, positions=p.positions, spacing=p.spacing)


def tiled_twin(op: GalerkinOperator) -> GalerkinOperator:
    """The same operator on the CSR-tile kernel (no stencil)."""
    return GalerkinOperator(op.pattern, op.kappa, op.coupling, op.rho_c, op.volumes,
                            op.flux_source, form=op.form, backend="tiled")


def compile_times() -> dict[str, float]:
    """Cold compile and warm cache load of the operator, in fresh interpreters."""
    code = ("import time, numpy as np\n"
            "t0 = time.perf_counter()\n"
            "from sssph.config import load_case\n"
            "from sssph.driver.galerkin import build_problem\n"
            "op = build_problem(load_case('paper-dirichlet', ['domain.resolution=20', "
            "'conductivity.kl_terms=4', 'conductivity.kl_cluster_tolerance=0']))"
            ".operator\n"
            "T = np.zeros((op.n, op.P)); out = np.empty_like(T)\n"
            "t1 = time.perf_counter(); op.apply(T, out); t2 = time.perf_counter()\n"
            "op.apply(T, out); t3 = time.perf_counter()\n"
            "print(t1 - t0, t2 - t1, t3 - t2)\n")
    res: dict[str, float] = {}
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        for label in ("cold", "warm"):
            out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                                 text=True, check=True).stdout.split()
            setup, first, second = (float(x) for x in out)
            res[f"{label}_setup_s"] = setup
            res[f"{label}_first_apply_s"] = first
            res[f"{label}_second_apply_s"] = second
    res["compile_s"] = res["cold_first_apply_s"] - res["cold_second_apply_s"]
    res["cache_load_s"] = res["warm_first_apply_s"] - res["warm_second_apply_s"]
    return res


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--res", type=int, nargs="+", default=[100, 316, 1000])
    ap.add_argument("--orders", type=int, nargs="+", default=[0, 1, 2, 3])
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--repeats", type=int, default=9)
    ap.add_argument("--scipy-max", type=int, default=120_000)
    ap.add_argument("--no-compile", action="store_true")
    ap.add_argument("--no-order", action="store_true")
    ap.add_argument("--lattice-tiles", action="store_true")
    ap.add_argument("--tag", default="", help="suffix of the JSON file name")
    a = ap.parse_args()

    bw = {t: C.bandwidth(t) for t in a.threads}
    print("bandwidth (triad, best of 10) GB/s: "
          + ", ".join(f"{t} thread(s) {bw[t]['triad']:.1f}" for t in a.threads), flush=True)
    rows = []
    rng = np.random.default_rng(0)
    for res in a.res:
        for order in a.orders:
            op = problem(res, order)
            T = rng.standard_normal((op.n, op.P))
            out = np.empty_like(T)
            mb, kb, sb = minimal_bytes(op), kernel_bytes(op), stencil_bytes(op)
            tp = two_pass(op)
            tw = tiled_twin(op)
            sc = None
            if op.n <= a.scipy_max:
                op.matrices()
                scipy_op = GalerkinOperator.from_data(op.data, op.coupling, "scipy")
                sc = C.stats(C.repeat(lambda: scipy_op.apply(T), 3))["median"]
            for t in a.threads:
                numba.set_num_threads(t)
                fns = {"c": lambda: op.apply(T, out), "t": lambda: tw.apply(T, out)}
                if op.uses_stencil and op.specialize:
                    def generic() -> None:
                        op.specialize = False
                        op.apply(T, out)
                        op.specialize = True
                    fns["g"] = generic
                st = C.interleaved(fns, a.repeats)
                comp, tl = st["c"], st["t"]
                gen = st.get("g", comp)
                old = C.stats(C.repeat(lambda: tp(T), max(3, a.repeats // 2)))
                floor = mb / (bw[t]["triad"] * 1e9)
                r = {"res": res, "N": op.n, "P": op.P, "K": op.kappa.shape[1],
                     "nnz": op.pattern.nnz, "threads": t, "minimal_MB": mb / 1e6,
                     "kernel_MB": kb / 1e6, "stencil_MB": sb / 1e6,
                     "bandwidth_GBs": bw[t]["triad"],
                     "floor_ms": 1e3 * floor, "compiled_ms": 1e3 * comp["median"],
                     "compiled_min_ms": 1e3 * comp["min"], "ratio": comp["median"] / floor,
                     "ratio_min": comp["min"] / floor, "stencil": op.uses_stencil,
                     "specialized": bool(op.uses_stencil and op.specialize),
                     "generic_ms": 1e3 * gen["median"],
                     "tiled_ms": 1e3 * tl["median"], "tiled_ratio": tl["median"] / floor,
                     "two_pass_ms": 1e3 * old["median"],
                     "scipy_ms": 1e3 * sc if sc is not None else float("nan"),
                     "gfma": op.flops_per_apply() / comp["median"] / 1e9,
                     "halo_per_particle": float(op.tiles().halo_ptr[-1] / op.n),
                     "tile": op.tiles().size,
                     "lattice_tile": list(op.lattice_tile) if op.uses_stencil else None,
                     "stencil_rows": op.lattice.stencil_fraction if op.lattice else 0.0}
                rows.append(r)
                print(f"N {op.n:8d} P {op.P:2d} threads {t}: compiled {r['compiled_ms']:8.2f} ms"
                      f" (best {r['compiled_min_ms']:.2f}), floor {r['floor_ms']:.2f} ms, "
                      f"x{r['ratio']:.1f}; tiled {r['tiled_ms']:.2f} (x{r['tiled_ratio']:.1f});"
                      f" two-pass {r['two_pass_ms']:.2f}; scipy "
                      f"{r['scipy_ms']:.1f}", flush=True)
            numba.set_num_threads(max(a.threads))
            del op
    bw_end = {t: C.bandwidth(t) for t in a.threads}
    cols = [("N", "N", "d"), ("P", "P", "d"), ("threads", "thr", "d"),
            ("minimal_MB", "min. MB", ".1f"), ("floor_ms", "floor ms", ".2f"),
            ("compiled_ms", "compiled ms", ".2f"), ("compiled_min_ms", "best ms", ".2f"),
            ("ratio", "÷ floor", ".1f"), ("generic_ms", "generic stencil ms", ".2f"),
            ("tiled_ms", "tiled ms", ".2f"),
            ("tiled_ratio", "tiled ÷ floor", ".1f"), ("two_pass_ms", "two-pass ms", ".2f"),
            ("scipy_ms", "scipy ms", ".1f"), ("gfma", "GFMA/s", ".2f")]
    print()
    print(C.table(rows, cols))

    orders = []
    if not a.no_order and 316 in a.res or (not a.no_order and a.res == [316]):
        tmpl = problem(316, 2)
        T = rng.standard_normal((tmpl.n, tmpl.P))
        out = np.empty_like(T)
        for name in ORDERINGS:
            op = ordered_operator(316, name, tmpl)
            tw = ordered_operator(316, name, tmpl, backend="tiled")
            for t in a.threads:
                numba.set_num_threads(t)
                st = C.interleaved({"c": lambda: op.apply(T, out),
                                  "t": lambda: tw.apply(T, out)}, max(3, a.repeats // 2))
                orders.append({"order": name, "threads": t, "ms": 1e3 * st["c"]["median"],
                               "min_ms": 1e3 * st["c"]["min"],
                               "tiled_ms": 1e3 * st["t"]["median"],
                               "halo_per_particle": float(tw.tiles()[1][-1] / op.n)})
            del op, tw
        print()
        print(C.table(orders, [("order", "particle order", ""), ("threads", "thr", "d"),
                               ("halo_per_particle", "tiled halo / N", ".3f"),
                               ("ms", "stencil ms", ".2f"), ("min_ms", "best ms", ".2f"),
                               ("tiled_ms", "tiled ms", ".2f")]))
    shapes = []
    if a.lattice_tiles:
        for order in (1, 2, 3):
            op = problem(316, order)
            T = rng.standard_normal((op.n, op.P))
            out = np.empty_like(T)
            numba.set_num_threads(max(a.threads))
            fns = {}
            for shp in ((32, 8), (32, 16), (32, 32), (32, 64), (64, 8), (64, 16), (64, 32)):
                def f(shp=shp):  # type: ignore[no-untyped-def]
                    op.lattice_tile = shp
                    op.apply(T, out)
                fns[shp] = f
            st = C.interleaved(fns, a.repeats)
            for shp, v in st.items():
                shapes.append({"P": op.P, "tile": f"{shp[0]}x{shp[1]}",
                               "ms": 1e3 * v["median"]})
            del op
        print()
        print(C.table(shapes, [("P", "P", "d"), ("tile", "tile", ""), ("ms", "ms", ".2f")]))
    comp_t = {} if a.no_compile else compile_times()
    if comp_t:
        print(f"\nnumba compile of the operator (cold cache): {comp_t['compile_s']:.1f} s; "
              f"load from cache: {comp_t['cache_load_s']:.2f} s")
    path = C.write_json("bench_operator" + a.tag, {"bandwidth_start": bw, "bandwidth_end": bw_end,
                                           "rows": rows, "orders": orders,
                                           "lattice_tiles": shapes,
                                           "compile": comp_t})
    print(f"wrote {path}")


if __name__ == "__main__":
    t0 = time.perf_counter()
    main()
    print(f"({time.perf_counter() - t0:.0f} s)")
