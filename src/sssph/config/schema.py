"""The case schema as data: one frozen dataclass per TOML table, every key with its type,
unit, meaning, default and allowed values.

The annotations give each key's type, the defaults its default, and the field metadata
(:func:`_meta`) its unit, its meaning and the values that the validation accepts: a
:class:`Bounds`, a :class:`Registry` of names owned by a lower layer (kernels,
integrators, covariances, operator backends, KL methods), a tuple of choices or a
:class:`Text`. :mod:`sssph.config.validate` enforces exactly these, and
:mod:`sssph.config.reference` renders them as the case reference; a key's ``rule``
metadata is the documentation of a further condition, enforced by a named function of
:mod:`sssph.config.validate` (the comment above the field says which).

Examples
--------
>>> DomainSpec().resolution
50
>>> {f.name: f for f in dataclasses.fields(DomainSpec)}["resolution"].metadata["allowed"]
Bounds(lo=2, hi=20000, lo_open=False)
>>> registry("kl_method")
['analytic', 'numerical']
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Sequence


from sssph.inputs import InputKind, InputSpec
from sssph.operator.choices import CONDUCTIVITY_FORMS
from sssph.sph.domain import FACES, SHAPES, SIDES, Wall, box_lattice
from sssph.config.geometry import domain_shape

if TYPE_CHECKING:
    from sssph.sph.shapes import Shape
from sssph.uq.quadrature import GRIDS as QUADRATURE_GRIDS
from sssph.uq.quadrature import SAMPLINGS as QUADRATURE_SAMPLINGS

__all__ = [
    "Case",
    "DomainSpec",
    "MaterialSpec",
    "ConductivitySpec",
    "ChaosSpec",
    "InitialSpec",
    "BoundarySpec",
    "BoundarySet",
    "TimeSpec",
    "SphSpec",
    "OutputSpec",
    "MethodSpec",
    "Bounds",
    "Registry",
    "Text",
    "registry",
    "EXCLUSIVE_KEYS",
    "INSULATED",
    "SIDES",
    "OUTPUT_FORMATS",
    "CONDUCTIVITY_MEANS",
    "METHODS",
    "SAMPLINGS",
    "GRIDS",
    "DISTRIBUTIONS",
    "BOUNDARY_TYPES",
    "MAX_TEMPERATURE",
    "Uncertain",
    "SCALAR_DISTRIBUTIONS",
    "mean_of",
    "RANDOM_INPUT_KEYS",
]

OUTPUT_FORMATS = ("netcdf", "vtk", "png")
CONDUCTIVITY_MEANS = CONDUCTIVITY_FORMS
METHODS = ("galerkin", "monte-carlo", "collocation")
SAMPLINGS = QUADRATURE_SAMPLINGS
GRIDS = QUADRATURE_GRIDS
DISTRIBUTIONS = ("gaussian", "lognormal")
#: Distributions of a random scalar input (:class:`Uncertain`).
SCALAR_DISTRIBUTIONS = ("gaussian", "uniform", "lognormal")
BOUNDARY_TYPES = ("dirichlet", "neumann", "convection")

#: The keys that may hold a random scalar (:class:`Uncertain`), in variable order: each
#: edge's ``temperature``, ``heat_flux``, ``ambient_temperature`` and
#: ``heat_transfer_coefficient`` (edges in
#: :data:`SIDES` order), then
#: ``initial.temperature``, ``source.power_density``, ``material.density`` and
#: ``material.specific_heat``.
_BOUNDARY_RANDOM = ("temperature", "heat_flux", "ambient_temperature",
                    "heat_transfer_coefficient")
_OTHER_RANDOM = ("initial.temperature", "source.power_density", "material.density",
                 "material.specific_heat")
#: The kind of each random key (a boundary table's by its field).
_INPUT_KINDS = {"temperature": InputKind.WALL_TEMPERATURE, "heat_flux": InputKind.HEAT_FLUX,
                "ambient_temperature": InputKind.AMBIENT_TEMPERATURE,
                "heat_transfer_coefficient": InputKind.FILM_COEFFICIENT,
                "initial.temperature": InputKind.INITIAL_TEMPERATURE,
                "source.power_density": InputKind.HEAT_SOURCE,
                "material.density": InputKind.DENSITY,
                "material.specific_heat": InputKind.SPECIFIC_HEAT}
RANDOM_INPUT_KEYS = tuple([f"boundary.{s}.{k}" for s in SIDES for k in _BOUNDARY_RANDOM]
                          + list(_OTHER_RANDOM))

#: Highest temperature [°C] accepted (its square, in the moments, stays finite).
MAX_TEMPERATURE = 1e12
#: The largest ``domain.resolution``.
MAX_RESOLUTION = 20000

#: Keys that exclude each other, as (table, key): a table may set one of a group, and an
#: override of one removes the others (:func:`sssph.config.load.apply_overrides`).
EXCLUSIVE_KEYS = ({("conductivity", "kl_terms"), ("conductivity", "kl_energy")},)


# --------------------------------------------------------------------------- key metadata
# Every field below carries metadata: "unit" ("-" when it has none), "doc" (its meaning),
# "allowed" (the values its validation accepts: a Bounds, a Registry, a tuple of choices
# or a Text), "rule" (a further condition, enforced by a named function of
# sssph.config.validate) and "shown" (how to show a default that is not a plain value).
# sssph.config.reference renders them as the case reference; tests/test_docs.py checks the
# bounds and choices against the validation.
@dataclass(frozen=True)
class Bounds:
    """The numeric range that the validation of a key enforces.

    ``lo <= value`` (``lo < value`` when ``lo_open``) and ``value <= hi``; None: no bound
    (a float key is then any finite number). For a pair such as ``domain.size`` it
    applies to each value.
    """

    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False


@dataclass(frozen=True)
class Registry:
    """The allowed values of a key are those registered under ``kind`` (:func:`registry`)."""

    kind: str


@dataclass(frozen=True)
class Text:
    """A free string key.

    ``shown``: the allowed values as the case reference writes them; ``expected``: as an
    error message names them; ``printable``: control characters (a newline, a NUL) are
    refused, for a string that becomes an address or a path.
    """

    shown: str = "a string"
    expected: str = "a string"
    printable: bool = False


def registry(kind: str) -> list[Any]:
    """The values registered under ``kind``, sorted, read from the layer that owns them.

    ``kernel`` (:data:`sssph.sph.smoothing.KERNELS`), ``integrator``
    (:data:`sssph.solvers.timestepping.INTEGRATORS`), ``covariance`` and ``matern_nu``
    (:mod:`sssph.uq.randomfield.covariance`), ``kl_method``
    (:data:`sssph.uq.randomfield.kl.KL_METHODS`), ``operator``
    (:data:`sssph.operator.choices.OPERATOR_BACKEND_NAMES`).
    """
    # Imported here: the registries live with the numerics they name, which `import
    # sssph.config` does not load.
    names: Any
    if kind == "kernel":
        from sssph.sph.smoothing import KERNELS as names
    elif kind == "integrator":
        from sssph.solvers.timestepping import INTEGRATORS

        names = [*INTEGRATORS, "auto"]      # auto: sssph.driver.schedule chooses
    elif kind == "covariance":
        from sssph.uq.randomfield.covariance import COVARIANCES as names
    elif kind == "matern_nu":
        from sssph.uq.randomfield.covariance import MATERN_NU as names
    elif kind == "kl_method":
        from sssph.uq.randomfield.kl import KL_METHODS as names
    elif kind == "operator":
        from sssph.operator.choices import OPERATOR_BACKEND_NAMES as names
    else:
        raise KeyError(kind)
    return sorted(names)


def _meta(unit: str, doc: str, allowed: Any = None, *, rule: str | None = None,
          shown: str | None = None, hidden: bool = False,
          lengths: tuple[int, ...] | None = None) -> dict[str, Any]:
    """Metadata of one case key (see the comment above; ``hidden``: not a key of its own,
    left out of the case reference; ``lengths``: a list of numbers of one of these
    lengths, one per axis)."""
    return {"unit": unit, "doc": doc, "allowed": allowed, "rule": rule, "shown": shown,
            "hidden": hidden, "lengths": lengths}


_POSITIVE = Bounds(0.0, lo_open=True)
_NONNEG = Bounds(0.0)
_TEMPERATURE = Bounds(-273.15, MAX_TEMPERATURE)


# --------------------------------------------------------------------------- random scalars
@dataclass(frozen=True)
class Uncertain:
    """A random scalar input: one independent random variable with this mean and standard
    deviation (in the unit of the key it stands for), fully correlated over its boundary
    or the domain. ``gaussian``: mean + std ξ, ξ standard normal (Hermite chaos);
    ``uniform``: on mean ± √3 std (Legendre chaos); ``lognormal``: exp of a Gaussian, with
    this mean and std (Hermite chaos; the mean must be positive)."""

    # rule: validate._uncertain (required; within the key's own bounds)
    mean: float = field(default=0.0, metadata=_meta(
        "(the key's)", "mean of the input", Bounds(), rule="required"))
    std: float = field(default=0.0, metadata=_meta(
        "(the key's)", "standard deviation of the input (0: the mean, deterministic)",
        Bounds(0.0)))
    distribution: str = field(default="gaussian", metadata=_meta(
        "-", "`gaussian`, `uniform` (mean ± √3 std) or `lognormal` (positive mean)",
        SCALAR_DISTRIBUTIONS))

    @property
    def random(self) -> bool:
        """True when the input has a spread (std > 0)."""
        return self.std > 0.0


def mean_of(value: float | Uncertain | None) -> float | None:
    """The mean of a scalar key that may be a number or an :class:`Uncertain` table.

    >>> mean_of(Uncertain(100.0, 5.0)), mean_of(20.0), mean_of(None)
    (100.0, 20.0, None)
    """
    if value is None:
        return None
    if isinstance(value, Uncertain):
        return float(value.mean)
    return float(value)


_UNCERTAIN = ("; or a table `{mean, std, distribution}` (`gaussian`, `uniform`, "
              "`lognormal`): an uncertain input")


# --------------------------------------------------------------------------- sections
@dataclass(frozen=True)
class HoleSpec:
    """A hole of a polygon: a circle ``{center, radius}`` or a polygon ``{vertices}``."""

    center: tuple[float, float] | None = field(default=None, metadata=_meta(
        "m", "centre of a circular hole"))
    radius: float | None = field(default=None, metadata=_meta(
        "m", "radius of a circular hole", _POSITIVE))
    vertices: tuple[tuple[float, float], ...] | None = field(default=None, metadata=_meta(
        "m", "vertices of a polygonal hole, in order"))


@dataclass(frozen=True)
class DomainSpec:
    """The shape (a rectangle by default) filled with a particle lattice.

    shape : one of :data:`~sssph.sph.shapes.SHAPES`; size : (Lx, Ly) [m] of the rectangle;
    radius, inner_radius, center : disk and annulus; vertices, holes : polygon; file : a
    mesh; resolution : particles across the x extent (dx = width / resolution);
    smoothing_ratio : h / dx; kernel : smoothing kernel name (registry in
    :mod:`sssph.sph.smoothing`).
    """

    shape: str = field(default="rectangle", metadata=_meta(
        "-", "`rectangle` (`size`), `disk` (`radius`), `annulus` (`radius`, `inner_radius`), "
        "`polygon` (`vertices`, `holes`) or `mesh` (`file`); boundary names: rectangle "
        "`left`/`right`/`bottom`/`top`, disk `outer`, annulus `inner`/`outer`, polygon "
        "`edge0`, `edge1`, … (edge k from vertex k to k + 1) and `hole0`, …, mesh its "
        "physical names", SHAPES,
        rule="each shape takes only its own keys"))

    size: tuple[float, ...] = field(default=(0.1, 0.1), metadata=_meta(
        "m", "rectangle `[Lx, Ly]`, or box `[Lx, Ly, Lz]` (a 3-D domain: faces `left`/`right` "
        "(x), `bottom`/`top` (y), `back`/`front` (z = −Lz/2 / +Lz/2)), centred at the "
        "origin; a single number means a square", _POSITIVE, lengths=(2, 3)))
    resolution: int = field(default=50, metadata=_meta(
        "-", "particles along x: dx = Lx / resolution, ny = round(Ly / dx) rows along y, "
        "dy = Ly / ny", Bounds(2, MAX_RESOLUTION),
        # rule: validate._lattice_rows (ny), validate._support_fits_domain (2h)
        rule="ny (and nz) must be at least 2, and the kernel support 2h at most half the "
        "shortest side"))
    # rule: the bound's reason in validate.BELOW_LOWER_BOUND; validate._uncorrected_laplacian
    smoothing_ratio: float = field(default=1.3, metadata=_meta(
        "-", "smoothing length in particle spacings, h / dx", Bounds(0.5, 4.0, lo_open=True),
        rule="> 0.5 so that the kernel support 2h reaches the nearest neighbours "
             "(r < 2h is strict); with `sph.laplacian_correction = false` also where the "
             "uncorrected lattice Laplacian conducts within 5 % of the right rate "
             "(h/dx ≳ 0.88 for the cubic spline)"))
    kernel: str = field(default="cubic_spline", metadata=_meta(
        "-", "smoothing kernel (`cubic_spline`: the paper's eq. 4)", Registry("kernel")))
    jitter: float = field(default=0.0, metadata=_meta(
        "-", "disordered particles: each lattice particle moved by independent uniform "
        "offsets in [−jitter·dx, jitter·dx] along x and y (seeded by `jitter_seed`; a "
        "particle that would leave the shape stays); with jitter > 0 every row's pair "
        "weights are made exact for quadratics (the consistent Laplacian, docs/theory.md), "
        "the operator is then not symmetric (implicit solves: CG, with GMRES behind it) and "
        "runs on CSR pairs",
        Bounds(0.0, 0.45)))
    jitter_seed: int = field(default=0, metadata=_meta(
        "-", "seed of the jitter's random numbers (`numpy.random.default_rng`)",
        Bounds(0, 2**63 - 1)))
    radius: float | None = field(default=None, metadata=_meta(
        "m", "radius of a `disk`, outer radius of an `annulus`", _POSITIVE,
        shown="– (required on disk and annulus)"))
    inner_radius: float | None = field(default=None, metadata=_meta(
        "m", "inner radius of an `annulus`", _POSITIVE,
        rule="smaller than `radius`", shown="– (required on annulus)"))
    center: tuple[float, float] | None = field(default=None, metadata=_meta(
        "m", "centre `[x, y]` of a `disk` or `annulus`", shown="`[0.0, 0.0]`"))
    vertices: tuple[tuple[float, float], ...] | None = field(default=None, metadata=_meta(
        "m", "outer boundary `[[x, y], ...]` of a `polygon`, in order along it",
        rule="a simple polygon: at least 3 vertices, no edge crossing another",
        shown="– (required on polygon)"))
    holes: tuple[HoleSpec, ...] = field(default=(), metadata=_meta(
        "m", "holes of a `polygon`: `[{center = [x, y], radius = r}, {vertices = [[x, y], "
        "...]}, ...]`, named `hole0`, `hole1`, …",
        rule="each strictly inside the polygon, none touching another"))
    file: str | None = field(default=None, metadata=_meta(
        "-", "a 2-D mesh that meshio reads (gmsh `.msh` first), for `shape = \"mesh\"`: its "
        "boundary line elements, grouped by physical name, bound the domain (a relative "
        "path is taken from the case file's folder)",
        Text("a file path", "a file path", printable=True),
        # rule: validate._domain_shape (the keys of each shape, the geometry)
        rule="must exist, be 2-D and have named boundary lines",
        shown="– (required on mesh)"))

    thickness: float | None = field(default=None, metadata=_meta(
        "m", "extrudes the 2-D shape along z over [−Lz/2, Lz/2] (a 3-D domain; nz = "
        "round(Lz / dx) layers): its faces are the shape's boundary names plus `back` "
        "(z = −Lz/2) and `front` (z = +Lz/2)", _POSITIVE,
        rule="not with a three-number `size` (the box has its Lz)",
        shown="– (2-D)"))

    @property
    def dim(self) -> int:
        """Spatial dimension: 3 for a box (three numbers in ``size``) or an extrusion
        (``thickness``), else 2."""
        return 3 if len(self.size) == 3 or self.thickness is not None else 2

    @property
    def box(self) -> tuple[float, ...]:
        """The rectangle's (Lx, Ly), or the box's (Lx, Ly, Lz) [m] (an extruded
        rectangle: Lz = ``thickness``)."""
        if self.thickness is not None:
            return (float(self.size[0]), float(self.size[1]), float(self.thickness))
        return tuple(float(x) for x in self.size)

    def geometry(self) -> "Shape":
        """The :class:`~sssph.sph.shapes.Shape` of these keys (built once)."""
        return domain_shape(self.shape, (self.size[0], self.size[1]), self.radius,
                            self.inner_radius, self.center, self.vertices, tuple(self.holes),
                            self.file)

    def lattice_size(self) -> tuple[int, float, float]:
        """(particles, dx, dy) of the lattice: the rectangle's exactly
        (:func:`~sssph.sph.domain.lattice_shape`), a shape's as |Ω|/dx² with
        dx = dy = width / resolution (no particle is placed)."""
        if self.shape == "rectangle":
            counts, (dx, dy, *_) = box_lattice(self.box, self.resolution)
            return math.prod(counts), dx, dy
        geo = self.geometry()
        dx = geo.width / self.resolution
        layers = self.layers()[0] if self.thickness is not None else 1
        return max(1, int(round(geo.area / (dx * dx)))) * layers, dx, dx

    @property
    def spacing(self) -> tuple[float, ...]:
        """The lattice spacing (dx, dy[, dz]) [m]: the rectangle's or box's
        (:func:`~sssph.sph.domain.box_lattice`), a shape's dx = dy = width / resolution
        (an extrusion adds dz, :meth:`layers`)."""
        if self.shape == "rectangle":
            return box_lattice(self.box, self.resolution)[1]
        dx = self.geometry().width / self.resolution
        return (dx, dx) if self.thickness is None else (dx, dx, self.layers()[1])

    def layers(self) -> tuple[int, float]:
        """(nz, dz) of an extrusion: nz = round(thickness / dx) layers (at least 1) of
        dz = thickness / nz [m], dx that of the 2-D lattice."""
        assert self.thickness is not None
        dx = self.extent[0] / self.resolution
        nz = max(1, int(round(float(self.thickness) / dx)))
        return nz, float(self.thickness) / nz

    @property
    def extent(self) -> tuple[float, ...]:
        """(width, height[, depth]) of the domain's bounding box [m] (``size`` for the
        rectangle or box; an extrusion adds its ``thickness``)."""
        if self.shape == "rectangle":
            return self.box
        ext = self.geometry().extent
        return ext if self.thickness is None else (*ext, float(self.thickness))


@dataclass(frozen=True)
class MaterialSpec:
    """Density rho [kg/m^3], specific heat c [J/(kg K)], mean conductivity k [W/(m K)]."""

    density: float | Uncertain = field(default=7850.0, metadata=_meta(
        "kg/m³", "density ρ" + _UNCERTAIN + " (uniform over the plate)", _POSITIVE))
    specific_heat: float | Uncertain = field(default=490.0, metadata=_meta(
        "J/(kg K)", "specific heat c" + _UNCERTAIN + " (uniform over the plate)",
        _POSITIVE))
    conductivity: float = field(default=50.0, metadata=_meta(
        "W/(m K)", "mean thermal conductivity k̄", _POSITIVE))
    # rule: validate._conductivity_field (the file's columns, values, deterministic k)
    conductivity_field: str | None = field(default=None, metadata=_meta(
        "-", "a deterministic conductivity field k(x) [W/(m K)] instead of the uniform "
        "`conductivity`: a text file of points and values, one per line, `x, y, k` "
        "(3-D: `x, y, z, k`), comma-separated in a `.csv` file, else blank-separated "
        "(`#` comments, an optional header line), linearly interpolated to the particles "
        "(exactly the file's value at a particle it names; the nearest point's outside "
        "the points' hull); a relative path is taken from the case file's folder. "
        "`conductivity` stays the reference k̄ of the default signal velocity and the "
        "convection walls' ghosts",
        Text("a file path", "a file path", printable=True),
        rule="one column per axis and the values, each > 0; only with `conductivity.std "
             "= 0` (a deterministic field)",
        shown="– (uniform `conductivity`)"))

    @property
    def rho_c(self) -> float:
        """The mean volumetric heat capacity E[ρ] E[c] [J/(m³ K)] (ρ and c independent)."""
        return float(mean_of(self.density) or 0.0) * float(mean_of(self.specific_heat) or 0.0)


@dataclass(frozen=True)
class ConductivitySpec:
    """Random part of the conductivity: a Gaussian field written as a KL expansion.

    std [W/(m K)] (0 = deterministic), correlation_length (bx, by) [m], covariance name,
    nu (Matérn smoothness), kl_terms (M) or kl_energy (smallest M whose captured
    variance fraction reaches it), kl_method, kl_quadrature (largest Nyström set),
    kl_cluster_tolerance (relative eigenvalue gap below which two KL terms are tied: a
    truncation never splits such a cluster).
    """

    # rule: validate._std_below_mean
    std: float = field(default=0.0, metadata=_meta(
        "W/(m K)", "standard deviation σ of the conductivity field; 0 = deterministic",
        _NONNEG, rule="smaller than `material.conductivity` for a `gaussian` field"))
    correlation_length: tuple[float, ...] = field(default=(0.1, 0.1), metadata=_meta(
        "m", "correlation lengths `[bx, by]` (`[bx, by, bz]` on a 3-D domain) of the "
        "covariance; a single number means the same along every axis", _POSITIVE,
        lengths=(2, 3), rule="one per axis of the domain",
        shown="`[0.1, 0.1]` (3-D: `[0.1, 0.1, 0.1]`)"))
    covariance: str = field(default="exponential", metadata=_meta(
        "-", "covariance family: `exponential` (the paper's separable eq. 8), "
        "`squared_exponential`, `matern`", Registry("covariance")))
    nu: float = field(default=1.5, metadata=_meta(
        "-", "Matérn smoothness ν (used by `matern` only)", Registry("matern_nu")))
    # rule: EXCLUSIVE_KEYS; validate._kl_truncation (>= 1); load.apply_overrides (--set);
    # validate._analytic_kl_clusters (the numerical KL checks its clusters when it is built)
    kl_terms: int | None = field(default=5, metadata=_meta(
        "-", "number M of Karhunen–Loève terms", Bounds(0, 500),
        rule="≥ 1 when `std` > 0 (0 only for a deterministic run); not together with "
             "`kl_energy`; setting `kl_energy` with `--set` removes it; must not split a "
             "cluster of tied eigenvalues (`kl_cluster_tolerance`): on a square with "
             "bx = by the admissible values are 1, 3, 5, 6, 8, 10, 12, …, checked before "
             "the run"))
    # rule: EXCLUSIVE_KEYS; validate._analytic_kl_method (1 only numerically)
    kl_energy: float | None = field(default=None, metadata=_meta(
        "-", "instead of `kl_terms`: the smallest M whose captured variance fraction "
        "reaches this value, extended to the end of its cluster of tied eigenvalues "
        "(the run says so)", Bounds(0.0, 1.0, lo_open=True),
        rule="not together with `kl_terms`; 1 only with `kl_method = \"numerical\"`",
        shown="– (`kl_terms` is used)"))
    # rule: validate._analytic_kl_method
    kl_method: str = field(default="analytic", metadata=_meta(
        "-", "`analytic`: exact eigenpairs of the exponential covariance on the rectangle; "
        "`numerical`: Nyström on the particles, any covariance", Registry("kl_method"),
        rule="`analytic` needs `covariance = \"exponential\"`"))
    kl_quadrature: int = field(default=2500, metadata=_meta(
        "-", "largest quadrature set of the numerical KL: with more particles than this, "
        "the eigenproblem is solved on that many well-spread nodes and interpolated to "
        "every particle", Bounds(16, 20000)))
    kl_cluster_tolerance: float = field(default=1e-8, metadata=_meta(
        "-", "relative gap (λ_m − λ_{m+1}) / λ_m below which consecutive KL eigenvalues "
        "are tied (one cluster, e.g. λ(i, j) = λ(j, i) on a square with bx = by); the "
        "truncation never splits a cluster, since only the whole eigenspace is defined; "
        "0 turns the rule off", Bounds(0.0, 0.1)))
    # rule: validate._lognormal_field
    distribution: str = field(default="gaussian", metadata=_meta(
        "-", "marginal distribution of the field: `gaussian` (k̄ + Σ √λ_m φ_m ξ_m), or "
        "`lognormal` (k = exp g with g a Gaussian field of this covariance and correlation "
        "lengths; `material.conductivity` and `std` are the mean and std of the "
        "untruncated k, so g has variance ln(1 + std²/k̄²) and mean ln k̄ − ln(1 + "
        "std²/k̄²)/2; the KL truncates g, which lowers the variance of k and, slightly, its "
        "mean; the Galerkin matrices are exact and positive definite at any std)",
        DISTRIBUTIONS))


@dataclass(frozen=True)
class ChaosSpec:
    """Total degree p of the Hermite chaos (0 = deterministic run with the mean field)."""

    order: int = field(default=2, metadata=_meta(
        "-", "total degree p of the Hermite chaos, P = (M + p)! / (M! p!) terms; "
        "0 = deterministic run with the mean conductivity", Bounds(0, 12)))
    error_estimate: bool = field(default=False, metadata=_meta(
        "-", "if true, estimate the chaos truncation error of the std per particle and "
        "output time (variables `chaos_error_estimate`, `chaos_error_estimate_max`): the "
        "correction towards order p + 1, driven by the run's Galerkin residual and "
        "started from the initial state's modes of degree p + 1 (every input's chaos "
        "above p enters: a lognormal field, initial temperature, wall or source, a film "
        "coefficient's lever, a random heat capacity's mass), integrated with four "
        "implicit steps per output interval (about 25 % more run time on the default "
        "case)",
        rule="Galerkin runs with `sph.conductivity_mean = \"arithmetic\"` on the "
        "rectangle without `domain.jitter`"))
    adaptive: bool = field(default=False, metadata=_meta(
        "-", "if true, start from total degree `chaos.order` and enrich the index set "
        "anisotropically (the reduced-margin terms that carry half of the estimated "
        "error, Dörfler marking) until `chaos_error_estimate` is at most "
        "`chaos.tolerance` at every particle and output time; the set used is "
        "`multi_index` in results.nc", rule="needs `chaos.tolerance`"))
    tolerance: float | None = field(default=None, metadata=_meta(
        "°C", "the adaptive run's target for the estimated chaos truncation error of the "
        "std", _POSITIVE, shown="– (none)"))
    max_terms: int = field(default=200, metadata=_meta(
        "-", "the adaptive run stops enriching at this many chaos terms (and says so)",
        Bounds(2, 5000)))


@dataclass(frozen=True)
class InitialSpec:
    """Uniform initial temperature [°C]."""

    temperature: float | Uncertain = field(default=20.0, metadata=_meta(
        "°C", "uniform initial temperature" + _UNCERTAIN + " (the same at every particle)",
        _TEMPERATURE))


@dataclass(frozen=True)
class SourceSpec:
    """A uniform volumetric heat source [W/m^3] (negative: a sink)."""

    power_density: float | Uncertain = field(default=0.0, metadata=_meta(
        "W/m³", "uniform volumetric heat source q (negative: a sink), "
        "ρc ∂T/∂t = ∇·(k∇T) + q" + _UNCERTAIN, Bounds()))


@dataclass(frozen=True)
class BoundarySpec:
    """One edge: ``dirichlet`` with a temperature [°C], ``neumann`` with a heat flux
    [W/m^2], positive into the plate (0 = insulated), or ``convection`` with a film
    coefficient [W/(m^2 K)] and an ambient temperature [°C]."""

    # rule (type, temperature, heat_flux): validate._boundary_kind
    type: str = field(default="neumann", metadata=_meta(
        "-", "`dirichlet` (a fixed wall temperature), `neumann` (a given heat flux) or "
        "`convection` (−k ∂T/∂n = h (T − T∞), a film coefficient and an ambient "
        "temperature)",
        BOUNDARY_TYPES,
        rule="required in every `[boundary.<side>]` table; a side without a table is "
        "insulated (`neumann` with `heat_flux = 0`)"))
    temperature: float | Uncertain | None = field(default=None, metadata=_meta(
        "°C", "wall temperature of a `dirichlet` edge" + _UNCERTAIN, _TEMPERATURE,
        rule="required on `dirichlet`, refused on `neumann`", shown="– (required on dirichlet)"))
    heat_flux: float | Uncertain | None = field(default=None, metadata=_meta(
        "W/m²", "heat flux into the plate through a `neumann` edge; 0 = insulated"
        + _UNCERTAIN,
        Bounds(), rule="refused on `dirichlet`", shown="`0.0` on neumann"))
    heat_transfer_coefficient: float | Uncertain | None = field(default=None, metadata=_meta(
        "W/(m² K)", "film coefficient h of a `convection` edge: −k ∂T/∂n = h (T − T∞)"
        + _UNCERTAIN, _POSITIVE, rule="required on `convection`, refused on the other types",
        shown="– (required on convection)"))
    ambient_temperature: float | Uncertain | None = field(default=None, metadata=_meta(
        "°C", "ambient temperature T∞ of a `convection` edge" + _UNCERTAIN, _TEMPERATURE,
        rule="required on `convection`, refused on the other types",
        shown="– (required on convection)"))
    edges: tuple[float, ...] | None = field(default=None, metadata=_meta(
        "-", "polygon edges this table applies to (`edges = [0, 3]`: `edge0` and `edge3`); "
        "the table's own name is then a free label", _NONNEG,
        rule="only with `domain.shape = \"polygon\"`; whole numbers below the number of "
        "vertices, each edge in one table at most"))


#: An edge without a table: no heat flux through it.
INSULATED = BoundarySpec("neumann", None, 0.0)


@dataclass(frozen=True)
class BoundarySet:
    """The four edges of the rectangle (:data:`SIDES`); an edge without a table is
    insulated."""

    left: BoundarySpec = field(default=INSULATED, metadata=_meta(
        "-", "the edge x = −Lx/2"))
    right: BoundarySpec = field(default=INSULATED, metadata=_meta(
        "-", "the edge x = +Lx/2"))
    bottom: BoundarySpec = field(default=INSULATED, metadata=_meta(
        "-", "the edge y = −Ly/2"))
    top: BoundarySpec = field(default=INSULATED, metadata=_meta(
        "-", "the edge y = +Ly/2"))
    back: BoundarySpec = field(default=INSULATED, metadata=_meta(
        "-", "the face z = −Lz/2 (3-D only)"))
    front: BoundarySpec = field(default=INSULATED, metadata=_meta(
        "-", "the face z = +Lz/2 (3-D only)"))
    named: tuple[tuple[str, BoundarySpec], ...] = field(default=(), metadata=_meta(
        "-", "the tables of a shape other than the rectangle, by name", hidden=True))

    @property
    def labels(self) -> tuple[str, ...]:
        """The names of the tables given (a shape's), or the rectangle's four edges and the
        box's back and front."""
        return tuple(n for n, _ in self.named) if self.named else FACES

    def pieces(self, label: str) -> tuple[str, ...]:
        """The boundary pieces that the table ``label`` applies to (its ``edges``, or
        itself)."""
        b = self.side(label)
        if b.edges is not None:
            return tuple(f"edge{int(k)}" for k in b.edges)
        return (label,)

    def side(self, name: str) -> BoundarySpec:
        """The table ``name`` (one of :data:`SIDES`, or of a shape's tables: insulated
        when not given)."""
        for n, b in self.named:
            if n == name:
                return b
        if self.named or name not in FACES:
            return INSULATED
        return getattr(self, name)  # type: ignore[no-any-return]

    def walls(self, names: Sequence[str] = SIDES) -> dict[str, Wall]:
        """The boundary pieces ``names`` (default the rectangle's four edges) as the
        numerics' plain :class:`~sssph.sph.domain.Wall` data; a piece without a table
        is insulated."""
        label_of = {p: label for label in self.labels for p in self.pieces(label)}
        out = {}
        for name in names:
            b = self.side(label_of[name]) if name in label_of else INSULATED
            t, q = mean_of(b.temperature), mean_of(b.heat_flux)
            if b.type == "convection" and b.heat_transfer_coefficient is not None:
                out[name] = Wall.convection(mean_of(b.heat_transfer_coefficient) or 0.0,
                                            mean_of(b.ambient_temperature) or 0.0)
                continue
            out[name] = (Wall.dirichlet(t) if b.type == "dirichlet" and t is not None
                         else Wall.neumann(q or 0.0))
        return out


@dataclass(frozen=True)
class TimeSpec:
    """Time stepping: end time and output interval [s], integrator name, optional dt [s].

    courant : C in dt = C rho c h^2 / k_max for explicit steps; tolerance : relative
    residual of the implicit solves; startup_steps : implicit-Euler half steps that
    start Crank-Nicolson.
    """

    end: float = field(default=60.0, metadata=_meta("s", "end time", _POSITIVE))
    # rule: validate._output_times
    output_interval: float = field(default=15.0, metadata=_meta(
        "s", "time between outputs; the outputs are at 0, interval, 2 interval, …, end",
        _POSITIVE, rule="at most `time.end`, and divides it; at most 10⁶ output times"))
    integrator: str = field(default="auto", metadata=_meta(
        "-", "`auto` (the explicit `predictor-corrector` when its stable step reaches "
        "`end` in at most 10⁴ steps, else `crank-nicolson` with dt = output_interval / 30; "
        "the choice and its reason are printed and stored in results.nc), "
        "`predictor-corrector` (explicit midpoint, the paper's), `crank-nicolson` "
        "(A-stable; conjugate gradients with the mean-block preconditioner), "
        "`backward-euler` (first order, L-stable)", Registry("integrator")))
    # rule: validate._step_size (the stability limit: checked when the run starts)
    dt: float | None = field(default=None, metadata=_meta(
        "s", "time step", _POSITIVE,
        rule="at most `time.output_interval`; an explicit dt above the stability limit "
        "is refused; at most 10⁹ steps",
        shown="explicit: C ρc h² / k_max with k_max = k̄ + r_{p+1} σ_M (the Galerkin "
        "bound); implicit: output_interval / 30"))
    # rule: checked against the scheme's limit when the run starts
    courant: float = field(default=0.1, metadata=_meta(
        "-", "C in the explicit default dt = C ρc h² / k_max", Bounds(0.0, 1.0, lo_open=True),
        rule="above 0.25 it is checked against the scheme's stability limit (0.347 for "
             "the cubic spline at h/dx = 1.3)"))
    tolerance: float = field(default=1e-10, metadata=_meta(
        "-", "relative residual at which the implicit solves stop",
        Bounds(0.0, 1e-2, lo_open=True)))
    # rule: validate._startup_pairs (even); the solver uses at most the first interval's
    startup_steps: int = field(default=4, metadata=_meta(
        "-", "implicit-Euler half steps that start Crank–Nicolson (Rannacher start-up): "
        "the first startup_steps / 2 steps are each taken as two implicit-Euler half steps",
        Bounds(0, 100), rule="even (half steps come in pairs, one pair per step); at most "
        "twice the steps of the first output interval are used"))


@dataclass(frozen=True)
class SphSpec:
    """SPH options: pair conductivity ``arithmetic`` ((k_i+k_j)/2, conservative) or
    ``neighbour`` (the paper's k_j), the Laplacian correction, and the artificial
    diffusion coefficient alpha_u of the paper's eq. (18) (0 = off) with its signal
    velocity [m/s] (default: thermal diffusivity / shorter side)."""

    conductivity_mean: str = field(default="arithmetic", metadata=_meta(
        "-", "pair conductivity: `arithmetic` (k_i + k_j)/2 (symmetric, conserves energy) "
        "or `neighbour` (the paper's k_j, eq. 17; not conservative for a varying k)",
        CONDUCTIVITY_MEANS))
    laplacian_correction: bool = field(default=True, metadata=_meta(
        "-", "renormalise the SPH Laplacian so that it is exact for quadratics "
        "(second order)"))
    artificial_diffusion: float = field(default=0.0, metadata=_meta(
        "-", "α_u of the paper's eq. (18); 0 = off. With fixed particles it adds a "
        "diffusion of about α_u v_sig h to every chaos mode, a first-order (O(h)) error; "
        "it is not needed for stability", _NONNEG))
    signal_velocity: float | None = field(default=None, metadata=_meta(
        "m/s", "signal velocity v_sig of eq. (18)", _POSITIVE,
        shown="a / min(Lx, Ly) with a = k̄ / (ρc), independent of h"))
    operator: str = field(default="compiled", metadata=_meta(
        "-", "implementation of the Galerkin operator: `compiled` (numba; on the lattice, "
        "a stencil kernel for the interior rows), `tiled` (numba, CSR pairs for every "
        "row) or `scipy` (sparse reference)", Registry("operator")))


@dataclass(frozen=True)
class OutputSpec:
    """Output: formats (netcdf, vtk, png), optional exceedance threshold [°C] and the
    number of surrogate samples that estimate P(T > threshold), and its seed;
    checkpoint_interval [s of simulated time] between restart checkpoints written to
    the output directory (None: only when the run is interrupted)."""

    formats: tuple[str, ...] = field(default=OUTPUT_FORMATS, metadata=_meta(
        "-", "what to write: `netcdf` (results.nc), `vtk` (vtk/results.pvd and one .vtu "
        "per output time), `png` (figures/)", OUTPUT_FORMATS,
        rule="a list drawn from these (a single string is accepted)"))
    threshold: float | None = field(default=None, metadata=_meta(
        "°C", "if set, P(T > threshold) per particle and output time is estimated by "
        "sampling the chaos surrogate (variable `exceedance`)", Bounds(),
        shown="– (off)"))
    exceedance_samples: int = field(default=20000, metadata=_meta(
        "-", "surrogate samples that estimate `exceedance`", Bounds(100, 10**8)))
    seed: int = field(default=12345, metadata=_meta(
        "-", "seed of the `exceedance` samples", _NONNEG))
    checkpoint_interval: float | None = field(default=None, metadata=_meta(
        "s", "simulated time between restart checkpoints written to the output directory "
        "(continue with `sssph run --resume DIR`)", _POSITIVE,
        shown="– (a checkpoint only when the run is interrupted)"))
    quantiles: tuple[float, ...] = field(default=(0.05, 0.5, 0.95), metadata=_meta(
        "-", "quantile levels of the probes' time series and of the quantile map",
        Bounds(0.0, 1.0, lo_open=True), rule="a list of levels in (0, 1]"))
    quantile_map: bool = field(default=False, metadata=_meta(
        "-", "if true, the quantiles of T at `output.quantiles` per particle and output "
        "time (variable `quantile`, figure `quantile_map.png`), from "
        "`output.exceedance_samples` seeded samples of the chaos surrogate (the same "
        "samples as `exceedance`)"))
    probes: tuple[tuple[float, ...], ...] = field(default=(), metadata=_meta(
        "m", "sensor points `[[x, y], ...]` (3-D: `[[x, y, z], ...]`) inside the domain: mean, std and quantiles "
        "at every step (or `output.probe_interval`), interpolated from the particles "
        "(variables `probe_*`, figures `probe_NAME.png`)", rule="points inside the domain",
        shown="[] (none)"))
    probe_names: tuple[str, ...] = field(default=(), metadata=_meta(
        "-", "a name per probe (default `p0`, `p1`, …)", Text(shown="distinct names"),
        shown="[] (p0, p1, …)"))
    probe_interval: float | None = field(default=None, metadata=_meta(
        "s", "simulated time between probe records (each at the step nearest to a multiple "
        "of it, and the last step)", _POSITIVE, shown="– (every step, at most 2 000 records)"))


@dataclass(frozen=True)
class MethodSpec:
    """How the stochastic problem is solved: intrusive ``galerkin`` (default),
    ``monte-carlo`` or ``collocation`` over the same particles and operators."""

    name: str = field(default="galerkin", metadata=_meta(
        "-", "`galerkin` (intrusive), `monte-carlo` or `collocation`, over the same "
        "particles and operators (also `sssph run --method NAME`)", METHODS))
    samples: int = field(default=1000, metadata=_meta(
        "-", "Monte Carlo samples", Bounds(2, 10**8)))
    seed: int = field(default=2024, metadata=_meta("-", "Monte Carlo seed", _NONNEG))
    sampling: str = field(default="random", metadata=_meta(
        "-", "Monte Carlo points: `random`, `latin-hypercube` or scrambled `sobol` "
        "(scipy.stats.qmc)", SAMPLINGS))
    level: int = field(default=3, metadata=_meta(
        "-", "collocation level L: L Gauss–Hermite points in the finest 1-D rule, for both "
        "grids (`tensor`: L^M nodes; `smolyak`: the sparse combination of those rules); "
        "level p + 1 projects order-p chaos exactly for polynomial responses",
        Bounds(1, 12)))
    grid: str = field(default="tensor", metadata=_meta(
        "-", "collocation grid: `tensor` Gauss–Hermite or `smolyak` sparse grid", GRIDS))
    scheduler: str | None = field(default=None, metadata=_meta(
        "-", "address of an existing Dask scheduler, e.g. `tcp://127.0.0.1:8786` "
        "(also `sssph run --scheduler`)",
        Text(expected="an address string such as 'tcp://127.0.0.1:8786'", printable=True),
        shown="– (a local cluster)"))
    batch_size: int | None = field(default=None, metadata=_meta(
        "-", "samples per task; a batch is solved as one (N, S) state", Bounds(1, 10**8),
        shown="automatic (about 3 batches per worker, at most 64 samples)"))
    workers: int | None = field(default=None, metadata=_meta(
        "-", "local Dask workers; 1 without a scheduler runs in-process, serially "
        "(same numbers)", Bounds(1, 1024), shown="the machine's cores"))
    cache_dir: str | None = field(default=None, metadata=_meta(
        "-", "where finished batches are checkpointed (one `.npz` each, keyed by a hash of "
        "the case), so that an interrupted sampling run resumes without recomputing them; "
        "removed after a complete run",
        Text("a directory path, or `\"off\"` (no checkpoints)", 'a directory path or "off"',
             printable=True),
        shown="`$SSSPH_CACHE_DIR`, else `~/.cache/sssph`"))


@dataclass(frozen=True)
class Case:
    """A fully resolved, validated case."""

    name: str = field(default="case", metadata=_meta(
        "-", "case name; the default output directory is `results/<name>/`",
        Text("a non-empty string without slashes", "a non-empty printable string without "
             "slashes (it names the output directory)", printable=True),
        # rule: validate._directory_name
        shown="the file stem (a built-in case: its name)"))
    description: str = field(default="", metadata=_meta(
        "-", "one line shown by `sssph cases`", Text()))
    domain: DomainSpec = field(default=DomainSpec(), metadata=_meta(
        "-", "The plate and its particles."))
    material: MaterialSpec = field(default=MaterialSpec(), metadata=_meta(
        "-", "Material data."))
    conductivity: ConductivitySpec = field(default=ConductivitySpec(), metadata=_meta(
        "-", "The random part of the conductivity: a Gaussian field k(x, ξ) = k̄ + "
        "Σ √λ_m φ_m(x) ξ_m written as a Karhunen–Loève expansion."))
    chaos: ChaosSpec = field(default=ChaosSpec(), metadata=_meta(
        "-", "The Hermite polynomial chaos of the temperature."))
    initial: InitialSpec = field(default=InitialSpec(), metadata=_meta(
        "-", "The initial condition."))
    source: SourceSpec = field(default=SourceSpec(), metadata=_meta(
        "-", "A uniform volumetric heat source (default none)."))
    boundary: BoundarySet = field(default=BoundarySet(), metadata=_meta(
        "-", "One table per edge: `[boundary.left]` (x = −Lx/2), `[boundary.right]`, "
        "`[boundary.bottom]` (y = −Ly/2), `[boundary.top]`, and on a 3-D domain the faces "
        "`[boundary.back]` (z = −Lz/2) and `[boundary.front]`; a shape's tables take its "
        "boundary names; an edge or face without a table is insulated."))
    time: TimeSpec = field(default=TimeSpec(), metadata=_meta(
        "-", "Time stepping."))
    sph: SphSpec = field(default=SphSpec(), metadata=_meta(
        "-", "SPH discretisation options."))
    output: OutputSpec = field(default=OutputSpec(), metadata=_meta(
        "-", "What is written, and restart checkpoints."))
    method: MethodSpec = field(default=MethodSpec(), metadata=_meta(
        "-", "How the stochastic problem is solved, and where the sampling methods run."))

    # ------------------------------------------------------------------ conversions
    def to_dict(self) -> dict[str, Any]:
        """Nested plain dict of every key (None values left out, as TOML has no null)."""
        out = _strip_none(dataclasses.asdict(self))
        if self.domain.shape != "rectangle":      # each shape writes its own keys only
            out["domain"].pop("size", None)
        if self.domain.shape != "polygon" and not self.domain.holes:
            out["domain"].pop("holes", None)
        out["boundary"].pop("named", None)
        if self.domain.dim == 2:
            out["boundary"].pop("back", None)
            out["boundary"].pop("front", None)
        if self.domain.shape != "rectangle":
            out["boundary"] = {n: _strip_none(dataclasses.asdict(b))
                               for n, b in self.boundary.named}
        return out  # type: ignore[no-any-return]

    def to_toml(self, source: str | None = None) -> str:
        """The resolved case as TOML text; :func:`load_case` reads it back unchanged.

        Arrays are written on one line. Given ``source``, the TOML text the case was read
        from, its layout and comments are kept: its values are updated to the resolved
        ones (a key the resolution removed is dropped) and the keys it lacks (defaults,
        overrides) are added to their tables."""
        import tomlkit

        doc = tomlkit.document()
        if source is not None:
            try:
                doc = tomlkit.parse(source)
            except tomlkit.exceptions.TOMLKitError:       # pragma: no cover - read before
                doc = tomlkit.document()
        _merge_toml(doc, self.to_dict())
        return tomlkit.dumps(doc)

    @property
    def stochastic(self) -> bool:
        """True when the conductivity or a scalar input is random and the chaos order is
        positive."""
        return ((self.conductivity.std > 0.0 or bool(self.random_inputs()))
                and self.chaos.order > 0)

    @property
    def random_conductivity(self) -> bool:
        """True when the conductivity field is random (``conductivity.std`` > 0)."""
        return self.conductivity.std > 0.0

    def random_inputs(self) -> list[tuple[str, Uncertain]]:
        """The random scalar inputs as ``(key, Uncertain)`` in the order of
        :meth:`random_input_keys` (each one random variable, after the KL terms)."""
        out = []
        for key in self.random_input_keys():
            table, *rest = key.split(".")
            obj: Any = getattr(self, table)
            for part in rest:
                obj = obj.side(part) if isinstance(obj, BoundarySet) else getattr(obj, part)
            if isinstance(obj, Uncertain) and obj.random:
                out.append((key, obj))
        return out

    def input_specs(self) -> tuple[InputSpec, ...]:
        """The random scalar inputs as typed records (:class:`~sssph.inputs.InputSpec`:
        key, kind, wall, law), in the order of :meth:`random_inputs` (their germs)."""
        out = []
        for key, u in self.random_inputs():
            parts = key.split(".")
            wall = parts[1] if parts[0] == "boundary" else None
            kind = _INPUT_KINDS[parts[2] if wall is not None else key]
            out.append(InputSpec(key, kind, wall, float(u.mean), float(u.std),
                                 u.distribution))
        return tuple(out)

    def boundary_labels(self) -> tuple[str, ...]:
        """The boundary tables' names: the rectangle's four edges, or the tables given for
        another shape (its other boundaries are insulated)."""
        if self.domain.shape == "rectangle":
            return FACES if self.domain.dim == 3 else SIDES
        return tuple(n for n, _ in self.boundary.named)

    def random_input_keys(self) -> tuple[str, ...]:
        """The keys that may hold a random scalar, in variable order:
        :data:`RANDOM_INPUT_KEYS` for the rectangle, the same with the shape's boundary
        tables (in the order given) for another shape."""
        if self.domain.shape == "rectangle" and self.domain.dim == 2:
            return RANDOM_INPUT_KEYS
        return tuple([f"boundary.{s}.{k}" for s in self.boundary_labels()
                      for k in _BOUNDARY_RANDOM] + list(_OTHER_RANDOM))

    def replace(self, **sections: Any) -> "Case":
        """A copy with whole sections replaced (``case.replace(chaos=ChaosSpec(3))``)."""
        return dataclasses.replace(self, **sections)


def _strip_none(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _strip_none(v) for k, v in obj.items() if v is not None}
    if isinstance(obj, tuple):
        return [_strip_none(v) for v in obj]
    return obj


def _merge_toml(container: Any, resolved: dict[str, Any]) -> None:
    """Make the tomlkit ``container`` hold exactly ``resolved`` (nested dicts), keeping
    its items (and their comments) where the value is unchanged."""
    import tomlkit
    from tomlkit.items import InlineTable, Table

    for key in [k for k in container if k not in resolved]:
        del container[key]
    for key, value in resolved.items():
        cur = container.get(key)
        if isinstance(value, dict):
            if isinstance(cur, Table):
                _merge_toml(cur, value)
            elif isinstance(cur, InlineTable) and cur.unwrap() == value:
                continue
            elif isinstance(cur, InlineTable) or isinstance(container, InlineTable):
                inline = tomlkit.inline_table()
                inline.update(value)
                container[key] = inline
            else:
                table = tomlkit.table(is_super_table=not value or all(
                    isinstance(v, dict) for v in value.values()))
                _merge_toml(table, value)
                container[key] = table
        elif cur is None or _unwrap(cur) != value:
            container[key] = value


def _unwrap(item: Any) -> Any:
    return item.unwrap() if hasattr(item, "unwrap") else item
