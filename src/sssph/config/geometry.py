"""The domain's shape from the case's ``[domain]`` keys, and a mesh file's boundary.

:func:`domain_shape` builds the :class:`~sssph.sph.shapes.Shape` once per set of keys;
:func:`read_mesh_boundary` reads a 2-D mesh with meshio and keeps its boundary line
elements that carry a physical name (gmsh's ``gmsh:physical`` cell data and
``field_data``). Geometry errors are :class:`~sssph.errors.CaseError` naming the key.
"""

from __future__ import annotations

import functools
import os
from typing import TYPE_CHECKING, Any, Mapping, Sequence

import numpy as np

from sssph.errors import CaseError

if TYPE_CHECKING:     # the shapes load numba: imported where a shape is built
    from sssph.sph.shapes import Shape

__all__ = ["domain_shape", "read_mesh_boundary", "SHAPE_KEYS"]

#: The ``[domain]`` keys of each shape (beyond resolution, smoothing_ratio, kernel).
SHAPE_KEYS: dict[str, tuple[str, ...]] = {
    "rectangle": ("size",),
    "disk": ("radius", "center"),
    "annulus": ("radius", "inner_radius", "center"),
    "polygon": ("vertices", "holes"),
    "mesh": ("file",),
}


@functools.lru_cache(maxsize=32)
def _mesh_cached(path: str, mtime: float, size: int) -> "Shape":
    import meshio

    from sssph.sph.shapes import from_segments

    try:
        mesh = meshio.read(path)
    except Exception as err:                      # meshio raises many kinds
        raise CaseError("domain.file", f"{path!r} cannot be read as a mesh: "
                        f"{str(err).splitlines()[0] if str(err) else type(err).__name__}"
                        ) from None
    pts = np.asarray(mesh.points, np.float64)
    if pts.ndim != 2 or pts.shape[1] < 2:
        raise CaseError("domain.file", f"{path!r} has no 2-D points")
    if pts.shape[1] > 2:
        if np.ptp(pts[:, 2]) > 1e-12 * max(float(np.ptp(pts[:, :2])), 1e-300):
            raise CaseError("domain.file", f"{path!r} is not a 2-D mesh: its points span "
                            f"z from {pts[:, 2].min():g} to {pts[:, 2].max():g}")
        pts = pts[:, :2]
    names_of: dict[int, str] = {}
    for name, data in (mesh.field_data or {}).items():
        arr = np.asarray(data).ravel()
        if arr.size >= 2 and int(arr[1]) == 1:    # (tag, dimension): a curve group
            names_of[int(arr[0])] = str(name)
    tags = mesh.cell_data.get("gmsh:physical")
    lines, line_names = [], []
    if tags is not None:
        for block, tag in zip(mesh.cells, tags):
            if block.type != "line":
                continue
            for cell, t in zip(np.asarray(block.data), np.asarray(tag)):
                if int(t) in names_of:
                    lines.append(cell[:2])
                    line_names.append(names_of[int(t)])
    if not lines:
        raise CaseError("domain.file", f"{path!r} has no named boundary: give its boundary "
                        "curves physical names (gmsh: Physical Curve(\"hot\") = {...};)")
    return from_segments(pts, np.asarray(lines, np.int64), line_names)


def read_mesh_boundary(path: str) -> "Shape":
    """The shape bounded by the named boundary lines of the mesh file ``path`` (read
    again when the file changes: keyed by its modification time and size)."""
    if not os.path.isfile(path):
        raise CaseError("domain.file", f"{path!r} does not exist")
    st = os.stat(path)
    return _mesh_cached(os.path.abspath(path), st.st_mtime, st.st_size)


def _holes(holes: Sequence[Any]) -> list[Mapping[str, Any]]:
    out: list[Mapping[str, Any]] = []
    for h in holes:
        d = {k: getattr(h, k) for k in ("center", "radius", "vertices")
             if getattr(h, k, None) is not None}
        out.append(d)
    return out


def domain_shape(shape: str, size: tuple[float, float], radius: float | None,
                 inner_radius: float | None, center: tuple[float, float] | None,
                 vertices: tuple[tuple[float, float], ...] | None, holes: tuple[Any, ...],
                 file: str | None) -> "Shape":
    """The :class:`~sssph.sph.shapes.Shape` of the ``[domain]`` keys (each shape takes
    its own, :data:`SHAPE_KEYS`; the validation has checked that the required ones are
    given); built once per set of keys, a mesh once per state of its file."""
    if shape == "mesh":
        assert file is not None
        return read_mesh_boundary(file)
    return _analytic_shape(shape, size, radius, inner_radius, center, vertices, holes)


@functools.lru_cache(maxsize=64)
def _analytic_shape(shape: str, size: tuple[float, float], radius: float | None,
                    inner_radius: float | None, center: tuple[float, float] | None,
                    vertices: tuple[tuple[float, float], ...] | None,
                    holes: tuple[Any, ...]) -> "Shape":
    from sssph.sph.shapes import annulus, disk, polygon, rectangle

    if shape == "rectangle":
        return rectangle(size)
    if shape == "disk":
        assert radius is not None
        return disk(radius, center)
    if shape == "annulus":
        assert radius is not None and inner_radius is not None
        return annulus(radius, inner_radius, center)
    if shape == "polygon":
        assert vertices is not None
        return polygon(vertices, _holes(holes))
    raise CaseError("domain.shape", f"unknown shape {shape!r}")  # pragma: no cover
