r"""The power each wall gives the body: ``wall_power`` of ``results.nc``.

The heat content changes as :math:`\sum_i \rho c V_i\, dT_i/dt = \sum_i V_i ((L T)_i +
s_i)` [W per unit depth in 2-D], a sum over the operator's pairs. Each pair is given to
the walls it belongs to, so that the walls' powers add up to that rate, less the heat
source, exactly, for every state and in every chaos mode:

- a ghost's pair :math:`w_p k_p (s_p T_j + a_p - T_i)` to its wall (at a corner, beyond
  several walls, to its Dirichlet walls in equal shares, else to all in equal shares);
  its offset :math:`a_p`, flux lever :math:`f_p` and convection lever
  :math:`c_p (T_\infty - T_j)` to each wall by that wall's own part (the ghosts of unit
  walls: every wall at zero but this one at 1 °C or 1 W/m², levers and offsets being
  linear in the values);
- a real pair, :math:`V_i w_{ij} k_{ij} (T_j - T_i)` and its reverse, which cancel
  unless the two ends' volumes differ (a shape's cut cells), to the walls closest to the
  pair's midpoint.

A flux wall's power is then its levers' :math:`q |\Gamma_b|` (the even part of a shape's
closure conserves heat, :mod:`sssph.sph.balance`), a convection wall's
:math:`\sum_p V_i w_p c_p (T_\infty - T_{j_p})`, and a Dirichlet wall's the exchange of
the particles with its ghosts. In chaos variables the power is linear in the
coefficients, :math:`P_\beta = E[P \Psi_\beta]/E[\Psi_\beta^2] = \sum_i V_i (G_b T +
S_b)_{i\beta} / E[\Psi_\beta^2]`, with the Galerkin coupling of the conductivity terms
(:class:`WallPower`); its mean is :math:`P_0`, its std
:math:`(\sum_{\beta > 0} P_\beta^2 E[\Psi_\beta^2])^{1/2}`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from sssph.inputs import InputKind
from sssph.operator.data import InputSource
from sssph.sph.conduction import ConductionPattern, pair_flux_source
from sssph.sph.domain import Wall

if TYPE_CHECKING:
    from sssph.driver.problem import Problem

__all__ = ["WallPower", "wall_power_terms", "wall_power_variables"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class WallPower:
    r"""The walls' powers as linear functionals of the chaos coefficients.

    Attributes
    ----------
    names : tuple of str
        The boundary pieces (the ``boundary`` coordinate).
    conduction : (B, K, N) float64
        :math:`v_{b,k} = V^T L^{(b)}_k`: the column sums, weighted by the volumes, of
        wall b's share of the conduction pairs with the k-th conductivity term [W/K].
    mode : (B, N) float64
        The same for the terms that act on every chaos mode alike (the convection levers'
        matrix, the artificial diffusion) [W/K].
    inputs : (B, R, N) float64 or None
        The same for the random inputs' matrices (a film coefficient's levers) [W/K].
    source : (B, P) float64
        :math:`\sum_i V_i S_{b,i\beta} / E[\Psi_\beta^2]`, the wall's share of the
        sources (offsets, levers, random inputs) [W].
    coupling : ModeCoupling
        The (untransformed) chaos coupling.
    """

    names: tuple[str, ...]
    conduction: FloatArray
    mode: FloatArray
    inputs: FloatArray | None
    source: FloatArray
    coupling: Any

    def coefficients(self, T: FloatArray) -> FloatArray:
        r"""(…, B, P) chaos coefficients of every wall's power [W] for states T (…, N, P):
        :math:`P_{b\beta} = \sum_{k\alpha} c_{k\alpha\beta} (v_{b,k} \cdot T_\alpha) /
        E[\Psi_\beta^2] + v^{mode}_b \cdot T_\beta + \sum_{r\alpha} (a_{b,r} \cdot
        T_\alpha) C^r_{\alpha\beta} / E[\Psi_\beta^2] + S_{b\beta}`."""
        T = np.asarray(T, np.float64)
        c = self.coupling
        norms = np.asarray(c.norms, np.float64)
        # (…, B, K, P): v_{b,k} · T_α for every α
        proj = np.einsum("bkn,...np->...bkp", self.conduction, T)
        out = np.zeros(T.shape[:-2] + (len(self.names), c.size))
        np.add.at(np.moveaxis(out, -1, 0), c.beta,
                  np.moveaxis(c.value * proj[..., c.k, c.alpha], -1, 0))
        out /= norms
        out += np.einsum("bn,...np->...bp", self.mode, T)
        if self.inputs is not None and c.input_couplings is not None:
            a = np.einsum("brn,...np->...brp", self.inputs, T)
            out += np.einsum("...brp,rpq->...bq", a, c.input_couplings) / norms
        return out + self.source


def _ghost_walls(problem: Problem) -> tuple[tuple[str, ...], NDArray[np.float64]]:
    """The wall names and the (G, B) membership of each ghost in the walls it lies
    beyond (a shape's ghost: the piece of its map, at a sharp corner both)."""
    case = problem.case
    d = case.domain
    from sssph.driver.problem import domain_walls

    names = tuple(domain_walls(case))
    g = problem.ghosts
    pos = g.positions
    member = np.zeros((g.n, len(names)))
    index = {n: k for k, n in enumerate(names)}
    if d.shape == "rectangle":
        half = np.asarray(d.box, np.float64) / 2.0
        from sssph.sph.domain import sides

        side = sides(d.dim)
        for a in range(d.dim):
            member[:, index[side[2 * a]]] = pos[:, a] < -half[a]
            member[:, index[side[2 * a + 1]]] = pos[:, a] > half[a]
        return names, member
    from sssph.sph.balance import ghost_pieces

    geo = d.geometry()
    member[:, :len(geo.names)] = ghost_pieces(geo, pos[:, :2])
    if d.thickness is not None:
        t_half = 0.5 * float(d.thickness)
        member[:, index["back"]] = pos[:, 2] < -t_half
        member[:, index["front"]] = pos[:, 2] > t_half
    return names, member


def _unit_walls(walls: dict[str, Wall], name: str) -> dict[str, Wall]:
    """Every wall of its kind at zero, but ``name`` at 1 °C (Dirichlet), 1 W/m² (flux)
    or T∞ = 1 °C with its own h (convection; the others at h = 0)."""
    out = {}
    for n, w in walls.items():
        one = 1.0 if n == name else 0.0
        if w.kind == "dirichlet":
            out[n] = Wall.dirichlet(one)
        elif w.kind == "convection":
            out[n] = Wall.convection(w.heat_transfer_coefficient if n == name else 0.0, one)
        else:
            out[n] = Wall.neumann(one)
    return out


def _subpattern(pat: ConductionPattern, keep: NDArray[np.int64]) -> ConductionPattern:
    """The pattern's pairs ``keep`` (sorted) alone, in the same rows."""
    rows = pat.rows()[keep]
    indptr = np.concatenate([[0], np.cumsum(np.bincount(rows, minlength=pat.n))])
    take = (lambda a: None if a is None else np.ascontiguousarray(a[keep]))
    return ConductionPattern(indptr.astype(np.int64), pat.col[keep], pat.weight[keep],
                             pat.sign[keep], pat.offset[keep], pat.diffusion_weight[keep],
                             pat.flux[keep], take(pat.ghost), take(pat.robin),
                             take(pat.robin_offset), symmetric=False)


def wall_power_terms(problem: Problem) -> WallPower:
    """The :class:`WallPower` of a problem (module docstring). Only the pairs with a
    ghost and the real pairs whose two directions do not cancel take part."""
    from sssph.driver.problem import domain_walls, make_ghosts
    from sssph.operator.galerkin import GalerkinOperator
    from sssph.sph.balance import exchange_shares, piece_shares
    from sssph.sph.smoothing import get_kernel

    case = problem.case
    full: ConductionPattern = problem.pattern
    op = problem.operator
    coupling = problem.coupling.source_coupling or problem.coupling
    parts_ = problem.particles
    V = parts_.volumes
    n, K = op.n, problem.kappa.shape[1]
    walls = domain_walls(case)
    names, member = _ghost_walls(problem)
    B = len(names)
    rows_f = full.rows()
    gp_f = full.ghost if full.ghost is not None else np.full(full.nnz, -1, np.int64)
    # real pairs whose two directions do not cancel: the ends' volumes differ (a shape's
    # cut cells), or their weights (the consistent weights of disordered particles)
    real = np.flatnonzero(gp_f < 0)
    if case.domain.jitter > 0:
        vw_r = V[rows_f[real]] * full.weight[real]
        M = sp.csr_matrix((vw_r, (rows_f[real], full.col[real])), shape=(n, n))
        gap = np.asarray(abs(M - M.T)[rows_f[real], full.col[real]]).ravel()
        odd = real[gap > 1e-13 * max(float(np.abs(vw_r).max(initial=0.0)), 1e-300)]
    else:
        odd = real[V[rows_f[real]] != V[full.col[real]]]
    keep = np.sort(np.concatenate([np.flatnonzero(gp_f >= 0), odd]))
    pat = _subpattern(full, keep)
    rows = pat.rows()
    gp = pat.ghost if pat.ghost is not None else np.full(pat.nnz, -1, np.int64)
    on = gp >= 0
    dirichlet = np.array([walls[nm].kind == "dirichlet" for nm in names])
    # the exchange's share of each ghost: its Dirichlet walls if any, else all its walls;
    # of a real pair: the walls closest to its midpoint
    share = np.zeros((pat.nnz, B))
    share[on] = exchange_shares(member, dirichlet)[gp[on]]
    if np.any(~on):
        geo = case.domain.geometry() if case.domain.shape != "rectangle" else None
        if geo is None:
            from sssph.sph.shapes import rectangle

            geo = rectangle(case.domain.box[:2])
        mid = 0.5 * (parts_.positions[rows[~on], :2] + parts_.positions[pat.col[~on], :2])
        share[np.flatnonzero(~on), :len(geo.names)] = piece_shares(
            geo, mid, 1e-9 * parts_.spacing[0]).toarray()

    # each wall's own offsets, levers and convection levers: the ghosts of unit walls
    kernel = get_kernel(case.domain.kernel)
    depth = kernel.support * parts_.h * (1 + 1e-9)
    offset = np.zeros((B, pat.nnz))
    flux = np.zeros((B, pat.nnz))
    robin = np.zeros((B, pat.nnz))
    robin_off = np.zeros((B, pat.nnz))
    unit_offset: dict[str, FloatArray] = {}
    unit_flux: dict[str, FloatArray] = {}
    unit_robin_off: dict[str, FloatArray] = {}
    for b, nm in enumerate(names):
        w = walls[nm]
        g = make_ghosts(case, parts_, _unit_walls(walls, nm), depth)
        if g.n != problem.ghosts.n or not np.array_equal(g.source, problem.ghosts.source):
            raise AssertionError("the unit-wall ghosts differ from the run's")  # pragma: no cover
        unit_offset[nm] = pat.ghost_pair_values(g.offset)
        unit_flux[nm] = pat.ghost_pair_values(g.flux)
        unit_robin_off[nm] = pat.ghost_pair_values(g.robin_offset)
        if w.kind == "dirichlet":
            assert w.temperature is not None
            offset[b] = w.temperature * unit_offset[nm]
        elif w.kind == "neumann":
            flux[b] = w.heat_flux * unit_flux[nm]
        else:
            robin[b] = pat.ghost_pair_values(g.robin)
            robin_off[b] = w.ambient_temperature * unit_robin_off[nm]
    # the rest of the offsets (a shape's Dirichlet ghosts see the heat source) by share
    offset += (pat.offset - offset.sum(axis=0))[None, :] * share.T
    robin_total = robin.sum(axis=0)
    film_share = np.where(robin_total[None, :] != 0.0,
                          robin / np.where(robin_total != 0.0, robin_total, 1.0)[None, :],
                          share.T)

    # the random inputs' parts, in the operator's order
    parts: list[list[InputSource]] = [[] for _ in range(B)]
    levers: list[FloatArray] = []
    for row, inp in zip(problem.model.source_rows, problem.inputs):
        wall = row.spec.wall
        mine = set(case.boundary.pieces(wall)) if wall is not None else set()
        lever = None if inp.lever is None else inp.lever[keep]
        for b, nm in enumerate(names):
            if wall is None:                   # the heat source: its offsets only
                off = None if inp.offset is None else inp.offset[keep] * share[:, b]
                parts[b].append(InputSource(offset=off))
            elif nm not in mine:
                parts[b].append(InputSource())
            elif row.kind is InputKind.WALL_TEMPERATURE:
                parts[b].append(InputSource(offset=unit_offset[nm]))
            elif row.kind is InputKind.HEAT_FLUX:
                parts[b].append(InputSource(volume=pair_flux_source(pat, unit_flux[nm])))
            elif row.kind is InputKind.AMBIENT_TEMPERATURE:
                parts[b].append(InputSource(volume=pair_flux_source(pat, unit_robin_off[nm])))
            else:                              # a film coefficient's sub-input
                lev = np.zeros(pat.nnz) if lever is None else lever * film_share[b]
                parts[b].append(InputSource(volume=pair_flux_source(pat, lev)))
        levers.append(np.zeros(pat.nnz) if lever is None else lever)

    # the linear functionals: Σ_i V_i (pair term) as column weights
    vw = V[rows] * pat.weight
    cond = np.zeros((B, K, n))
    mode = np.zeros((B, n))
    film = (np.zeros((B, len(levers), n)) if any(np.any(x) for x in levers) else None)
    kappa = problem.kappa
    half = (0.5, 0.5) if op.form == "arithmetic" else (0.0, 1.0)
    diffusion = op.diffusion
    for k in range(K):
        kp = half[0] * kappa[rows, k] + half[1] * kappa[pat.col, k]
        for b in range(B):
            wv = vw * share[:, b] * kp
            cond[b, k] = (np.bincount(pat.col, weights=wv * pat.sign, minlength=n)
                          - np.bincount(rows, weights=wv, minlength=n))
    for b in range(B):
        if diffusion > 0.0:
            dv = V[rows] * pat.diffusion_weight * diffusion * share[:, b]
            mode[b] += (np.bincount(pat.col, weights=dv * pat.sign, minlength=n)
                        - np.bincount(rows, weights=dv, minlength=n))
        mode[b] -= np.bincount(pat.col, weights=vw * robin[b], minlength=n)
        if film is not None:
            for r, lev in enumerate(levers):
                film[b, r] = -np.bincount(pat.col, weights=vw * lev * film_share[b],
                                          minlength=n)
    source = np.zeros((B, coupling.size))
    for b in range(B):
        pb = dataclasses.replace(pat, offset=offset[b],
                                 robin=robin[b] if np.any(robin[b]) else None,
                                 robin_offset=robin_off[b] if np.any(robin[b]) else None)
        ob = GalerkinOperator(pb, kappa, coupling, case.material.rho_c, V,
                              pair_flux_source(pat, flux[b]), form=op.form,
                              diffusion=diffusion, backend="scipy", inputs=tuple(parts[b]))
        source[b] = (V @ ob.source) / coupling.norms
    return WallPower(names, cond, mode, film, source, coupling)


def wall_power_variables(problem: Problem, coefficients: FloatArray) -> dict[str, Any]:
    """``wall_power`` (boundary, time) [W, per metre of depth in 2-D], the mean power each
    wall gives the body (positive into it), and ``wall_power_std``, its std (0 for a
    deterministic run), from the chaos coefficients (time, particle, mode)."""
    from sssph.uq.statistics import moments

    terms = wall_power_terms(problem)
    coef = terms.coefficients(coefficients)               # (time, B, P)
    mean, std = moments(coef, np.asarray(terms.coupling.norms, np.float64))
    unit = "W" if problem.case.domain.dim == 3 else "W m-1"
    return {
        "wall_power": (("boundary", "time"), mean.T, {
            "units": unit, "long_name": "power through each boundary into the body "
            "(mean; per metre of depth in 2-D)"}),
        "wall_power_std": (("boundary", "time"), std.T, {
            "units": unit, "long_name": "standard deviation of wall_power"}),
    }
