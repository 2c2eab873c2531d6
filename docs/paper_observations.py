"""Reproduce the paper's figures (Tables 1 and 2) and check its observations in numbers.

Run from the repository root:  python docs/paper_observations.py
It runs the built-in cases paper-dirichlet and paper-neumann, copies their frames figures
to docs/figures/ and prints (and writes docs/figures/observations.json):

- symmetry of each first-order chaos mode about the x axis (y -> -y):
  sym = ||T(x,-y) - T(x,y)|| / ||T||  (0: symmetric), anti = ||T(x,-y) + T(x,y)|| / ||T||
  (0: antisymmetric), at t = 60 s;
- how far each field has diffused from the x = -Lx/2 edge: the centroid
  x_c(t) = sum |f| x / sum |f| + Lx/2 of the mean excess T - 20, the std and |mode 1|,
  and the exponent of x_c ~ t^n fitted over t = 15..60 s (n = 1/2 for diffusion).
"""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

import numpy as np

import sssph

ROOT = Path(__file__).resolve().parent


def mirror_index(pos: np.ndarray) -> np.ndarray:
    """Index of the particle at (x, -y) for each particle (lattice symmetric in y)."""
    from scipy.spatial import cKDTree

    d, j = cKDTree(pos).query(pos * [1.0, -1.0])
    assert d.max() < 1e-12
    return j


def analyse(name: str, out: Path) -> dict:
    res = sssph.run(name, progress=False)
    res.write(str(out))
    ds = res.dataset
    pos = ds["position"].values
    j = mirror_index(pos)
    first = [int(m) for m in np.flatnonzero(ds["mode_degree"].values == 1)]
    c = ds["coefficients"].isel(time=-1).values
    modes = {}
    for k, m in enumerate(first, start=1):
        f = c[:, m]
        n = np.linalg.norm(f)
        modes[f"xi{k}"] = {"sym": float(np.linalg.norm(f[j] - f) / n),
                           "anti": float(np.linalg.norm(f[j] + f) / n)}
    t = ds["time"].values[1:]
    x = pos[:, 0] + 0.05

    def centroid(f: np.ndarray) -> float:
        w = np.abs(f)
        return float((w * x).sum() / w.sum())

    spread = {}
    for label, field in (("mean-20", ds["mean"].values[1:] - 20.0),
                         ("std", ds["std"].values[1:]),
                         ("|mode1|", ds["coefficients"].values[1:, :, first[0]])):
        xc = np.array([centroid(f) for f in field])
        spread[label] = {"centroid_mm": [round(1e3 * v, 2) for v in xc],
                         "exponent": float(np.polyfit(np.log(t), np.log(xc), 1)[0])}
    return {"modes": modes, "spread": spread, "times": t.tolist(),
            "max_std_60s": float(ds["std"].isel(time=-1).max()),
            "max_mean_60s": float(ds["mean"].isel(time=-1).max()),
            "kl_captured_fraction": ds.attrs["kl_captured_fraction"],
            "wall_time_s": ds.attrs["wall_time_s"]}


def main() -> int:
    out = {}
    for name in ("paper-dirichlet", "paper-neumann"):
        d = ROOT / "out" / name
        out[name] = analyse(name, d)
        shutil.copy(d / "figures" / "frames.png", ROOT / "figures" / f"{name}-frames.png")
        shutil.copy(d / "figures" / "std_sobol.png", ROOT / "figures" / f"{name}-std-sobol.png")
    (ROOT / "figures" / "observations.json").write_text(json.dumps(out, indent=2))
    json.dump(out, sys.stdout, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
