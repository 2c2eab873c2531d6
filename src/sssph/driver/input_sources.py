r"""Where each random scalar input acts on the particles, per unit of its value.

A source input of the :class:`~sssph.operator.stochastic.StochasticModel` enters the
operator as an :class:`~sssph.operator.data.InputSource`, chosen by its kind:

* a wall temperature: the ghost offsets of the walls all at 0 but its own at 1 °C;
* a heat flux: the flux levers of its wall at 1 W/m²;
* an ambient temperature: the convection levers' constant part at T∞ = 1 °C;
* the heat source: 1 W/m³ everywhere (and, on a shape, what its Dirichlet ghosts see);
* a film coefficient h: the :data:`~sssph.uq.variables.FILM_TERMS` sub-inputs of its
  lever :math:`c_p(h) = 2 h d/(1 + h d/\bar k)` projected per pair on the germ's
  polynomials, :math:`c_{p,n} = E[c_p(h(\xi)) \psi_n]/E[\psi_n^2]` (Gauss quadrature),
  less, for n = 0, the lever at the mean h that the run's pattern holds; each as a
  matrix (−w_p c_{p,n} at (i, j_p)) and a volume per unit T∞ (Σ_p w_p c_{p,n}).

The ghosts of the unit walls come from the run's own ghost builder (``ghosts_for``), and
must have the run's ghost layout (checked).
"""

from __future__ import annotations

from typing import Callable, Mapping

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from sssph.inputs import InputKind
from sssph.operator.data import InputSource
from sssph.operator.stochastic import ScalarInput, StochasticModel
from sssph.sph.conduction import ConductionPattern, pair_flux_source
from sssph.sph.domain import Wall
from sssph.sph.particles import GhostLayer
from sssph.uq.variables import FILM_TERMS, germ_polynomials, germ_rule

__all__ = ["input_sources", "FILM_POINTS"]

#: Gauss points of the projection of a film coefficient's lever on its germ polynomials.
FILM_POINTS = 24

#: ``ghosts_for(walls, source)``: the ghost layer of the run's domain for these walls
#: (piece → Wall) and a uniform heat source [W/m³].
GhostBuilder = Callable[[Mapping[str, Wall], float], GhostLayer]


def input_sources(model: StochasticModel, pattern: ConductionPattern, ghosts: GhostLayer,
                  walls: Mapping[str, Wall], pieces: Callable[[str], tuple[str, ...]],
                  ghosts_for: GhostBuilder, n: int, source_on_ghosts: bool
                  ) -> tuple[InputSource, ...]:
    """The :class:`InputSource` of every row of the model's source modes, in their order
    (module docstring).

    Parameters
    ----------
    model : StochasticModel
    pattern : ConductionPattern
        The run's pair pattern.
    ghosts : GhostLayer
        The run's ghosts (the unit walls' must have the same layout).
    walls : mapping
        Every boundary piece → its Wall at the means.
    pieces : callable
        A boundary table's label → the pieces it applies to.
    ghosts_for : callable
        The run's ghost builder (:data:`GhostBuilder`).
    n : int
        The particles N.
    source_on_ghosts : bool
        The domain's Dirichlet ghosts see a uniform heat source (a shape's interpolated
        ghosts), so the source input has offsets too.
    """
    out: list[InputSource] = []

    def built(unit: Mapping[str, Wall], source: float = 0.0) -> GhostLayer:
        g = ghosts_for(unit, source)
        if g.n != ghosts.n or not np.array_equal(g.source, ghosts.source):
            raise AssertionError("the unit-wall ghosts differ from the run's")  # pragma: no cover
        return g

    for s in model.sources:
        if s.kind is InputKind.FILM_COEFFICIENT:
            out.extend(_film_sources(s, pattern, walls, set(pieces(s.spec.wall or "")), built))
        else:
            out.append(_unit_source(s, pattern, walls, pieces, built, n, source_on_ghosts))
    return tuple(out)


def _unit_source(s: ScalarInput, pattern: ConductionPattern, walls: Mapping[str, Wall],
                 pieces: Callable[[str], tuple[str, ...]],
                 built: Callable[..., GhostLayer], n: int, source_on_ghosts: bool
                 ) -> InputSource:
    """A wall temperature, heat flux, ambient temperature or the heat source per unit
    value (module docstring)."""
    if s.kind is InputKind.HEAT_SOURCE:
        if not source_on_ghosts:
            return InputSource(volume=np.ones(n))
        # a shape's Dirichlet ghosts see the source too: with every wall at 0
        g = built({name: _unit(w, False) for name, w in walls.items()}, 1.0)
        return InputSource(offset=pattern.ghost_pair_values(g.offset), volume=np.ones(n))
    mine = set(pieces(s.spec.wall or ""))
    g = built({name: _unit(w, name in mine) for name, w in walls.items()})
    if s.kind is InputKind.WALL_TEMPERATURE:
        return InputSource(offset=pattern.ghost_pair_values(g.offset))
    lever = g.robin_offset if s.kind is InputKind.AMBIENT_TEMPERATURE else g.flux
    return InputSource(volume=pair_flux_source(pattern, pattern.ghost_pair_values(lever)))


def _unit(w: Wall, mine: bool) -> Wall:
    """The wall ``w`` with its value 1 on the input's own pieces, 0 elsewhere (a
    convection wall keeps its film coefficient)."""
    one = 1.0 if mine else 0.0
    if w.kind == "dirichlet":
        return Wall.dirichlet(one)
    if w.kind == "convection":
        return Wall.convection(w.heat_transfer_coefficient, one)
    return Wall.neumann(one)


def _film_sources(s: ScalarInput, pattern: ConductionPattern, walls: Mapping[str, Wall],
                  mine: set[str], built: Callable[..., GhostLayer]
                  ) -> list[InputSource]:
    """The FILM_TERMS sub-inputs of a random film coefficient (module docstring)."""

    def levers(h: float) -> NDArray[np.float64]:
        one = {name: (Wall.convection(h if name in mine else 0.0, 0.0)
                      if w.kind == "convection" else w) for name, w in walls.items()}
        return pattern.ghost_pair_values(built(one).robin)

    law = s.law
    x, w = germ_rule(law.family, FILM_POINTS)
    psi = germ_polynomials(law.family, x, FILM_TERMS - 1)              # (Q, n)
    norms = np.einsum("q,qn->n", w, psi * psi)
    lev = np.array([levers(float(h)) for h in law.value(x)])           # (Q, nnz)
    coef = np.einsum("q,qn,qp->np", w, psi, lev) / norms[:, None]      # (n, nnz)
    coef[0] -= levers(law.mean)
    rows = pattern.rows()
    out = []
    for c in coef:
        R = sp.csr_matrix((-pattern.weight * c, (rows, pattern.col)),
                          shape=(pattern.n, pattern.n))
        R.sum_duplicates()
        out.append(InputSource(volume=pair_flux_source(pattern, c), matrix=R, lever=c))
    return out
