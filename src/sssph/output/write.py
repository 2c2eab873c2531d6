"""Writing the results of a run: the requested formats into an output directory.

:func:`write_outputs` writes netCDF (:mod:`sssph.output.netcdf`), VTK
(:mod:`sssph.output.vtk`) and PNG figures (:mod:`sssph.output.figures`, imported only
when ``"png"`` is asked for, so that matplotlib is loaded only then) into a staging
folder and commits the complete set into the directory all or nothing
(:mod:`sssph.output.files`).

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
>>> from sssph.output.netcdf import read_results
>>> back = read_results(scratch.name)
>>> back.attrs["converged"], "note" in back.attrs
(1, False)
>>> float(back["mean"].sel(time=15.0).max())
35.0
>>> scratch.cleanup()
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Sequence
from pathlib import Path

import xarray as xr

from sssph.config import OUTPUT_FORMATS
from sssph.output.files import OutputError, check_targets, commit_staged, open_staging
from sssph.output.netcdf import RESULTS_FILENAME, write_netcdf
from sssph.output.vtk import write_vtk

__all__ = ["OUTPUT_FORMATS", "write_outputs"]

#: Files written into an output directory in place, not through its staging folder: their
#: temporaries, left by a killed write, are removed by the next :func:`write_outputs`.
_IN_PLACE = (RESULTS_FILENAME, "checkpoint.npz")


def write_outputs(
    ds: xr.Dataset, directory: str | os.PathLike[str], formats: Sequence[str]
) -> list[Path]:
    """Write the requested output formats into an output directory, all or nothing.

    ============  =========================================================
    ``netcdf``    ``{directory}/results.nc`` (:func:`~sssph.output.netcdf.write_netcdf`)
    ``vtk``       ``{directory}/vtk/results_*.vtu`` and ``results.pvd``
                  (:func:`~sssph.output.vtk.write_vtk`)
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
    requested = [formats] if isinstance(formats, str) else list(formats)
    unknown = [f for f in requested if f not in OUTPUT_FORMATS]
    if unknown:
        raise OutputError(
            f"unknown output format(s) {', '.join(map(repr, unknown))}; "
            f"valid formats are {', '.join(OUTPUT_FORMATS)}"
        )
    out_dir = Path(directory)
    out_dir.mkdir(parents=True, exist_ok=True)
    stage = open_staging(out_dir, in_place=_IN_PLACE)
    try:
        staged: list[Path] = []
        if "netcdf" in requested:
            staged.append(write_netcdf(ds, stage / RESULTS_FILENAME))
        if "vtk" in requested:
            staged.extend(write_vtk(ds, stage / "vtk"))
        if "png" in requested:
            from sssph.output.figures import write_figures  # lazy: matplotlib only for png

            staged.extend(write_figures(ds, stage / "figures"))
        rel = [p.relative_to(stage).as_posix() for p in staged]
        check_targets(out_dir, rel)
    except BaseException:
        shutil.rmtree(stage, ignore_errors=True)
        raise
    return commit_staged(out_dir, stage, rel, last=RESULTS_FILENAME)
