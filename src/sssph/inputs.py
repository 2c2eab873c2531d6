"""The kinds of uncertain scalar input, as typed data shared by the case schema (which
reads them from the case's keys, once) and the numerics (which couple them by kind).

A case's random scalar inputs are :class:`InputSpec` records: the key that names it
(in messages and in results.nc), its :class:`InputKind`, the wall it acts on (for a wall
input) and its law (mean, standard deviation, distribution). No module below the case
schema reads a key string to find out what an input is.

Examples
--------
>>> spec = InputSpec("boundary.left.temperature", InputKind.WALL_TEMPERATURE, "left",
...                  100.0, 5.0, "gaussian")
>>> spec.kind.is_source, spec.kind.is_wall, spec.kind.is_heat_capacity
(True, True, False)
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

__all__ = ["InputKind", "InputSpec"]


class InputKind(enum.Enum):
    """What a random scalar input is, and so how it enters the equations."""

    #: a Dirichlet wall's temperature [°C]: ghost offsets
    WALL_TEMPERATURE = "wall temperature"
    #: a Neumann wall's heat flux [W/m²]: flux levers
    HEAT_FLUX = "heat flux"
    #: a convection wall's film coefficient h [W/(m² K)]: a matrix on the state and a
    #: source h T∞ (its lever expanded in the germ's polynomials)
    FILM_COEFFICIENT = "film coefficient"
    #: a convection wall's ambient temperature T∞ [°C]: the levers' constant part
    AMBIENT_TEMPERATURE = "ambient temperature"
    #: the uniform volumetric heat source [W/m³]
    HEAT_SOURCE = "heat source"
    #: the density [kg/m³]: the Galerkin mass
    DENSITY = "density"
    #: the specific heat [J/(kg K)]: the Galerkin mass
    SPECIFIC_HEAT = "specific heat"
    #: the uniform initial temperature [°C]: the initial modes
    INITIAL_TEMPERATURE = "initial temperature"

    @property
    def is_wall(self) -> bool:
        """Acts on one wall (a boundary table's key)."""
        return self in (InputKind.WALL_TEMPERATURE, InputKind.HEAT_FLUX,
                        InputKind.FILM_COEFFICIENT, InputKind.AMBIENT_TEMPERATURE)

    @property
    def is_heat_capacity(self) -> bool:
        """A factor of ρc (the Galerkin mass)."""
        return self in (InputKind.DENSITY, InputKind.SPECIFIC_HEAT)

    @property
    def is_source(self) -> bool:
        """Enters the right-hand side (a source or a boundary term), not the mass or the
        initial state."""
        return not (self.is_heat_capacity or self is InputKind.INITIAL_TEMPERATURE)


@dataclass(frozen=True)
class InputSpec:
    """One random scalar input of a case.

    Attributes
    ----------
    key : str
        The case key that holds it (``boundary.left.temperature``), its name in
        results.nc and in messages.
    kind : InputKind
    wall : str or None
        The boundary table it acts on (a wall input), else None.
    mean, std : float
        Mean and standard deviation, in the key's unit.
    distribution : str
        ``gaussian``, ``uniform`` or ``lognormal``.
    """

    key: str
    kind: InputKind
    wall: str | None
    mean: float
    std: float
    distribution: str
