"""Figures that fit the part (issue 32, item 5): panels laid out from the part's aspect
ratio with no tick label running into a neighbour, the frames' modes of the inputs with
the largest total Sobol index, the probe's quantiles told apart, the quantile map."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.cm import ScalarMappable
from matplotlib.figure import Figure
from matplotlib.transforms import Bbox

from sssph.output import figures as plots

from synthetic_results import make_results  # noqa: E402


def _with_outline(ds: xr.Dataset, half: tuple[float, float]) -> xr.Dataset:
    """`ds` with the rectangle of half-sides `half` [m] as its boundary outline."""
    a, b = half
    loop = np.array([[-a, -b], [a, -b], [a, b], [-a, b], [-a, -b], [np.nan, np.nan]])
    return ds.assign(boundary_outline=(("outline", "dim"), loop, {"units": "m"}))


@pytest.fixture(scope="module")
def fin() -> xr.Dataset:
    """60 x 5 mm, the issue's fin: a wide part."""
    return _with_outline(make_results("fin"), (0.03, 0.0025))


@pytest.fixture(scope="module")
def tall() -> xr.Dataset:
    """The fin stood upright, 5 x 60 mm."""
    return _with_outline(make_results("tall"), (0.0025, 0.03))


@pytest.fixture(scope="module")
def plate() -> xr.Dataset:
    return make_results()


def _maps(fig: Figure) -> list[Axes]:
    return [ax for ax in fig.axes if ax.get_label() != "<colorbar>"]


def _inches(ax: Axes) -> tuple[float, float, float, float]:
    """(x0, y0, width, height) of the box the equal aspect draws in [in]."""
    fig_w, fig_h = ax.get_figure().get_size_inches()  # type: ignore[union-attr]
    pos = ax.get_position()
    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
    scale = min(pos.width * fig_w / (x1 - x0), pos.height * fig_h / (y1 - y0))
    return pos.x0 * fig_w, pos.y0 * fig_h, (x1 - x0) * scale, (y1 - y0) * scale


def _texts(fig: Figure) -> list[tuple[str, Bbox]]:
    """Every visible tick label and title of every axes, and the figure's texts, with
    their boxes on the canvas (owner: the axes' index, or "figure")."""
    canvas = FigureCanvasAgg(fig)
    canvas.draw()  # tick labels get their text when drawn
    renderer = canvas.get_renderer()
    out = []
    for k, ax in enumerate(fig.axes):
        for axis in (ax.xaxis, ax.yaxis):
            low, high = sorted(axis.get_view_interval())
            span = high - low
            for tick in axis.get_major_ticks():  # those drawn: inside the view
                label = tick.label1
                inside = low - 1e-9 * span <= tick.get_loc() <= high + 1e-9 * span
                if inside and label.get_visible() and label.get_text():
                    out.append((f"axes {k}: {label.get_text()}", label.get_window_extent(renderer)))
        for title in (ax.title, ax._left_title, ax._right_title):  # noqa: SLF001
            if title.get_text():
                out.append((f"axes {k} title {title.get_text()}", title.get_window_extent(renderer)))
    for text in fig.texts:
        if text.get_text().strip():
            out.append((f"figure: {text.get_text()[:30]}", text.get_window_extent(renderer)))
    return out


def _overlapping(fig: Figure) -> list[tuple[str, str]]:
    boxes = _texts(fig)
    return [(a, b) for (a, box_a), (b, box_b) in itertools.combinations(boxes, 2)
            if box_a.overlaps(box_b)]


def _drawn_share(fig: Figure) -> float:
    """The share of the figure's area that the maps cover."""
    fig_w, fig_h = fig.get_size_inches()
    return sum(w * h for _, _, w, h in map(_inches, _maps(fig))) / (fig_w * fig_h)


# --------------------------------------------------------------------------- layouts
def test_a_wide_part_gets_full_width_panels_stacked_per_column(fin: xr.Dataset) -> None:
    fig = plots.plot_frames(fin)
    maps = _maps(fig)
    assert len(maps) == 4 * 6  # t = 15..60 s; mean, std and four modes
    boxes = [_inches(ax) for ax in maps]
    assert all(w > 3.5 and h == pytest.approx(w * 5 / 60) for _, _, w, h in boxes)
    # each column's four panels (made column by column) lie one above the other, at one
    # x, in time order, the column's title on the first
    for j in range(6):
        column = boxes[4 * j:4 * j + 4]
        assert len({round(x0, 6) for x0, _, _, _ in column}) == 1
        tops = [y0 for _, y0, _, _ in column]
        assert tops == sorted(tops, reverse=True)
        assert all(a - b > h for a, b, h in zip(tops, tops[1:], [c[3] for c in column]))
        assert maps[4 * j].get_title() and not any(ax.get_title() for ax in maps[4 * j + 1:4 * j + 4])
    assert [ax.get_title() for ax in maps[::4]][:2] == ["mean [°C]", "std [°C]"]
    # the panels end at the faces, x = ±30 mm, y = ±2.5 mm
    assert all(ax.get_xlim() == pytest.approx((-30.0, 30.0)) for ax in maps)
    assert all(ax.get_ylim() == pytest.approx((-2.5, 2.5)) for ax in maps)
    assert _overlapping(fig) == []
    assert _drawn_share(fig) > 0.3  # not thin strips in a mostly empty figure


def test_a_wide_part_stacks_the_columns_in_time_order(fin: xr.Dataset) -> None:
    fig = plots.plot_frames(fin, n_modes=0)  # mean and std: two blocks of four rows,
    maps = _maps(fig)                          # the std block under the mean block
    assert len({round(ax.get_position().x0, 6) for ax in maps}) == 1
    ys = [ax.get_position().y0 for ax in maps]
    assert ys == sorted(ys, reverse=True)
    labels = [ax.get_ylabel().splitlines()[0] for ax in maps]
    assert labels == [f"t = {t:g} s" for t in (15, 30, 45, 60)] * 2
    assert all(ax.yaxis.get_label().get_rotation() == 0 for ax in maps)  # level, not rotated
    assert [ax.get_title() for ax in maps] == ["mean [°C]", "", "", "", "std [°C]", "", "", ""]


def test_a_tall_part_gets_full_height_panels_side_by_side(tall: xr.Dataset) -> None:
    fig = plots.plot_frames(tall)
    maps = _maps(fig)
    boxes = [_inches(ax) for ax in maps]
    assert all(h >= 3.5 and w == pytest.approx(h * 5 / 60) for _, _, w, h in boxes)
    # one row of blocks: every panel at one height, each titled with its time
    assert len({round(ax.get_position().y0, 6) for ax in maps}) == 1
    assert [ax.get_title() for ax in maps[:4]] == [f"t = {t:g} s" for t in (15, 30, 45, 60)]
    column_titles = [t.get_text() for t in fig.texts][:6]
    assert column_titles[:2] == ["mean [°C]", "std [°C]"]
    assert all(ax.get_ylim() == pytest.approx((-30.0, 30.0)) for ax in maps)
    assert _overlapping(fig) == []


@pytest.mark.parametrize("part", ["fin", "tall", "plate"])
def test_no_label_runs_into_another_in_any_map_figure(part: str, request: pytest.FixtureRequest
                                                      ) -> None:
    ds = request.getfixturevalue(part)
    figures = [plots.plot_frames(ds), plots.plot_field(ds, "std"), plots.plot_exceedance(ds),
               plots.plot_std_sobol(ds)]
    for fig in figures:
        assert fig is not None
        assert _overlapping(fig) == [], fig.get_suptitle()


def test_the_square_plate_keeps_its_table(plate: xr.Dataset) -> None:
    fig = plots.plot_frames(plate)
    maps = _maps(fig)
    assert len({round(ax.get_position().x0, 6) for ax in maps}) == 6  # columns: fields
    assert len({round(ax.get_position().y0, 6) for ax in maps}) == 4  # rows: times
    assert all(w == pytest.approx(2.3) for _, _, w, _ in map(_inches, maps))


# --------------------------------------------------------------------------- frames: the modes
@pytest.fixture(scope="module")
def fin_run() -> xr.Dataset:
    """The built-in cooling fin, small: two KL terms, an uncertain root temperature and
    ambient temperature, probes and the quantile map (seconds)."""
    import sssph

    small = ["domain.resolution=30", "time.dt=50", "time.end=600", "time.output_interval=300",
             "conductivity.kl_terms=2", "output.quantile_map=true",
             "output.probes=[[0.0, 0.0]]", "output.exceedance_samples=2000",
             "output.threshold=60.0"]
    return sssph.run("cooling-fin", small, progress=False).dataset


def _importance(ds: xr.Dataset) -> dict[str, float]:
    """Total Sobol index of each variable over the frames' times, from the dataset's
    own sobol_total_variable weighted by Var(T) and the volume."""
    rows = ds.isel(time=slice(1, None))
    weight = rows["std"] ** 2 * rows["volume"]
    share = (rows["sobol_total_variable"].fillna(0.0) * weight).sum(("time", "particle"))
    share = share / weight.sum()
    return {str(v): float(share.sel(variable=v)) for v in ds["variable"].values}


def test_frames_show_the_inputs_with_the_largest_total_sobol_index(fin_run: xr.Dataset) -> None:
    importance = _importance(fin_run)
    ranked = sorted(importance, key=importance.get, reverse=True)  # type: ignore[arg-type]
    assert ranked[0] == "boundary.left.temperature"  # a scalar input, not ξ1, dominates
    modes = plots.frame_modes(fin_run, 2)
    assert [m.variable for m in modes] == ranked[:2]
    assert [m.importance for m in modes] == pytest.approx([importance[v] for v in ranked[:2]],
                                                          rel=1e-9)
    every = plots.frame_modes(fin_run, 10)
    assert [m.variable for m in every] == ranked
    assert [m.label for m in every] == [plots.input_label(v) for v in ranked]
    fig = plots.plot_frames(fin_run, n_modes=2)
    titles = [ax.get_title() for ax in _maps(fig) if ax.get_title()]
    assert titles == ["mean [°C]", "std [°C]", "mode T left [°C]", "mode ξ1 [°C]"]
    # the T-left column shows that input's first-order coefficient
    multi = fin_run["multi_index"].values
    column = list(fin_run["variable"].values).index("boundary.left.temperature")
    (mode,) = np.flatnonzero((multi.sum(axis=1) == 1) & (multi[:, column] == 1))
    panel = next(ax for ax in _maps(fig) if ax.get_title() == "mode T left [°C]")
    (mesh,) = [c for c in panel.collections if isinstance(c, ScalarMappable)]
    shown = fin_run["coefficients"].isel(time=1, mode=int(mode)).values
    np.testing.assert_allclose(np.asarray(mesh.get_array()), shown)
    note = " ".join(t.get_text() for t in fig.texts)
    assert f"T left {importance['boundary.left.temperature']:.2f}" in note
    assert f"ξ1 {importance['kl1']:.2f}" in note
    for figure in (fig, plots.plot_input_sobol(fin_run), plots.plot_quantile_map(fin_run)):
        assert figure is not None and _overlapping(figure) == []


def test_input_labels() -> None:
    assert [plots.input_label(v) for v in (
        "kl12", "boundary.bottom.heat_transfer_coefficient", "boundary.top.ambient_temperature",
        "boundary.left.heat_flux", "initial.temperature", "source.power_density",
        "material.specific_heat", "something.else")] == [
        "ξ12", "h bottom", "T∞ top", "q left", "T initial", "q_V source", "c", "something.else"]


def test_frame_modes_of_results_without_variable_names(plate: xr.Dataset) -> None:
    """Results from before random scalar inputs (multi_index over kl): ranked too."""
    modes = plots.frame_modes(plate, 2)
    assert [m.variable for m in modes] == ["kl1", "kl2"] and modes[0].importance > 0.5
    assert plots.frame_modes(make_results(n_kl=0), 4) == []


# --------------------------------------------------------------------------- probes
def test_probe_quantiles_have_their_own_styles_and_names(fin_run: xr.Dataset) -> None:
    fig = plots.plot_probe(fin_run, 0)
    history, density = _maps(fig)
    lines = {line.get_label(): line for line in history.get_lines()}
    assert set(lines) == {"mean", "5 % quantile", "median", "95 % quantile"}
    styles = [(line.get_color(), line.get_linestyle()) for line in lines.values()]
    assert len(set(styles)) == len(styles)
    legend = history.get_legend()
    assert legend is not None
    assert {t.get_text() for t in legend.get_texts()} >= {"5 % quantile", "median",
                                                          "95 % quantile", "mean"}
    for k, name in enumerate(["5 % quantile", "median", "95 % quantile"]):
        np.testing.assert_array_equal(lines[name].get_ydata(),
                                      fin_run["probe_quantile"].values[:, 0, k])
    # the density panel marks the same quantiles in the same styles
    marks = [(line.get_color(), line.get_linestyle()) for line in density.get_lines()
             if np.ptp(line.get_xdata()) == 0]
    assert set(styles) == set(marks)


def test_quantile_styles_are_all_different() -> None:
    levels = [0.01, 0.05, 0.25, 0.5, 0.75, 0.95, 0.99]
    styles = plots.quantile_styles(levels)
    assert len(set(map(str, styles))) == len(levels)
    assert styles[3] == ("tab:green", "-.")
    assert [c for c, _ in styles[:3]] == ["tab:blue"] * 3
    assert [c for c, _ in styles[4:]] == ["tab:red"] * 3
    assert styles[0][1] == styles[-1][1]  # the outermost pair dashed alike, coloured apart
    assert plots.quantile_label(0.5) == "median" and plots.quantile_label(0.025) == "2.5 % quantile"


# --------------------------------------------------------------------------- quantile map
def test_quantile_map_shows_the_quantile_fields(fin_run: xr.Dataset, tmp_path: Path) -> None:
    fig = plots.plot_quantile_map(fin_run)
    assert fig is not None
    maps = _maps(fig)
    levels = fin_run["q"].values
    assert len(maps) == 2 * levels.size  # t = 300, 600 s
    assert [ax.get_title() for ax in maps if ax.get_title()] == [
        "5 % quantile [°C]", "median [°C]", "95 % quantile [°C]"]
    assert len([ax for ax in fig.axes if ax.get_label() == "<colorbar>"]) == 1
    quantile = fin_run["quantile"]
    shown = quantile.isel(time=slice(1, None)).values
    for ax in maps:
        (mesh,) = [c for c in ax.collections if isinstance(c, ScalarMappable)]
        assert mesh.get_clim() == pytest.approx((np.nanmin(shown), np.nanmax(shown)))
    # column k, row r shows quantile level k at the r-th frame time
    per_column = len(maps) // levels.size
    for k in range(levels.size):
        for r in range(per_column):
            (mesh,) = [c for c in maps[k * per_column + r].collections
                       if isinstance(c, ScalarMappable)]
            np.testing.assert_allclose(np.asarray(mesh.get_array()),
                                       quantile.isel(time=1 + r, q=k).values)
    assert "quantiles of T (2000 samples)" in fig.get_suptitle()
    assert plots.plot_quantile_map(fin_run.drop_vars("quantile")) is None
    names = [p.name for p in plots.write_figures(fin_run, tmp_path, dpi=30)]
    assert "quantile_map.png" in names and "probe_p0.png" in names
    assert names.index("quantile_map.png") == names.index("exceedance.png") + 1
