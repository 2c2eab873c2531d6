"""Convergence in space, time and chaos order: docs/figures/convergence.png.

Run from the repository root:  python docs/convergence.py
(about three minutes on one core). Writes docs/figures/convergence.png and the numbers in
docs/figures/convergence.json; ``--plot`` redraws the figure from that JSON file.

- Space: paper-dirichlet with the mean conductivity (chaos.order = 0) at t = 60 s
  against the exact series solution (sssph.sph.analytic.hot_edge_plate), RMS error over the
  far field (particles at least 10 % of the side from every edge), at resolutions
  20…160, without and with the artificial diffusion of the paper's eq. (18) (α_u = 1).
- Time: the stochastic paper-dirichlet at resolution 20, all chaos coefficients at
  t = 60 s, Crank–Nicolson and backward Euler at dt = 3.75…0.234 s against
  Crank–Nicolson at dt = 15/512 s; max-norm error relative to the largest coefficient.
- Chaos order: the same case, Crank–Nicolson with dt = 1 s for every order, the std at
  t = 60 s at orders 1…5 against order 7; max-norm error relative to the largest std.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

import sssph  # noqa: E402
from sssph.sph.analytic import hot_edge_plate  # noqa: E402

OUT = ROOT / "docs" / "figures"
DIFFUSIVITY = 50.0 / (7850.0 * 490.0)  # k / (rho c) of the paper cases [m^2/s]


def space(resolutions: list[int], alpha: float) -> list[float]:
    errors = []
    for n in resolutions:
        ds = sssph.run("paper-dirichlet", ["chaos.order=0", f"domain.resolution={n}",
                                           f"sph.artificial_diffusion={alpha}"],
                       progress=False).dataset
        pos = ds["position"].values
        exact = hot_edge_plate(pos, 60.0, (0.1, 0.1), DIFFUSIVITY, 100.0, 20.0)
        far = np.all(np.abs(pos) <= 0.04 + 1e-12, axis=1)
        T = ds["mean"].isel(time=-1).values
        errors.append(float(np.sqrt(np.mean((T[far] - exact[far]) ** 2))))
    return errors


def _final(extra: list[str]) -> Any:
    ds = sssph.run("paper-dirichlet", ["domain.resolution=20", *extra], progress=False).dataset
    return ds


def time_errors(integrator: str, dts: list[float], ref: np.ndarray) -> list[float]:
    out = []
    for dt in dts:
        c = _final([f"time.integrator={integrator}", f"time.dt={dt}"])["coefficients"]
        out.append(float(np.abs(c.values[-1] - ref).max() / np.abs(ref).max()))
    return out


def chaos_errors(orders: list[int], reference_order: int) -> list[float]:
    common = ["time.integrator=crank-nicolson", "time.dt=1.0"]
    ref = _final([*common, f"chaos.order={reference_order}"])["std"].values[-1]
    return [float(np.abs(_final([*common, f"chaos.order={p}"])["std"].values[-1] - ref).max()
                  / ref.max()) for p in orders]


def slope(x: list[float], y: list[float]) -> float:
    return float(np.polyfit(np.log(x), np.log(y), 1)[0])


def main() -> None:
    resolutions = [20, 40, 80, 160]
    dts = [3.75, 1.875, 0.9375, 0.46875, 0.234375]
    orders = [1, 2, 3, 4, 5]
    ref = _final(["time.integrator=crank-nicolson", f"time.dt={15 / 512}"])
    ref_coeff = ref["coefficients"].values[-1]
    data = {
        "space": {"resolution": resolutions,
                  "rms_error_K": space(resolutions, 0.0),
                  "rms_error_K_artificial_diffusion_1": space(resolutions, 1.0)},
        "time": {"dt_s": dts,
                 "crank-nicolson": time_errors("crank-nicolson", dts, ref_coeff),
                 "backward-euler": time_errors("backward-euler", dts, ref_coeff)},
        "chaos": {"order": orders, "reference_order": 7,
                  "std_error": chaos_errors(orders, 7)},
    }
    sp, tm = data["space"], data["time"]
    data["observed_orders"] = {
        "space": -slope(resolutions, sp["rms_error_K"]),
        "space_artificial_diffusion_1": -slope(resolutions,
                                               sp["rms_error_K_artificial_diffusion_1"]),
        "crank-nicolson": slope(dts, tm["crank-nicolson"]),
        "backward-euler": slope(dts, tm["backward-euler"]),
    }
    (OUT / "convergence.json").write_text(json.dumps(data, indent=2) + "\n")
    print(json.dumps(data["observed_orders"], indent=2))
    plot(data, OUT / "convergence.png")


def plot(data: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(13, 4.2), constrained_layout=True)
    sp, tm, ch = data["space"], data["time"], data["chaos"]

    ax = axes[0]
    n = np.array(sp["resolution"], float)
    ax.loglog(n, sp["rms_error_K"], "o-", label="SPH, Laplacian correction")
    ax.loglog(n, sp["rms_error_K_artificial_diffusion_1"], "s-",
              label="with artificial diffusion α_u = 1")
    for order, anchor, style in ((2, sp["rms_error_K"][0], "k--"),
                                 (1, sp["rms_error_K_artificial_diffusion_1"][0], "k:")):
        ax.loglog(n, anchor * (n / n[0]) ** -order, style, lw=0.8, label=f"order {order}")
    ax.set(xlabel="particles along x", ylabel="far-field RMS error of T [K]",
           title="space: deterministic, t = 60 s, vs exact")

    ax = axes[1]
    dt = np.array(tm["dt_s"])
    ax.loglog(dt, tm["crank-nicolson"], "o-", label="Crank–Nicolson")
    ax.loglog(dt, tm["backward-euler"], "s-", label="backward Euler")
    for order, anchor, style in ((2, tm["crank-nicolson"][-1], "k--"),
                                 (1, tm["backward-euler"][-1], "k:")):
        ax.loglog(dt, anchor * (dt / dt[-1]) ** order, style, lw=0.8, label=f"order {order}")
    ax.set(xlabel="time step dt [s]", ylabel="max error / max |coefficient|",
           title="time: all chaos coefficients, t = 60 s")

    ax = axes[2]
    ax.semilogy(ch["order"], ch["std_error"], "o-", label="Galerkin")
    ax.set(xlabel="chaos order p", ylabel="max error of std / max std",
           title=f"chaos: std at t = 60 s vs order {ch['reference_order']}")
    ax.set_xticks(ch["order"])

    from matplotlib.ticker import NullFormatter, ScalarFormatter

    for ax, ticks in ((axes[0], n), (axes[1], dt)):
        ax.set_xticks(ticks)
        ax.xaxis.set_major_formatter(ScalarFormatter())
        ax.xaxis.set_minor_formatter(NullFormatter())
    for ax in axes:
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    fig.savefig(path, dpi=110)
    print(f"wrote {path.relative_to(ROOT)}")


if __name__ == "__main__":
    if sys.argv[1:] == ["--plot"]:
        plot(json.loads((OUT / "convergence.json").read_text()), OUT / "convergence.png")
    else:
        main()
