"""ParaView VTK output: one ``.vtu`` file per output time and a ``.pvd`` collection.

The particles are points with one ``vertex`` cell each (z = 0 in 2-D); the per-particle
fields of the results dataset (:mod:`sssph.output.dataset`) are point data, one array
per field, per first-order chaos mode and per KL variable of a Sobol index
(:func:`write_vtk`). Every file is written atomically
(:func:`sssph.output.files.atomic_path`). This module does not import matplotlib.

Examples
--------
>>> import tempfile
>>> ds = xr.Dataset({"position": (("particle", "dim"), [[0.0, 0.0], [1.0, 0.0]]),
...                  "std": (("time", "particle"), [[0.0, 0.5], [0.1, 0.6]])},
...                 coords={"time": [0.0, 1.0]})
>>> scratch = tempfile.TemporaryDirectory()
>>> [p.name for p in write_vtk(ds, scratch.name, stem="plate")]
['plate_0000.vtu', 'plate_0001.vtu', 'plate.pvd']
>>> scratch.cleanup()
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from pathlib import Path

import meshio
import numpy as np
import xarray as xr

from sssph.output.files import OutputError, atomic_path
from sssph.output.modes import first_order_modes
from sssph.output.netcdf import ResultsFormatError

__all__ = ["write_vtk"]

_VTK_STATIC_FIELDS = ("conductivity_mean", "conductivity_std")
_VTK_OPTIONAL_FIELDS = ("exceedance", "exceedance_lower", "exceedance_upper", "mean_stderr",
                        "std_stderr")


def _require(ds: xr.Dataset, names: Sequence[str], what: str) -> None:
    missing = [n for n in names if n not in ds.variables]
    if missing:
        raise ResultsFormatError(f"{what} needs the dataset variable(s) {', '.join(missing)}")


def _points3(ds: xr.Dataset) -> np.ndarray:
    """Particle positions as (N, 3) float64 [m], padded with z = 0."""
    pos = np.asarray(ds["position"].transpose("particle", ...).values, dtype=np.float64)
    if pos.ndim != 2 or not 1 <= pos.shape[1] <= 3:
        raise ResultsFormatError(f"position must have shape (particle, dim) with dim <= 3, not {pos.shape}")
    points = np.zeros((pos.shape[0], 3))
    points[:, : pos.shape[1]] = pos
    return points


def _particle_values(da: xr.DataArray) -> np.ndarray:
    return np.ascontiguousarray(da.transpose("particle").values, dtype=np.float64)


def _vtk_point_data(ds: xr.Dataset, step: int) -> dict[str, np.ndarray]:
    """Point-data arrays for output time `step`, in a stable order."""

    def at(name: str) -> xr.DataArray:
        da = ds[name]
        return da.isel(time=step) if "time" in da.dims else da

    data: dict[str, np.ndarray] = {}
    for name in ("mean", "std"):
        if name in ds:
            data[name] = _particle_values(at(name))
    if "coefficients" in ds:
        coefficients = at("coefficients")
        for position, kl in first_order_modes(ds):
            data[f"mode_{kl}"] = _particle_values(coefficients.isel(mode=position))
    for name in _VTK_STATIC_FIELDS:
        if name in ds:
            data[name] = _particle_values(at(name))
    for name in ("sobol_first", "sobol_total"):
        if name in ds:
            da = at(name)
            labels = ds["kl"].values if "kl" in ds.coords else np.arange(1, da.sizes["kl"] + 1)
            for j, label in enumerate(labels):
                data[f"{name}_{int(label)}"] = _particle_values(da.isel(kl=j))
    for name in _VTK_OPTIONAL_FIELDS:
        if name in ds:
            data[name] = _particle_values(at(name))
    return data


def _write_pvd(path: Path, entries: Sequence[tuple[float, str]]) -> None:
    root = ET.Element("VTKFile", type="Collection", version="0.1", byte_order="LittleEndian")
    collection = ET.SubElement(root, "Collection")
    for time, file in entries:
        ET.SubElement(collection, "DataSet", timestep=repr(float(time)), group="", part="0", file=file)
    ET.indent(root)
    with atomic_path(path) as tmp:
        ET.ElementTree(root).write(tmp, encoding="utf-8", xml_declaration=True)


def write_vtk(ds: xr.Dataset, directory: str | os.PathLike[str], stem: str = "results") -> list[Path]:
    """Write one ParaView ``.vtu`` file per output time and a ``.pvd`` collection.

    Each ``{stem}_{i:04d}.vtu`` (written with meshio) holds the particles as points
    (z = 0 in 2-D) with one ``vertex`` cell each, and these point-data arrays where
    the dataset has them:
    ``mean``, ``std``, ``mode_m`` (the first-order chaos coefficient of ξ_m, see
    :func:`~sssph.output.modes.first_order_modes`), ``conductivity_mean``, ``conductivity_std``,
    ``sobol_first_m``, ``sobol_total_m`` (NaN where std = 0), ``exceedance`` with its
    interval ``exceedance_lower`` and ``exceedance_upper``, ``mean_stderr`` and
    ``std_stderr``. ``{stem}.pvd`` lists every file with its time,
    by a name relative to `directory` (meshio's VTU writer stores no field data, so
    the times live only there); open it in ParaView to step through time
    (render with the "Point Gaussian" representation). Each file is written
    atomically.

    Parameters
    ----------
    ds : xarray.Dataset
        Results dataset (needs ``position`` and the ``time`` coordinate).
    directory : path-like
        Created if missing.
    stem : str
        File-name stem, without a directory.

    Returns
    -------
    list of pathlib.Path
        The ``.vtu`` files in time order, then the ``.pvd`` file.

    Examples
    --------
    >>> import tempfile
    >>> ds = xr.Dataset({"position": (("particle", "dim"), [[0.0, 0.0], [1.0, 0.0]]),
    ...                  "mean": (("time", "particle"), [[1.0, 2.0]])}, coords={"time": [0.5]})
    >>> scratch = tempfile.TemporaryDirectory()
    >>> paths = write_vtk(ds, scratch.name)
    >>> [p.name for p in paths], meshio.read(paths[0]).point_data["mean"].tolist()
    (['results_0000.vtu', 'results.pvd'], [1.0, 2.0])
    >>> scratch.cleanup()
    """
    if not stem or Path(stem).name != stem:
        raise OutputError(f"stem must be a plain file-name stem, not {stem!r}")
    _require(ds, ["position", "time"], "write_vtk")
    out_dir = Path(directory)
    out_dir.mkdir(parents=True, exist_ok=True)
    points = _points3(ds)
    cells = [("vertex", np.arange(points.shape[0], dtype=np.int64).reshape(-1, 1))]
    times = np.atleast_1d(np.asarray(ds["time"].values, dtype=np.float64))
    written: list[Path] = []
    entries: list[tuple[float, str]] = []
    for step, time in enumerate(times):
        data = _vtk_point_data(ds, step)
        mesh = meshio.Mesh(points, cells, point_data=data)
        target = out_dir / f"{stem}_{step:04d}.vtu"
        with atomic_path(target) as tmp:
            meshio.write(tmp, mesh, file_format="vtu")
        written.append(target)
        entries.append((float(time), target.name))
    pvd = out_dir / f"{stem}.pvd"
    _write_pvd(pvd, entries)
    written.append(pvd)
    return written
