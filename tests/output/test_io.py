"""Tests of sssph.output.files, .netcdf, .vtk, .modes and .write: netCDF round trips, atomic writes,
VTK/PVD output, output directory."""

from __future__ import annotations

import itertools
import math
import os
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import h5py
import meshio
import numpy as np
import pytest
import xarray as xr
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import special

import sssph
from sssph.output.files import OutputError, atomic_path
from sssph.output.modes import first_order_modes
from sssph.output.netcdf import (ResultsFormatError, ResultsNotFoundError, read_results,
                                 sanitize_attrs, write_netcdf)
from sssph.output.vtk import write_vtk
from sssph.output.write import write_outputs
from sssph.errors import SssphError

# --------------------------------------------------------------------------- synthetic results
from synthetic_results import CASE_TOML, LX, LY, TIMES, make_results  # noqa: E402,F401


def _nan_equal(a: np.ndarray, b: np.ndarray) -> None:
    np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


@pytest.fixture(scope="module")
def results() -> xr.Dataset:
    return make_results()


@pytest.fixture(scope="module")
def deterministic() -> xr.Dataset:
    return make_results(n_kl=0, optional=False)


# --------------------------------------------------------------------------- netCDF
@pytest.mark.parametrize("kind", ["lattice", "disk", "deterministic"])
def test_netcdf_roundtrip_preserves_every_variable(tmp_path: Path, kind: str) -> None:
    ds = make_results(n_kl=0, optional=False) if kind == "deterministic" else make_results(kind)
    path = write_netcdf(ds, tmp_path / "results.nc")
    assert path == tmp_path / "results.nc"
    back = read_results(path)
    assert set(back.variables) == set(ds.variables)
    assert dict(back.sizes) == dict(ds.sizes)
    for name, var in ds.variables.items():
        assert back[name].dims == var.dims, name
        _nan_equal(back[name].values, var.values)
        assert back[name].attrs.get("units") == var.attrs.get("units"), name
    assert back["dim"].values.tolist() == ["x", "y"]
    assert back["time"].dtype == np.float64  # "s" units must not decode as timedelta


def test_netcdf_attributes_are_sanitised(tmp_path: Path, results: xr.Dataset) -> None:
    back = read_results(write_netcdf(results, tmp_path / "results.nc"))
    assert back.attrs["stochastic"] == 1 and type(back.attrs["stochastic"]) is int
    assert "seed" not in back.attrs  # None is dropped
    assert back.attrs["case"] == CASE_TOML
    assert back.attrs["dt"] == 0.25 and back.attrs["n_steps"] == 240
    assert back["exceedance"].attrs["threshold"] == 50.0
    # the caller's dataset is not modified
    assert results.attrs["stochastic"] is True and results.attrs["seed"] is None
    flagged = results.copy()
    flagged["volume"] = flagged["volume"].assign_attrs(uniform=True, note=None)
    back = read_results(write_netcdf(flagged, tmp_path / "flagged.nc"))
    assert back["volume"].attrs == {"units": "m^2", "long_name": "particle volume", "uniform": 1}
    assert flagged["volume"].attrs["uniform"] is True and "note" in flagged["volume"].attrs


def test_netcdf_is_plain_hdf5_with_compression(tmp_path: Path, results: xr.Dataset) -> None:
    path = write_netcdf(results, tmp_path / "results.nc")
    with h5py.File(path, "r") as f:
        assert f["coefficients"].shape == results["coefficients"].shape
        assert f["coefficients"].compression == "gzip"
        assert f["coefficients"].compression_opts == 4
        np.testing.assert_array_equal(f["mean"][...], results["mean"].values)
        assert int(np.ravel(f.attrs["stochastic"])[0]) == 1
        assert f["dim"].asstr()[...].tolist() == ["x", "y"]
    # and xarray opens it directly, too
    with xr.open_dataset(path, engine="h5netcdf") as opened:
        assert opened.attrs["case_name"] == "synthetic"


def test_netcdf_rejects_nested_attributes_and_writes_nothing(tmp_path: Path, results: xr.Dataset) -> None:
    bad = results.copy()
    bad.attrs = {**results.attrs, "solver": {"tol": 1e-8}}
    with pytest.raises(OutputError, match=r"'solver'.*dict.*str, int, float or bool"):
        write_netcdf(bad, tmp_path / "results.nc")
    assert list(tmp_path.iterdir()) == []
    nested = results.copy()
    nested["mean"] = nested["mean"].assign_attrs(bounds=[[0, 1], [2, 3]])
    with pytest.raises(ValueError, match="variable 'mean' attribute 'bounds'"):
        write_netcdf(nested, tmp_path / "results.nc")


def test_failed_write_leaves_existing_file_and_no_temporary(tmp_path: Path, results: xr.Dataset) -> None:
    path = write_netcdf(results, tmp_path / "results.nc")
    before = path.read_bytes()
    broken = results.copy()
    broken["bad/name"] = broken["volume"]  # h5netcdf refuses this mid-write
    with pytest.raises(ValueError):
        write_netcdf(broken, path)
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["results.nc"]


def test_atomic_path_cleans_up_after_an_interrupted_writer(tmp_path: Path) -> None:
    target = tmp_path / "file.bin"
    target.write_bytes(b"old")
    with pytest.raises(RuntimeError):
        with atomic_path(target) as tmp:
            tmp.write_bytes(b"half")
            raise RuntimeError("disk full")
    assert target.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["file.bin"]


def test_write_netcdf_refuses_a_directory(tmp_path: Path, results: xr.Dataset) -> None:
    with pytest.raises(OutputError, match="is a directory"):
        write_netcdf(results, tmp_path)


scalars = st.one_of(
    st.none(), st.booleans(), st.integers(-(2**62), 2**62),
    st.floats(allow_nan=False, width=64), st.text(max_size=20),
)


@settings(max_examples=60, deadline=None)
@given(st.dictionaries(st.text(min_size=1, max_size=10), scalars, max_size=8))
def test_sanitize_attrs_keeps_storable_scalars(attrs: dict[str, object]) -> None:
    clean = sanitize_attrs(attrs)
    assert set(clean) == {k for k, v in attrs.items() if v is not None}
    for key, value in clean.items():
        assert type(value) in (str, int, float)
        original = attrs[key]
        assert value == (int(original) if isinstance(original, bool) else original)


def test_sanitize_attrs_flat_sequences() -> None:
    clean = sanitize_attrs({"size": (0.1, 0.075), "flags": np.array([True, False]), "names": ["a", "b"]})
    np.testing.assert_array_equal(clean["size"], [0.1, 0.075])
    assert clean["flags"].tolist() == [1, 0]
    assert clean["names"] == ["a", "b"]
    for bad in ({"x": [1, "a"]}, {"x": np.zeros((2, 2))}, {"x": object()}, {"x": [None]}):
        with pytest.raises(OutputError):
            sanitize_attrs(bad)


# --------------------------------------------------------------------------- reading
def test_read_results_accepts_the_output_directory(tmp_path: Path, results: xr.Dataset) -> None:
    write_netcdf(results, tmp_path / "results.nc")
    back = read_results(tmp_path)
    _nan_equal(back["sobol_first"].values, results["sobol_first"].values)


def test_read_results_loads_into_memory_and_closes(tmp_path: Path, results: xr.Dataset) -> None:
    path = write_netcdf(results, tmp_path / "results.nc")
    back = read_results(path)
    path.write_bytes(b"overwritten")  # a lazily loaded dataset would now fail
    np.testing.assert_array_equal(back["coefficients"].values, results["coefficients"].values)
    path.unlink()
    assert float(back["mean"].isel(time=-1).max()) == pytest.approx(float(results["mean"].isel(time=-1).max()))


def test_read_results_errors_say_what_was_expected(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match=r"does not exist: expected a results\.nc"):
        read_results(tmp_path / "missing.nc")
    with pytest.raises(FileNotFoundError, match=r"has no results\.nc"):
        read_results(tmp_path)
    text = tmp_path / "results.nc"
    text.write_text("not netCDF")
    with pytest.raises(ValueError, match="not a netCDF-4/HDF5 file"):
        read_results(text)
    other = tmp_path / "other.nc"
    xr.Dataset({"u": ("x", np.arange(3.0))}).to_netcdf(other, engine="h5netcdf")
    with pytest.raises(ValueError, match="not sssph results: it lacks position, mean"):
        read_results(other)


def test_errors_are_sssph_errors() -> None:
    assert issubclass(ResultsNotFoundError, SssphError)
    assert issubclass(ResultsFormatError, SssphError)
    assert issubclass(OutputError, SssphError)


# --------------------------------------------------------------------------- VTK
def test_first_order_modes_follow_the_multi_index(results: xr.Dataset, deterministic: xr.Dataset) -> None:
    assert first_order_modes(results) == [(1, 1), (2, 2), (3, 3), (4, 4)]
    assert first_order_modes(deterministic) == []
    shuffled = results.isel(mode=[0, 3, 1, 2, 4] + list(range(5, 15)))
    assert first_order_modes(shuffled) == [(1, 3), (2, 1), (3, 2), (4, 4)]


def test_vtk_files_hold_every_field(tmp_path: Path, results: xr.Dataset) -> None:
    paths = write_vtk(results, tmp_path / "vtk")
    n_times = results.sizes["time"]
    assert [p.name for p in paths] == [f"results_{i:04d}.vtu" for i in range(n_times)] + ["results.pvd"]
    n = results.sizes["particle"]
    expected_names = (
        ["mean", "std", "mode_1", "mode_2", "mode_3", "mode_4", "conductivity_mean", "conductivity_std"]
        + [f"sobol_first_{m}" for m in range(1, 5)] + [f"sobol_total_{m}" for m in range(1, 5)]
        + ["exceedance"]
    )
    for i, path in enumerate(paths[:-1]):
        mesh = meshio.read(path)
        np.testing.assert_array_equal(mesh.points[:, :2], results["position"].values)
        np.testing.assert_array_equal(mesh.points[:, 2], 0.0)
        assert len(mesh.cells) == 1 and mesh.cells[0].type == "vertex"
        np.testing.assert_array_equal(mesh.cells[0].data.ravel(), np.arange(n))
        assert sorted(mesh.point_data) == sorted(expected_names)
        at = results.isel(time=i)
        _nan_equal(mesh.point_data["mean"], at["mean"].values)
        _nan_equal(mesh.point_data["std"], at["std"].values)
        for m in range(1, 5):
            _nan_equal(mesh.point_data[f"mode_{m}"], at["coefficients"].isel(mode=m).values)
            _nan_equal(mesh.point_data[f"sobol_first_{m}"], at["sobol_first"].sel(kl=m).values)
            _nan_equal(mesh.point_data[f"sobol_total_{m}"], at["sobol_total"].sel(kl=m).values)
        _nan_equal(mesh.point_data["exceedance"], at["exceedance"].values)
        _nan_equal(mesh.point_data["conductivity_std"], results["conductivity_std"].values)
    # t = 0 has std = 0, so its Sobol indices are NaN and must survive as NaN
    assert np.isnan(meshio.read(paths[0]).point_data["sobol_first_1"]).all()


def test_pvd_lists_every_step_with_its_time(tmp_path: Path, results: xr.Dataset) -> None:
    paths = write_vtk(results, tmp_path, stem="plate")
    root = ET.parse(paths[-1]).getroot()
    assert root.tag == "VTKFile" and root.get("type") == "Collection"
    datasets = root.findall("./Collection/DataSet")
    assert [float(d.get("timestep", "nan")) for d in datasets] == list(TIMES)
    assert [d.get("file") for d in datasets] == [p.name for p in paths[:-1]]
    assert all((tmp_path / str(d.get("file"))).is_file() for d in datasets)
    assert not any(p.name.endswith(".tmp") for p in tmp_path.iterdir())


def test_vtk_deterministic_and_disk(tmp_path: Path, deterministic: xr.Dataset) -> None:
    paths = write_vtk(deterministic, tmp_path / "det")
    mesh = meshio.read(paths[-2])
    assert sorted(mesh.point_data) == ["conductivity_mean", "conductivity_std", "mean", "std"]
    disk = make_results("disk")
    mesh = meshio.read(write_vtk(disk, tmp_path / "disk")[1])
    np.testing.assert_array_equal(mesh.points[:, :2], disk["position"].values)
    _nan_equal(mesh.point_data["mode_2"], disk["coefficients"].isel(time=1, mode=2).values)


def test_vtk_rejects_a_stem_with_a_directory(tmp_path: Path, results: xr.Dataset) -> None:
    with pytest.raises(OutputError, match="stem"):
        write_vtk(results, tmp_path, stem="sub/results")


# --------------------------------------------------------------------------- directory
def test_write_outputs_writes_each_format_where_documented(tmp_path: Path) -> None:
    small = make_results(times=(0.0, 30.0))
    out = tmp_path / "runs" / "a"
    paths = write_outputs(small, out, ["netcdf", "vtk", "png", "netcdf"])
    assert paths[0] == out / "results.nc"
    assert {p.parent for p in paths} == {out, out / "vtk", out / "figures"}
    assert (out / "vtk" / "results.pvd") in paths
    assert (out / "figures" / "frames.png") in paths
    assert all(p.is_file() for p in paths)
    assert len(paths) == len(set(paths))


def test_write_outputs_single_format_and_unknown_format(tmp_path: Path, deterministic: xr.Dataset) -> None:
    assert write_outputs(deterministic, tmp_path / "nc", "netcdf") == [tmp_path / "nc" / "results.nc"]
    with pytest.raises(ValueError, match=r"unknown output format\(s\) 'hdf5'; valid formats are netcdf, vtk, png"):
        write_outputs(deterministic, tmp_path / "never", ["netcdf", "hdf5"])
    assert not (tmp_path / "never").exists()


@pytest.mark.slow
def test_writers_do_not_import_matplotlib() -> None:
    code = ("import sys, sssph.output.files, sssph.output.netcdf, sssph.output.vtk, "
            "sssph.output.write, sssph.output.modes, sssph.output.dataset; print('matplotlib' in sys.modules)")
    env = {**os.environ, "PYTHONPATH": str(Path(sssph.__file__).parents[1])}
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True)
    assert done.stdout.strip() == "False"
