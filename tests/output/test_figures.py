"""Tests of sssph.output.figures: figure structure, shared colour limits, PNG files."""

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

from sssph.output import figures as plots

# --------------------------------------------------------------------------- synthetic results
from synthetic_results import CASE_TOML, LX, LY, TIMES, make_results  # noqa: E402,F401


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
    names = plots.temperature_figure_names(np.array([0.0, 0.01, 0.02, 1.0]))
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
