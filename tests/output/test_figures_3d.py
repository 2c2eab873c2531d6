"""Tests of the 3-D figures of sssph.output.figures: planes of a 3-D dataset
(slice_dataset), their axis labels and titles, std_slices.png and write_figures."""

from __future__ import annotations

from pathlib import Path

import matplotlib.image as mpimg
import numpy as np
import pytest
import xarray as xr
from matplotlib.axes import Axes
from matplotlib.cm import ScalarMappable
from matplotlib.figure import Figure

from sssph.output import figures as plots

from synthetic_results import make_results  # noqa: E402

# --------------------------------------------------------------------------- synthetic 3-D results
DX = 0.01
NX, NY, NZ = 8, 6, 4  # even counts: x = 0, y = 0 and z = 0 lie between two layers
LX, LY, LZ = NX * DX, NY * DX, NZ * DX
TIMES = (0.0, 30.0, 60.0)
A, B, C, D = 20.0, 300.0, -150.0, 80.0  # mean = growth * (A + B x + C y + D z)
S0, SX, SY, SZ = 0.5, 10.0, 20.0, 30.0  # std = growth * (S0 + SX x + SY y + SZ z) > 0


def _growth() -> np.ndarray:
    return np.asarray(TIMES) / TIMES[-1]  # 0 at t = 0: std vanishes there


def mean_of(pos: np.ndarray) -> np.ndarray:
    """(time, particle) mean of the positions (particle, 3)."""
    x, y, z = pos.T
    return _growth()[:, None] * (A + B * x + C * y + D * z)[None, :]


def std_of(pos: np.ndarray) -> np.ndarray:
    x, y, z = pos.T
    return _growth()[:, None] * (S0 + SX * x + SY * y + SZ * z)[None, :]


def _box() -> np.ndarray:
    axes = [(np.arange(n) + 0.5) * DX - n * DX / 2 for n in (NX, NY, NZ)]
    return np.column_stack([a.ravel() for a in np.meshgrid(*axes, indexing="ij")])


def make_box(seed: int = 0, stochastic: bool = True, points: np.ndarray | None = None) -> xr.Dataset:
    """Cell centres of the box, in a seeded random order, with linear mean and std."""
    pos = np.random.default_rng(seed).permutation(_box() if points is None else points)
    n = len(pos)
    layer = np.rint((pos[:, 2] + LZ / 2) / DX - 0.5).astype(np.int64)  # z layer 0..NZ-1
    outline = np.array([[-LX / 2, -LY / 2, 0.0], [LX / 2, -LY / 2, 0.0], [LX / 2, LY / 2, 0.0],
                        [-LX / 2, LY / 2, 0.0], [-LX / 2, -LY / 2, 0.0], [np.nan] * 3])
    ds = xr.Dataset(
        {
            "position": (("particle", "dim"), pos, {"units": "m", "long_name": "particle position"}),
            "volume": ("particle", np.full(n, DX**3), {"units": "m^3"}),
            "mean": (("time", "particle"), mean_of(pos),
                     {"units": "degC", "long_name": "mean temperature"}),
            "wall_piece": ("particle", layer, {"long_name": "index of the closest boundary"}),
            "boundary_outline": (("outline", "dim"), outline, {"units": "m"}),
        },
        coords={"time": ("time", np.asarray(TIMES), {"units": "s"}), "particle": np.arange(n),
                "dim": ["x", "y", "z"]},
        attrs={"case_name": "box3d"},
    )
    if stochastic:
        std = std_of(pos)
        ds["std"] = (("time", "particle"), std,
                     {"units": "degC", "long_name": "standard deviation of temperature"})
        share = np.clip(0.5 + 5.0 * pos[:, 0], 0.0, 1.0)
        first = np.stack([np.broadcast_to(share, std.shape), 1.0 - np.broadcast_to(share, std.shape)],
                         axis=-1)
        first = np.where(std[..., None] > 0, first, np.nan)
        ds["sobol_first"] = (("time", "particle", "kl"), first,
                             {"units": "1", "long_name": "first-order Sobol index"})
        ds["exceedance"] = (("time", "particle"), np.clip(0.5 + 10 * pos[None, :, 0] * _growth()[:, None],
                                                          0.0, 1.0),
                            {"units": "1", "threshold": 30.0})
        ds = ds.assign_coords(kl=[1, 2])
    return ds


@pytest.fixture(scope="module")
def box() -> xr.Dataset:
    return make_box()


def _sorted(plane: xr.Dataset) -> xr.Dataset:
    """The plane's particles in lexicographic order of their in-plane position."""
    pos = plane["position"].transpose("particle", "dim").values
    return plane.isel(particle=np.lexsort((pos[:, 1], pos[:, 0])))


def _with_axis(plane_pos: np.ndarray, axis: int, value: float) -> np.ndarray:
    """3-D positions of the plane's (particle, 2) positions, the axis column set to value."""
    return np.insert(plane_pos, axis, value, axis=1)


def _maps(fig: Figure) -> list[Axes]:
    return [ax for ax in fig.axes if ax.get_label() != "<colorbar>"]


def _clim(ax: Axes) -> tuple[float, float]:
    (mesh,) = [c for c in ax.collections if isinstance(c, ScalarMappable)]
    low, high = mesh.get_clim()
    assert low is not None and high is not None
    return float(low), float(high)


# --------------------------------------------------------------------------- slice_dataset
@pytest.mark.parametrize("value", [0.0, 0.0037, -0.0121])
@pytest.mark.parametrize(("axis", "k", "names"), [("x", 0, ["y", "z"]), ("y", 1, ["x", "z"]),
                                                  ("z", 2, ["x", "y"])])
def test_slice_of_a_linear_field_is_exact_between_layers(
    box: xr.Dataset, axis: str, k: int, names: list[str], value: float
) -> None:
    plane = plots.slice_dataset(box, axis, value)
    counts = [n for j, n in enumerate((NX, NY, NZ)) if j != k]
    assert plane.sizes["particle"] == counts[0] * counts[1]
    assert plane["dim"].values.tolist() == names
    assert plane["position"].dims == ("particle", "dim") and plane["position"].shape[1] == 2
    full = _with_axis(plane["position"].values, k, value)
    np.testing.assert_allclose(plane["mean"].values, mean_of(full), rtol=0, atol=1e-12)
    np.testing.assert_allclose(plane["std"].values, std_of(full), rtol=0, atol=1e-12)
    assert plane.attrs["slice"] == f"{axis} = {value * 1e3 + 0.0:g} mm"
    assert plane.attrs["case_name"] == "box3d" and "slice" not in box.attrs
    assert ("boundary_outline" in plane) == (axis == "z")


def test_slice_on_a_layer_is_that_layer(box: xr.Dataset) -> None:
    z = 0.5 * DX
    plane = _sorted(plots.slice_dataset(box, "z", z + 1e-13))  # within the layer tolerance
    pos = box["position"].values
    layer = box.isel(particle=np.flatnonzero(np.isclose(pos[:, 2], z)))
    lpos = layer["position"].values
    layer = layer.isel(particle=np.lexsort((lpos[:, 1], lpos[:, 0])))
    np.testing.assert_array_equal(plane["mean"].values, layer["mean"].values)
    np.testing.assert_array_equal(plane["std"].values, layer["std"].values)
    np.testing.assert_array_equal(plane["position"].values, layer["position"].values[:, :2])
    np.testing.assert_array_equal(plane["particle"].values, layer["particle"].values)
    assert plane.attrs["slice"] == "z = 5 mm"


def test_integer_variables_take_the_nearer_layer(box: xr.Dataset) -> None:
    near = plots.slice_dataset(box, "z", 0.3 * DX)  # layers at -5 and +5 mm: +5 is nearer
    assert near["wall_piece"].dtype == np.int64
    assert set(near["wall_piece"].values.tolist()) == {NZ // 2}
    below = plots.slice_dataset(box, "z", -0.3 * DX)
    assert set(below["wall_piece"].values.tolist()) == {NZ // 2 - 1}
    # the variables without a particle dimension are kept; the z-outline keeps x and y
    np.testing.assert_array_equal(near["boundary_outline"].values,
                                  box["boundary_outline"].values[:, :2])
    np.testing.assert_array_equal(near["time"].values, box["time"].values)


def test_particle_order_does_not_change_the_slice() -> None:
    one, two = make_box(seed=1), make_box(seed=2)
    assert not np.array_equal(one["position"].values, two["position"].values)
    for axis in ("x", "y", "z"):
        a = _sorted(plots.slice_dataset(one, axis, 0.0017))
        b = _sorted(plots.slice_dataset(two, axis, 0.0017))
        np.testing.assert_array_equal(a["position"].values, b["position"].values)
        for name in ("mean", "std", "sobol_first", "exceedance", "wall_piece"):
            np.testing.assert_allclose(a[name].values, b[name].values, rtol=0, atol=1e-13)


def test_layers_with_different_points_fall_back_to_the_nearer_layer() -> None:
    pts = _box()
    drop = np.flatnonzero(np.isclose(pts[:, 2], 0.5 * DX))[0]  # one point of the +5 mm layer
    ds = make_box(points=np.delete(pts, drop, axis=0))
    plane = plots.slice_dataset(ds, "z", -0.1 * DX)  # between -5 and +5 mm, nearer -5 mm
    assert plane.sizes["particle"] == NX * NY
    assert plane.attrs["slice"] == "z = -5 mm (nearest layer to z = -1 mm)"
    full = _with_axis(plane["position"].values, 2, -0.5 * DX)
    np.testing.assert_allclose(plane["mean"].values, mean_of(full), rtol=0, atol=1e-12)


def test_slice_outside_the_layers_or_of_a_2d_dataset_raises(box: xr.Dataset) -> None:
    with pytest.raises(ValueError, match=r"outside the particle layers.*z = -15 to 15 mm"):
        plots.slice_dataset(box, "z", 0.016)
    with pytest.raises(ValueError, match="outside"):
        plots.slice_dataset(box, "x", -0.05)
    with pytest.raises(ValueError, match="axis must be one of"):
        plots.slice_dataset(box, "w", 0.0)
    with pytest.raises(ValueError, match="3-D dataset"):
        plots.slice_dataset(make_results(n_kl=0, optional=False), "z", 0.0)
    with pytest.raises(ValueError, match="slice_dataset"):  # maps need a plane
        plots.plot_field(box)


def test_x_plane_of_an_extruded_annulus_leaves_the_hole_blank() -> None:
    r_in, r_out, dx = 0.02, 0.04, 0.005
    axis = np.arange(-r_out + dx / 2, r_out, dx)
    x, y = (a.ravel() for a in np.meshgrid(axis, axis))
    ring = (np.hypot(x, y) >= r_in) & (np.hypot(x, y) <= r_out)
    z = (np.arange(4) + 0.5) * dx - 2 * dx
    pts = np.column_stack([np.repeat(x[ring], 4), np.repeat(y[ring], 4), np.tile(z, ring.sum())])
    ds = make_box(points=pts, stochastic=False)
    plane = plots.slice_dataset(ds, "x", 0.0)  # between x = -2.5 and +2.5 mm: interpolated
    assert plane.attrs["slice"] == "x = 0 mm"
    tri = plots.particle_triangulation(plane)
    assert tri is not None and tri.mask is not None
    shown = tri.triangles[~tri.mask]
    centre_y = tri.x[shown].mean(axis=1)  # the plane's first axis is y [mm]
    assert shown.size and np.all(np.abs(centre_y) > 1e3 * (r_in - dx))  # no triangle spans the hole
    assert bool(tri.mask.any())


# --------------------------------------------------------------------------- figures
def test_maps_of_a_plane_are_labelled_with_its_axes(box: xr.Dataset) -> None:
    fig = plots.plot_field(plots.slice_dataset(box, "y", 0.0))
    (ax,) = _maps(fig)
    assert (ax.get_xlabel(), ax.get_ylabel()) == ("x [mm]", "z [mm]")
    assert ax.get_title() == "mean temperature, t = 60 s, y = 0 mm"
    # the axes end at the box's faces (x = ±40 mm, z = ±20 mm), not at the outer
    # particle centres (±35, ±15 mm)
    assert ax.get_xlim() == pytest.approx((-40.0, 40.0)) and ax.get_ylim() == pytest.approx((-20.0, 20.0))
    frames = plots.plot_frames(plots.slice_dataset(box, "x", 0.0))
    assert frames.get_suptitle() == "x = 0 mm"
    assert _maps(frames)[-1].get_xlabel() == "y [mm]"
    assert _maps(frames)[0].get_ylabel().endswith("\nz [mm]")


def test_std_slices_three_planes_one_colour_bar(box: xr.Dataset) -> None:
    fig = plots.plot_std_slices(box)
    maps = _maps(fig)
    assert [ax.get_title() for ax in maps] == ["x = 0 mm", "y = 0 mm", "z = 0 mm"]
    assert [(ax.get_xlabel(), ax.get_ylabel()) for ax in maps] == [
        ("y [mm]", "z [mm]"), ("x [mm]", "z [mm]"), ("x [mm]", "y [mm]")]
    assert all(ax.get_aspect() == 1.0 for ax in maps)
    assert len(fig.axes) == 4  # one shared colour bar
    # shared limits: 0 to the largest std of the three planes; the std is linear and
    # grows with x, y and z, so each plane's largest value is at its far corner
    corners = np.array([[0.0, 0.025, 0.015], [0.035, 0.0, 0.015], [0.035, 0.025, 0.0]])
    top = float(std_of(corners)[-1].max())
    for ax in maps:
        assert _clim(ax) == pytest.approx((0.0, top), rel=1e-12)
    assert fig.get_suptitle() == "standard deviation, t = 60 s"
    # at t = 0 the std vanishes: the mean is shown instead
    assert "mean temperature (the standard deviation is zero)" in plots.plot_std_slices(box, 0).get_suptitle()
    deterministic = plots.plot_std_slices(make_box(stochastic=False), time=30.0)
    assert deterministic.get_suptitle() == ("mean temperature (no standard deviation: a "
                                            "deterministic run), t = 30 s")
    with pytest.raises(ValueError, match="3-D"):
        plots.plot_std_slices(make_results(n_kl=0, optional=False))


def _check_png(path: Path) -> None:
    pixels = mpimg.imread(path)
    assert pixels.ndim == 3 and pixels.shape[0] > 150 and pixels.shape[1] > 150, path.name
    assert float(pixels[..., :3].std()) > 0.05, f"{path.name} looks blank"


def test_write_figures_of_a_3d_dataset(tmp_path: Path, box: xr.Dataset) -> None:
    paths = plots.write_figures(box, tmp_path, dpi=50)
    names = [p.name for p in paths]
    assert names == [f"temperature_t{t:06.1f}s.png" for t in TIMES] + [
        "frames.png", "std_slices.png", "std_sobol.png", "exceedance.png"]
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(names)
    for path in paths:
        _check_png(path)


def test_write_figures_of_a_2d_dataset_has_no_std_slices(tmp_path: Path) -> None:
    disk = make_results("disk", n_kl=0, optional=False, times=(0.0, 30.0))
    names = [p.name for p in plots.write_figures(disk, tmp_path, dpi=40)]
    assert names == ["temperature_t0000.0s.png", "temperature_t0030.0s.png", "frames.png"]
    assert not (tmp_path / "std_slices.png").exists()


# --------------------------------------------------------------------------- the faces
FACES = {"x": (-LX / 2e-3, LX / 2e-3), "y": (-LY / 2e-3, LY / 2e-3), "z": (-LZ / 2e-3, LZ / 2e-3)}


@pytest.mark.parametrize("outline", [True, False])
def test_every_plane_axis_ends_at_the_box_faces(box: xr.Dataset, outline: bool) -> None:
    """x = ±40, y = ±30, z = ±20 mm on every plane, not the outer particle centres
    (±35, ±25, ±15 mm): from the outline where there is one, else from the particle
    layers widened by half their spacing."""
    ds = box if outline else box.drop_vars("boundary_outline")
    fig = plots.plot_std_slices(ds)
    for ax, (first, second) in zip(_maps(fig), [("y", "z"), ("x", "z"), ("x", "y")]):
        assert ax.get_xlim() == pytest.approx(FACES[first])
        assert ax.get_ylim() == pytest.approx(FACES[second])
    for axis, (first, second) in (("x", ("y", "z")), ("y", ("x", "z")), ("z", ("x", "y"))):
        plane = plots.slice_dataset(ds, axis, 0.0037)
        assert np.asarray(plane.attrs["extent"]) * 1e3 == pytest.approx(
            [*FACES[first], *FACES[second]])
        for fig in (plots.plot_frames(plane), plots.plot_field(plane, "std")):
            for ax in _maps(fig):
                assert ax.get_xlim() == pytest.approx(FACES[first])
                assert ax.get_ylim() == pytest.approx(FACES[second])


def test_the_quantile_map_of_a_3d_dataset_is_drawn_on_the_mid_plane(tmp_path: Path,
                                                                     box: xr.Dataset) -> None:
    offsets = np.array([-1.645, 0.0, 1.645])
    quantile = box["mean"].values[..., None] + box["std"].values[..., None] * offsets
    ds = box.assign(quantile=(("time", "particle", "q"), quantile, {"units": "degC",
                                                                    "samples": 500}))
    ds = ds.assign_coords(q=[0.05, 0.5, 0.95])
    fig = plots.plot_quantile_map(plots.slice_dataset(ds, "z", 0.0))
    assert fig is not None and fig.get_suptitle() == "quantiles of T (500 samples), z = 0 mm"
    assert all(ax.get_xlim() == pytest.approx(FACES["x"]) for ax in _maps(fig))
    names = [p.name for p in plots.write_figures(ds, tmp_path, dpi=40)]
    assert names[-1] == "quantile_map.png" and names[-2] == "exceedance.png"
