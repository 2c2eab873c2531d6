"""The heated edge of paper-neumann against a fine run: the numbers of the flux-wall table
in docs/validation.md ("Walls, corners and the KL truncation").

Run from the repository root:  python docs/flux_walls.py      (about 6 min on one core)

paper-neumann (M = 5, chaos order 2) at resolutions 25, 45 and 75 against resolution 225,
all with Crank–Nicolson at dt = 0.05 s, at t = 60 s. The three coarse lattices are
cell-centred with spacings 9, 5 and 3 times the fine one (odd ratios), so every coarse
particle is a fine particle and no interpolation enters. Printed per resolution, for the
mean and the std: the largest error over all particles (it sits where the heated edge
meets a cold one, a singular corner), over the row next to the heated wall away from
the corners (|y| < 0.03 m), and the RMS over the far field (at least 10 % of the side
from every edge).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from sssph.driver.galerkin import run  # noqa: E402

COMMON = ["conductivity.kl_terms=5", "time.integrator=crank-nicolson", "time.dt=0.05"]


def fields(res: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Positions, mean and std at t = 60 s of paper-neumann at ``res``."""
    ds = run("paper-neumann", [f"domain.resolution={res}", *COMMON], progress=False).dataset
    return (ds["position"].values, ds["mean"].sel(time=60.0).values,
            ds["std"].sel(time=60.0).values)


def main() -> int:
    fine = 225
    pos_r, mean_r, std_r = fields(fine)

    def key(p: np.ndarray) -> list[tuple[int, ...]]:
        return [tuple(k) for k in np.round(p / (0.1 / (2 * fine))).astype(np.int64)]

    ref = {k: (m, s) for k, m, s in zip(key(pos_r), mean_r, std_r)}
    print("res | mean: max, wall row, far RMS [K] | std: max, wall row, far RMS [K]")
    for res in (25, 45, 75):
        pos, mean, std = fields(res)
        r = np.array([ref[k] for k in key(pos)])
        em, es = mean - r[:, 0], std - r[:, 1]
        x, y = pos.T
        row = (np.abs(x - x.min()) < 1e-12) & (np.abs(y) < 0.03)
        far = np.all(np.abs(pos) <= 0.04 + 1e-12, axis=1)
        stats = [f(e) for e in (em, es) for f in (
            lambda e: np.abs(e).max(), lambda e: np.abs(e[row]).max(),
            lambda e: np.sqrt(np.mean(e[far] ** 2)))]
        print(f"{res:3d} | " + ", ".join(f"{v:.3g}" for v in stats[:3]) + " | "
              + ", ".join(f"{v:.3g}" for v in stats[3:]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
