"""Spatial fields given as files: ``material.conductivity_field``.

A field file is a text table of points and values, one point per line: ``x y value``
(2-D) or ``x y z value`` (3-D), separated by commas (a ``.csv`` file) or by blanks; lines
that start with ``#`` are comments, and a first line that is not numbers is a header.
:func:`read_point_values` reads it once per version of the file; errors are
:class:`~sssph.errors.CaseError` naming the key.
"""

from __future__ import annotations

import functools
import os

import numpy as np
from numpy.typing import NDArray

from sssph.errors import CaseError

__all__ = ["read_point_values"]


@functools.lru_cache(maxsize=16)
def _read_cached(path: str, mtime: float, size: int, dim: int, key: str
                 ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    sep = "," if path.lower().endswith(".csv") else None
    rows: list[list[float]] = []
    header = False
    try:
        with open(path, encoding="utf-8") as fh:
            for n, line in enumerate(fh, 1):
                text = line.strip()
                if not text or text.startswith("#"):
                    continue
                parts = [p for p in (text.split(sep) if sep else text.split()) if p.strip()]
                try:
                    rows.append([float(p) for p in parts])
                except ValueError:
                    if rows or header:
                        raise CaseError(key, f"{path!r} line {n}: expected numbers, got "
                                        f"{text[:60]!r}") from None
                    header = True                    # a header line
                    continue
                if len(rows[-1]) != dim + 1:
                    raise CaseError(key, f"{path!r} line {n}: expected {dim + 1} columns "
                                    f"({'x, y, z' if dim == 3 else 'x, y'}, value) on a "
                                    f"{dim}-D domain, got {len(rows[-1])}")
    except UnicodeDecodeError as err:
        raise CaseError(key, f"{path!r} is not a UTF-8 text file ({err.reason})") from None
    except OSError as err:
        raise CaseError(key, f"{path!r} cannot be read: {err.strerror or err}") from None
    if not rows:
        raise CaseError(key, f"{path!r} holds no points")
    table = np.array(rows, np.float64)
    if not np.isfinite(table).all():
        raise CaseError(key, f"{path!r} holds a value that is not a finite number")
    points = np.ascontiguousarray(table[:, :dim])
    values = np.ascontiguousarray(table[:, dim])
    if np.unique(points, axis=0).shape[0] != points.shape[0]:
        raise CaseError(key, f"{path!r} gives a point twice")
    points.setflags(write=False)
    values.setflags(write=False)
    return points, values


def read_point_values(path: str, dim: int, key: str
                      ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The points (n, dim) [m] and values (n,) of the field file ``path`` (module
    docstring), read again when the file changes.

    Raises
    ------
    CaseError
        On ``key`` when the file is missing or unreadable, a line is not ``dim + 1``
        numbers, a value is not finite, or a point is given twice.
    """
    try:
        st = os.stat(path)
    except OSError as err:
        raise CaseError(key, f"{path!r} cannot be read: {err.strerror or err}") from None
    if not os.path.isfile(path):
        raise CaseError(key, f"{path!r} is not a file")
    return _read_cached(os.path.abspath(path), st.st_mtime, st.st_size, int(dim), key)
