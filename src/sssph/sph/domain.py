r"""The plate and its edges: the rectangle, its lattice shape and the wall conditions.

The plate is the rectangle :math:`[-L_x/2, L_x/2] \times [-L_y/2, L_y/2]`, its edges
are named by :data:`SIDES`, and each edge carries a :class:`Wall` (plain data: the
numerics never see the case file).

Examples
--------
>>> lattice_shape((0.1, 0.07), 24)
(24, 17, 0.004166666666666667, 0.00411764705882353)
>>> Wall.dirichlet(100.0).ghost_map()
(-1.0, 200.0, 0.0)
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["SIDES", "FACES", "SHAPES", "Wall", "lattice_shape", "box_lattice", "sides",
           "smoothing_length"]

#: The edges of the rectangle: x = −Lx/2, x = +Lx/2, y = −Ly/2, y = +Ly/2.
SIDES = ("left", "right", "bottom", "top")

#: The faces of the box [−Lx/2, Lx/2] × [−Ly/2, Ly/2] × [−Lz/2, Lz/2]: the rectangle's
#: edges extruded, then z = −Lz/2 (``back``) and z = +Lz/2 (``front``).
FACES = SIDES + ("back", "front")


def sides(dim: int) -> tuple[str, ...]:
    """The wall names of the rectangle (``dim`` = 2: :data:`SIDES`) or the box (3:
    :data:`FACES`), two per axis in axis order."""
    if dim not in (2, 3):
        raise ValueError(f"dim must be 2 or 3, got {dim!r}")
    return SIDES if dim == 2 else FACES

#: Shape names (``domain.shape``; the shapes themselves: :mod:`sssph.sph.shapes`).
SHAPES = ("rectangle", "disk", "annulus", "polygon", "mesh")


@dataclass(frozen=True)
class Wall:
    """The condition on one edge.

    Attributes
    ----------
    kind : {"dirichlet", "neumann", "convection"}
        A fixed temperature, a heat flux (0: insulated), or convection to an ambient,
        −k ∂T/∂n = h (T − T∞).
    temperature : float or None
        Wall temperature [°C] (Dirichlet).
    heat_flux : float
        Heat flux into the plate [W/m²] (Neumann; 0 for a Dirichlet wall).
    heat_transfer_coefficient : float
        h [W/(m² K)] (convection; 0 otherwise).
    ambient_temperature : float
        T∞ [°C] (convection).
    """

    kind: str
    temperature: float | None = None
    heat_flux: float = 0.0
    heat_transfer_coefficient: float = 0.0
    ambient_temperature: float = 0.0

    @classmethod
    def dirichlet(cls, temperature: float) -> "Wall":
        """A wall held at ``temperature`` [°C]."""
        return cls("dirichlet", float(temperature), 0.0)

    @classmethod
    def neumann(cls, heat_flux: float = 0.0) -> "Wall":
        """A wall with ``heat_flux`` [W/m²] into the plate (0: insulated)."""
        return cls("neumann", None, float(heat_flux))

    @classmethod
    def convection(cls, heat_transfer_coefficient: float, ambient_temperature: float) -> "Wall":
        """A wall losing h (T − T∞) [W/m²] to an ambient at T∞ [°C]."""
        return cls("convection", None, 0.0, float(heat_transfer_coefficient),
                   float(ambient_temperature))

    def ghost_map(self) -> tuple[float, float, float]:
        r"""(s, a, q) of the mirror across this wall: :math:`T_g = a + s T_{src}` plus, for a
        flux wall, the lever 2 d q (:mod:`sssph.sph.particles`); a convection wall is an
        even mirror whose lever depends on the temperature (``robin`` ghosts)."""
        if self.kind == "dirichlet":
            assert self.temperature is not None
            return -1.0, 2.0 * self.temperature, 0.0
        return 1.0, 0.0, float(self.heat_flux)


def box_lattice(size: tuple[float, ...], resolution: int
                ) -> tuple[tuple[int, ...], tuple[float, ...]]:
    """(counts, spacing) of the cell-centred lattice on a rectangle or box of ``size`` [m].

    dx = Lx / resolution; along every other axis n_a = round(L_a / dx) cells (at least 1)
    of spacing L_a / n_a, so the cells tile the box exactly (all spacings equal dx when
    each L_a / dx is an integer).

    >>> box_lattice((0.1, 0.05, 0.02), 10)
    ((10, 5, 2), (0.01, 0.01, 0.01))
    """
    nx = int(resolution)
    dx = float(size[0]) / nx
    counts, spacing = [nx], [dx]
    for length in size[1:]:
        n = max(1, int(round(float(length) / dx)))
        counts.append(n)
        spacing.append(float(length) / n)
    return tuple(counts), tuple(spacing)


def lattice_shape(size: tuple[float, ...], resolution: int) -> tuple[int, int, float, float]:
    """(nx, ny, dx, dy) of the cell-centred lattice on a rectangle of ``size`` [m].

    dx = Lx / resolution; ny = round(Ly / dx) rows (at least 1) and dy = Ly / ny, so the
    cells tile the rectangle exactly (dx = dy when Ly / dx is an integer); a box's z axis
    is :func:`box_lattice`'s.
    """
    (nx, ny, *_), (dx, dy, *_) = box_lattice(tuple(size[:2]), resolution)
    return nx, ny, dx, dy


def smoothing_length(smoothing_ratio: float, *spacing: float) -> float:
    """h = smoothing_ratio · max(dx, dy[, dz]) [m] (``domain.smoothing_ratio`` is h / dx)."""
    return float(smoothing_ratio) * max(float(s) for s in spacing)
