"""Figures of a results dataset: fields, the table of frames, std and Sobol maps, the
quantile map and the probes.

Per-particle fields are drawn on a Delaunay triangulation of the particle positions
with Gouraud shading (values interpolated linearly between particles); triangles
whose longest edge exceeds ``max_edge_ratio`` times the median edge length are
masked, so that a non-convex cloud (an annulus, an L shape) is not bridged across its
gaps. Axes are in millimetres with equal aspect, labelled after the dataset's ``dim``
coordinate (x and y by default), and end at the part's boundary (its outline; on a
plane of a 3-D part, its faces).

Panels are laid out from the part's aspect ratio (:data:`SLENDER`): a table for a
compact part, full-width panels stacked one above the other for a wide one, full-height
panels side by side for a tall one; tick values are chosen so that no label runs into
a neighbouring panel. The table of frames shows the first-order modes of the inputs with
the largest total Sobol index (:func:`frame_modes`).

A 3-D dataset (``position`` with three columns) is drawn plane by plane:
:func:`slice_dataset` gives the plane ``axis = value`` as a 2-D dataset, and
:func:`write_figures` draws its maps on the mid-plane z = 0, adding
:func:`plot_std_slices` (the planes x = 0, y = 0 and z = 0).

The figures read the dataset only (``results.nc``): ``sssph plot`` redraws them.

Only matplotlib's object API is used (:class:`matplotlib.figure.Figure`, no
``pyplot``), so figures can be drawn headless and from several threads; PNGs are
written atomically through :func:`sssph.output.files.atomic_path`. This module writes no
netCDF or VTK.

Examples
--------
>>> import numpy as np, xarray as xr
>>> x, y = np.meshgrid(np.linspace(-0.05, 0.05, 6), np.linspace(-0.05, 0.05, 5))
>>> pos = np.column_stack([x.ravel(), y.ravel()])
>>> ds = xr.Dataset({"position": (("particle", "dim"), pos),
...                  "mean": (("time", "particle"), [20 + 100 * pos[:, 0], 20 + 200 * pos[:, 0]],
...                           {"units": "degC", "long_name": "mean temperature"})},
...                 coords={"time": [15.0, 30.0]})
>>> fig = plot_field(ds, "mean", time=30.0)
>>> [ax.get_label() for ax in fig.axes], fig.axes[1].get_xlabel()
(['', '<colorbar>'], 'mean temperature [°C]')
"""

from __future__ import annotations

import math
import os
import textwrap
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr
from matplotlib.axes import Axes
from matplotlib.cm import ScalarMappable
from matplotlib.colors import Normalize
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator
from matplotlib.path import Path as MplPath
from matplotlib.tri import Triangulation

from sssph.output.layers import coordinate_layers
from sssph.output.files import atomic_path
from sssph.output.modes import basis_of, multi_index_of, variable_modes, variable_names

__all__ = [
    "particle_triangulation",
    "slice_dataset",
    "plot_field",
    "plot_frames",
    "frame_modes",
    "FrameMode",
    "input_label",
    "plot_quantile_map",
    "quantile_label",
    "quantile_styles",
    "plot_std_sobol",
    "plot_input_sobol",
    "plot_exceedance",
    "plot_std_slices",
    "plot_probe",
    "probe_figure_names",
    "write_figures",
    "DPI",
    "SLENDER",
]

#: Resolution of the PNG files written by :func:`write_figures`.
DPI = 120
_MM = 1e3  # metres to millimetres
_UNITS = {"degC": "°C", "deg_C": "°C", "celsius": "°C", "1": "", "": "", "m^2": "m²", "m2": "m²"}
_DIVERGING = "RdBu_r"


@dataclass(frozen=True)
class _Style:
    """How a variable is coloured: colormap and the rule for its colour limits.

    limits : "auto" (data range), "zero" (0 to max), "symmetric" (-max|v| to max|v|)
    or "unit" (0 to 1, for probabilities and Sobol indices).
    """

    cmap: str
    limits: str


_STYLES = {
    "mean": _Style("inferno", "auto"),
    "std": _Style("viridis", "zero"),
    "coefficients": _Style(_DIVERGING, "symmetric"),
    "kl_terms": _Style(_DIVERGING, "symmetric"),
    "conductivity_mean": _Style("cividis", "auto"),
    "conductivity_std": _Style("viridis", "zero"),
    "sobol_first": _Style("magma", "unit"),
    "sobol_total": _Style("magma", "unit"),
    "exceedance": _Style("cividis", "unit"),
    "mean_stderr": _Style("viridis", "zero"),
    "std_stderr": _Style("viridis", "zero"),
}


# --------------------------------------------------------------------------- helpers
def _unit(units: Any) -> str:
    text = "" if units is None else str(units)
    return _UNITS.get(text, text)


def _bracket(units: Any) -> str:
    text = _unit(units)
    return f" [{text}]" if text else ""


def _style(name: Any) -> _Style:
    return _STYLES.get(str(name), _Style("viridis", "auto"))


def _times(ds: xr.Dataset) -> np.ndarray:
    if "time" not in ds.variables:
        raise ValueError("the dataset has no 'time' coordinate")
    return np.atleast_1d(np.asarray(ds["time"].values, dtype=np.float64))


def _time_index(ds: xr.Dataset, time: int | float | None) -> int:
    """Position along ``time``: None is the last, an int an index, a float a value [s]."""
    times = _times(ds)
    if time is None:
        return len(times) - 1
    if isinstance(time, (int, np.integer)) and not isinstance(time, bool):
        index = int(time)
        if not -len(times) <= index < len(times):
            raise ValueError(
                f"time index {index} is out of range for {len(times)} output times; "
                f"pass a float (e.g. {float(times[-1])!r}) to select a time by value"
            )
        return index % len(times)
    value = float(time)
    scale = max(1.0, float(np.max(np.abs(times))))
    hits = np.flatnonzero(np.isclose(times, value, rtol=0.0, atol=1e-9 * scale))
    if hits.size == 0:
        shown = ", ".join(f"{t:g}" for t in times[:12]) + (" ..." if len(times) > 12 else "")
        raise ValueError(f"no output at t = {value:g} s; output times are {shown}")
    return int(hits[0])


def _positions_mm(ds: xr.Dataset) -> tuple[np.ndarray, np.ndarray]:
    pos = np.asarray(ds["position"].transpose("particle", ...).values, dtype=np.float64)
    if pos.ndim != 2 or pos.shape[1] < 2:
        raise ValueError(f"plots need 2-D positions (particle, dim), not shape {pos.shape}")
    if pos.shape[1] > 2:
        raise ValueError(
            f"the dataset is {pos.shape[1]}-D: draw a plane of it, e.g. "
            "slice_dataset(ds, 'z', 0.0)"
        )
    return pos[:, 0] * _MM, pos[:, 1] * _MM


def _axis_names(ds: xr.Dataset) -> tuple[str, str]:
    """The names of the two plotted axes: the ``dim`` coordinate's, else x and y."""
    if "dim" in ds.coords and ds["dim"].size >= 2:
        names = [str(v) for v in np.asarray(ds["dim"].values)[:2]]
        return names[0], names[1]
    return "x", "y"


def _plane_suffix(ds: xr.Dataset) -> str:
    """``", z = 0 mm"`` for a plane of a 3-D dataset (:func:`slice_dataset`), else ``""``."""
    plane = ds.attrs.get("slice")
    return f", {plane}" if plane else ""


def _columns(ds: xr.Dataset) -> int:
    """Number of columns of ``position`` (2 or 3)."""
    pos = ds["position"]
    return int(pos.shape[1]) if pos.ndim == 2 else 0


def _mm_text(value: float) -> str:
    return f"{float(value) * _MM + 0.0:g}"


def _axis_tolerance(pos: np.ndarray) -> float:
    extent = float(np.max(np.ptp(pos, axis=0))) if pos.size else 0.0
    return 1e-9 * (extent if extent > 0 else 1.0)


def _centre_plane(ds: xr.Dataset, axis: str) -> float:
    """0 when the particle layers along ``axis`` reach it, else the middle of their range."""
    pos = np.asarray(ds["position"].transpose("particle", "dim").values, dtype=np.float64)
    names = _dim_names(ds, pos.shape[1])
    coord = pos[:, names.index(axis)]
    tol = _axis_tolerance(pos)
    low, high = float(coord.min()), float(coord.max())
    return 0.0 if low - tol <= 0.0 <= high + tol else 0.5 * (low + high)


def _dim_names(ds: xr.Dataset, count: int) -> list[str]:
    if "dim" in ds.coords and ds["dim"].size == count:
        return [str(v) for v in np.asarray(ds["dim"].values)]
    return ["x", "y", "z"][:count] if count <= 3 else [f"x{j}" for j in range(count)]


def slice_dataset(ds: xr.Dataset, axis: str = "z", value: float = 0.0) -> xr.Dataset:
    """The plane ``axis = value`` of a 3-D results dataset, as a 2-D dataset.

    The particles of a 3-D set lie on layers along each axis (the unique coordinates,
    to 1e-9 of the cloud's extent). When `value` lies on a layer the plane is that
    layer. Otherwise it lies between two layers and every floating-point variable with
    a ``particle`` dimension is interpolated linearly between the matching particles of
    the two (those at the same in-plane position); when the two layers do not hold the
    same in-plane points, the nearer layer is taken instead. Integer and other
    variables take the nearer layer's values (and its ``particle`` labels).

    Parameters
    ----------
    ds : xarray.Dataset
        Results dataset with ``position(particle, dim)`` [m] of three columns.
    axis : str
        The axis normal to the plane, a name of the ``dim`` coordinate (x, y or z).
    value : float
        The plane's coordinate [m].

    Returns
    -------
    xarray.Dataset
        The plane's particles, in the order of their in-plane position; every
        variable with the ``dim`` dimension (``position``, ``probe_position``) keeps
        the two in-plane columns (``dim`` e.g. ["x", "z"] for a y-plane), the variables
        without a ``particle`` dimension are kept. ``boundary_outline`` (the outline
        of the mid-plane z = 0) is kept, on its first two columns, for a z-plane and
        dropped otherwise. ``attrs["slice"]`` names the plane, e.g. ``"z = 0 mm"``
        (``"z = -2.5 mm (nearest layer to z = 0 mm)"`` after a fall-back);
        ``attrs["extent"]`` [m] is the part's extent along the two in-plane axes,
        ``[low0, high0, low1, high1]``: the faces (the outer particle layers widened
        by half their spacing, and at least the boundary outline along x and y), where
        the figures end the plane's axes.

    Raises
    ------
    ValueError
        For a dataset that is not 3-D, an unknown axis, or a value outside the range
        of the layers.

    Examples
    --------
    >>> import numpy as np, xarray as xr
    >>> c = np.array([-1.5, -0.5, 0.5, 1.5]) * 0.01
    >>> x, y, z = (a.ravel() for a in np.meshgrid(c, c[:3], c, indexing="ij"))
    >>> ds = xr.Dataset({"position": (("particle", "dim"), np.column_stack([x, y, z])),
    ...                  "mean": (("time", "particle"), [20 + 100 * z])},
    ...                 coords={"time": [1.0], "dim": ["x", "y", "z"]})
    >>> plane = slice_dataset(ds, "z", 0.0)
    >>> plane.sizes["particle"], plane["dim"].values.tolist(), plane.attrs["slice"]
    (12, ['x', 'y'], 'z = 0 mm')
    >>> bool(np.allclose(plane["mean"].values, 20.0))
    True
    """
    if "position" not in ds:
        raise ValueError("the dataset has no 'position' variable")
    pos = np.asarray(ds["position"].transpose("particle", "dim").values, dtype=np.float64)
    if pos.ndim != 2 or pos.shape[1] != 3:
        raise ValueError(
            f"slice_dataset needs a 3-D dataset (position with 3 columns), "
            f"not position of shape {pos.shape}"
        )
    names = _dim_names(ds, 3)
    if axis not in names:
        raise ValueError(f"axis must be one of {names}, not {axis!r}")
    k = names.index(axis)
    plane = [j for j in range(3) if j != k]
    tol = _axis_tolerance(pos)
    levels, labels = coordinate_layers(pos[:, k], tol)
    value = float(value)
    if not levels[0] - tol <= value <= levels[-1] + tol:
        raise ValueError(
            f"{axis} = {_mm_text(value)} mm is outside the particle layers, which span "
            f"{axis} = {_mm_text(levels[0])} to {_mm_text(levels[-1])} mm"
        )
    hits = np.flatnonzero(np.abs(levels - value) <= tol)
    far: int | None = None
    weight = 0.0
    if hits.size:
        near = int(hits[0])
    else:
        upper = int(np.searchsorted(levels, value))
        lower = upper - 1
        near, far = (lower, upper) if value - levels[lower] <= levels[upper] - value else (upper, lower)
        weight = float((value - levels[near]) / (levels[far] - levels[near]))
    # in-plane order: the layers of each in-plane axis, then the raw coordinates
    _, first = coordinate_layers(pos[:, plane[0]], tol)
    _, second = coordinate_layers(pos[:, plane[1]], tol)

    def members(layer: int) -> np.ndarray:
        idx = np.flatnonzero(labels == layer)
        return idx[np.lexsort((pos[idx, plane[1]], pos[idx, plane[0]], second[idx], first[idx]))]

    take = members(near)
    text = f"{axis} = {_mm_text(value)} mm"
    if far is not None:
        other = members(far)
        if other.size != take.size or not bool(
            np.all(np.abs(pos[take][:, plane] - pos[other][:, plane]) <= tol)
        ):
            far = None
            text = f"{axis} = {_mm_text(levels[near])} mm (nearest layer to {text})"
    out = ds.drop_vars("boundary_outline") if "boundary_outline" in ds and k != 2 else ds
    out = out.isel(particle=take)
    if far is not None:
        mixed: dict[str, xr.Variable] = {}
        for name, var in ds.variables.items():
            if (
                "particle" in var.dims
                and name not in ("position", "particle")
                and name not in ds.indexes
                and np.issubdtype(var.dtype, np.floating)
            ):
                a = np.asarray(out[name].values)
                b = np.asarray(ds[name].isel(particle=other).values)
                mixed[str(name)] = out[name].variable.copy(data=(1.0 - weight) * a + weight * b)
        data = {n: v for n, v in mixed.items() if n in out.data_vars}
        coords = {n: v for n, v in mixed.items() if n not in out.data_vars}
        out = out.assign(data).assign_coords(coords)
    out = out.isel(dim=plane).assign_coords(dim=[names[j] for j in plane])
    bounds = _domain_bounds(ds)
    out.attrs = {**ds.attrs, "slice": text,
                 "extent": [v for j in plane for v in bounds[j]]}
    return out


def _domain_bounds(ds: xr.Dataset) -> list[tuple[float, float]]:
    """(low, high) [m] of the part along each axis of a 3-D dataset: the outer particle
    layers widened by half the layer spacing (the faces of a cell-centred lattice, which
    tiles each axis exactly), and along x and y at least the boundary outline."""
    pos = np.asarray(ds["position"].transpose("particle", "dim").values, dtype=np.float64)
    tol = _axis_tolerance(pos)
    bounds = []
    for k in range(pos.shape[1]):
        levels, _ = coordinate_layers(pos[:, k], tol)
        half = 0.5 * float(np.min(np.diff(levels))) if levels.size > 1 else 0.0
        bounds.append((float(levels[0]) - half, float(levels[-1]) + half))
    if "boundary_outline" in ds:
        outline = np.asarray(ds["boundary_outline"].values, dtype=np.float64)
        outline = outline[np.all(np.isfinite(outline), axis=1)]
        for k in range(min(2, outline.shape[1]) if outline.size else 0):
            bounds[k] = (min(bounds[k][0], float(outline[:, k].min())),
                         max(bounds[k][1], float(outline[:, k].max())))
    return bounds


def particle_triangulation(ds: xr.Dataset, max_edge_ratio: float = 3.0) -> Triangulation | None:
    """Delaunay triangulation of the particles, in millimetres, with long triangles masked.

    Parameters
    ----------
    ds : xarray.Dataset
        Results dataset (``position`` [m]).
    max_edge_ratio : float
        A triangle is masked when its longest edge exceeds this multiple of the
        median edge length of the triangulation.

    Returns
    -------
    matplotlib.tri.Triangulation or None
        None when the particles cannot be triangulated (fewer than 3, or collinear);
        the figures then fall back to a scatter plot.

    Examples
    --------
    >>> import numpy as np, xarray as xr
    >>> angle = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    >>> ring = np.concatenate([np.column_stack([r * np.cos(angle), r * np.sin(angle)])
    ...                        for r in (0.040, 0.045, 0.050)])
    >>> tri = particle_triangulation(xr.Dataset({"position": (("particle", "dim"), ring)}))
    >>> bool(tri.mask.any())  # the hole of the annulus is not bridged
    True
    """
    x, y = _positions_mm(ds)
    if x.size < 3:
        return None
    try:
        tri = Triangulation(x, y)
    except (ValueError, RuntimeError):
        return None
    if len(tri.triangles) == 0:
        return None
    edges = tri.edges
    lengths = np.hypot(x[edges[:, 0]] - x[edges[:, 1]], y[edges[:, 0]] - y[edges[:, 1]])
    median = float(np.median(lengths))
    corners = tri.triangles
    longest = np.zeros(len(corners))
    for a, b in ((0, 1), (1, 2), (2, 0)):
        i, j = corners[:, a], corners[:, b]
        longest = np.maximum(longest, np.hypot(x[i] - x[j], y[i] - y[j]))
    mask = longest > max_edge_ratio * median
    if "boundary_outline" in ds:
        # a shape's results: triangles whose centre lies outside the shape are empty
        # (holes, notches), and the figures outline the boundary
        outline = np.asarray(ds["boundary_outline"].values, np.float64) * _MM
        cx = x[corners].mean(axis=1)
        cy = y[corners].mean(axis=1)
        inside = np.zeros(len(corners), dtype=np.int64)
        loops = np.split(outline, np.flatnonzero(np.isnan(outline[:, 0])))
        for loop in loops:
            loop = loop[np.isfinite(loop[:, 0])]
            if loop.shape[0] >= 3:
                inside += MplPath(loop).contains_points(np.column_stack([cx, cy]))
        mask |= inside % 2 == 0
        tri.outline = outline  # type: ignore[attr-defined]
    tri.set_mask(mask)
    return tri


def _limits(values: np.ndarray, rule: str) -> tuple[float, float]:
    """Colour limits of the finite `values` under a `_Style` rule, never degenerate."""
    finite = values[np.isfinite(values)]
    if rule == "unit":
        return 0.0, 1.0
    if finite.size == 0:
        return (-1.0, 1.0) if rule == "symmetric" else (0.0, 1.0)
    if rule == "symmetric":
        top = float(np.max(np.abs(finite)))
        return (-top, top) if top > 0 else (-1.0, 1.0)
    low = 0.0 if rule == "zero" else float(np.min(finite))
    high = float(np.max(finite))
    if high <= low:
        pad = max(abs(low), 1.0) * 1e-3 if low != 0 else 1.0
        low, high = (low - pad, high + pad) if rule != "zero" else (0.0, high + pad)
    return low, high


def _extent(ds: xr.Dataset) -> tuple[float, float, float, float]:
    """(x0, x1, y0, y1) [mm] where the map axes of a 2-D dataset end: a plane's
    ``attrs["extent"]`` (:func:`slice_dataset`: the part's faces), else the particles and
    the boundary outline."""
    given = ds.attrs.get("extent")
    if given is not None and len(given) == 4:
        x0, x1, y0, y1 = (float(v) * _MM for v in given)
    else:
        x, y = _positions_mm(ds)
        if "boundary_outline" in ds:
            outline = np.asarray(ds["boundary_outline"].values, np.float64)[:, :2] * _MM
            outline = outline[np.all(np.isfinite(outline), axis=1)]
            x, y = np.concatenate([x, outline[:, 0]]), np.concatenate([y, outline[:, 1]])
        if x.size == 0:
            return -1.0, 1.0, -1.0, 1.0
        x0, x1, y0, y1 = float(x.min()), float(x.max()), float(y.min()), float(y.max())
    if x1 <= x0:
        x0, x1 = x0 - 1.0, x1 + 1.0
    if y1 <= y0:
        y0, y1 = y0 - 1.0, y1 + 1.0
    return x0, x1, y0, y1


def _draw(
    ax: Axes,
    tri: Triangulation | None,
    xy: tuple[np.ndarray, np.ndarray],
    values: np.ndarray,
    cmap: str,
    vmin: float,
    vmax: float,
    extent: tuple[float, float, float, float],
) -> ScalarMappable:
    """Draw one per-particle field on `ax`, limits `extent` (:func:`_extent`); NaN
    particles are left blank."""
    values = np.asarray(values, dtype=np.float64)
    finite = np.isfinite(values)
    mappable: ScalarMappable
    if tri is not None:
        base = tri.mask if tri.mask is not None else np.zeros(len(tri.triangles), dtype=bool)
        mask = base | ~finite[tri.triangles].all(axis=1)
        if not mask.all():
            shown = Triangulation(tri.x, tri.y, tri.triangles, mask=mask)
            mappable = ax.tripcolor(
                shown, np.where(finite, values, 0.0), shading="gouraud",
                cmap=cmap, vmin=vmin, vmax=vmax, rasterized=True,
            )
        else:
            mappable = ScalarMappable(norm=Normalize(vmin, vmax), cmap=cmap)
            ax.text(0.5, 0.5, "undefined", transform=ax.transAxes, ha="center", va="center")
    else:
        mappable = ax.scatter(
            xy[0][finite], xy[1][finite], c=values[finite], cmap=cmap, vmin=vmin, vmax=vmax, s=12
        )
    outline = getattr(tri, "outline", None)
    if outline is not None:
        ax.plot(outline[:, 0], outline[:, 1], color="0.2", linewidth=0.6)
    ax.set_xlim(extent[0], extent[1])
    ax.set_ylim(extent[2], extent[3])
    ax.set_aspect("equal")
    return mappable


def _aspect(ds: xr.Dataset) -> float:
    """Height / width of the part as drawn (:func:`_extent`), clipped to [0.01, 100]."""
    x0, x1, y0, y1 = _extent(ds)
    return float(np.clip((y1 - y0) / (x1 - x0), 0.01, 100.0))


def _field_values(da: xr.DataArray, ds: xr.Dataset, time: int | float | None) -> tuple[np.ndarray, int | None]:
    """The (particle,) values of `da` at `time`, and the time index used (None if static)."""
    index = None
    if "time" in da.dims:
        index = _time_index(ds, time)
        da = da.isel(time=index)
    extra = [str(d) for d in da.dims if d != "particle"]
    if extra or "particle" not in da.dims:
        raise ValueError(
            f"variable {da.name!r} has dimensions {tuple(map(str, da.dims))}; plot_field needs "
            f"(particle,) or (time, particle): select the others first, e.g. "
            f"plot_field(ds, ds['coefficients'].isel(mode=1))"
        )
    return np.asarray(da.values, dtype=np.float64), index


def _is_stochastic(ds: xr.Dataset) -> bool:
    if ds.sizes.get("mode", 1) > 1:
        return True
    if "std" in ds:
        std = np.asarray(ds["std"].values, dtype=np.float64)
        return bool(np.any(std[np.isfinite(std)] > 0))
    return False


def _frame_times(ds: xr.Dataset, times: Sequence[int | float] | None) -> list[int]:
    if times is not None:
        return [_time_index(ds, t) for t in times]
    all_times = _times(ds)
    chosen = [i for i, t in enumerate(all_times) if t != 0.0]
    return chosen or list(range(len(all_times)))


#: A part whose height / width is below SLENDER (a wide one) gets its map panels stacked
#: at full width, one above 1 / SLENDER (a tall one) gets them side by side at full
#: height; the others get the table.
SLENDER = 0.45


@dataclass(frozen=True)
class _Grid:
    """A figure of equal-aspect map panels with colour bars below groups of columns.

    axes : (nrows, ncols) array of Axes, the logical table (row r, column j); bars :
    one horizontal colour-bar Axes per group of columns; gaps : the horizontal and
    vertical space between neighbouring panels [in] (:func:`_tidy_ticks` keeps tick
    labels out of the neighbours); layout : ``"table"``, ``"stacked"`` (a wide part,
    :func:`_stacked_grid`) or ``"side"`` (a tall one, :func:`_side_grid`); leftmost :
    the columns whose panels are at the left edge (they carry the y tick labels and the
    row labels); ylabel : the y axis's name. The layout is computed in inches (no layout
    engine), which keeps panels flush with their colour bars and drawing fast for large
    tables.
    """

    figure: Figure
    axes: np.ndarray
    bars: list[Axes]
    gaps: tuple[float, float] = (0.14, 0.1)
    layout: str = "table"
    leftmost: frozenset[int] = frozenset({0})
    ylabel: str = "y"

    def label_column(self, j: int, text: str) -> None:
        """Title column `j`: above its first panel, or above its block of panels side
        by side."""
        if self.layout == "side" and self.axes.shape[0] > 1:
            first, last = self.axes[0, j].get_position(), self.axes[-1, j].get_position()
            self.figure.text(0.5 * (first.x0 + last.x1),
                             first.y1 + 0.3 / self.figure.get_figheight(), text, ha="center",
                             va="bottom", fontsize=10)
        else:
            self.axes[0, j].set_title(text, fontsize=10)

    def label_row(self, r: int, j: int, time: str) -> None:
        """Name row `r` (an output time) at column `j`: beside the first column of the
        table (rotated) or of the stacked blocks (level), above each panel of a block
        side by side."""
        if self.layout == "side":
            ax = self.axes[r, j]
            room = (ax.get_position().width * self.figure.get_figwidth() + self.gaps[0]
                    - 0.05)
            short = time if _text_width(time, 7.5) <= room else time.removeprefix("t = ")
            ax.set_title(short, fontsize=7.5, pad=2)
        elif j in self.leftmost:
            text = f"{time}\n{self.ylabel} [mm]"
            if self.layout == "stacked":
                self.axes[r, j].set_ylabel(text, fontsize=9, rotation=0, ha="right",
                                           va="center", labelpad=4)
            else:
                self.axes[r, j].set_ylabel(text, fontsize=9, labelpad=2)


@dataclass(frozen=True)
class _Look:
    """How :func:`_grid` labels its panels: row labels (times), the lines of the column
    titles, labelled colour bars, a figure title, the tick font size [pt], the axes'
    names, the column titles and the lines of a note under the bars."""

    row_labels: bool
    title_lines: int
    bar_labels: bool
    suptitle: bool
    fontsize: float
    labels: tuple[str, str]
    titles: tuple[str, ...]
    note_lines: int


def _text_width(text: str, fontsize: float) -> float:
    """Rough width [in] of one line of `text` at `fontsize` [pt] (DejaVu Sans)."""
    return 0.58 * fontsize / 72.0 * max((len(line) for line in text.splitlines()), default=0)


def _grid(
    aspect: float,
    nrows: int,
    ncols: int,
    groups: Sequence[tuple[int, int]],
    *,
    panel: float = 2.3,
    row_labels: bool = False,
    title_lines: int = 1,
    bar_labels: bool = False,
    suptitle: bool = False,
    fontsize: float = 7.5,
    labels: tuple[str, str] = ("x", "y"),
    titles: Sequence[str] = (),
    note_lines: int = 0,
) -> _Grid:
    """Lay out `nrows` x `ncols` map panels; `groups` are column ranges [a, b) sharing a bar.

    A part of height / width between :data:`SLENDER` and its inverse gets the table:
    row r, column j, the bars below the columns. A wide one gets each column as a
    block of `nrows` full-width panels stacked one above the other
    (:func:`_stacked_grid`), a tall one as a block of full-height panels side by side
    (:func:`_side_grid`). `titles` (the columns' titles, at 10 pt) widen the gaps
    between columns so that they do not overlap; `note_lines` lines of text fit below
    the bars.
    """
    if aspect < SLENDER or aspect > 1.0 / SLENDER:
        look = _Look(row_labels, title_lines, bar_labels, suptitle, fontsize, labels,
                     tuple(titles), note_lines)
        return (_stacked_grid if aspect < SLENDER else _side_grid)(aspect, nrows, ncols,
                                                                   groups, look)
    # panel size [in]: tall domains get narrower panels, but never too narrow for titles
    # (nor taller than 6 in, for the tallest parts)
    width = max(min(panel, 3.2 / aspect), min(1.5, 6.0 / aspect))
    height = width * aspect
    left = 0.62 + (0.2 if row_labels else 0.0)  # y tick labels, y label, row label
    right = 0.25
    top = 0.1 + 0.2 * title_lines + (0.35 if suptitle else 0.0)
    widest = max((_text_width(t, 10.0) for t in titles), default=0.0)
    wgap, hgap = max(0.14, widest - width + 0.12), 0.1
    below = 0.45  # x tick labels and x label
    bar_height, bar_below = 0.11, 0.3 + (0.2 if bar_labels else 0.0)
    fig_w = left + ncols * width + (ncols - 1) * wgap + right
    grid_h = nrows * height + (nrows - 1) * hgap
    fig_h = top + grid_h + below + bar_height + bar_below + 0.16 * note_lines
    fig = Figure(figsize=(fig_w, fig_h))
    axes = np.empty((nrows, ncols), dtype=object)
    for r in range(nrows):
        for j in range(ncols):
            x0 = left + j * (width + wgap)
            y0 = fig_h - top - (r + 1) * height - r * hgap
            ax = fig.add_axes((x0 / fig_w, y0 / fig_h, width / fig_w, height / fig_h))
            ax.tick_params(labelleft=j == 0, labelbottom=r == nrows - 1, labelsize=fontsize)
            if r == nrows - 1:
                ax.set_xlabel(f"{labels[0]} [mm]", fontsize=fontsize + 0.5, labelpad=2)
            if j == 0 and not row_labels:
                ax.set_ylabel(f"{labels[1]} [mm]", fontsize=fontsize + 0.5, labelpad=2)
            axes[r, j] = ax
    bar_y = fig_h - top - grid_h - below - bar_height
    bars = [_bar_axes(fig, left + a * (width + wgap), bar_y, b - a, width, wgap, bar_height,
                      fontsize, 0.86 if b - a == 1 else 0.6) for a, b in groups]
    if suptitle:
        fig.suptitle(" ", y=1 - 0.08 / fig_h, va="top")
    return _Grid(fig, axes, bars, (wgap, hgap), ylabel=labels[1])


def _bar_axes(fig: Figure, x0: float, y0: float, count: int, width: float, wgap: float,
              height: float, fontsize: float, fraction: float) -> Axes:
    """A horizontal colour-bar Axes, `fraction` of the span of `count` panels of `width`
    [in] from `x0` and centred below them."""
    fig_w, fig_h = fig.get_size_inches()
    span = count * width + (count - 1) * wgap
    bar_w = fraction * span
    start = x0 + (span - bar_w) / 2
    cax = fig.add_axes((start / fig_w, y0 / fig_h, bar_w / fig_w, height / fig_h),
                       label="<colorbar>")  # the label matplotlib gives the bars it makes
    cax.tick_params(labelsize=fontsize)
    return cax


def _stacked_grid(aspect: float, nrows: int, ncols: int, groups: Sequence[tuple[int, int]],
                  look: _Look) -> _Grid:
    """The layout of a slender part: each column of the table is a block of `nrows`
    panels of the full width stacked one above the other (x tick labels under its last
    panel), and the blocks fill `per_row` block columns row by row, `per_row` (1 to 3)
    chosen for a figure about 0.6 as high as wide. The y tick labels and the row
    labels (horizontal) are on the left of the first block column; a group's colour bar
    lies under its last block."""
    hgap, wgap = 0.08, 0.35
    title_h = 0.1 + 0.2 * look.title_lines
    below = 0.45
    bar_h, bar_below = 0.11, 0.3 + (0.2 if look.bar_labels else 0.0)
    ends = {b - 1 for _, b in groups}
    left = 0.4 + (0.72 if look.row_labels else 0.5)
    right = 0.25
    top = 0.05 + (0.35 if look.suptitle else 0.0)

    def size(per_row: int) -> tuple[float, float, float, list[float]]:
        width = float(np.clip(1.8 / aspect, 3.6, {1: 7.0, 2: 5.0, 3: 4.0}[per_row]))
        height = width * aspect
        block = title_h + nrows * height + (nrows - 1) * hgap + below
        rows = [block + (bar_h + bar_below if ends & set(range(i, min(i + per_row, ncols)))
                         else 0.0) for i in range(0, ncols, per_row)]
        fig_w = left + per_row * width + (per_row - 1) * wgap + right
        return width, height, fig_w, rows

    options = [n for n in (1, 2, 3) if n <= max(ncols, 1)]

    def badness(n: int) -> float:
        _, _, fig_w, rows = size(n)
        return abs(math.log((top + sum(rows)) / fig_w / 0.6))

    per_row = min(options, key=badness)
    width, height, fig_w, rows = size(per_row)
    fig_h = top + sum(rows) + 0.16 * look.note_lines
    fig = Figure(figsize=(fig_w, fig_h))
    axes = np.empty((nrows, ncols), dtype=object)
    row_top = [fig_h - top - sum(rows[:i]) for i in range(len(rows))]
    for j in range(ncols):
        br, bc = divmod(j, per_row)
        x0 = left + bc * (width + wgap)
        for r in range(nrows):
            y0 = row_top[br] - title_h - (r + 1) * height - r * hgap
            ax = fig.add_axes((x0 / fig_w, y0 / fig_h, width / fig_w, height / fig_h))
            ax.tick_params(labelleft=bc == 0, labelbottom=r == nrows - 1, labelsize=look.fontsize)
            if r == nrows - 1:
                ax.set_xlabel(f"{look.labels[0]} [mm]", fontsize=look.fontsize + 0.5, labelpad=2)
            if bc == 0 and not look.row_labels:
                ax.set_ylabel(f"{look.labels[1]} [mm]", fontsize=look.fontsize + 0.5, rotation=0,
                              ha="right", va="center", labelpad=4)
            axes[r, j] = ax
    bars = []
    for a, b in groups:
        br = (b - 1) // per_row
        first = max(a, br * per_row)  # the group's blocks in its last block row
        bar_y = (row_top[br] - title_h - nrows * height - (nrows - 1) * hgap - below
                 - bar_h)
        bars.append(_bar_axes(fig, left + (first % per_row) * (width + wgap), bar_y,
                              b - first, width, wgap, bar_h, look.fontsize, 0.6))
    if look.suptitle:
        fig.suptitle(" ", y=1 - 0.08 / fig_h, va="top")
    return _Grid(fig, axes, bars, (wgap, hgap), layout="stacked",
                 leftmost=frozenset(range(0, ncols, per_row)), ylabel=look.labels[1])


def _side_grid(aspect: float, nrows: int, ncols: int, groups: Sequence[tuple[int, int]],
               look: _Look) -> _Grid:
    """The layout of a tall part: each column of the table is a block of `nrows` panels
    of the full height side by side (each titled with its row, the block with its
    column), in a cell at least as wide as its title and its colour bar; the cells fill
    `per_row` cells a row, `per_row` chosen for a figure about 0.6 as high as wide. The
    y tick labels are on the first panel of each row of cells; a group's colour bar
    lies under its last block, at least 1.6 in long."""
    height = float(np.clip(1.8 * aspect, 3.6, 5.0))
    width = height / aspect
    pgap, cgap = 0.14, 0.35
    block = nrows * width + (nrows - 1) * pgap
    ends = {b - 1 for _, b in groups}
    cells = [max(block, (_text_width(look.titles[j], 10.0) if j < len(look.titles) else 0.0) + 0.1,
                 1.6 if j in ends else 0.0) for j in range(ncols)]
    for a, b in groups:  # the blocks of a group are as wide as each other
        cells[a:b] = [max(cells[a:b])] * (b - a)
    head = 0.1 + 0.2 * look.title_lines + (0.18 if look.row_labels and nrows > 1 else 0.0)
    below = 0.45
    bar_h, bar_below = 0.11, 0.3 + (0.2 if look.bar_labels else 0.0)
    left, right = 0.75, 0.25
    top = 0.05 + (0.35 if look.suptitle else 0.0)

    def rows_of(per_row: int) -> list[list[int]]:
        return [list(range(i, min(i + per_row, ncols))) for i in range(0, ncols, per_row)]

    def size(per_row: int) -> tuple[float, list[float]]:
        fig_w = left + right + max(sum(cells[j] for j in row) + (len(row) - 1) * cgap
                                   for row in rows_of(per_row))
        heights = [head + height + below + (bar_h + bar_below if ends & set(row) else 0.0)
                   for row in rows_of(per_row)]
        return fig_w, heights

    def badness(n: int) -> float:
        fig_w, heights = size(n)
        return abs(math.log((top + sum(heights)) / fig_w / 0.6)) + (0.0 if fig_w < 16 else 9.0)

    per_row = min(range(1, max(ncols, 1) + 1), key=badness)
    fig_w, heights = size(per_row)
    fig_h = top + sum(heights) + 0.16 * look.note_lines
    fig = Figure(figsize=(fig_w, fig_h))
    axes = np.empty((nrows, ncols), dtype=object)
    start: dict[int, float] = {}
    bottom: dict[int, float] = {}
    for br, row in enumerate(rows_of(per_row)):
        y0 = fig_h - top - sum(heights[:br]) - head - height
        x = left
        for j in row:
            start[j], bottom[j] = x, y0 - below - bar_h
            x0 = x + (cells[j] - block) / 2
            for r in range(nrows):
                ax = fig.add_axes(((x0 + r * (width + pgap)) / fig_w, y0 / fig_h,
                                   width / fig_w, height / fig_h))
                ax.tick_params(labelleft=j == row[0] and r == 0, labelsize=look.fontsize)
                ax.set_xlabel(f"{look.labels[0]} [mm]", fontsize=look.fontsize + 0.5, labelpad=2)
                if j == row[0] and r == 0:
                    ax.set_ylabel(f"{look.labels[1]} [mm]", fontsize=look.fontsize + 0.5,
                                  labelpad=2)
                axes[r, j] = ax
            x += cells[j] + cgap
    bars = []
    for a, b in groups:
        last_row = next(row for row in rows_of(per_row) if b - 1 in row)
        members = [j for j in last_row if a <= j < b]
        span = sum(cells[j] for j in members) + (len(members) - 1) * cgap
        bars.append(_bar_axes(fig, start[members[0]], bottom[b - 1], 1, span, 0.0, bar_h,
                              look.fontsize, 0.86 if len(members) == 1 else 0.6))
    if look.suptitle:
        fig.suptitle(" ", y=1 - 0.08 / fig_h, va="top")
    return _Grid(fig, axes, bars, (pgap, 0.1), layout="side",
                 leftmost=frozenset(row[0] for row in rows_of(per_row)), ylabel=look.labels[1])


def _axis_ticks(low: float, high: float, length: float, fontsize: float, vertical: bool,
                gap: float) -> list[float]:
    """Round tick values on [low, high] for an axis `length` [in] long whose labels stay
    apart and reach at most half the `gap` [in] past its ends (into a neighbour).

    The density is matplotlib's own (``Axis.get_tick_space``: one tick per 3 font sizes
    along x, 2 along y, at most 9 bins); where the labels at the ends would not fit,
    sparser and then denser round steps are tried for at least two that do, else one
    label is kept."""
    scale = length / (high - low)
    bins = min(9, max(1, int(length * 72.0 / ((2.0 if vertical else 3.0) * fontsize))))
    best: list[float] = []
    for n in [*range(bins, 0, -1), *range(bins + 1, 4 * bins + 4)]:
        values = np.asarray(MaxNLocator(nbins=n, steps=[1, 2, 2.5, 5, 10]).tick_values(low, high),
                            dtype=np.float64)
        inside = values[(values >= low - 1e-9 * (high - low)) &
                        (values <= high + 1e-9 * (high - low))]
        size = [0.9 * fontsize / 72.0 if vertical else _text_width(f"{v + 0.0:g}", fontsize)
                for v in inside]
        keep = [float(v) for v, w in zip(inside, size)
                if min(v - low, high - v) * scale + 0.5 * gap - 0.02 >= 0.5 * w]
        if len(keep) >= 2 and (keep[1] - keep[0]) * scale >= 1.3 * max(size):
            return keep
        if keep and not best:  # no pair fits: one label, the middle one
            best = [keep[len(keep) // 2]]
    return best


def _tidy_ticks(grid: _Grid, fontsize: float = 7.5) -> None:
    """Set every map panel's ticks with :func:`_axis_ticks`, from the box the equal
    aspect leaves it, so that no tick label runs into a neighbouring panel."""
    fig_w, fig_h = grid.figure.get_size_inches()
    for ax in grid.axes.ravel():
        pos = ax.get_position()
        x0, x1 = ax.get_xlim()
        y0, y1 = ax.get_ylim()
        scale = min(pos.width * fig_w / (x1 - x0), pos.height * fig_h / (y1 - y0))
        ax.set_xticks(_axis_ticks(x0, x1, (x1 - x0) * scale, fontsize, False, grid.gaps[0]))
        ax.set_yticks(_axis_ticks(y0, y1, (y1 - y0) * scale, fontsize, True, grid.gaps[1]))
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)


def _colorbar(fig: Figure, mappable: ScalarMappable, cax: Axes, low: float, high: float, label: str = "") -> None:
    bar = fig.colorbar(mappable, cax=cax, orientation="horizontal")
    bar.ax.xaxis.set_major_locator(MaxNLocator(nbins=4, symmetric=math.isclose(low, -high)))
    if label:
        bar.set_label(label, fontsize=8, labelpad=2)


def _time_label(ds: xr.Dataset, index: int) -> str:
    return f"t = {_times(ds)[index]:g} s"


# --------------------------------------------------------------------------- figures
def plot_field(
    ds: xr.Dataset,
    variable: str | xr.DataArray = "mean",
    time: int | float | None = None,
    ax: Axes | None = None,
    cmap: str | None = None,
    title: str | None = None,
    *,
    vmin: float | None = None,
    vmax: float | None = None,
    triangulation: Triangulation | None = None,
) -> Figure:
    """Map of one per-particle field at one output time, with a colour bar.

    Parameters
    ----------
    ds : xarray.Dataset
        Results dataset (``position`` [m], ``time`` [s]).
    variable : str or xarray.DataArray
        Name of a ``(particle,)`` or ``(time, particle)`` variable of `ds`, or such an
        array, e.g. ``ds["coefficients"].isel(mode=1)`` or
        ``ds["sobol_first"].sel(kl=2)``.
    time : int, float or None
        Output time: an int is an index (negative from the end), a float a value in
        seconds; None is the last output. Ignored for a static field.
    ax : matplotlib.axes.Axes, optional
        Axes to draw into (its colour bar takes space from it); by default a new
        figure with the colour bar below the map.
    cmap : str, optional
        Colormap; by default one suited to the variable (diverging and centred at 0
        for chaos coefficients, 0 to 1 for probabilities and Sobol indices).
    title : str, optional
        Axes title; by default the long name and the time.
    vmin, vmax : float, optional
        Colour limits; by default from the data at this time.
    triangulation : matplotlib.tri.Triangulation, optional
        :func:`particle_triangulation` of `ds`, to reuse across figures.

    Returns
    -------
    matplotlib.figure.Figure
        The figure that holds the map.

    Raises
    ------
    ValueError
        For a variable with dimensions other than ``time`` and ``particle``, or a time
        that is not an output time.
    """
    da = ds[variable] if isinstance(variable, str) else variable
    values, index = _field_values(da, ds, time)
    style = _style(da.name)
    low, high = _limits(values, style.limits)
    low = low if vmin is None else float(vmin)
    high = high if vmax is None else float(vmax)
    name = str(da.attrs.get("long_name", da.name))
    label = f"{name}{_bracket(da.attrs.get('units'))}"
    if title is None:
        title = name if index is None else f"{name}, {_time_label(ds, index)}"
        title += _plane_suffix(ds)
    tri = triangulation if triangulation is not None else particle_triangulation(ds)
    xy = _positions_mm(ds)
    extent = _extent(ds)
    names = _axis_names(ds)
    if ax is None:
        grid = _grid(_aspect(ds), 1, 1, [(0, 1)], panel=4.2, bar_labels=True,
                     title_lines=title.count("\n") + 1, fontsize=8, labels=names)
        fig, target = grid.figure, grid.axes[0, 0]
        mappable = _draw(target, tri, xy, values, cmap or style.cmap, low, high, extent)
        _colorbar(fig, mappable, grid.bars[0], low, high, label)
        _tidy_ticks(grid, 8)
    else:
        fig, target = ax.get_figure(root=True), ax  # type: ignore[assignment]
        mappable = _draw(target, tri, xy, values, cmap or style.cmap, low, high, extent)
        fig.colorbar(mappable, ax=target, label=label)
        target.set_xlabel(f"{names[0]} [mm]")
        target.set_ylabel(f"{names[1]} [mm]")
    target.set_title(title, fontsize=10)
    return fig


@dataclass(frozen=True)
class _Column:
    """One column of the table of frames: a title, a per-time getter and a style."""

    title: str
    values: Callable[[int], np.ndarray]
    style: _Style


def _cluster_tolerance(ds: xr.Dataset) -> float:
    """``conductivity.kl_cluster_tolerance`` of the run (its ``case`` attribute), else the
    default."""
    import tomllib

    try:
        return float(tomllib.loads(str(ds.attrs["case"]))["conductivity"]["kl_cluster_tolerance"])
    except (KeyError, TypeError, ValueError, tomllib.TOMLDecodeError):
        from sssph.uq.randomfield.kl import CLUSTER_TOLERANCE

        return CLUSTER_TOLERANCE


#: Short names of the random scalar inputs in figure titles: the case key's last part.
_SYMBOLS = {"heat_transfer_coefficient": "h", "ambient_temperature": "T∞", "temperature": "T",
            "heat_flux": "q", "power_density": "q_V", "density": "ρ", "specific_heat": "c"}


_MEANINGS = {"heat_transfer_coefficient": "heat transfer coefficient",
             "ambient_temperature": "ambient temperature", "temperature": "temperature",
             "heat_flux": "heat flux", "power_density": "heat source",
             "density": "density", "specific_heat": "specific heat"}


def input_label(variable: str) -> str:
    """The short name of a random variable in the figures: ``ξ3`` for ``kl3``, the
    symbol of a random scalar input and its boundary (``h bottom`` for
    ``boundary.bottom.heat_transfer_coefficient``, ``T∞ top``), ``T initial``,
    ``q_V source``, ``ρ``, ``c``; other names as they are.

    Examples
    --------
    >>> [input_label(v) for v in ("kl2", "boundary.left.temperature", "material.density")]
    ['ξ2', 'T left', 'ρ']
    """
    parts = variable.split(".")
    if len(parts) == 1 and variable.startswith("kl") and variable[2:].isdigit():
        return f"ξ{variable[2:]}"
    symbol = _SYMBOLS.get(parts[-1])
    if symbol is None:
        return variable
    if parts[0] == "boundary" and len(parts) == 3:
        return f"{symbol} {parts[1]}"
    if parts[0] in ("initial", "source"):
        return f"{symbol} {parts[0]}"
    return symbol


@dataclass(frozen=True)
class FrameMode:
    """A first-order chaos mode that :func:`plot_frames` shows as a column.

    position : int
        The mode's position along ``mode``.
    variable : str
        Its random variable: ``kl1`` ... or a random scalar input's case key.
    label : str
        :func:`input_label` of the variable (``ξ1``, ``h bottom``).
    importance : float
        The total Sobol index of the variable's input over the frames: the share of the
        variance of T (summed over the particles by volume and over the frames' times) in
        the chaos terms with one of its variables, in [0, 1]. A cluster of tied KL
        eigenvalues is one input (its modes span one eigenspace), so its variables share
        one value.
    """

    position: int
    variable: str
    label: str
    importance: float


def _units(ds: xr.Dataset, variables: Sequence[int]) -> list[list[int]]:
    """The variables (columns of ``multi_index``) as inputs: each KL cluster of tied
    eigenvalues (consecutive ξ_m with a relative gap below the run's
    ``conductivity.kl_cluster_tolerance``) together, every other variable alone."""
    n_kl = int(ds.sizes.get("kl", 0))
    lam = (np.asarray(ds["kl_eigenvalues"].values, dtype=np.float64)
           if "kl_eigenvalues" in ds else np.zeros(0))
    tol = _cluster_tolerance(ds) if lam.size else 0.0
    units: list[list[int]] = []
    for j in variables:
        last = units[-1][-1] if units else -2
        if (j < min(n_kl, lam.size) and j == last + 1 and 0 <= last
                and lam[last] - lam[j] < tol * abs(lam[last])):
            units[-1].append(j)
        else:
            units.append([j])
    return units


def _variance_shares(ds: xr.Dataset, rows: Sequence[int], units: Sequence[Sequence[int]]
                     ) -> list[float]:
    """The share of Σ_t Σ_i V_i Var(T_i(t)) over the output times `rows` in the chaos
    terms that hold a variable of each unit: its total Sobol index over the frames
    (all 0 where T has no variance there)."""
    multi = multi_index_of(ds)
    if "mode_norm" in ds:
        norm = np.asarray(ds["mode_norm"].values, dtype=np.float64)
    else:  # results from before mode_norm: Hermite germs, E[He_a^2] = a!
        norm = np.array([math.prod(math.factorial(int(a)) for a in row) for row in multi],
                        dtype=np.float64)
    weight = (np.asarray(ds["volume"].values, dtype=np.float64) if "volume" in ds
              else np.ones(ds.sizes["particle"]))
    energy = np.zeros(multi.shape[0])
    coefficients = ds["coefficients"].transpose("time", "particle", "mode")
    for index in rows:
        c = np.asarray(coefficients.isel(time=index).values, dtype=np.float64)
        energy += np.nan_to_num(weight @ (c * c)) * norm
    varying = multi.sum(axis=1) > 0
    total = float(energy[varying].sum())
    if not total > 0:
        return [0.0] * len(units)
    return [float(energy[multi[:, list(u)].sum(axis=1) > 0].sum()) / total for u in units]


def frame_modes(ds: xr.Dataset, n_modes: int,
                times: Sequence[int | float] | None = None) -> list[FrameMode]:
    """The first-order chaos modes that :func:`plot_frames` shows: those of the inputs
    with the largest total Sobol index.

    Every random variable's first-order mode (:func:`sssph.output.modes.variable_modes`)
    is a candidate, KL variables ξ_m and random scalar inputs alike. They are grouped
    into inputs, each KL cluster of tied eigenvalues (``kl_eigenvalues``, relative gap
    below the run's ``conductivity.kl_cluster_tolerance``) being one: the modes of a
    cluster span one eigenspace, any one of them alone is an arbitrary choice, so a
    cluster is shown whole or not at all. The inputs are ranked by their total Sobol
    index over the frames (:attr:`FrameMode.importance`), ties in variable order, and
    taken in that order until at least `n_modes` modes are chosen. For the paper's
    square (M = 5, clusters {1}, {2, 3}, {4, 5}) ``n_modes = 4`` shows all five.

    Parameters
    ----------
    ds : xarray.Dataset
        Results dataset (``coefficients``, ``multi_index``, ``mode_norm``, ``volume``).
    n_modes : int
        Number of first-order modes to show at least (fewer if there are fewer).
    times : sequence of int or float, optional
        The frames' output times, as for :func:`plot_frames` (default: every output
        time except t = 0); the ranking sums the variance over them.

    Returns
    -------
    list of FrameMode
        The columns, the most important input first (a cluster's modes in ξ order).

    Examples
    --------
    >>> P = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    >>> c = np.array([[20.0, 0.1, 0.5, 2.0]])          # one particle: the scalar dominates
    >>> ds = xr.Dataset({"coefficients": (("time", "particle", "mode"), c[None]),
    ...                  "multi_index": (("mode", "variable"), P),
    ...                  "mode_norm": ("mode", [1.0, 1.0, 1.0, 1.0]),
    ...                  "kl_eigenvalues": ("kl", [3.0, 1.0])},
    ...                 coords={"time": [60.0], "kl": [1, 2],
    ...                         "variable": ["kl1", "kl2", "initial.temperature"]})
    >>> [(m.label, round(m.importance, 3)) for m in frame_modes(ds, 2)]
    [('T initial', 0.939), ('ξ2', 0.059)]
    """
    modes = variable_modes(ds)
    if int(n_modes) <= 0 or not modes or "coefficients" not in ds:
        return []
    names = variable_names(ds)
    position = {j: p for p, j in modes}
    units = _units(ds, [j for _, j in modes])
    shares = _variance_shares(ds, _frame_times(ds, times), units)
    chosen: list[FrameMode] = []
    for u in sorted(range(len(units)), key=lambda u: (-shares[u], units[u][0])):
        if len(chosen) >= int(n_modes):
            break
        chosen.extend(FrameMode(position[j], names[j], input_label(names[j]), shares[u])
                      for j in units[u])
    return chosen


def _frame_note(ds: xr.Dataset, modes: Sequence[FrameMode], rows: Sequence[int]) -> str:
    """The line under the frames that says why these modes: each input's total index."""
    if not modes:
        return ""
    names = variable_names(ds)
    unit_of = {j: k for k, unit in enumerate(_units(ds, sorted(names.index(m.variable)
                                                               for m in modes)))
               for j in unit}
    parts: list[str] = []
    last = -1
    for mode in modes:  # the modes of a cluster of tied eigenvalues are one input
        unit = unit_of[names.index(mode.variable)]
        if unit == last:
            parts[-1] = parts[-1].rsplit(" ", 1)[0] + f" & {mode.label} {mode.importance:.2f}"
        else:
            parts.append(f"{mode.label} {mode.importance:.2f}")
        last = unit
    times = _times(ds)[list(rows)]
    span = (f"t = {times[0]:g} s" if len(times) == 1 or times[0] == times[-1]
            else f"t = {times[0]:g}–{times[-1]:g} s")
    symbols = {mode.label.split(" ")[0]: _MEANINGS[mode.variable.rsplit(".", 1)[-1]]
               for mode in modes if mode.variable.rsplit(".", 1)[-1] in _MEANINGS
               and mode.label != mode.variable}
    key = "; ".join(f"{s}: {n}" for s, n in symbols.items())
    return (f"modes of the inputs with the largest total Sobol index over {span}: "
            + ", ".join(parts) + (f"  ({key})" if key else ""))


def _frame_columns(ds: xr.Dataset, modes: Sequence[FrameMode]) -> list[_Column]:
    def getter(name: str, mode: int | None = None) -> Callable[[int], np.ndarray]:
        def get(index: int) -> np.ndarray:
            da = ds[name].isel(time=index)
            if mode is not None:
                da = da.isel(mode=mode)
            return np.asarray(da.transpose("particle").values, dtype=np.float64)

        return get

    columns = [_Column(f"mean{_bracket(ds['mean'].attrs.get('units'))}", getter("mean"), _STYLES["mean"])]
    if not _is_stochastic(ds):
        return columns
    if "std" in ds:
        columns.append(_Column(f"std{_bracket(ds['std'].attrs.get('units'))}", getter("std"), _STYLES["std"]))
    if "coefficients" in ds:
        units = _bracket(ds["coefficients"].attrs.get("units"))
        for mode in modes:
            columns.append(_Column(f"mode {mode.label}{units}", getter("coefficients", mode.position),
                                   _STYLES["coefficients"]))
    return columns


def _map_table(ds: xr.Dataset, rows: Sequence[int], columns: Sequence[_Column],
               groups: Sequence[tuple[int, int]], triangulation: Triangulation | None,
               note: str = "", title: str = "", panel: float = 2.3) -> Figure:
    """A table of maps: one row per output time of `rows`, the `columns`; each group of
    columns shares its colour limits and one colour bar. `title` goes above, `note`
    below."""
    tri = triangulation if triangulation is not None else particle_triangulation(ds)
    xy = _positions_mm(ds)
    extent = _extent(ds)
    names = _axis_names(ds)
    aspect = _aspect(ds)
    fig_width = 0.0
    lines: list[str] = []
    grid: _Grid | None = None
    for _ in range(2):  # wrap the note to the figure's width
        grid = _grid(aspect, len(rows), len(columns), groups, panel=panel, row_labels=True,
                     labels=names, suptitle=bool(title), titles=[c.title for c in columns],
                     note_lines=len(lines))
        width = float(grid.figure.get_figwidth())
        if not note or width == fig_width:
            break
        fig_width = width
        chars = max(40, int((width - 0.4) / _text_width("x", 7.5)))
        lines = textwrap.wrap(note, chars)
    assert grid is not None
    for a, b in groups:
        data = [[columns[j].values(i) for i in rows] for j in range(a, b)]
        style = columns[a].style
        low, high = _limits(np.concatenate([v for col in data for v in col]), style.limits)
        for j, col in zip(range(a, b), data):
            for r, values in enumerate(col):
                ax = grid.axes[r, j]
                mappable = _draw(ax, tri, xy, values, columns[j].style.cmap, low, high, extent)
                if r == 0:
                    grid.label_column(j, columns[j].title)
                grid.label_row(r, j, _time_label(ds, rows[r]))
        _colorbar(grid.figure, mappable, grid.bars[groups.index((a, b))], low, high)
    _tidy_ticks(grid)
    fig = grid.figure
    if title:
        fig.suptitle(title, y=1 - 0.08 / fig.get_figheight(), va="top", fontsize=11)
    if lines:
        fig.text(0.5, 0.06 / fig.get_figheight(), "\n".join(lines), ha="center", va="bottom",
                 fontsize=7.5, color="0.25")
    return fig


def plot_frames(
    ds: xr.Dataset,
    times: Sequence[int | float] | None = None,
    n_modes: int = 4,
    *,
    triangulation: Triangulation | None = None,
) -> Figure:
    """Table of frames: one row per output time, one column per field.

    The columns are the mean, the standard deviation and the first-order chaos
    coefficients (the modes of degree 1, whose coefficient is the linear response to
    one germ) of the `n_modes` inputs with the largest total Sobol index
    (:func:`frame_modes`: KL variables ξ_m and random scalar inputs alike, titled by
    :func:`input_label`; a cluster of tied KL eigenvalues is shown whole, so the
    paper's cases, M = 5 with the pairs λ_2 = λ_3 and λ_4 = λ_5, show all five modes),
    as in the tables of frames of a stochastic SPH paper. A line under the table gives
    each shown input's total index. Each column has one colour bar, below it, shared
    by all its rows (common colour limits); the chaos modes use a diverging colormap
    centred at 0. A deterministic dataset gives the mean column only; fewer modes than
    `n_modes` give fewer columns. The layout follows the part's aspect ratio
    (:data:`SLENDER`): a slender part's columns become blocks of stacked full-width
    panels.

    Parameters
    ----------
    ds : xarray.Dataset
        Results dataset.
    times : sequence of int or float, optional
        Rows, each an index or a value [s] as for :func:`plot_field`; by default every
        output time except t = 0.
    n_modes : int
        Number of chaos-mode columns, extended to the end of a cluster of tied
        eigenvalues.
    triangulation : matplotlib.tri.Triangulation, optional
        :func:`particle_triangulation` of `ds`, to reuse.

    Returns
    -------
    matplotlib.figure.Figure
        ``rows x columns`` map axes, then one colour-bar axes per column.
    """
    rows = _frame_times(ds, times)
    modes = frame_modes(ds, n_modes, rows) if _is_stochastic(ds) else []
    columns = _frame_columns(ds, modes)
    plane = str(ds.attrs.get("slice") or "")
    return _map_table(ds, rows, columns, [(j, j + 1) for j in range(len(columns))],
                      triangulation, note=_frame_note(ds, modes, rows), title=plane,
                      panel=2.3 if len(columns) > 1 else 3.0)


def plot_quantile_map(
    ds: xr.Dataset,
    times: Sequence[int | float] | None = None,
    *,
    triangulation: Triangulation | None = None,
) -> Figure | None:
    """The quantile fields of T (``quantile``, from ``output.quantile_map = true``): one
    row per output time, one column per quantile level, on one colour scale.

    Parameters
    ----------
    ds : xarray.Dataset
        Results dataset with ``quantile(time, particle, q)``.
    times : sequence of int or float, optional
        Rows as for :func:`plot_frames`; by default every output time except t = 0.
    triangulation : matplotlib.tri.Triangulation, optional
        :func:`particle_triangulation` of `ds`, to reuse.

    Returns
    -------
    matplotlib.figure.Figure or None
        ``rows x levels`` map axes, titled by level (``5 % quantile [°C]``,
        ``median [°C]``), then one colour-bar axes; None without ``quantile``.
    """
    if "quantile" not in ds or ds["quantile"].sizes.get("q", 0) == 0:
        return None
    da = ds["quantile"]
    levels = (np.asarray(ds["q"].values, dtype=np.float64) if "q" in ds.coords
              else np.arange(1, da.sizes["q"] + 1) / (da.sizes["q"] + 1))
    fallback = ds["mean"].attrs.get("units") if "mean" in ds else None
    units = _bracket(da.attrs.get("units", fallback))

    def getter(k: int) -> Callable[[int], np.ndarray]:
        def get(index: int) -> np.ndarray:
            return np.asarray(da.isel(time=index, q=k).transpose("particle").values,
                              dtype=np.float64)

        return get

    columns = [_Column(f"{quantile_label(q)}{units}", getter(k), _STYLES["mean"])
               for k, q in enumerate(levels)]
    samples = da.attrs.get("samples")
    title = "quantiles of T" + (f" ({int(samples)} samples)" if samples is not None else "") \
        + _plane_suffix(ds)
    return _map_table(ds, _frame_times(ds, times), columns, [(0, len(columns))], triangulation,
                      title=title)


def quantile_label(level: float) -> str:
    """``median`` for 0.5, else ``5 % quantile``, ``97.5 % quantile``."""
    return "median" if math.isclose(level, 0.5) else f"{100 * level:g} % quantile"


def plot_std_sobol(
    ds: xr.Dataset,
    time: int | float | None = None,
    max_variables: int = 5,
    *,
    triangulation: Triangulation | None = None,
) -> Figure | None:
    """Standard deviation and first-order Sobol index maps at one output time.

    The first-order index S_m = Var(E[T | ξ_m]) / Var(T) is the share of the variance
    explained by KL variable ξ_m alone; the panels, in one row, show the std and S_m
    for the first `max_variables` variables. The Sobol panels share one colour bar on
    [0, 1]; particles where std = 0 (S undefined, NaN) are left blank.

    Parameters
    ----------
    ds : xarray.Dataset
        Results dataset with ``std`` and ``sobol_first(time, particle, kl)``.
    time : int, float or None
        Output time as for :func:`plot_field`; default the last.
    max_variables : int
        Largest number of Sobol panels.
    triangulation : matplotlib.tri.Triangulation, optional
        :func:`particle_triangulation` of `ds`, to reuse.

    Returns
    -------
    matplotlib.figure.Figure or None
        Map axes, then two colour-bar axes (std, Sobol); None when the dataset has no
        Sobol indices.
    """
    if "sobol_first" not in ds or "std" not in ds or ds["sobol_first"].sizes.get("kl", 0) == 0:
        return None
    index = _time_index(ds, time)
    sobol = ds["sobol_first"].isel(time=index)
    labels = ds["kl"].values if "kl" in ds.coords else np.arange(1, sobol.sizes["kl"] + 1)
    count = min(int(sobol.sizes["kl"]), max(1, max_variables))
    maps = [(sobol.isel(kl=j), f"$S_{{{int(labels[j])}}}$ (ξ{int(labels[j])})", 10)
            for j in range(count)]
    return _std_and_indices(ds, index, maps, "first-order Sobol index",
                            f"std and first-order Sobol indices, {_time_label(ds, index)}"
                            f"{_plane_suffix(ds)}",
                            triangulation)


def _std_and_indices(ds: xr.Dataset, index: int, maps: list[tuple[xr.DataArray, str, int]],
                     bar: str, title: str, triangulation: Triangulation | None) -> Figure:
    """The std map at output ``index`` next to maps of indices in [0, 1] (``maps``:
    (particle values, panel title, title font size)), with one colour bar each."""
    count = len(maps)
    grid = _grid(_aspect(ds), 1, 1 + count, [(0, 1), (1, 1 + count)],
                 panel=2.5 if count < 5 else 2.2, bar_labels=True, suptitle=True,
                 labels=_axis_names(ds), titles=["standard deviation"] + [m[1] for m in maps])
    tri = triangulation if triangulation is not None else particle_triangulation(ds)
    xy = _positions_mm(ds)
    extent = _extent(ds)
    std = np.asarray(ds["std"].isel(time=index).transpose("particle").values, dtype=np.float64)
    low, high = _limits(std, "zero")
    fig, axes = grid.figure, grid.axes[0]
    mappable = _draw(axes[0], tri, xy, std, _STYLES["std"].cmap, low, high, extent)
    _colorbar(fig, mappable, grid.bars[0], low, high, f"std{_bracket(ds['std'].attrs.get('units'))}")
    axes[0].set_title("standard deviation", fontsize=10)
    for j, (da, label, size) in enumerate(maps):
        values = np.asarray(da.transpose("particle").values, dtype=np.float64)
        mappable = _draw(axes[1 + j], tri, xy, values, _STYLES["sobol_first"].cmap, 0.0, 1.0,
                         extent)
        axes[1 + j].set_title(label, fontsize=size)
    _colorbar(fig, mappable, grid.bars[1], 0.0, 1.0, bar)
    _tidy_ticks(grid)
    fig.suptitle(title, y=1 - 0.08 / fig.get_figheight(), va="top", fontsize=11)
    return fig


def plot_input_sobol(
    ds: xr.Dataset,
    time: int | float | None = None,
    *,
    triangulation: Triangulation | None = None,
) -> Figure | None:
    """Maps of the total Sobol index of each uncertain input (``sobol_total_group``: the
    conductivity's KL terms together, each random scalar alone) at one output time,
    with the std: which input drives the variance where.

    Returns None unless the dataset has at least two input groups.
    """
    if "sobol_total_group" not in ds or ds.sizes.get("group", 0) < 2 or "std" not in ds:
        return None
    index = _time_index(ds, time)
    sobol = ds["sobol_total_group"].isel(time=index)
    groups = [str(g) for g in ds["group"].values]
    maps = [(sobol.isel(group=j), g.replace("boundary.", "").replace(".", " "), 9)
            for j, g in enumerate(groups)]
    return _std_and_indices(ds, index, maps, "total Sobol index", "std and total Sobol index "
                            f"of each uncertain input, {_time_label(ds, index)}{_plane_suffix(ds)}",
                            triangulation)


def plot_exceedance(
    ds: xr.Dataset,
    time: int | float | None = None,
    *,
    triangulation: Triangulation | None = None,
) -> Figure | None:
    """Map of the exceedance probability P(T > threshold) at one output time.

    Parameters
    ----------
    ds : xarray.Dataset
        Results dataset with ``exceedance(time, particle)`` (attrs ``threshold`` [°C],
        and optionally ``samples`` and ``standard_error``).
    time : int, float or None
        Output time as for :func:`plot_field`; default the last.
    triangulation : matplotlib.tri.Triangulation, optional
        :func:`particle_triangulation` of `ds`, to reuse.

    Returns
    -------
    matplotlib.figure.Figure or None
        One map and its colour bar; None when the dataset has no exceedance
        probability.
    """
    if "exceedance" not in ds:
        return None
    da = ds["exceedance"]
    index = _time_index(ds, time)
    threshold = da.attrs.get("threshold")
    event = f"T > {float(threshold):g} °C" if threshold is not None else "T > threshold"
    title = f"P({event}), {_time_label(ds, index)}{_plane_suffix(ds)}"
    details = []
    if da.attrs.get("samples") is not None:
        details.append(f"{int(da.attrs['samples'])} samples")
    if da.attrs.get("standard_error") is not None:
        details.append(f"standard error {float(da.attrs['standard_error']):.2g}")
    if details:
        title += "\n" + ", ".join(details)
    labelled = da.copy()
    labelled.attrs["long_name"] = f"P({event})"
    labelled.attrs["units"] = ""
    return plot_field(ds, labelled, time=index, title=title, triangulation=triangulation)


def plot_std_slices(ds: xr.Dataset, time: int | float | None = None) -> Figure:
    """The standard deviation of a 3-D dataset on the planes x = 0, y = 0 and z = 0.

    Three panels, one per plane (:func:`slice_dataset`; a plane that the particle
    layers do not reach is replaced by the middle of their range), each titled with
    its plane, in equal aspect, with axes that end at the part's faces (the plane's
    ``extent``), on one shared colour bar (0 to the largest std of the three); side by
    side, or one above the other for a slender part (a plane's height / width below
    :data:`SLENDER`). A dataset without ``std``, or whose std is zero at this time (a
    deterministic run), shows the mean instead and says so in the title. Triangles
    longer than the triangulation's usual edge are masked
    (:func:`particle_triangulation`), so planes that cut through holes leave them
    blank.

    Parameters
    ----------
    ds : xarray.Dataset
        3-D results dataset (``position`` with three columns).
    time : int, float or None
        Output time as for :func:`plot_field`; default the last.

    Returns
    -------
    matplotlib.figure.Figure
        Three map axes (x, y and z planes), then the colour-bar axes.

    Raises
    ------
    ValueError
        For a dataset that is not 3-D, or a time that is not an output time.
    """
    if _columns(ds) != 3:
        raise ValueError("plot_std_slices needs a 3-D dataset (position with 3 columns)")
    index = _time_index(ds, time)
    name, note = "std", ""
    if "std" not in ds:
        name, note = "mean", " (no standard deviation: a deterministic run)"
    else:
        std = np.asarray(ds["std"].isel(time=index).values, dtype=np.float64)
        if not np.any(np.abs(std[np.isfinite(std)]) > 0):
            name, note = "mean", " (the standard deviation is zero)"
    planes = [slice_dataset(ds, axis, _centre_plane(ds, axis)) for axis in _dim_names(ds, 3)]
    data = [np.asarray(p[name].isel(time=index).transpose("particle").values, dtype=np.float64)
            for p in planes]
    style = _STYLES[name]
    low, high = _limits(np.concatenate(data), style.limits)
    aspects = [_aspect(p) for p in planes]
    if min(aspects) < SLENDER:  # a slender part: the planes one above the other
        heights = [float(np.clip(7.0 * a, 0.8, 2.5)) + 0.6 for a in aspects]
        fig = Figure(figsize=(8.5, sum(heights) + 1.3), layout="constrained")
        axes = fig.subplots(3, 1, height_ratios=heights)
    else:
        fig = Figure(figsize=(10.5, min(3.2 * max(aspects), 9.0) + 1.6), layout="constrained")
        axes = fig.subplots(1, 3)
    mappable: ScalarMappable | None = None
    for ax, plane, values in zip(axes, planes, data):
        mappable = _draw(ax, particle_triangulation(plane), _positions_mm(plane), values,
                         style.cmap, low, high, _extent(plane))
        first, second = _axis_names(plane)
        ax.set_xlabel(f"{first} [mm]", fontsize=8.5)
        ax.set_ylabel(f"{second} [mm]", fontsize=8.5)
        ax.tick_params(labelsize=8)
        ax.set_title(str(plane.attrs["slice"]), fontsize=10)
    assert mappable is not None
    da = ds[name]
    long_name = "standard deviation" if name == "std" else str(da.attrs.get("long_name", name))
    bar = fig.colorbar(mappable, ax=list(axes), orientation="horizontal", shrink=0.5,
                       aspect=40)
    bar.ax.xaxis.set_major_locator(MaxNLocator(nbins=5))
    bar.ax.tick_params(labelsize=8)
    bar.set_label(f"{name}{_bracket(da.attrs.get('units'))}", fontsize=8.5)
    fig.suptitle(f"{long_name}{note}, {_time_label(ds, index)}", fontsize=11)
    return fig


def plot_probe(ds: xr.Dataset, probe: int | str, *, samples: int = 20000,
               seed: int = 12345) -> Figure:
    """A probe's temperature over time and its probability density at the last record.

    Left: the mean, the band between the lowest and the highest of the recorded
    quantiles (5–95 % by default) and each quantile as a line of its own style
    (:func:`quantile_styles`: the lower tail blue, the median green, the upper tail
    red), named in the legend. Right: the density of T at the last record, from
    ``samples`` seeded samples of the probe's chaos expansion (a histogram and a
    Gaussian kernel density estimate), with the mean and the quantiles marked in the
    same styles.

    Parameters
    ----------
    ds : xarray.Dataset
        Results with the ``probe_*`` variables (``output.probes``).
    probe : int or str
        The probe's position along ``probe`` or its name.
    samples, seed : int
        Draws of the density panel.
    """
    from scipy.stats import gaussian_kde


    names = [str(n) for n in ds["probe"].values]
    k = names.index(probe) if isinstance(probe, str) else int(probe)
    name = names[k]
    t = np.asarray(ds["probe_time"].values, np.float64)
    mean = np.asarray(ds["probe_mean"].values[:, k], np.float64)
    quant = np.asarray(ds["probe_quantile"].values[:, k, :], np.float64)
    levels = np.asarray(ds["q"].values, np.float64)
    pos = ds["probe_position"].values[k]
    fig = Figure(figsize=(10.0, 3.8), layout="constrained")
    ax, ax_pdf = fig.subplots(1, 2, width_ratios=[2.2, 1.0])
    styles = quantile_styles(levels)
    if levels.size >= 2:
        ax.fill_between(t, quant[:, 0], quant[:, -1], color="0.6", alpha=0.25, lw=0,
                        label=f"{100 * levels[0]:g}–{100 * levels[-1]:g} % band")
    ax.plot(t, mean, color="black", lw=1.4, label="mean")
    for j, q in enumerate(levels):
        ax.plot(t, quant[:, j], color=styles[j][0], ls=styles[j][1], lw=1.1,
                label=quantile_label(q))
    ax.set_xlabel("time [s]")
    ax.set_ylabel("T [°C]")
    ax.set_title(f"probe {name} at ({', '.join(f'{1e3 * p:.3g}' for p in pos)}) mm")
    ax.legend(loc="best", fontsize="small", ncols=1 if levels.size <= 5 else 2)
    # density at the last record with finite coefficients
    coef = np.asarray(ds["probe_coefficients"].values[:, k, :], np.float64)
    last = int(np.flatnonzero(np.isfinite(coef[:, 0]))[-1])
    mi = multi_index_of(ds)
    if mi.shape[1] > 0 and mi.shape[0] > 1:
        basis = basis_of(ds)
        xi = basis.from_normal(np.random.default_rng(seed).standard_normal((samples,
                                                                           mi.shape[1])))
        values = basis.evaluate(xi) @ coef[last]
        ax_pdf.hist(values, bins=60, density=True, color="0.6", alpha=0.45)
        if np.ptp(values) > 0:
            grid = np.linspace(values.min(), values.max(), 200)
            ax_pdf.plot(grid, gaussian_kde(values)(grid), color="0.3", lw=1.2)
        for j, q in enumerate(quant[last]):
            ax_pdf.axvline(q, color=styles[j][0], ls=styles[j][1], lw=1.1)
    ax_pdf.axvline(mean[last], color="black", lw=1.2)
    ax_pdf.set_xlabel("T [°C]")
    ax_pdf.set_ylabel("probability density [1/K]")
    ax_pdf.set_title(f"t = {t[last]:g} s")
    return fig


def quantile_styles(levels: Sequence[float] | np.ndarray) -> list[tuple[str, Any]]:
    """A (colour, line style) for each quantile level, all different: the levels below
    the median blue, the median green (dash-dotted), those above red; in each tail the
    line styles go dashed, dotted, dash-dot-dotted, ... from the outermost level in.

    Examples
    --------
    >>> quantile_styles([0.05, 0.5, 0.95])
    [('tab:blue', '--'), ('tab:green', '-.'), ('tab:red', '--')]
    """
    dashes: list[Any] = ["--", ":", (0, (5, 1.5, 1, 1.5, 1, 1.5)), (0, (1, 3)), (0, (8, 2)),
                         (0, (3, 1, 1, 1))]
    values = [float(q) for q in levels]
    lower = sorted((q for q in values if q < 0.5 and not math.isclose(q, 0.5)))
    upper = sorted((q for q in values if q > 0.5 and not math.isclose(q, 0.5)), reverse=True)
    out: list[tuple[str, Any]] = []
    for q in values:
        if math.isclose(q, 0.5):
            out.append(("tab:green", "-."))
        elif q < 0.5:
            k = lower.index(q)
            out.append(("tab:blue" if k < len(dashes) else "tab:cyan", dashes[k % len(dashes)]))
        else:
            k = upper.index(q)
            out.append(("tab:red" if k < len(dashes) else "tab:orange", dashes[k % len(dashes)]))
    return out


def probe_figure_names(names: Sequence[str]) -> list[str]:
    """``probe_{name}.png``, with characters other than letters, digits, ``-`` and ``_``
    replaced by ``_``."""
    return [f"probe_{''.join(c if c.isalnum() or c in '-_' else '_' for c in n)}.png"
            for n in names]


# --------------------------------------------------------------------------- files
def _save(fig: Figure, path: Path, dpi: int) -> Path:
    with atomic_path(path) as tmp:
        # zlib level 1: a third of the encoding time of the default (6) for files about
        # 30 % larger (benchmarks/README.md, "Start-up and output")
        fig.savefig(tmp, format="png", dpi=dpi, pil_kwargs={"compress_level": 1})
    fig.clear()
    return path


def temperature_figure_names(times: np.ndarray) -> list[str]:
    """``temperature_t{time:06.1f}s.png``, with more decimals if times would collide."""
    for decimals in range(1, 7):
        names = [f"temperature_t{t:0{5 + decimals}.{decimals}f}s.png" for t in times]
        if len(set(names)) == len(names):
            return names
    return [f"temperature_{i:04d}.png" for i in range(len(times))]


def _temperature_figure(
    ds: xr.Dataset, index: int, tri: Triangulation | None, limits: dict[str, tuple[float, float]]
) -> Figure:
    """Mean (and std) at output `index`, on the colour limits given per variable."""
    names = [n for n in ("mean", "std") if n in limits]
    titles = [f"{name}, {_time_label(ds, index)}{_plane_suffix(ds)}" for name in names]
    grid = _grid(_aspect(ds), 1, len(names), [(j, j + 1) for j in range(len(names))],
                 panel=3.4, bar_labels=True, fontsize=8, labels=_axis_names(ds), titles=titles)
    xy = _positions_mm(ds)
    extent = _extent(ds)
    for j, name in enumerate(names):
        da = ds[name]
        low, high = limits[name]
        values = np.asarray(da.isel(time=index).transpose("particle").values, dtype=np.float64)
        mappable = _draw(grid.axes[0, j], tri, xy, values, _STYLES[name].cmap, low, high,
                         extent)
        long_name = str(da.attrs.get("long_name", name))
        _colorbar(grid.figure, mappable, grid.bars[j], low, high,
                  f"{long_name}{_bracket(da.attrs.get('units'))}")
        grid.axes[0, j].set_title(titles[j], fontsize=10)
    _tidy_ticks(grid, 8)
    return grid.figure


def write_figures(
    ds: xr.Dataset, directory: str | os.PathLike[str], *, dpi: int = DPI
) -> list[Path]:
    """Write the standard PNG figures of a results dataset.

    ==================================  =============================================
    ``temperature_t{time:06.1f}s.png``  mean (and std, for a stochastic run) at each
                                        output time, on colour limits common to all
                                        times (more decimals if times would collide)
    ``frames.png``                      :func:`plot_frames`
    ``std_slices.png``                  :func:`plot_std_slices`, for a 3-D dataset only
    ``std_sobol.png``                   :func:`plot_std_sobol`, if Sobol indices exist
    ``input_sobol.png``                 :func:`plot_input_sobol`, with two uncertain inputs or more
    ``exceedance.png``                  :func:`plot_exceedance`, if it exists
    ``quantile_map.png``                :func:`plot_quantile_map`, if ``quantile``
                                        exists (``output.quantile_map = true``)
    ``probe_{name}.png``                :func:`plot_probe`, one per probe
    ==================================  =============================================

    Each file is written atomically and each figure is cleared once saved. For a 3-D
    dataset (``position`` with three columns) the maps are drawn on the mid-plane
    z = 0 (:func:`slice_dataset`; the plane is in their titles) and the probe figures
    from the whole dataset.

    Parameters
    ----------
    ds : xarray.Dataset
        Results dataset.
    directory : path-like
        Created with its parents if missing.
    dpi : int
        Resolution of the PNGs.

    Returns
    -------
    list of pathlib.Path
        The files, in the order above.
    """
    out_dir = Path(directory)
    out_dir.mkdir(parents=True, exist_ok=True)
    three_d = _columns(ds) == 3
    maps = slice_dataset(ds, "z", _centre_plane(ds, "z")) if three_d else ds
    tri = particle_triangulation(maps)
    limits = {"mean": _limits(np.asarray(maps["mean"].values, dtype=np.float64).ravel(), "auto")}
    if _is_stochastic(maps) and "std" in maps:
        limits["std"] = _limits(np.asarray(maps["std"].values, dtype=np.float64).ravel(), "zero")
    written = []
    for index, name in enumerate(temperature_figure_names(_times(maps))):
        written.append(_save(_temperature_figure(maps, index, tri, limits), out_dir / name, dpi))
    written.append(_save(plot_frames(maps, triangulation=tri), out_dir / "frames.png", dpi))
    if three_d:
        written.append(_save(plot_std_slices(ds), out_dir / "std_slices.png", dpi))
    sobol = plot_std_sobol(maps, triangulation=tri)
    if sobol is not None:
        written.append(_save(sobol, out_dir / "std_sobol.png", dpi))
    inputs = plot_input_sobol(maps, triangulation=tri)
    if inputs is not None:
        written.append(_save(inputs, out_dir / "input_sobol.png", dpi))
    exceedance = plot_exceedance(maps, triangulation=tri)
    if exceedance is not None:
        written.append(_save(exceedance, out_dir / "exceedance.png", dpi))
    quantiles = plot_quantile_map(maps, triangulation=tri)
    if quantiles is not None:
        written.append(_save(quantiles, out_dir / "quantile_map.png", dpi))
    if "probe_mean" in ds:
        names = [str(n) for n in ds["probe"].values]
        for k, fname in enumerate(probe_figure_names(names)):
            written.append(_save(plot_probe(ds, k), out_dir / fname, dpi))
    return written
