"""From a case to the discrete problem: particles, ghosts, pair pattern, KL terms, chaos
tensors and the Galerkin operator — the only place that turns a case into numerics.

:func:`build_problem` assembles everything that does not change in time: the domain's
particles, ghosts and pair pattern, the conductivity's KL, the stochastic model
(:func:`stochastic_model`, :mod:`sssph.operator.stochastic`) with where its inputs act
(:mod:`sssph.driver.input_sources`), and the Galerkin operator; it is reused by the
non-intrusive methods, for which a sample is a P = 1 run. The time grid is
:mod:`sssph.driver.schedule`'s, the physical checks :mod:`sssph.driver.checks`'.

Examples
--------
>>> prob = build_problem("paper-dirichlet", ["domain.resolution=12"])
>>> prob.operator.n, prob.operator.P
(144, 21)
"""

from __future__ import annotations

import functools
import time as _time
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np
from numpy.typing import NDArray

from sssph.config import Case, load_case
from sssph.config.schema import mean_of
from sssph.errors import CaseError
from sssph.operator.coupling import ModeCoupling, deterministic_coupling
from sssph.operator.galerkin import GalerkinOperator
from sssph.operator.data import InputSource
from sssph.sph.balance import GhostBalance, ghost_balance
from sssph.sph.conduction import ConductionPattern, artificial_diffusion, build_pattern, \
    neumann_source
from sssph.sph.domain import Wall, sides
from sssph.sph.particles import GhostLayer, Particles, extruded, extruded_ghosts, jittered, \
    lattice, mirror_ghosts, shape_ghosts, shape_particles
from sssph.sph.smoothing import get_kernel
from sssph.driver.input_sources import input_sources
from sssph.operator.stochastic import StochasticModel
from sssph.uq.variables import RandomScalar, RandomVariable

__all__ = ["Problem", "build_problem", "stochastic_model"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Problem:
    """Everything of a case that is fixed in time.

    Attributes
    ----------
    case : Case
    particles : Particles
        Interior particles (N).
    ghosts : GhostLayer
        Mirrored ghost layers.
    pattern : ConductionPattern
        Pair pattern with geometric weights.
    kl : KLExpansion or None
        The conductivity's KL expansion (None for a deterministic run).
    basis : ChaosBasis or None
        Chaos basis (None for a deterministic run).
    coupling : ModeCoupling
        Galerkin tensor c[k, α, β] and norms.
    kappa : (N, M+1) array
        Per-particle conductivity terms [W/(m K)].
    flux_source : (N,) array
        Edge-flux source [W/m^3].
    operator : GalerkinOperator
    timings : dict
        Setup wall time per phase [s].
    model : StochasticModel
        The germs and the random inputs (:mod:`sssph.operator.stochastic`).
    inputs : tuple of InputSource
        Where each source input acts, per unit value (:mod:`sssph.driver.input_sources`).
    """

    case: Case
    particles: Particles
    ghosts: GhostLayer
    pattern: ConductionPattern
    kl: Any
    basis: Any
    coupling: ModeCoupling
    kappa: FloatArray
    flux_source: FloatArray
    operator: GalerkinOperator
    timings: dict[str, float]
    model: StochasticModel = StochasticModel()
    inputs: tuple[InputSource, ...] = ()

    @property
    def scalars(self) -> tuple[RandomScalar, ...]:
        """The random scalar inputs' laws, in germ order (after the M KL ones)."""
        return tuple(i.law for i in self.model.inputs)

    @property
    def multi_index(self) -> NDArray[np.int64]:
        """(P, M + S) multi-indices (an (1, 0) array for a deterministic run)."""
        if self.basis is None:
            return np.zeros((1, 0), np.int64)
        return np.asarray(self.basis.multi_indices, np.int64)

    @property
    def n_kl(self) -> int:
        """Number of KL variables M."""
        return int(self.kl.n_terms) if self.kl is not None else 0

    @property
    def lognormal(self) -> bool:
        """True for a lognormal conductivity field (``kappa`` holds its chaos terms)."""
        return bool(self.coupling.expansion)

    @property
    def kl_terms(self) -> NDArray[np.float64]:
        """(N, M) √λ_m φ_m of the Gaussian field's KL: the conductivity's for a Gaussian
        field, ln k's for a lognormal one [W/(m K), or 1]."""
        if self.kl is None:
            return np.zeros((self.particles.n, 0))
        return np.asarray(self.kl.terms, np.float64).reshape(self.particles.n, -1)

    @property
    def field_std(self) -> float:
        """σ of the Gaussian field the KL expands: the conductivity's std, or ln k's
        σ_g for a lognormal field."""
        return _log_parameters(self.case)[1] if self.lognormal else self.case.conductivity.std

    @property
    def transform(self) -> NDArray[np.float64] | None:
        """Q of a random heat capacity's change of variables T = U Qᵀ
        (:meth:`StochasticModel.heat_capacity_transform`), None without one."""
        return self.coupling.transform

    def to_state(self, T: NDArray[np.float64]) -> NDArray[np.float64]:
        """The integrated state U = T Q^{-T} of chaos coefficients T (…, P)."""
        Q = self.transform
        return T if Q is None else np.ascontiguousarray(T @ np.linalg.inv(Q).T)

    def from_state(self, U: NDArray[np.float64]) -> NDArray[np.float64]:
        """The chaos coefficients T = U Qᵀ of an integrated state U (…, P)."""
        Q = self.transform
        return U if Q is None else U @ Q.T

    @property
    def log_kappa(self) -> NDArray[np.float64] | None:
        """(N, M+1) [μ_g, a_1, …, a_M] of ln k for a lognormal field (what a sample needs:
        k = exp(μ_g + Σ a_m ξ_m)); None for a Gaussian one."""
        if not self.lognormal:
            return None
        mu, _ = _log_parameters(self.case)
        return np.column_stack([np.full(self.particles.n, mu), self.kl_terms])

    def conductivity_moments(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Mean and std (N,) of the truncated conductivity field at the particles [W/(m K)]."""
        if self.lognormal:
            from sssph.uq.randomfield.lognormal import lognormal_moments

            mu, _ = _log_parameters(self.case)
            return lognormal_moments(self.kl_terms, mu)
        terms = self.kl_terms
        return self.kappa[:, 0].copy(), np.sqrt(np.sum(terms * terms, axis=1))

    @property
    def n_variables(self) -> int:
        """Number of germs: the M KL variables and the S random scalars."""
        return self.model.dim if self.basis is not None else 0

    @property
    def variables(self) -> tuple[RandomVariable, ...]:
        """Every germ: ``kl1``… (group ``conductivity``), then the random scalars."""
        if self.basis is None:
            return ()
        return self.model.variables(self.case.conductivity.distribution)

    @property
    def input_keys(self) -> tuple[str, ...]:
        """The case key of the random scalar of each of :attr:`inputs` (a film
        coefficient's key once for each of its FILM_TERMS sub-inputs)."""
        return self.model.source_keys

    def input_modes(self, basis: Any = None) -> NDArray[np.float64] | None:
        """(R, P) chaos coefficients of each source input's fluctuation X_r − μ_r in
        ``basis`` (default the problem's); None without source inputs."""
        return self.model.source_modes(self.basis if basis is None else basis)

    def initial_state(self, basis: Any = None) -> NDArray[np.float64]:
        """(N, P) initial chaos coefficients: the initial temperature's expansion in every
        particle, or its mean in mode 0."""
        basis = self.basis if basis is None else basis
        if basis is None:
            T0 = np.zeros((self.operator.n, 1))
            T0[:, 0] = self.model.initial
            return T0
        return np.tile(self.model.initial_modes(basis), (self.operator.n, 1))

    def operator_for(self, kappa: FloatArray, coupling: ModeCoupling | None = None,
                     backend: str | None = None) -> GalerkinOperator:
        """A Galerkin operator on the same particles with other conductivity terms
        (a deterministic sample: kappa (N, 1), the default coupling)."""
        case = self.case
        rho_c = case.material.rho_c
        return GalerkinOperator(self.pattern, kappa, coupling or deterministic_coupling(),
                                rho_c, solver_volumes(case, self.particles),
                                self.flux_source,
                                form=case.sph.conductivity_mean,
                                diffusion=_diffusion(case, self.particles.h),
                                backend=backend or case.sph.operator,
                                positions=self.particles.positions,
                                spacing=self.particles.spacing, inputs=self.inputs,
                                diffusion_scales=case.sph.signal_velocity is not None)


def _log_parameters(case: Case) -> tuple[float, float]:
    from sssph.uq.randomfield.lognormal import lognormal_parameters

    return lognormal_parameters(case.material.conductivity, case.conductivity.std)


def _diffusion(case: Case, h: float) -> float:
    """ρc α_u v_sig of the case's artificial diffusion (:func:`sssph.sph.conduction.artificial_diffusion`)."""
    m = case.material
    return artificial_diffusion(case.sph.artificial_diffusion, m.rho_c,
                                m.conductivity, case.domain.extent, case.sph.signal_velocity)


def mean_conductivity(case: Case, positions: FloatArray) -> FloatArray:
    """k̄ (N,) [W/(m K)] at the particle ``positions``: ``material.conductivity``, or the
    ``material.conductivity_field`` file interpolated to them
    (:func:`~sssph.sph.interpolation.scattered_values`)."""
    path = case.material.conductivity_field
    if path is None:
        return np.full(positions.shape[0], case.material.conductivity)
    from sssph.config.fields import read_point_values
    from sssph.sph.interpolation import scattered_values

    points, values = read_point_values(path, positions.shape[1],
                                       "material.conductivity_field")
    return scattered_values(points, values, positions)


def build_problem(case: Case | str, overrides: Sequence[str] = (), *,
                  multi_indices: Any = None) -> Problem:
    """Assemble particles, ghosts, pair weights, KL terms, chaos tensors and operator.

    ``multi_indices``: a downward-closed chaos index set (P, M) to use instead of the
    total degree ``chaos.order`` (an adaptive run's anisotropic set)."""
    if not isinstance(case, Case) or overrides:
        case = load_case(case, overrides)
    timings: dict[str, float] = {}

    t0 = _time.perf_counter()
    d = case.domain
    kernel = get_kernel(d.kernel)
    if d.shape == "rectangle":
        particles = lattice(d.box, d.resolution, d.smoothing_ratio)
        if d.jitter > 0:
            half = np.array(d.size) / 2
            particles = jittered(particles, d.jitter, d.jitter_seed,
                                 lambda x: np.all(np.abs(x) < half, axis=1))
    elif d.thickness is not None:
        particles = extruded_shape(case)[0]
    else:
        particles = shape_particles_of(case)
        particles = jittered(particles, d.jitter, d.jitter_seed, d.geometry().contains)
    ghosts = make_ghosts(case, particles, domain_walls(case),
                         kernel.support * particles.h * (1 + 1e-9),
                         float(mean_of(case.source.power_density) or 0.0))
    pattern = build_pattern(particles, ghosts, kernel, correction=case.sph.laplacian_correction,
                            consistent=d.jitter > 0)
    # edge fluxes (levers) and the uniform volumetric source at their means [W/m^3]
    flux = neumann_source(pattern) + float(mean_of(case.source.power_density) or 0.0)
    depth = kernel.support * particles.h * (1 + 1e-9)
    timings["neighbours"] = _time.perf_counter() - t0

    t0 = _time.perf_counter()
    kbar = mean_conductivity(case, particles.positions)
    kl = basis = None
    if case.stochastic and case.random_conductivity:
        from sssph.uq.randomfield.kl import compute_kl

        c = case.conductivity
        field_std = _log_parameters(case)[1] if c.distribution == "lognormal" else c.std
        try:
            kl = compute_kl(c.kl_method, covariance=c.covariance, std=field_std,
                            correlation_length=c.correlation_length, nu=c.nu,
                            positions=particles.positions, volumes=particles.volumes,
                            size=d.box, n_terms=c.kl_terms, energy=c.kl_energy,
                            quadrature_size=c.kl_quadrature,
                            cluster_tolerance=c.kl_cluster_tolerance)
        except ValueError as err:     # KLTruncationError names its key (kl_terms, ...)
            raise CaseError(getattr(err, "key", "conductivity"), str(err)) from None
        timings["kl"] = _time.perf_counter() - t0
        t0 = _time.perf_counter()
    model = stochastic_model(case, kl.n_terms if kl is not None else 0)
    walls = domain_walls(case)
    inputs = input_sources(model, pattern, ghosts, walls, case.boundary.pieces,
                           lambda w, q: make_ghosts(case, particles, w, depth, q),
                           particles.n, case.domain.shape != "rectangle")
    if case.stochastic:
        from sssph.uq.chaos.basis import ChaosBasis

        if multi_indices is None:
            basis = ChaosBasis.create(model.dim, case.chaos.order, model.families)
        else:
            basis = ChaosBasis.from_indices(multi_indices, model.families)
        coupling, kappa = model.coupling(basis, kl.terms if kl is not None else None, kbar)
        timings["tensors"] = _time.perf_counter() - t0
    else:
        coupling = deterministic_coupling()
        kappa = kbar[:, None]
    t0 = _time.perf_counter()
    rho_c = case.material.rho_c
    op = GalerkinOperator(pattern, kappa, coupling, rho_c, solver_volumes(case, particles),
                          flux,
                          form=case.sph.conductivity_mean,
                          diffusion=_diffusion(case, particles.h), backend=case.sph.operator,
                          positions=particles.positions, spacing=particles.spacing,
                          inputs=inputs, diffusion_scales=case.sph.signal_velocity is not None)
    timings["operator"] = _time.perf_counter() - t0
    return Problem(case, particles, ghosts, pattern, kl, basis, coupling, kappa, flux, op,
                   timings, model, inputs)


def stochastic_model(case: Case, n_kl: int) -> StochasticModel:
    """The case's germs and random inputs (:class:`~sssph.operator.stochastic.StochasticModel`):
    M = ``n_kl`` KL variables, then the random scalars of :meth:`Case.input_specs`."""
    m = case.material
    lognormal = case.random_conductivity and case.conductivity.distribution == "lognormal"
    ambient = {side: float(mean_of(case.boundary.side(side).ambient_temperature) or 0.0)
               for side in case.boundary_labels()
               if case.boundary.side(side).type == "convection"}
    return StochasticModel.of(case.input_specs() if case.stochastic else (), n_kl,
                              lognormal=lognormal,
                              log_mean=_log_parameters(case)[0] if lognormal else 0.0,
                              density=float(mean_of(m.density) or 0.0),
                              specific_heat=float(mean_of(m.specific_heat) or 0.0),
                              ambient=ambient,
                              initial=float(mean_of(case.initial.temperature) or 0.0))


def geometry_variables(problem: "Problem") -> dict[str, Any]:
    """The shape's variables of ``results.nc``: ``wall_distance`` (particle) [m], the
    distance of each particle to the boundary; ``wall_piece`` (particle), the index of
    the closest boundary in the ``boundary`` coordinate (the shape's boundary names); and
    ``boundary_outline`` (outline, dim) [m], the boundary's closed loops and circles
    (circles sampled at about dx/2), a row of NaN after each (for figures; in 3-D those
    of the mid-plane z = 0). In 3-D the faces ``back`` and ``front`` follow the 2-D
    boundary names (a box: :data:`~sssph.sph.domain.FACES`)."""
    import xarray as xr

    d = problem.case.domain
    geo = d.geometry()
    pos = problem.particles.positions
    _, dist, piece = geo.closest(pos[:, :2])
    names_list = list(geo.names)
    if d.dim == 3:
        # the faces z = ∓Lz/2 (back, front) after the 2-D shape's boundaries
        if d.shape == "rectangle":
            names_list = list(sides(3))
            half = np.asarray(d.box) / 2
            gap = half[None, :] - np.abs(pos)
            axis = np.argmin(gap, axis=1)
            dist = gap[np.arange(pos.shape[0]), axis]
            piece = 2 * axis + (pos[np.arange(pos.shape[0]), axis] > 0)
        else:
            names_list += ["back", "front"]
            dz = d.extent[2] / 2 - np.abs(pos[:, 2])
            face = dz < dist
            piece = np.where(face, len(geo.names) + (pos[:, 2] > 0), piece)
            dist = np.minimum(dist, dz)
    rows = []
    for loop in geo.outlines(0.5 * problem.particles.spacing[0]):
        rows.extend([loop, np.full((1, 2), np.nan)])
    outline = np.vstack(rows) if rows else np.zeros((0, 2))
    if d.dim == 3:      # the outline of the mid-plane z = 0
        outline = np.column_stack([outline, np.where(np.isnan(outline[:, 0]), np.nan, 0.0)])
    names = np.array(names_list, dtype=object)
    return {
        "wall_distance": xr.DataArray(dist, dims=("particle",), attrs={
            "units": "m", "long_name": "distance to the boundary"}),
        "wall_piece": xr.DataArray(piece.astype(np.int64), dims=("particle",), attrs={
            "long_name": "index of the closest boundary (coordinate boundary)"}),
        "boundary_outline": xr.DataArray(outline, dims=("outline", "dim"), attrs={
            "units": "m", "long_name": "boundary points, NaN after each piece"}),
        "boundary": xr.DataArray(names, dims=("boundary",), attrs={
            "long_name": "boundary names of the shape"}),
    }


def domain_walls(case: Case) -> dict[str, Wall]:
    """Every boundary piece of the case's shape (the rectangle's four edges, a shape's
    names) → its :class:`~sssph.sph.domain.Wall` at the means."""
    d = case.domain
    if d.shape == "rectangle":
        return case.boundary.walls(sides(d.dim))
    names = d.geometry().names + (("back", "front") if d.thickness is not None else ())
    return case.boundary.walls(names)


def shape_particles_of(case: Case) -> Particles:
    """The 2-D particles of the case's shape (not the rectangle)
    (:func:`~sssph.sph.particles.shape_particles`; a shape the resolution does not
    resolve is a :class:`~sssph.errors.CaseError` on ``domain.resolution``)."""
    d = case.domain
    try:
        return shape_particles(d.geometry(), d.resolution, d.smoothing_ratio)
    except ValueError as err:
        raise _too_coarse(d.resolution, str(err)) from None


@functools.lru_cache(maxsize=2)
def extruded_shape(case: Case) -> tuple[Particles, NDArray[np.int64], Particles]:
    """The particles of the case's extruded shape (``domain.thickness``), the (N₂, n_z)
    map of (2-D particle, layer) to them, and the 2-D particles
    (:func:`~sssph.sph.particles.extruded`); built once per case (the ghosts of every
    unit-wall input reuse them)."""
    d = case.domain
    assert d.thickness is not None
    # an extrusion keeps the equal cell volumes |Ω|/N (its ghosts get no conservative
    # correction: the 3-D kernel's pairs are not the 2-D shape's)
    cut = shape_particles_of(case)
    flat = Particles(cut.positions, cut.kernel_volumes, cut.h, cut.spacing)
    particles, where = extruded(flat, d.thickness, d.layers()[0], d.smoothing_ratio)
    return particles, where, flat


def make_ghosts(case: Case, particles: Particles, walls: Mapping[str, Wall],
                depth: float, source: float = 0.0) -> GhostLayer:
    """The ghost layer of the case's shape with the walls ``walls`` (piece → Wall): the
    rectangle's mirror images, or a shape's interpolated ghosts
    (:func:`sssph.sph.particles.shape_ghosts`, whose Dirichlet ghosts see the uniform
    heat ``source`` [W/m³]; a shape thinner than the lattice resolves is a
    :class:`~sssph.errors.CaseError` on ``domain.resolution``)."""
    d = case.domain
    k = case.material.conductivity
    if d.shape == "rectangle":
        return mirror_ghosts(particles, d.box, walls, depth, conductivity=k)
    flat, where = particles, None
    if d.thickness is not None:
        _, where, flat = extruded_shape(case)
    try:
        ghosts = shape_ghosts(flat, d.geometry(), d.resolution, walls, depth,
                              conductivity=k, source=source)
    except ValueError as err:
        raise _too_coarse(d.resolution, str(err)) from None
    if where is None:
        balance = wall_balance(case)
        if balance is None:
            return ghosts
        return balance.apply(ghosts, walls, d.geometry().names, k)
    assert d.thickness is not None
    return extruded_ghosts(ghosts, where, particles, d.thickness,
                           {f: walls[f] for f in ("back", "front")}, depth, conductivity=k)


def solver_volumes(case: Case, particles: Particles) -> FloatArray:
    """The volumes V of the operator's V-weighted form (the implicit solves, their
    preconditioner): a 2-D shape's quadrature volumes where its ghosts take the
    conservative change (its columns then sum to zero in them: V·G is nearer symmetric,
    and CG takes about half the iterations), else the kernel's equal cell volumes (the
    real pairs' V·G is then symmetric: a shape with Dirichlet walls only solves as
    before). Either weighting has the same solution."""
    balance = wall_balance(case)
    if balance is not None and np.any(balance.changed):
        return particles.volumes
    return particles.kernel_volumes


@functools.lru_cache(maxsize=4)
def wall_balance(case: Case) -> GhostBalance | None:
    """The conservative change of the ghost weights of the case's 2-D shape
    (:func:`~sssph.sph.balance.ghost_balance`), computed once per case (every set of
    unit walls of a random input has the same wall kinds, hence the same change); None
    for the rectangle, an extrusion (its 3-D pairs are not the 2-D shape's) and
    disordered particles (whose consistent weights depend on the ghosts')."""
    d = case.domain
    if d.shape == "rectangle" or d.thickness is not None or d.jitter > 0:
        return None
    kernel = get_kernel(d.kernel)
    particles = shape_particles_of(case)
    walls = domain_walls(case)
    depth = kernel.support * particles.h * (1 + 1e-9)
    try:
        ghosts = shape_ghosts(particles, d.geometry(), d.resolution, walls, depth,
                              conductivity=case.material.conductivity)
    except ValueError as err:
        raise _too_coarse(d.resolution, str(err)) from None
    balance = ghost_balance(particles, d.geometry(), ghosts, walls, kernel,
                            correction=case.sph.laplacian_correction)
    if balance.residual > 1e-8:
        import warnings

        from sssph.errors import SssphWarning

        warnings.warn(f"the walls of this shape conserve heat only to {balance.residual:.2g} "
                      f"of their ghosts' defect at domain.resolution = {d.resolution} (some "
                      f"particle is beyond the reach of every ghost that could correct "
                      f"it); the heat content then differs from the walls' energy by "
                      f"about that share", SssphWarning, stacklevel=2)
    return balance


def _too_coarse(resolution: int, why: str) -> CaseError:
    """The error of a shape that ``domain.resolution`` does not resolve."""
    return CaseError("domain.resolution", f"({resolution}) is too coarse: {why}; raise "
                     "domain.resolution")


