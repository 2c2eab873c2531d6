"""Benchmark: where the time of one operator application goes (profile evidence).

The generic intrinsic lattice stencil kernel (what a run below 20 000 particles or
above P = 20 uses; the kernel with the coupling compiled in is plain loops without
parts: benchmarks/README.md, "Intrinsics or plain loops") is rendered from a template
(``sssph.operator.backends.generated``), which can leave parts out
(``GalerkinOperator.profiling_variant``; results are then wrong, only the time is of
interest). For the Dirichlet plate, P = 15, each part's cost is the time saved by
leaving it out (median of interleaved repeats), and, more robust on a noisy machine, the
time each part adds when the parts are switched on one by one in the kernel's order
(cumulative):

- copies into the tile (T rows, κ and d columns), 8 x 8 transposes (T, Y, A/B, result),
  the Y = K T contraction (tile and halo), the pair sums (2P lanes per pair, 8-lane
  FMAs), the ½KA + ½B − DT contraction, the epilogue (write-out);

with the work of each part (bytes, multiply-adds) and what that implies: the pair sums
read 8 W bytes per pair from the tile's buffer (W = 32 lanes for P = 15), which is
bounded by the L1/L2 load bandwidth, not by memory; a tile-size sweep shows the buffer's
cache level at work.

``--kernel tiled`` runs the CSR-tile kernel instead, which has no parts to leave out:
its whole application and a tile-size sweep.

Usage:  PYTHONPATH=src python benchmarks/bench_profile.py [--res 316 1000] [--threads 1 2]
        [--kernel stencil|tiled]
Writes benchmarks/out/bench_profile.json and prints tables.
"""

from __future__ import annotations

import argparse
from functools import partial

import _common as C
import numba
import numpy as np

from sssph.config import load_case
from sssph.driver.problem import build_problem

#: report names of the kernel's parts (sssph.operator.backends.generated.PARTS)
PARTS = {"Y contraction": "contract_y", "pair sums": "pairs", "O contraction": "contract_o",
         "transposes": "transpose", "copies": "copy", "epilogue": "epilogue"}
ALL = tuple(PARTS.values())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--res", type=int, nargs="+", default=[316, 1000])
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--repeats", type=int, default=9)
    ap.add_argument("--kernel", choices=["stencil", "tiled"], default="stencil",
                    help="the lattice stencil kernel (what a run uses) or the CSR-tile one")
    a = ap.parse_args()
    rows, sweep, cumulative = [], [], []
    for res in a.res:
        ov = [f"domain.resolution={res}", *C.BENCH_KL] + (["sph.operator=tiled"] if a.kernel == "tiled"
                                             else [])
        op = build_problem(load_case("paper-dirichlet", ov)).operator
        assert op.uses_stencil == (a.kernel == "stencil")
        T = np.random.default_rng(0).standard_normal((op.n, op.P))
        out = np.empty_like(T)
        nnz, n, W = op.pattern.nnz, op.n, 2 * op.cdata.Pp
        variants: dict[tuple[str, ...], object] = {}

        def variant(parts: tuple[str, ...]):  # type: ignore[no-untyped-def]
            key = tuple(p for p in ALL if p in parts)
            if key not in variants:
                variants[key] = op.profiling_variant(key)
            return variants[key]
        for t in a.threads:
            numba.set_num_threads(t)

            def with_parts(parts: tuple[str, ...]) -> None:
                variant(parts).apply(T, out)  # type: ignore[attr-defined]

            def medians(sets: dict[str, tuple[str, ...]]) -> dict[str, float]:
                st = C.interleaved({k: partial(with_parts, v) for k, v in sets.items()},
                                   a.repeats)
                return {k: v["median"] for k, v in st.items()}

            if a.kernel == "tiled":
                s_ = C.stats(C.repeat(lambda: op.apply(T, out), a.repeats))
                rows.append({"res": res, "N": n, "P": op.P, "threads": t,
                             "total_ms": 1e3 * s_["median"]})
                continue
            times = medians({"all": ALL, **{k: tuple(p for p in ALL if p != v)
                                            for k, v in PARTS.items()}})
            # cumulative: the parts added one by one in the kernel's order
            order = ["copy", "transpose", "contract_y", "pairs", "contract_o", "epilogue"]
            names = ["copies", "+ transposes", "+ Y contraction", "+ pair sums",
                     "+ O contraction", "+ epilogue"]
            ct = medians({nm: tuple(order[:i + 1]) for i, nm in enumerate(names)})
            prev, crow = 0.0, {"N": n, "threads": t}
            for k, v in ct.items():
                crow[k] = 1e3 * v - prev
                prev = 1e3 * v
            crow["total_ms"] = prev
            cumulative.append(crow)
            full = times["all"]
            row = {"res": res, "N": n, "P": op.P, "threads": t, "total_ms": 1e3 * full}
            for k in PARTS:
                row[k] = 1e3 * (full - times[k])
            row["pair_ns"] = 1e9 * row["pair sums"] / 1e3 / nnz * t
            row["pair_GBs_from_buffer"] = 8 * W * nnz / (row["pair sums"] / 1e3) / 1e9
            rows.append(row)
            print(f"N {n} threads {t}: total {row['total_ms']:.2f} ms; "
                  + ", ".join(f"{k} {row[k]:.2f}" for k in PARTS)
                  + f"; pairs {row['pair_ns']:.2f} ns/pair/thread, "
                  f"{row['pair_GBs_from_buffer']:.0f} GB/s from the tile buffers", flush=True)
        if res == a.res[0] and a.kernel == "tiled":
            numba.set_num_threads(1)
            for size in (128, 256, 512, 1024, 2048, 4096):
                op.tile_size = size
                s = C.stats(C.repeat(lambda: op.apply(T, out), a.repeats))
                hp = op.tiles().halo_ptr
                buf = (size + hp[-1] / max(hp.size - 1, 1)) * W * 8
                sweep.append({"tile": size, "halo_per_particle": float(hp[-1] / n),
                              "buffer_KiB": buf / 1024, "ms": 1e3 * s["median"]})
            op.tile_size = 1024
    cols = [("N", "N", "d"), ("threads", "thr", "d"), ("total_ms", "total ms", ".2f")]
    if cumulative:
        cols += [(k, k + " ms", ".2f") for k in PARTS] + [("pair_ns", "ns/pair/thread", ".2f")]
    print()
    print(C.table(rows, cols))
    if cumulative:
        print()
        print(f"cumulative ({a.kernel} kernel; each column: time added by that part):")
        print(C.table(cumulative, [("N", "N", "d"), ("threads", "thr", "d"),
                                   ("total_ms", "total ms", ".2f")]
                      + [(k, k + " ms", ".2f") for k in list(cumulative[0])[2:-1]]))
    if sweep:
        print()
        print("tile-size sweep (1 thread, N = %d):" % rows[0]["N"])
        print(C.table(sweep, [("tile", "tile", "d"), ("halo_per_particle", "halo / N", ".3f"),
                              ("buffer_KiB", "Z buffer KiB", ".0f"),
                              ("ms", "apply ms", ".2f")]))
    name = "bench_profile" + ("" if a.kernel == "stencil" else "_tiled")
    print(f"wrote {C.write_json(name, {'kernel': a.kernel, 'rows': rows, 'tile_sweep': sweep, 'cumulative': cumulative})}")


if __name__ == "__main__":
    main()
