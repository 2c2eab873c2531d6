"""Benchmark: the heat balance on shapes (issue 26, item 4).

The issue's tables on a disk (R = 50 mm), an annulus (20–50 mm, inner wall heated,
outer insulated) and the 100 × 60 mm plate with a round hole (r = 12 mm, heated; edges
insulated), each heated by q = 100 kW/m² from 20 °C, k = 50 W/(m K), ρc = 3.85 MJ/(m³ K):

- the power injected at a uniform temperature, Σ V s/(q·perimeter) − 1, at resolutions
  20, 24, 30, 36, 40;
- the heat content Σ ρc V (T − T0) against q·perimeter·t at t = 0.1, 1, 3, 10, 30 s, at
  resolutions 20, 30, 40, 80 (T exact in time: ``expm_multiply`` of the semi-discrete
  system);
- on the disk at 20 °C with its wall at 100 °C, the wall's power Σ V (L T + s) against the
  Bessel series 4πk(T_w − T0) Σ exp(−λ_n² a t/R²) at t = 1, 3, 10, 30 s.

The operator is the run's (the particles' volumes, the ghosts with the conservative
change of :mod:`sssph.sph.balance`); on a source tree without that module the plain
ghosts are used, so that ``PYTHONPATH=<old tree>/src`` gives the "before" numbers.

Usage:  PYTHONPATH=src python benchmarks/bench_heat_balance.py
Writes benchmarks/out/bench_heat_balance.json and prints the tables.
"""

from __future__ import annotations

import _common as C

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.special import jn_zeros

from sssph.sph.conduction import build_pattern, laplacian_matrix, neumann_source
from sssph.sph.domain import Wall
from sssph.sph.particles import shape_ghosts, shape_particles
from sssph.sph.shapes import annulus, disk, polygon

try:
    from sssph.sph.balance import balanced_ghosts as ghosts_of
except ImportError:                     # a tree before the conservative change
    ghosts_of = shape_ghosts

K, RHO_C, R, RI, Q = 50.0, 3.85e6, 0.05, 0.02, 1e5
TIMES = (0.1, 1.0, 3.0, 10.0, 30.0)


def shapes() -> dict:
    plate = polygon([[-0.05, -0.03], [0.05, -0.03], [0.05, 0.03], [-0.05, 0.03]],
                    holes=[{"center": [-0.015, 0.0], "radius": 0.012}])
    return {"disk": (disk(R), {"outer": Wall.neumann(Q)}, 2 * np.pi * R),
            "annulus": (annulus(R, RI), {"inner": Wall.neumann(Q),
                                         "outer": Wall.neumann(0.0)}, 2 * np.pi * RI),
            "plate-hole": (plate, {**{f"edge{k}": Wall.neumann(0.0) for k in range(4)},
                                   "hole0": Wall.neumann(Q)}, 2 * np.pi * 0.012)}


def operator(shape, res, walls):
    p = shape_particles(shape, res)
    g = ghosts_of(p, shape, res, walls, 2 * p.h * (1 + 1e-9), conductivity=K)
    pat = build_pattern(p, g)
    L, b = laplacian_matrix(pat, np.full(pat.nnz, K))
    return p, L, b + neumann_source(pat)


def states(L, b, n, times, t0):
    A = sp.bmat([[L / RHO_C, (b / RHO_C)[:, None]], [None, sp.csr_matrix((1, 1))]]).tocsc()
    y0 = np.concatenate([np.full(n, t0), [1.0]])
    return [spla.expm_multiply(t * A, y0)[:n] for t in times]


def main() -> None:
    out: dict = {"closure": "plain" if ghosts_of is shape_ghosts else "conservative",
                 "power": {}, "heat": {}, "dirichlet_power": {}}
    rows = []
    for name, (shape, walls, perimeter) in shapes().items():
        power = []
        for res in (20, 24, 30, 36, 40):
            p, L, s = operator(shape, res, walls)
            power.append(float(p.volumes @ s / (Q * perimeter) - 1))
        out["power"][name] = power
        rows.append({"shape": name, "what": "power, res 20/24/30/36/40",
                     "values": " ".join(f"{100 * v:+.3g} %" for v in power)})
        for res in (20, 30, 40, 80):
            p, L, s = operator(shape, res, walls)
            heat = [float(RHO_C * (p.volumes @ (T - 20.0)) / (Q * perimeter * t) - 1)
                    for t, T in zip(TIMES, states(L, s, p.n, TIMES, 20.0))]
            out["heat"][f"{name}/{res}"] = heat
            rows.append({"shape": name, "what": f"heat content, res {res}, t = 0.1/1/3/10/30 s",
                         "values": " / ".join(f"{100 * v:.2g} %" for v in heat)})
    lam = jn_zeros(0, 400)
    a = K / RHO_C
    times = (1.0, 3.0, 10.0, 30.0)
    for res in (20, 40, 80):
        p, L, s = operator(disk(R), res, {"outer": Wall.dirichlet(100.0)})
        err = []
        for t, T in zip(times, states(L, s, p.n, times, 20.0)):
            exact = 4 * np.pi * K * 80.0 * np.sum(np.exp(-lam ** 2 * a * t / R ** 2))
            err.append(float((p.volumes @ (L @ T + s)) / exact - 1))
        out["dirichlet_power"][str(res)] = err
        rows.append({"shape": "disk, wall at 100 °C", "what": f"wall power, res {res}, "
                     "t = 1/3/10/30 s", "values": " / ".join(f"{v:+.2e}" for v in err)})
    print(C.table(rows, [("shape", "shape", "s"), ("what", "quantity", "s"),
                         ("values", "relative error", "s")]))
    C.write_json("bench_heat_balance", {"machine": C.machine(), "commit": C.git_commit(),
                                        **out})


if __name__ == "__main__":
    main()
