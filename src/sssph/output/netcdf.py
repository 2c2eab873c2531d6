"""netCDF-4 (HDF5) results files: ``results.nc`` written and read back.

The input of :func:`write_netcdf` is the results :class:`xarray.Dataset` whose layout
is the public contract of :mod:`sssph.output.dataset`: dims ``time``, ``particle``,
``dim``, ``mode`` and ``kl``; per-particle fields such as ``mean(time, particle)``
[degC] and ``coefficients(time, particle, mode)`` [degC]; optional Sobol indices and
exceedance probabilities. Attributes are made storable by :func:`sanitize_attrs`
(netCDF has no boolean or ``None``); the file is written atomically
(:func:`sssph.output.files.atomic_path`). :func:`read_results` reads it back into
memory and checks that it is an sssph results file. This module does not import
matplotlib.

Examples
--------
>>> import tempfile
>>> ds = xr.Dataset(
...     {"position": (("particle", "dim"), [[0.0, 0.0], [1e-3, 0.0], [0.0, 1e-3]]),
...      "mean": (("time", "particle"), [[20.0, 20.0, 20.0], [25.0, 30.0, 35.0]])},
...     coords={"time": [0.0, 15.0], "dim": ["x", "y"]},
...     attrs={"case_name": "tiny", "converged": True, "note": None})
>>> scratch = tempfile.TemporaryDirectory()
>>> back = read_results(write_netcdf(ds, Path(scratch.name) / RESULTS_FILENAME))
>>> back.attrs["converged"], "note" in back.attrs
(1, False)
>>> float(back["mean"].sel(time=15.0).max())
35.0
>>> scratch.cleanup()
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import xarray as xr

from sssph.errors import SssphError
from sssph.output.files import OutputError, atomic_path

__all__ = [
    "RESULTS_FILENAME",
    "REQUIRED_VARIABLES",
    "ResultsNotFoundError",
    "ResultsFormatError",
    "write_netcdf",
    "read_results",
    "sanitize_attrs",
]

#: Name of the netCDF file in an output directory.
RESULTS_FILENAME = "results.nc"
#: Variables without which a file is not an sssph results file.
REQUIRED_VARIABLES: tuple[str, ...] = ("position", "mean")

_COMPRESSION_MIN_SIZE = 512  # float arrays at least this large are zlib-compressed


class ResultsNotFoundError(SssphError, FileNotFoundError):
    """No results file where one was expected."""


class ResultsFormatError(SssphError, ValueError):
    """A file or dataset does not have the layout of sssph results."""


# --------------------------------------------------------------------------- attributes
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
    sssph.output.files.OutputError: dataset attribute 'bad' has a value of type dict ...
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
    sssph.output.netcdf.ResultsNotFoundError: results path /nonexistent/run does not exist: ...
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
