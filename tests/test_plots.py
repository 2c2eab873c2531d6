"""Tests of sssph.plots: figure structure, shared colour limits, PNG files."""

from __future__ import annotations

import io
import itertools
import math
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import matplotlib.image as mpimg
import numpy as np
import pytest
import xarray as xr
from matplotlib.axes import Axes
from matplotlib.cm import ScalarMappable
from matplotlib.collections import TriMesh
from matplotlib.figure import Figure
from scipy import special

from sssph import plots

# --------------------------------------------------------------------------- synthetic results
LX, LY = 0.1, 0.075
TIMES = (0.0, 15.0, 30.0, 45.0, 60.0)
CASE_TOML = 'name = "synthetic"\n\n[domain]\nsize = [0.1, 0.075]\nresolution = 20\n'


def _multi_indices(n_kl: int, order: int) -> np.ndarray:
    """Total-degree multi-indices in graded reverse-lexicographic order, shape (P, M)."""
    alphas = [a for a in itertools.product(range(order + 1), repeat=n_kl) if sum(a) <= order]
    alphas.sort(key=lambda a: (sum(a), tuple(-v for v in a)))
    return np.array(alphas, dtype=np.int64).reshape(len(alphas), n_kl)


def _cloud(kind: str, seed: int) -> tuple[np.ndarray, np.ndarray]:
    if kind == "lattice":
        nx, ny = 20, 15
        dx = LX / nx
        xs = (np.arange(nx) + 0.5) * dx - LX / 2
        ys = (np.arange(ny) + 0.5) * dx - LY / 2
        x, y = np.meshgrid(xs, ys)
        return np.column_stack([x.ravel(), y.ravel()]), np.full(nx * ny, dx * dx)
    if kind == "disk":  # jittered lattice clipped to a disk, in random order
        rng = np.random.default_rng(seed)
        radius, dx = 0.05, 0.005
        axis = np.arange(-radius + dx / 2, radius, dx)
        x, y = (a.ravel() for a in np.meshgrid(axis, axis))
        pts = np.column_stack([x, y]) + rng.uniform(-0.3 * dx, 0.3 * dx, size=(x.size, 2))
        pts = rng.permutation(pts[np.hypot(pts[:, 0], pts[:, 1]) < radius])
        return pts, np.full(len(pts), np.pi * radius**2 / len(pts))
    raise ValueError(kind)


def make_results(
    cloud: str = "lattice",
    n_kl: int = 4,
    order: int = 2,
    times: tuple[float, ...] = TIMES,
    optional: bool = True,
    seed: int = 0,
) -> xr.Dataset:
    """Analytic stand-in for a solver result with the public Dataset layout.

    P = 15 modes for M = 4, order 2; all chaos coefficients vanish at t = 0 (so std = 0
    and the Sobol indices are NaN there). ``n_kl=0`` gives a deterministic run.
    """
    pos, vol = _cloud(cloud, seed)
    x, y = pos[:, 0], pos[:, 1]
    n = len(x)
    t = np.asarray(times, dtype=float)
    growth = 1.0 - np.exp(-t / 20.0)  # (time,)
    multi = _multi_indices(n_kl, order)
    n_modes = multi.shape[0]
    degree = multi.sum(axis=1)
    norm = np.prod([[math.factorial(int(a)) for a in row] for row in multi], axis=1).astype(float)
    norm = norm.reshape(n_modes)
    coeff = np.zeros((len(t), n, n_modes))
    coeff[:, :, 0] = 20.0 + 80.0 * growth[:, None] * (0.5 - x / LX)[None, :]
    for beta in range(1, n_modes):
        shape = np.sin(np.pi * (beta + 1) * (x / LX + 0.5)) * np.cos(np.pi * degree[beta] * y / LY)
        coeff[:, :, beta] = growth[:, None] * (6.0 / beta) * shape[None, :]
    weighted = coeff[:, :, 1:] ** 2 * norm[1:]
    variance = weighted.sum(axis=2)
    mean = coeff[:, :, 0]
    std = np.sqrt(variance)
    kl = np.arange(1, n_kl + 1)
    eigen = 0.5 ** np.arange(n_kl)
    kl_terms = np.sqrt(eigen)[None, :] * np.cos(np.pi * kl[None, :] * (x[:, None] / LX + 0.5)) * 0.1
    ds = xr.Dataset(
        {
            "position": (("particle", "dim"), pos, {"units": "m", "long_name": "particle position"}),
            "volume": ("particle", vol, {"units": "m^2", "long_name": "particle volume"}),
            "coefficients": (("time", "particle", "mode"), coeff,
                             {"units": "degC", "long_name": "chaos coefficients"}),
            "mean": (("time", "particle"), mean, {"units": "degC", "long_name": "mean temperature"}),
            "std": (("time", "particle"), std,
                    {"units": "degC", "long_name": "standard deviation of temperature"}),
            "multi_index": (("mode", "kl"), multi, {"long_name": "chaos multi-indices"}),
            "mode_norm": ("mode", norm, {"long_name": "E[Psi^2]"}),
            "mode_degree": ("mode", degree, {"long_name": "total degree"}),
            "kl_eigenvalues": ("kl", eigen, {"units": "W2/(m2 K2)", "long_name": "KL eigenvalues"}),
            "kl_terms": (("particle", "kl"), kl_terms, {"units": "W/(m K)", "long_name": "KL terms"}),
            "conductivity_mean": ("particle", 1.0 + 0.2 * x / LX,
                                  {"units": "W/(m K)", "long_name": "mean conductivity"}),
            "conductivity_std": ("particle", np.sqrt((kl_terms**2).sum(axis=1)),
                                 {"units": "W/(m K)", "long_name": "conductivity std"}),
        },
        coords={
            "time": ("time", t, {"units": "s", "long_name": "time"}),
            "particle": np.arange(n),
            "dim": ["x", "y"],
            "mode": np.arange(n_modes),
            "kl": kl,
        },
        attrs={
            "case": CASE_TOML, "case_name": "synthetic", "sssph_version": "0.1.0",
            "method": "galerkin", "integrator": "predictor-corrector", "dt": 0.25,
            "n_steps": 240, "wall_time_s": 1.5, "kl_captured_fraction": 0.93,
            "stochastic": n_kl > 0, "seed": None,
        },
    )
    if optional and n_kl > 0:
        first = np.full((len(t), n, n_kl), np.nan)
        total = np.full((len(t), n, n_kl), np.nan)
        positive = variance > 0
        for m in range(n_kl):
            only_m = (multi[1:, m] > 0) & (multi[1:].sum(axis=1) == multi[1:, m])
            has_m = multi[1:, m] > 0
            first[..., m][positive] = weighted[..., only_m].sum(axis=2)[positive] / variance[positive]
            total[..., m][positive] = weighted[..., has_m].sum(axis=2)[positive] / variance[positive]
        sd = np.where(std > 0, std, 1.0)
        prob = np.where(std > 0, 0.5 * special.erfc((50.0 - mean) / (sd * np.sqrt(2))), (mean > 50.0) * 1.0)
        ds["sobol_first"] = (("time", "particle", "kl"), first, {"units": "1", "long_name": "first-order Sobol index"})
        ds["sobol_total"] = (("time", "particle", "kl"), total, {"units": "1", "long_name": "total Sobol index"})
        ds["exceedance"] = (("time", "particle"), prob, {
            "units": "1", "long_name": "probability that T > 50 degC",
            "threshold": 50.0, "samples": 20000, "standard_error": 0.0035})
        ds["cg_iterations"] = ("step", np.arange(240) % 7 + 3, {"long_name": "CG iterations per step"})
    return ds


@pytest.fixture(scope="module")
def results() -> xr.Dataset:
    return make_results()


@pytest.fixture(scope="module")
def deterministic() -> xr.Dataset:
    return make_results(n_kl=0, optional=False)


def _maps(fig: Figure) -> list[Axes]:
    return [ax for ax in fig.axes if ax.get_label() != "<colorbar>"]


def _bars(fig: Figure) -> list[Axes]:
    return [ax for ax in fig.axes if ax.get_label() == "<colorbar>"]


def _table(fig: Figure) -> list[list[Axes]]:
    """Map axes as rows (top to bottom) of columns (left to right), from their positions."""
    maps = _maps(fig)
    ys = sorted({round(ax.get_position().y0, 4) for ax in maps}, reverse=True)
    return [sorted((ax for ax in maps if round(ax.get_position().y0, 4) == y),
                   key=lambda ax: ax.get_position().x0) for y in ys]


def _clim(ax: Axes) -> tuple[float, float]:
    (mesh,) = [c for c in ax.collections if isinstance(c, ScalarMappable)]
    low, high = mesh.get_clim()
    assert low is not None and high is not None
    return float(low), float(high)


# --------------------------------------------------------------------------- plot_field
def test_plot_field_is_a_map_with_one_colour_bar(results: xr.Dataset) -> None:
    fig = plots.plot_field(results)
    assert isinstance(fig, Figure)
    assert [ax.get_label() for ax in fig.axes] == ["", "<colorbar>"]
    ax, bar = fig.axes
    assert any(isinstance(c, TriMesh) for c in ax.collections)  # Gouraud tripcolor
    assert ax.get_aspect() == 1.0
    assert ax.get_xlabel() == "x [mm]" and ax.get_ylabel() == "y [mm]"
    assert "t = 60 s" in ax.get_title()
    assert bar.get_xlabel() == "mean temperature [°C]"
    # axes in millimetres: the lattice spans (-50, 50) x (-37.5, 37.5) mm at particle centres
    assert ax.get_xlim() == pytest.approx((-47.5, 47.5))
    final = results["mean"].isel(time=-1).values
    assert _clim(ax) == pytest.approx((final.min(), final.max()))


def test_plot_field_time_by_index_or_value(results: xr.Dataset) -> None:
    by_value = _clim(plots.plot_field(results, "std", time=15.0).axes[0])
    by_index = _clim(plots.plot_field(results, "std", time=1).axes[0])
    assert by_value == by_index
    assert by_value[0] == 0.0  # std starts at zero
    with pytest.raises(ValueError, match=r"time index 15 is out of range for 5 output times.*float"):
        plots.plot_field(results, time=15)
    with pytest.raises(ValueError, match=r"no output at t = 7.5 s; output times are 0, 15, 30, 45, 60"):
        plots.plot_field(results, time=7.5)


def test_plot_field_of_a_mode_is_centred_and_selections_are_required(results: xr.Dataset) -> None:
    fig = plots.plot_field(results, results["coefficients"].isel(mode=2), time=-1)
    low, high = _clim(fig.axes[0])
    assert -low == high > 0
    with pytest.raises(ValueError, match=r"'coefficients' has dimensions \('particle', 'mode'\)"):
        plots.plot_field(results, "coefficients")


def test_plot_field_into_given_axes_and_static_fields(results: xr.Dataset) -> None:
    fig = Figure(figsize=(8, 3))
    left, right = fig.subplots(1, 2)
    assert plots.plot_field(results, "conductivity_mean", ax=left) is fig
    assert left.get_title() == "mean conductivity"  # static: no time in the title
    sobol = results["sobol_total"].sel(kl=2)
    assert plots.plot_field(results, sobol, time=30.0, ax=right, cmap="gray", title="S_T,2") is fig
    assert right.get_title() == "S_T,2"
    (mesh,) = right.collections
    assert mesh.get_cmap().name == "gray" and _clim(right) == (0.0, 1.0)
    assert len(_bars(fig)) == 2


def test_plot_field_nan_particles_are_blank(results: xr.Dataset) -> None:
    fig = plots.plot_field(results, results["sobol_first"].sel(kl=1), time=0)  # std = 0: all NaN
    ax = fig.axes[0]
    assert [t.get_text() for t in ax.texts] == ["undefined"]
    assert _bars(fig)


# --------------------------------------------------------------------------- triangulation
def test_triangulation_masks_gaps_of_non_convex_clouds_only() -> None:
    lattice = plots.particle_triangulation(make_results(times=(1.0,)))
    assert lattice is not None and not np.asarray(lattice.mask).any()
    angle = np.linspace(0.0, 2 * np.pi, 60, endpoint=False)
    radii = np.arange(0.040, 0.0501, 0.002)
    ring = np.concatenate([np.column_stack([r * np.cos(angle), r * np.sin(angle)]) for r in radii])
    tri = plots.particle_triangulation(xr.Dataset({"position": (("particle", "dim"), ring)}))
    assert tri is not None
    kept = tri.triangles[~np.asarray(tri.mask)]
    centroid_r = np.hypot(tri.x[kept].mean(axis=1), tri.y[kept].mean(axis=1))  # mm
    assert centroid_r.min() > 38.0  # nothing drawn across the hole of the annulus
    assert len(kept) > 0.9 * 2 * 60 * (len(radii) - 1)


def test_collinear_particles_fall_back_to_scatter() -> None:
    line = np.column_stack([np.linspace(0, 0.01, 5), np.zeros(5)])
    ds = xr.Dataset({"position": (("particle", "dim"), line), "mean": (("time", "particle"), [np.arange(5.0)])},
                    coords={"time": [1.0]})
    assert plots.particle_triangulation(ds) is None
    fig = plots.plot_field(ds)
    assert _clim(fig.axes[0]) == (0.0, 4.0)


# --------------------------------------------------------------------------- frames
def test_frames_table_has_one_shared_colour_bar_per_column(results: xr.Dataset) -> None:
    fig = plots.plot_frames(results)
    table = _table(fig)
    assert [len(row) for row in table] == [6, 6, 6, 6]  # t = 15..60 s; mean, std, 4 modes
    assert len(_bars(fig)) == 6
    titles = [ax.get_title() for ax in table[0]]
    assert titles == ["mean [°C]", "std [°C]"] + [f"mode ξ{m} [°C]" for m in range(1, 5)]
    assert all(ax.get_title() == "" for row in table[1:] for ax in row)
    assert [row[0].get_ylabel().splitlines()[0] for row in table] == [f"t = {t:g} s" for t in (15, 30, 45, 60)]
    for j in range(6):
        limits = {_clim(row[j]) for row in table}
        assert len(limits) == 1, f"column {j} has different colour limits {limits}"
        (low, high) = limits.pop()
        if j == 0:
            shown = results["mean"].isel(time=slice(1, None)).values
            assert (low, high) == pytest.approx((shown.min(), shown.max()))
        if j >= 2:
            assert -low == high > 0  # diverging, centred at 0
    # each colour bar sits below its own column
    for bar, top in zip(sorted(_bars(fig), key=lambda a: a.get_position().x0), table[0]):
        assert top.get_position().x0 <= bar.get_position().x0 < bar.get_position().x1 <= top.get_position().x1
        assert bar.get_position().y1 < table[-1][0].get_position().y0


def test_frames_deterministic_fewer_modes_and_chosen_times(deterministic: xr.Dataset) -> None:
    fig = plots.plot_frames(deterministic)
    assert [len(row) for row in _table(fig)] == [1, 1, 1, 1] and len(_bars(fig)) == 1
    assert _table(fig)[0][0].get_title() == "mean [°C]"
    two = make_results(n_kl=2)
    fig = plots.plot_frames(two, times=[30.0, -1], n_modes=4)
    table = _table(fig)
    assert [ax.get_title() for ax in table[0]] == ["mean [°C]", "std [°C]", "mode ξ1 [°C]", "mode ξ2 [°C]"]
    assert [row[0].get_ylabel().splitlines()[0] for row in table] == ["t = 30 s", "t = 60 s"]
    assert len(_table(plots.plot_frames(two, n_modes=0))[0]) == 2


def test_frames_of_a_disk(results: xr.Dataset) -> None:
    disk = make_results("disk")
    fig = plots.plot_frames(disk, n_modes=2)
    assert [len(row) for row in _table(fig)] == [4, 4, 4, 4]
    ax = _table(fig)[0][0]
    assert ax.get_xlim()[1] == pytest.approx(1e3 * disk["position"].sel(dim="x").max())


# --------------------------------------------------------------------------- std / Sobol / exceedance
def test_std_sobol_panels(results: xr.Dataset, deterministic: xr.Dataset) -> None:
    fig = plots.plot_std_sobol(results, time=30.0)
    assert fig is not None
    maps = _maps(fig)
    assert len(maps) == 5 and len(_bars(fig)) == 2
    assert [ax.get_title() for ax in maps[1:]] == [f"$S_{{{m}}}$ (ξ{m})" for m in range(1, 5)]
    assert all(_clim(ax) == (0.0, 1.0) for ax in maps[1:])
    assert "t = 30 s" in fig.get_suptitle()
    assert len(_maps(plots.plot_std_sobol(results, max_variables=2))) == 3  # type: ignore[arg-type]
    assert plots.plot_std_sobol(deterministic) is None
    assert plots.plot_std_sobol(make_results(optional=False)) is None


def test_exceedance_map(results: xr.Dataset, deterministic: xr.Dataset) -> None:
    fig = plots.plot_exceedance(results)
    assert fig is not None
    (ax,) = _maps(fig)
    assert _clim(ax) == (0.0, 1.0)
    assert ax.get_title().startswith("P(T > 50 °C), t = 60 s")
    assert "20000 samples" in ax.get_title()
    assert plots.plot_exceedance(deterministic) is None


# --------------------------------------------------------------------------- files
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _check_png(path: Path) -> None:
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC, path
    assert len(data) > 10_000, path
    pixels = mpimg.imread(path)
    assert pixels.ndim == 3 and pixels.shape[0] > 200 and pixels.shape[1] > 200
    assert float(pixels[..., :3].std()) > 0.05, f"{path.name} looks blank"


def test_write_figures_stochastic(tmp_path: Path, results: xr.Dataset) -> None:
    paths = plots.write_figures(results, tmp_path / "figs")
    names = [p.name for p in paths]
    assert names == [f"temperature_t{t:06.1f}s.png" for t in TIMES] + ["frames.png", "std_sobol.png", "exceedance.png"]
    for path in paths:
        _check_png(path)
    assert sorted(p.name for p in (tmp_path / "figs").iterdir()) == sorted(names)  # no temporaries left
    width = mpimg.imread(paths[0]).shape[1]
    assert width > 1.5 * mpimg.imread(paths[-1]).shape[1]  # mean and std side by side


def test_write_figures_deterministic_disk(tmp_path: Path) -> None:
    disk = make_results("disk", n_kl=0, optional=False, times=(0.0, 30.0))
    paths = plots.write_figures(disk, tmp_path)
    assert [p.name for p in paths] == ["temperature_t0000.0s.png", "temperature_t0030.0s.png", "frames.png"]
    for path in paths:
        _check_png(path)


def test_temperature_file_names_stay_distinct() -> None:
    names = plots._temperature_names(np.array([0.0, 0.01, 0.02, 1.0]))
    assert names == ["temperature_t0000.00s.png", "temperature_t0000.01s.png",
                     "temperature_t0000.02s.png", "temperature_t0001.00s.png"]


def test_figures_can_be_drawn_from_threads(results: xr.Dataset) -> None:
    def draw(variable: str) -> int:
        buffer = io.BytesIO()
        plots.plot_field(results, variable).savefig(buffer, format="png", dpi=40)
        return len(buffer.getvalue())

    with ThreadPoolExecutor(max_workers=4) as pool:
        sizes = list(pool.map(draw, ["mean", "std", "exceedance", "conductivity_std"]))
    assert all(size > 1000 for size in sizes)
