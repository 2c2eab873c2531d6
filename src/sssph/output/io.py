"""Result files: netCDF-4 (HDF5), ParaView VTK and the output directory.

Every writer is atomic: it writes to a temporary file beside the target and renames
it onto the target (:func:`os.replace`) only once the file is complete, so a reader
never sees a half-written file and a failed write leaves an existing file untouched.

The input of every writer is the results :class:`xarray.Dataset` whose layout is the
public contract of :mod:`sssph.output.dataset`: dims ``time``, ``particle``, ``dim``, ``mode``
and ``kl``; per-particle fields such as ``mean(time, particle)`` [degC] and
``coefficients(time, particle, mode)`` [degC]; optional Sobol indices and exceedance
probabilities. This module does not import matplotlib; ``"png"`` output is drawn by
:mod:`sssph.output.figures`, imported only when it is asked for.

Examples
--------
>>> import tempfile
>>> import numpy as np, xarray as xr
>>> ds = xr.Dataset(
...     {"position": (("particle", "dim"), [[0.0, 0.0], [1e-3, 0.0], [0.0, 1e-3]]),
...      "mean": (("time", "particle"), [[20.0, 20.0, 20.0], [25.0, 30.0, 35.0]])},
...     coords={"time": [0.0, 15.0], "dim": ["x", "y"]},
...     attrs={"case_name": "tiny", "converged": True, "note": None})
>>> scratch = tempfile.TemporaryDirectory()
>>> [p.name for p in write_outputs(ds, scratch.name, ["netcdf", "vtk"])]
['results.nc', 'results_0000.vtu', 'results_0001.vtu', 'results.pvd']
>>> back = read_results(scratch.name)
>>> back.attrs["converged"], "note" in back.attrs
(1, False)
>>> float(back["mean"].sel(time=15.0).max())
35.0
>>> scratch.cleanup()
"""

from __future__ import annotations

import contextlib
import json
import os
import secrets
import xml.etree.ElementTree as ET
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import h5py
import meshio
import numpy as np
import xarray as xr

from sssph.errors import SssphError

__all__ = [
    "OUTPUT_FORMATS",
    "RESULTS_FILENAME",
    "REQUIRED_VARIABLES",
    "ResultsNotFoundError",
    "ResultsFormatError",
    "OutputError",
    "write_netcdf",
    "read_results",
    "write_vtk",
    "write_outputs",
    "sanitize_attrs",
    "first_order_modes",
    "atomic_path",
    "read_manifest",
    "MANIFEST_FILENAME",
]

#: Output formats understood by :func:`write_outputs` (the case key ``output.formats``).
from sssph.config.case import OUTPUT_FORMATS  # noqa: E402  (one list for the case keys and the writers)
#: Name of the netCDF file in an output directory.
RESULTS_FILENAME = "results.nc"
#: Variables without which a file is not an sssph results file.
REQUIRED_VARIABLES: tuple[str, ...] = ("position", "mean")

_COMPRESSION_MIN_SIZE = 512  # float arrays at least this large are zlib-compressed
_VTK_STATIC_FIELDS = ("conductivity_mean", "conductivity_std")
_VTK_OPTIONAL_FIELDS = ("exceedance", "exceedance_lower", "exceedance_upper", "mean_stderr",
                        "std_stderr")


class ResultsNotFoundError(SssphError, FileNotFoundError):
    """No results file where one was expected."""


class ResultsFormatError(SssphError, ValueError):
    """A file or dataset does not have the layout of sssph results."""


class OutputError(SssphError, ValueError):
    """An output request cannot be honoured (unknown format, unstorable attribute)."""


# --------------------------------------------------------------------------- helpers
@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path beside `path`; rename it onto `path` on success.

    The temporary file is created empty (permissions from the umask, as for a normal
    file) in the directory of `path`, so the final :func:`os.replace` is an atomic
    rename on POSIX and Windows. The caller writes the whole file to the yielded path.
    If the body raises, the temporary file is removed, any existing file at `path` is
    left untouched and the exception propagates.

    Parameters
    ----------
    path : path-like
        Final location of the file. Its directory must exist.

    Yields
    ------
    pathlib.Path
        Temporary path ``.{name}.{random}.tmp`` in the same directory.

    Examples
    --------
    >>> import tempfile
    >>> scratch = tempfile.TemporaryDirectory()
    >>> target = Path(scratch.name) / "note.txt"
    >>> with atomic_path(target) as tmp:
    ...     _ = tmp.write_text("done")
    >>> target.read_text(), [p.name for p in target.parent.iterdir()]
    ('done', ['note.txt'])
    >>> scratch.cleanup()
    """
    target = Path(path)
    tmp = _create_temporary(target)
    try:
        yield tmp
        _fsync(tmp)
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


def _create_temporary(target: Path) -> Path:
    """Create an empty, uniquely named file beside `target` and return its path."""
    for _ in range(100):
        tmp = target.with_name(f".{target.name}.{secrets.token_hex(6)}.tmp")
        try:
            fd = os.open(tmp, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o666)
        except FileExistsError:
            continue
        os.close(fd)
        return tmp
    raise OutputError(f"could not create a temporary file beside {target}")  # pragma: no cover


def _fsync(path: Path) -> None:
    """Flush `path` to disk so that the rename never exposes an empty file."""
    with open(path, "rb") as handle:
        os.fsync(handle.fileno())


def _scalar_attr(value: Any) -> Any:
    """netCDF form of one scalar attribute value, or raise TypeError."""
    if isinstance(value, (bool, np.bool_)):
        return int(value)
    if isinstance(value, (str, bytes)):
        return value
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value)
    if isinstance(value, np.str_):  # pragma: no cover - np.str_ is a str subclass
        return str(value)
    raise TypeError(type(value).__name__)


def sanitize_attrs(attrs: Mapping[Any, Any], where: str = "dataset") -> dict[str, Any]:
    """Attributes in a form that netCDF-4 can store.

    ``None`` values are dropped, booleans become ``0``/``1`` (netCDF has no boolean
    type), NumPy scalars become Python numbers, and flat lists, tuples or 1-D arrays of
    numbers (or of strings) become 1-D arrays (lists). Anything else -- a dict, a
    nested list, an arbitrary object -- is rejected.

    Parameters
    ----------
    attrs : mapping
        Attribute names (str) to values.
    where : str
        What the attributes belong to, for the error message.

    Returns
    -------
    dict
        A new dictionary; `attrs` is not modified.

    Raises
    ------
    OutputError
        If a key is not a string or a value cannot be stored as a netCDF attribute.

    Examples
    --------
    >>> sanitize_attrs({"a": True, "b": None, "c": np.float32(0.5), "d": (1, 2)})
    {'a': 1, 'c': 0.5, 'd': array([1, 2])}
    >>> sanitize_attrs({"bad": {"x": 1}})  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    sssph.output.io.OutputError: dataset attribute 'bad' has a value of type dict ...
    """
    allowed = "str, int, float or bool, or a flat list of numbers or strings"
    clean: dict[str, Any] = {}
    for key, value in attrs.items():
        if not isinstance(key, str):
            raise OutputError(f"{where} attribute name {key!r} is not a string")
        if value is None:
            continue
        try:
            if isinstance(value, (list, tuple, np.ndarray)):
                clean[key] = _sequence_attr(value)
            else:
                clean[key] = _scalar_attr(value)
        except TypeError:
            shown = repr(value)
            if len(shown) > 60:
                shown = shown[:57] + "..."
            raise OutputError(
                f"{where} attribute {key!r} has a value of type {type(value).__name__} "
                f"({shown}); netCDF attributes must be {allowed}"
            ) from None
    return clean


def _sequence_attr(value: list[Any] | tuple[Any, ...] | np.ndarray) -> Any:
    """netCDF form of a flat sequence attribute, or raise TypeError."""
    if isinstance(value, np.ndarray):
        if value.ndim != 1:
            raise TypeError("ndarray")
        items = value.tolist()
    else:
        items = list(value)
    if items and all(isinstance(v, str) for v in items):
        return [str(v) for v in items]
    scalars = []
    for item in items:
        if isinstance(item, (list, tuple, dict, np.ndarray, str, bytes)) or item is None:
            raise TypeError(type(item).__name__)
        scalars.append(_scalar_attr(item))
    array = np.asarray(scalars)
    if array.ndim != 1 or array.dtype.kind not in "iuf":
        raise TypeError("sequence")
    return array


def first_order_modes(ds: xr.Dataset) -> list[tuple[int, int]]:
    """The first-order chaos modes of a results dataset, in mode order.

    A mode is first order when its degree (``mode_degree``, or the row sum of
    ``multi_index``) is 1; its coefficient is the linear response to one KL variable
    ξ_m. Returns ``(position, m)`` pairs: the mode's position along ``mode`` and the
    ``kl`` coordinate value m of its variable (numbered 1.. when ``multi_index`` is
    absent).

    Parameters
    ----------
    ds : xarray.Dataset
        Results dataset.

    Returns
    -------
    list of (int, int)
        Empty for a deterministic dataset (one mode).

    Examples
    --------
    >>> ds = xr.Dataset({"multi_index": (("mode", "kl"), [[0, 0], [1, 0], [0, 1], [2, 0]]),
    ...                  "mode_degree": ("mode", [0, 1, 1, 2])}, coords={"kl": [1, 2]})
    >>> first_order_modes(ds)
    [(1, 1), (2, 2)]
    """
    if "mode_degree" in ds:
        degree = np.asarray(ds["mode_degree"].values)
    elif "multi_index" in ds:
        degree = np.asarray(ds["multi_index"].transpose("mode", "kl").values).sum(axis=1)
    else:
        return []
    positions = [int(p) for p in np.flatnonzero(degree == 1)]
    if "multi_index" in ds and ds.sizes.get("kl", 0) > 0:
        multi = np.asarray(ds["multi_index"].transpose("mode", "kl").values)
        kl_values = (
            np.asarray(ds["kl"].values) if "kl" in ds.coords else np.arange(1, multi.shape[1] + 1)
        )
        return [(p, int(kl_values[int(np.argmax(multi[p]))])) for p in positions]
    return [(p, j + 1) for j, p in enumerate(positions)]


# --------------------------------------------------------------------------- netCDF
def _netcdf_ready(ds: xr.Dataset, complevel: int) -> tuple[xr.Dataset, dict[str, dict[str, Any]]]:
    """A shallow copy of `ds` with storable attributes, and its encoding."""
    out = ds.copy(deep=False)
    out.attrs = sanitize_attrs(ds.attrs, "global")
    encoding: dict[str, dict[str, Any]] = {}
    for name in list(out.variables):
        var = out.variables[name]
        var.attrs = sanitize_attrs(ds.variables[name].attrs, f"variable {str(name)!r}")
        var.encoding = {}
        enc: dict[str, Any] = {}
        if name in out.coords:
            enc["_FillValue"] = None
        if var.dtype.kind == "f" and var.size >= _COMPRESSION_MIN_SIZE and complevel > 0:
            enc.update(zlib=True, complevel=complevel, shuffle=True)
        encoding[str(name)] = enc
    return out, encoding


def write_netcdf(ds: xr.Dataset, path: str | os.PathLike[str], *, complevel: int = 4) -> Path:
    """Write a results dataset to a netCDF-4 (HDF5) file, atomically.

    The file is written with ``engine="h5netcdf"`` and is readable by
    :func:`xarray.open_dataset` and by :mod:`h5py`. Floating-point arrays of at least
    512 values are compressed losslessly (zlib with byte shuffle). Attributes are
    sanitised by :func:`sanitize_attrs` (booleans to 0/1, ``None`` dropped); `ds`
    itself is not modified.

    Parameters
    ----------
    ds : xarray.Dataset
        Results dataset.
    path : path-like
        Target file, conventionally ``results.nc``. Missing parent directories are
        created.
    complevel : int
        zlib level 0 (no compression) to 9.

    Returns
    -------
    pathlib.Path
        `path`.

    Raises
    ------
    OutputError
        If an attribute cannot be stored or `path` is a directory. Nothing is written.

    Examples
    --------
    >>> import tempfile
    >>> ds = xr.Dataset({"mean": (("time", "particle"), np.zeros((2, 3)))},
    ...                 coords={"time": [0.0, 1.0]}, attrs={"stochastic": False})
    >>> scratch = tempfile.TemporaryDirectory()
    >>> path = write_netcdf(ds, Path(scratch.name) / "results.nc")
    >>> with h5py.File(path) as f:
    ...     int(f.attrs["stochastic"][0]), f["mean"].shape
    (0, (2, 3))
    >>> scratch.cleanup()
    """
    if not 0 <= complevel <= 9:
        raise OutputError(f"complevel must be between 0 and 9, not {complevel}")
    target = Path(path)
    if target.is_dir():
        raise OutputError(f"{target} is a directory; pass a file path such as {target / RESULTS_FILENAME}")
    prepared, encoding = _netcdf_ready(ds, complevel)
    target.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(target) as tmp:
        prepared.to_netcdf(tmp, engine="h5netcdf", encoding=encoding)
    return target


def read_results(path: str | os.PathLike[str]) -> xr.Dataset:
    """Read a results file into memory.

    Parameters
    ----------
    path : path-like
        A ``results.nc`` file written by :func:`write_netcdf`, or an output directory
        that contains one.

    Returns
    -------
    xarray.Dataset
        Fully loaded; the file is closed on return, so it may be overwritten or
        removed afterwards. Scalar attributes are Python str, int or float;
        booleans come back as 0/1.

    Raises
    ------
    ResultsNotFoundError
        (a :class:`FileNotFoundError`) if there is no such file, or the directory has
        no ``results.nc``.
    ResultsFormatError
        (a :class:`ValueError`) if the file is not netCDF-4/HDF5, cannot be decoded,
        or lacks the variables of sssph results.

    Examples
    --------
    >>> read_results("/nonexistent/run")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    sssph.output.io.ResultsNotFoundError: results path /nonexistent/run does not exist: ...
    """
    given = Path(path)
    expected = f"expected a {RESULTS_FILENAME} file written by sssph, or the output directory that holds it"
    if given.is_dir():
        file = given / RESULTS_FILENAME
        if not file.is_file():
            raise ResultsNotFoundError(f"directory {given} has no {RESULTS_FILENAME}: {expected}")
    elif given.exists():
        file = given
    else:
        raise ResultsNotFoundError(f"results path {given} does not exist: {expected}")
    if not h5py.is_hdf5(file):
        raise ResultsFormatError(
            f"{file} is not a netCDF-4/HDF5 file (no HDF5 signature): {expected}"
        )
    try:
        with xr.open_dataset(file, engine="h5netcdf", decode_timedelta=False) as opened:
            ds = opened.load()
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ResultsFormatError(f"{file} could not be read as netCDF-4 ({exc}): {expected}") from exc
    missing = [name for name in REQUIRED_VARIABLES if name not in ds.variables]
    if missing:
        raise ResultsFormatError(
            f"{file} is netCDF but not sssph results: it lacks {', '.join(missing)} "
            f"(expected at least {', '.join(REQUIRED_VARIABLES)} over dims time, particle, dim)"
        )
    ds.attrs = _python_scalars(ds.attrs)
    for var in ds.variables.values():
        var.attrs = _python_scalars(var.attrs)
    return ds


def _python_scalars(attrs: Mapping[Any, Any]) -> dict[Any, Any]:
    """Attributes with NumPy scalars (as h5netcdf returns them) turned into Python ones."""
    return {k: v.item() if isinstance(v, np.generic) else v for k, v in attrs.items()}


# --------------------------------------------------------------------------- VTK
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
            for j, kl in enumerate(labels):
                data[f"{name}_{int(kl)}"] = _particle_values(da.isel(kl=j))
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
    :func:`first_order_modes`), ``conductivity_mean``, ``conductivity_std``,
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


# --------------------------------------------------------------------------- directory
#: Hidden file listing the files of the complete result set in a directory.
MANIFEST_FILENAME = ".sssph-manifest.json"
_STAGING_PREFIX = ".sssph-staging-"


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _remove_stale_staging(out_dir: Path) -> None:
    """Remove staging folders left by runs that were killed while writing."""
    import shutil

    for entry in out_dir.glob(f"{_STAGING_PREFIX}*"):
        try:
            pid = int(entry.name[len(_STAGING_PREFIX):].split("-")[0])
        except ValueError:
            continue
        if entry.is_dir() and (pid == os.getpid() or not _pid_alive(pid)):
            shutil.rmtree(entry, ignore_errors=True)
    # temporaries of the two files written in place (a killed atomic_path leaves them)
    for name in (MANIFEST_FILENAME, RESULTS_FILENAME, "checkpoint.npz"):
        for tmp in out_dir.glob(f".{name}.*.tmp"):
            with contextlib.suppress(OSError):
                tmp.unlink()


def read_manifest(directory: str | os.PathLike[str]) -> list[str]:
    """Relative paths of the files sssph wrote in `directory` ([] if none): the complete
    result set, or, while a write is being committed, every file it may have left."""
    path = Path(directory) / MANIFEST_FILENAME
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        return [str(f) for f in data.get("files", [])]
    except (OSError, ValueError, AttributeError):
        return []


def _write_manifest(out_dir: Path, files: Sequence[str], complete: bool) -> None:
    with atomic_path(out_dir / MANIFEST_FILENAME) as tmp:
        tmp.write_text(json.dumps({"complete": complete, "files": list(files)}, indent=1),
                       encoding="utf-8")


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def write_outputs(
    ds: xr.Dataset, directory: str | os.PathLike[str], formats: Sequence[str]
) -> list[Path]:
    """Write the requested output formats into an output directory, all or nothing.

    ============  =========================================================
    ``netcdf``    ``{directory}/results.nc`` (:func:`write_netcdf`)
    ``vtk``       ``{directory}/vtk/results_*.vtu`` and ``results.pvd``
                  (:func:`write_vtk`)
    ``png``       ``{directory}/figures/*.png``
                  (:func:`sssph.output.figures.write_figures`; matplotlib is imported only then)
    ============  =========================================================

    The files are first written into a hidden staging folder inside `directory`;
    only when all of them are complete is the set moved into place: the previous
    ``results.nc`` and manifest are removed first, the new files renamed in, files of
    the previous set that the new one lacks (listed in ``.sssph-manifest.json``, never
    other files) removed, and the new manifest and ``results.nc`` renamed in last.
    So at any moment — even if the process is killed — the directory holds either the
    previous complete results or, for the instant of the swap, none (no
    ``results.nc``), never a mixture under a ``results.nc``. Staging folders of
    killed runs are removed by the next write.

    Parameters
    ----------
    ds : xarray.Dataset
        Results dataset.
    directory : path-like
        Output directory; created with its parents if missing.
    formats : sequence of str
        Any of :data:`OUTPUT_FORMATS`; repeats are ignored, a single string is
        accepted.

    Returns
    -------
    list of pathlib.Path
        Every file written, netCDF first, then VTK, then PNG.

    Raises
    ------
    OutputError
        For an unknown format (before anything is written).
    """
    import shutil

    requested = [formats] if isinstance(formats, str) else list(formats)
    unknown = [f for f in requested if f not in OUTPUT_FORMATS]
    if unknown:
        raise OutputError(
            f"unknown output format(s) {', '.join(map(repr, unknown))}; "
            f"valid formats are {', '.join(OUTPUT_FORMATS)}"
        )
    out_dir = Path(directory)
    out_dir.mkdir(parents=True, exist_ok=True)
    _remove_stale_staging(out_dir)
    stage = out_dir / f"{_STAGING_PREFIX}{os.getpid()}-{secrets.token_hex(4)}"
    stage.mkdir()
    try:
        staged: list[Path] = []
        if "netcdf" in requested:
            staged.append(write_netcdf(ds, stage / RESULTS_FILENAME))
        if "vtk" in requested:
            staged.extend(write_vtk(ds, stage / "vtk"))
        if "png" in requested:
            from sssph.output.figures import write_figures  # lazy: keeps matplotlib out of io imports

            staged.extend(write_figures(ds, stage / "figures"))
        rel = [p.relative_to(stage).as_posix() for p in staged]
        _check_targets(out_dir, rel)
    except BaseException:
        shutil.rmtree(stage, ignore_errors=True)
        raise
    # commit: remove the old marker, record every file that may be present, move the
    # new files in, drop the old set's leftovers, then the manifest and the marker
    # (results.nc) last. If this fails half-way, the complete new set stays in the
    # staging folder and the error says where.
    try:
        old = read_manifest(out_dir)
        marker = out_dir / RESULTS_FILENAME
        if marker.exists() and not marker.is_dir():
            marker.unlink()
        _write_manifest(out_dir, sorted(set(old) | set(rel)), complete=False)
        _fsync_dir(out_dir)
        last = RESULTS_FILENAME if RESULTS_FILENAME in rel else None
        for name in rel:
            if name != last:
                target = out_dir / name
                target.parent.mkdir(parents=True, exist_ok=True)
                os.replace(stage / name, target)
        for sub in {Path(name).parent for name in rel}:
            _fsync_dir(out_dir / sub)
        root = out_dir.resolve()
        for name in set(old) - set(rel):
            stale = out_dir / name
            if (stale.is_file() and not stale.is_symlink()
                    and stale.resolve().is_relative_to(root)):
                stale.unlink()
        _write_manifest(out_dir, rel, complete=True)
        if last is not None:
            os.replace(stage / last, out_dir / last)
        _fsync_dir(out_dir)
    except OSError as err:
        raise OutputError(f"could not move the results into {out_dir} ({err}); the "
                          f"complete new results are kept in {stage}") from None
    shutil.rmtree(stage, ignore_errors=True)
    return [out_dir / name for name in rel]


def _check_targets(out_dir: Path, rel: Sequence[str]) -> None:
    """Refuse, before anything is replaced, a commit that could not complete: a
    directory where a file goes, a file where a directory goes, or no write access."""
    for name in rel:
        target = out_dir / name
        if target.is_dir():
            raise OutputError(f"{target} is a directory; sssph writes a file there (move "
                              f"it away or choose another --out)")
        parent = target.parent
        while parent != out_dir and not parent.exists():
            parent = parent.parent
        if not parent.is_dir():
            raise OutputError(f"{parent} is a file; sssph needs a directory there (move "
                              f"it away or choose another --out)")
        if not os.access(parent, os.W_OK | os.X_OK):
            raise OutputError(f"{parent} is not writable")

