"""Case files: TOML loading, validation, ``--set`` overrides and the built-in cases.

A case is parsed once into frozen dataclasses (one per TOML table); nothing is read
at import time and no string is evaluated. Every key is validated, and an unknown or
bad key raises :class:`~sssph.errors.CaseError` whose one-line message names the key
and what is allowed.

The keys are a public contract; ``docs/case-reference.md`` documents each of them.

Examples
--------
>>> case = load_case("paper-dirichlet", overrides=["domain.resolution=20", "chaos.order=0"])
>>> case.domain.resolution, case.chaos.order
(20, 0)
>>> case.boundary.left.temperature
100.0
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import tomli_w

from sssph.errors import CaseError
from sssph.sph.domain import SIDES, Wall, lattice_shape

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
    "load_case",
    "builtin_cases",
    "parse_override",
    "apply_overrides",
    "case_from_dict",
    "SIDES",
    "OUTPUT_FORMATS",
]

OUTPUT_FORMATS = ("netcdf", "vtk", "png")
KL_METHODS = ("analytic", "numerical")
CONDUCTIVITY_MEANS = ("arithmetic", "neighbour")
METHODS = ("galerkin", "monte-carlo", "collocation")
SAMPLINGS = ("random", "latin-hypercube", "sobol")
GRIDS = ("tensor", "smolyak")
DISTRIBUTIONS = ("gaussian",)


# --------------------------------------------------------------------------- key metadata
# Every field below carries metadata: "unit" ("-" when it has none), "doc" (its meaning),
# "allowed" (the values its validation accepts: a Bounds, a Registry, a tuple of choices
# or a sentence), "rule" (a further condition the validation enforces) and "shown"
# (how to show a default that is not a plain value). sssph.config.reference renders them as the
# case reference; tests/test_docs.py checks the bounds against the validation below.
@dataclass(frozen=True)
class Bounds:
    """The numeric range that the validation of a key enforces.

    ``lo <= value`` (``lo < value`` when ``lo_open``) and ``value <= hi``; None: no bound.
    For a pair such as ``domain.size`` it applies to each value.
    """

    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False


@dataclass(frozen=True)
class Registry:
    """The allowed values of a key are the names registered under ``kind``."""

    kind: str


def _meta(unit: str, doc: str, allowed: Any = None, *, rule: str | None = None,
          shown: str | None = None) -> dict[str, Any]:
    """Metadata of one case key (see the comment above)."""
    return {"unit": unit, "doc": doc, "allowed": allowed, "rule": rule, "shown": shown}


_POSITIVE = Bounds(0.0, lo_open=True)
_NONNEG = Bounds(0.0)
_ABOVE_ABSOLUTE_ZERO = Bounds(-273.15)
_ANY_NUMBER = "any finite number"


# --------------------------------------------------------------------------- sections
@dataclass(frozen=True)
class DomainSpec:
    """Rectangle [-Lx/2, Lx/2] x [-Ly/2, Ly/2] filled with a particle lattice.

    size : (Lx, Ly) [m]; resolution : particles along x (dx = Lx / resolution);
    smoothing_ratio : h / dx; kernel : smoothing kernel name (registry in
    :mod:`sssph.sph.smoothing`).
    """

    size: tuple[float, float] = field(default=(0.1, 0.1), metadata=_meta(
        "m", "rectangle `[Lx, Ly]`, centred at the origin; a single number means both",
        _POSITIVE))
    resolution: int = field(default=50, metadata=_meta(
        "-", "particles along x: dx = Lx / resolution, ny = round(Ly / dx) rows along y, "
        "dy = Ly / ny", Bounds(2, 20000),
        rule="ny must be at least 2, and the kernel support 2h at most half the shorter "
        "side"))
    smoothing_ratio: float = field(default=1.3, metadata=_meta(
        "-", "smoothing length in particle spacings, h / dx", Bounds(0.5, 4.0, lo_open=True),
        rule="> 0.5 so that the kernel support 2h reaches the nearest neighbours "
             "(r < 2h is strict); with `sph.laplacian_correction = false` also where the "
             "uncorrected lattice Laplacian conducts within 5 % of the right rate "
             "(h/dx ≳ 0.88 for the cubic spline)"))
    kernel: str = field(default="cubic_spline", metadata=_meta(
        "-", "smoothing kernel (`cubic_spline`: the paper's eq. 4)", Registry("kernel")))


@dataclass(frozen=True)
class MaterialSpec:
    """Density rho [kg/m^3], specific heat c [J/(kg K)], mean conductivity k [W/(m K)]."""

    density: float = field(default=7850.0, metadata=_meta("kg/m³", "density ρ", _POSITIVE))
    specific_heat: float = field(default=490.0, metadata=_meta(
        "J/(kg K)", "specific heat c", _POSITIVE))
    conductivity: float = field(default=50.0, metadata=_meta(
        "W/(m K)", "mean thermal conductivity k̄", _POSITIVE))


@dataclass(frozen=True)
class ConductivitySpec:
    """Random part of the conductivity: a Gaussian field written as a KL expansion.

    std [W/(m K)] (0 = deterministic), correlation_length (bx, by) [m], covariance name,
    nu (Matérn smoothness), kl_terms (M) or kl_energy (smallest M whose captured
    variance fraction reaches it), kl_method, kl_quadrature (largest Nyström set),
    kl_cluster_tolerance (relative eigenvalue gap below which two KL terms are tied: a
    truncation never splits such a cluster).
    """

    std: float = field(default=0.0, metadata=_meta(
        "W/(m K)", "standard deviation σ of the conductivity field; 0 = deterministic",
        _NONNEG, rule="smaller than `material.conductivity`"))
    correlation_length: tuple[float, float] = field(default=(0.1, 0.1), metadata=_meta(
        "m", "correlation lengths `[bx, by]` of the covariance; a single number means both",
        _POSITIVE))
    covariance: str = field(default="exponential", metadata=_meta(
        "-", "covariance family: `exponential` (the paper's separable eq. 8), "
        "`squared_exponential`, `matern`", Registry("covariance")))
    nu: float = field(default=1.5, metadata=_meta(
        "-", "Matérn smoothness ν (used by `matern` only)", (1.5, 2.5)))
    kl_terms: int | None = field(default=5, metadata=_meta(
        "-", "number M of Karhunen–Loève terms", Bounds(0, 500),
        rule="≥ 1 when `std` > 0 (0 only for a deterministic run); not together with "
             "`kl_energy`; setting `kl_energy` with `--set` removes it; must not split a "
             "cluster of tied eigenvalues (`kl_cluster_tolerance`): on a square with "
             "bx = by the admissible values are 1, 3, 5, 6, 8, 10, 12, …, checked before "
             "the run"))
    kl_energy: float | None = field(default=None, metadata=_meta(
        "-", "instead of `kl_terms`: the smallest M whose captured variance fraction "
        "reaches this value, extended to the end of its cluster of tied eigenvalues "
        "(the run says so)", Bounds(0.0, 1.0, lo_open=True),
        rule="not together with `kl_terms`; 1 only with `kl_method = \"numerical\"`",
        shown="– (`kl_terms` is used)"))
    kl_method: str = field(default="analytic", metadata=_meta(
        "-", "`analytic`: exact eigenpairs of the exponential covariance on the rectangle; "
        "`numerical`: Nyström on the particles, any covariance", KL_METHODS,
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
    distribution: str = field(default="gaussian", metadata=_meta(
        "-", "marginal distribution of the field", DISTRIBUTIONS))


@dataclass(frozen=True)
class ChaosSpec:
    """Total degree p of the Hermite chaos (0 = deterministic run with the mean field)."""

    order: int = field(default=2, metadata=_meta(
        "-", "total degree p of the Hermite chaos, P = (M + p)! / (M! p!) terms; "
        "0 = deterministic run with the mean conductivity", Bounds(0, 12)))


@dataclass(frozen=True)
class InitialSpec:
    """Uniform initial temperature [°C]."""

    temperature: float = field(default=20.0, metadata=_meta(
        "°C", "uniform initial temperature", _ABOVE_ABSOLUTE_ZERO))


@dataclass(frozen=True)
class BoundarySpec:
    """One edge: ``dirichlet`` with a temperature [°C] or ``neumann`` with a heat flux
    [W/m^2], positive into the plate (0 = insulated)."""

    type: str = field(default="neumann", metadata=_meta(
        "-", "`dirichlet` (a fixed wall temperature) or `neumann` (a given heat flux)",
        ("dirichlet", "neumann"),
        rule="required in every `[boundary.<side>]` table; a side without a table is "
        "insulated (`neumann` with `heat_flux = 0`)"))
    temperature: float | None = field(default=None, metadata=_meta(
        "°C", "wall temperature of a `dirichlet` edge", _ABOVE_ABSOLUTE_ZERO,
        rule="required on `dirichlet`, refused on `neumann`", shown="– (required on dirichlet)"))
    heat_flux: float | None = field(default=None, metadata=_meta(
        "W/m²", "heat flux into the plate through a `neumann` edge; 0 = insulated",
        _ANY_NUMBER, rule="refused on `dirichlet`", shown="`0.0` on neumann"))


@dataclass(frozen=True)
class BoundarySet:
    """The four edges of the rectangle."""

    left: BoundarySpec = field(default=BoundarySpec(), metadata=_meta(
        "-", "the edge x = −Lx/2"))
    right: BoundarySpec = field(default=BoundarySpec(), metadata=_meta(
        "-", "the edge x = +Lx/2"))
    bottom: BoundarySpec = field(default=BoundarySpec(), metadata=_meta(
        "-", "the edge y = −Ly/2"))
    top: BoundarySpec = field(default=BoundarySpec(), metadata=_meta(
        "-", "the edge y = +Ly/2"))

    def side(self, name: str) -> BoundarySpec:
        """The boundary on side ``name`` (one of :data:`SIDES`)."""
        return getattr(self, name)  # type: ignore[no-any-return]

    def walls(self) -> dict[str, Wall]:
        """The four edges as the numerics' plain :class:`~sssph.sph.domain.Wall` data."""
        out = {}
        for name in SIDES:
            b = self.side(name)
            out[name] = (Wall.dirichlet(b.temperature) if b.type == "dirichlet"
                         and b.temperature is not None else Wall.neumann(b.heat_flux or 0.0))
        return out


@dataclass(frozen=True)
class TimeSpec:
    """Time stepping: end time and output interval [s], integrator name, optional dt [s].

    courant : C in dt = C rho c h^2 / k_max for explicit steps; tolerance : relative
    residual of the implicit solves; startup_steps : implicit-Euler half steps that
    start Crank-Nicolson.
    """

    end: float = field(default=60.0, metadata=_meta("s", "end time", _POSITIVE))
    output_interval: float = field(default=15.0, metadata=_meta(
        "s", "time between outputs; the outputs are at 0, interval, 2 interval, …, end",
        _POSITIVE, rule="at most `time.end`, and divides it; at most 10⁶ output times"))
    integrator: str = field(default="predictor-corrector", metadata=_meta(
        "-", "`predictor-corrector` (explicit midpoint, the paper's), `crank-nicolson` "
        "(A-stable; conjugate gradients with the mean-block preconditioner), "
        "`backward-euler` (first order, L-stable)", Registry("integrator")))
    dt: float | None = field(default=None, metadata=_meta(
        "s", "time step", _POSITIVE,
        rule="at most `time.output_interval`; an explicit dt above the stability limit "
        "is refused; at most 10⁹ steps",
        shown="explicit: C ρc h² / k_max with k_max = k̄ + r_{p+1} σ_M (the Galerkin "
        "bound); implicit: output_interval / 30"))
    courant: float = field(default=0.1, metadata=_meta(
        "-", "C in the explicit default dt = C ρc h² / k_max", Bounds(0.0, 1.0, lo_open=True),
        rule="above 0.25 it is checked against the scheme's stability limit (0.347 for "
             "the cubic spline at h/dx = 1.3)"))
    tolerance: float = field(default=1e-10, metadata=_meta(
        "-", "relative residual at which the implicit solves stop",
        Bounds(0.0, 1e-2, lo_open=True)))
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
        "sampling the chaos surrogate (variable `exceedance`)", _ANY_NUMBER,
        shown="– (off)"))
    exceedance_samples: int = field(default=20000, metadata=_meta(
        "-", "surrogate samples that estimate `exceedance`", Bounds(100, 10**8)))
    seed: int = field(default=12345, metadata=_meta(
        "-", "seed of the `exceedance` samples", _NONNEG))
    checkpoint_interval: float | None = field(default=None, metadata=_meta(
        "s", "simulated time between restart checkpoints written to the output directory "
        "(continue with `sssph run --resume DIR`)", _POSITIVE,
        shown="– (a checkpoint only when the run is interrupted)"))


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
        "(also `sssph run --scheduler`)", "a string", shown="– (a local cluster)"))
    batch_size: int | None = field(default=None, metadata=_meta(
        "-", "samples per task; a batch is solved as one (N, S) state", Bounds(1),
        shown="automatic (about 3 batches per worker, at most 64 samples)"))
    workers: int | None = field(default=None, metadata=_meta(
        "-", "local Dask workers; 1 without a scheduler runs in-process, serially "
        "(same numbers)", Bounds(1, 1024), shown="the machine's cores"))
    cache_dir: str | None = field(default=None, metadata=_meta(
        "-", "where finished batches are checkpointed (one `.npz` each, keyed by a hash of "
        "the case), so that an interrupted sampling run resumes without recomputing them; "
        "removed after a complete run", "a directory path, or `\"off\"` (no checkpoints)",
        shown="`$SSSPH_CACHE_DIR`, else `~/.cache/sssph`"))


@dataclass(frozen=True)
class Case:
    """A fully resolved, validated case."""

    name: str = field(default="case", metadata=_meta(
        "-", "case name; the default output directory is `results/<name>/`",
        "a non-empty string without slashes",
        shown="the file stem (a built-in case: its name)"))
    description: str = field(default="", metadata=_meta(
        "-", "one line shown by `sssph cases`", "a string"))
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
    boundary: BoundarySet = field(default=BoundarySet(), metadata=_meta(
        "-", "One table per edge: `[boundary.left]` (x = −Lx/2), `[boundary.right]`, "
        "`[boundary.bottom]` (y = −Ly/2), `[boundary.top]`; an edge without a table is "
        "insulated."))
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
        return _strip_none(dataclasses.asdict(self))

    def to_toml(self) -> str:
        """The resolved case as TOML text; :func:`load_case` reads it back unchanged."""
        return tomli_w.dumps(self.to_dict())

    @property
    def stochastic(self) -> bool:
        """True when the conductivity is random and the chaos order is positive."""
        return self.conductivity.std > 0.0 and self.chaos.order > 0

    def replace(self, **sections: Any) -> "Case":
        """A copy with whole sections replaced (``case.replace(chaos=ChaosSpec(3))``)."""
        return dataclasses.replace(self, **sections)


def _strip_none(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _strip_none(v) for k, v in obj.items() if v is not None}
    if isinstance(obj, tuple):
        return [_strip_none(v) for v in obj]
    return obj


# --------------------------------------------------------------------------- validation
#: Largest integer a case key accepts (TOML integers are 64-bit).
INT_MAX = 2**63 - 1
#: At most this many particle rows along y (as ``domain.resolution`` along x).
MAX_ROWS = 20000
#: At most this many output times (``time.end / time.output_interval + 1``).
MAX_OUTPUTS = 10**6
#: Highest temperature [°C] accepted (its square, in the moments, stays finite).
MAX_TEMPERATURE = 1e12
#: At most this many time steps (a given ``time.dt``, or the explicit stability bound).
MAX_STEPS = 10**9
#: Largest relative error of the uncorrected lattice Laplacian's conduction rate that
#: ``sph.laplacian_correction = false`` accepts (:func:`sssph.sph.conduction.lattice_conduction_rates`).
UNCORRECTED_RATE_TOLERANCE = 0.05


def _fail(key: str, msg: str) -> CaseError:
    return CaseError(key, msg)


def _show(v: Any, width: int = 60) -> str:
    """The bad value as the user wrote it, on one line and at most ``width`` characters
    (``repr`` escapes newlines and control characters)."""
    if isinstance(v, int) and not isinstance(v, bool) and v.bit_length() > 4 * width:
        return f"an integer of about {int(v.bit_length() * math.log10(2)) + 1} digits"
    try:
        text = repr(v)
    except Exception:  # pragma: no cover - a user object with a broken repr
        text = f"<{type(v).__name__}>"
    return text if len(text) <= width else text[: width - 3] + "..."


def _name(k: Any) -> str:
    """A key as it appears in a message: as written when it is plain printable text,
    else quoted as a TOML key with escapes (``"a\\nb"``, ``""``), on one line."""
    if not isinstance(k, str):
        return _show(k, 40)
    if 0 < len(k) <= 40 and k.isprintable() and k.strip() == k \
            and not any(c in k for c in "'\"\\"):
        return k
    inner = "".join(c if c.isprintable() and c not in "\"\\" else
                    ("\\" + c if c in "\"\\" else repr(c)[1:-1]) for c in k)
    return f'"{inner}"' if len(inner) <= 40 else f'"{inner[:37]}..."'


def _float(v: Any) -> float | None:
    """``v`` as a float, or None if it is not a number (bools are not numbers)."""
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return None
    try:
        return float(v)
    except OverflowError:                      # an int beyond the float range
        return math.inf if v > 0 else -math.inf


def _num(raw: Mapping[str, Any], key: str, prefix: str, default: float | None, *,
         positive: bool = False, nonneg: bool = False, optional: bool = False,
         lo: float | None = None, hi: float | None = None) -> float | None:
    full = f"{prefix}.{key}"
    if key not in raw:
        return default
    v = raw[key]
    if v is None and optional:
        return None
    f = _float(v)
    if f is None:
        raise _fail(full, f"expected a number, got {_show(v)}")
    if not math.isfinite(f):
        raise _fail(full, f"expected a finite number, got {_show(v)}")
    if positive and f <= 0:
        raise _fail(full, f"must be > 0, got {f:g}")
    if nonneg and f < 0:
        raise _fail(full, f"must be >= 0, got {f:g}")
    if lo is not None and f < lo:
        raise _fail(full, f"must be >= {lo:g}, got {f:g}")
    if hi is not None and f > hi:
        raise _fail(full, f"must be <= {hi:g}, got {f:g}")
    return f


def _int(raw: Mapping[str, Any], key: str, prefix: str, default: int | None, *,
         lo: int | None = None, hi: int | None = None) -> int | None:
    full = f"{prefix}.{key}"
    if key not in raw:
        return default
    v = raw[key]
    if isinstance(v, float) and v.is_integer():
        v = int(v)
    if isinstance(v, bool) or not isinstance(v, int):
        raise _fail(full, f"expected an integer, got {_show(v)}")
    hi = INT_MAX if hi is None else hi
    if lo is not None and v < lo:
        raise _fail(full, f"must be >= {lo}, got {_show(v)}")
    if v > hi:
        raise _fail(full, f"must be <= {hi}, got {_show(v)}")
    return v


def _choice(raw: Mapping[str, Any], key: str, prefix: str, default: str,
            choices: Iterable[str]) -> str:
    full = f"{prefix}.{key}"
    if key not in raw:
        return default
    v = raw[key]
    choices = sorted(choices)
    if not isinstance(v, str) or v not in choices:
        hint = ""
        if isinstance(v, str):
            close = difflib.get_close_matches(v, choices, n=1)
            hint = f" (did you mean '{close[0]}'?)" if close else ""
        raise _fail(full, f"unknown value {_show(v)}{hint}; allowed: {', '.join(choices)}")
    return v


def _bool(raw: Mapping[str, Any], key: str, prefix: str, default: bool) -> bool:
    if key not in raw:
        return default
    v = raw[key]
    if not isinstance(v, bool):
        raise _fail(f"{prefix}.{key}", f"expected true or false, got {_show(v)}")
    return v


def _pair(raw: Mapping[str, Any], key: str, prefix: str,
          default: tuple[float, float]) -> tuple[float, float]:
    full = f"{prefix}.{key}"
    if key not in raw:
        return default
    v = raw[key]
    pair = [v, v] if _float(v) is not None else v
    if not isinstance(pair, list) or len(pair) != 2 or any(_float(x) is None for x in pair):
        raise _fail(full, f"expected two numbers [x, y], got {_show(v)}")
    a, b = (_float(x) for x in pair)
    assert a is not None and b is not None
    if not (a > 0 and b > 0 and math.isfinite(a) and math.isfinite(b)):
        raise _fail(full, f"both values must be finite and > 0, got {_show(v)}")
    return (a, b)


def _string(raw: Mapping[str, Any], key: str, prefix: str, what: str) -> str | None:
    """An optional string without control characters (an address, a path)."""
    v = raw.get(key)
    if v is None:
        return None
    if not isinstance(v, str) or not v.isprintable():
        raise _fail(f"{prefix}.{key}", f"expected {what}, got {_show(v)}")
    return v


def _check_keys(raw: Any, prefix: str, allowed: Iterable[str]) -> Mapping[str, Any]:
    if not isinstance(raw, Mapping):
        raise _fail(prefix or "CASE", f"expected a table, got {_show(raw)}")
    allowed = list(allowed)
    for k in raw:
        if k not in allowed:
            close = difflib.get_close_matches(str(k), allowed, n=1)
            hint = ""
            if close:
                hint = f" (did you mean '{prefix}.{close[0]}'?)" if prefix else \
                    f" (did you mean '{close[0]}'?)"
            name = f"{prefix}.{_name(k)}" if prefix else _name(k)
            raise _fail(name, f"unknown key{hint}; allowed in [{prefix or 'top level'}]: "
                        f"{', '.join(allowed)}")
    return raw


def _fields(cls: type) -> list[str]:
    return [f.name for f in dataclasses.fields(cls)]


def _registry_names(kind: str) -> list[str]:
    # Imported lazily: the registries live with the numerics they name.
    if kind == "kernel":
        from sssph.sph.smoothing import KERNELS
        return sorted(KERNELS)
    if kind == "integrator":
        from sssph.solvers.timestepping import INTEGRATORS
        return sorted(INTEGRATORS)
    if kind == "covariance":
        from sssph.uq.randomfield.covariance import COVARIANCES
        return sorted(COVARIANCES)
    if kind == "operator":
        from sssph.operator.galerkin import OPERATOR_BACKENDS
        return sorted(OPERATOR_BACKENDS)
    raise KeyError(kind)


def _rows(size: tuple[float, float], resolution: int) -> int:
    """Particle rows along y (:func:`sssph.sph.domain.lattice_shape`); the size and
    resolution are validated, so the division is finite."""
    return lattice_shape(size, resolution)[1]


def _domain(raw: Any) -> DomainSpec:
    p = "domain"
    raw = _check_keys(raw, p, _fields(DomainSpec))
    d = DomainSpec()
    size = _pair(raw, "size", p, d.size)
    res = _int(raw, "resolution", p, d.resolution, lo=2, hi=20000)
    assert res is not None
    ratio = _num(raw, "smoothing_ratio", p, d.smoothing_ratio, lo=0.5, hi=4.0)
    assert ratio is not None
    if ratio <= 0.5:
        raise _fail("domain.smoothing_ratio", f"must be > 0.5, got {ratio:g}: the kernel "
                    f"support 2h = {2 * ratio:g} dx reaches no neighbour (r < 2h)")
    dx = size[0] / res
    rows = size[1] / dx if dx > 0 else math.inf
    if not rows < MAX_ROWS + 0.5:
        raise _fail("domain.size", f"{_show(list(size))} at domain.resolution = {res} gives "
                    f"{rows:.3g} particle rows along y; at most {MAX_ROWS} (Ly / Lx * "
                    f"resolution)")
    ny = round(rows)
    if ny < 2:
        raise _fail("domain.resolution", f"({res}) gives {ny} particle row(s) along y for "
                    f"size {list(size)}; need at least 2 (raise domain.resolution)")
    kernel = _choice(raw, "kernel", p, d.kernel, _registry_names("kernel"))
    return DomainSpec(size, res, ratio, kernel)


def _material(raw: Any) -> MaterialSpec:
    p = "material"
    raw = _check_keys(raw, p, _fields(MaterialSpec))
    d = MaterialSpec()
    vals = [_num(raw, k, p, getattr(d, k), positive=True) for k in _fields(MaterialSpec)]
    return MaterialSpec(*vals)  # type: ignore[arg-type]


def _conductivity(raw: Any) -> ConductivitySpec:
    p = "conductivity"
    raw = _check_keys(raw, p, _fields(ConductivitySpec))
    d = ConductivitySpec()
    std = _num(raw, "std", p, d.std, nonneg=True)
    assert std is not None
    corr = _pair(raw, "correlation_length", p, d.correlation_length)
    cov = _choice(raw, "covariance", p, d.covariance, _registry_names("covariance"))
    nu = _num(raw, "nu", p, d.nu)
    if "nu" in raw and nu not in (1.5, 2.5):
        raise _fail("conductivity.nu", f"Matérn smoothness must be 1.5 or 2.5, got {nu:g}")
    terms = _int(raw, "kl_terms", p, d.kl_terms, lo=0, hi=500)
    energy = _num(raw, "kl_energy", p, None, positive=True, hi=1.0)
    if energy is not None:
        if "kl_terms" in raw:
            raise _fail("conductivity.kl_energy", "give either kl_terms or kl_energy, not both")
        terms = None
    elif terms == 0 and std > 0:
        raise _fail("conductivity.kl_terms", f"must be >= 1 when conductivity.std > 0 "
                    f"(std = {std:g}), got 0; give the number of KL terms, or "
                    f"conductivity.std = 0 for a deterministic conductivity")
    method = _choice(raw, "kl_method", p, d.kl_method, KL_METHODS)
    if method == "analytic" and cov != "exponential":
        raise _fail("conductivity.kl_method", f"'analytic' exists only for the separable "
                    f"'exponential' covariance, not {cov!r}; use kl_method = \"numerical\"")
    if method == "analytic" and energy is not None and energy >= 1.0:
        raise _fail("conductivity.kl_energy", "1 needs infinitely many analytic KL terms; "
                    "give kl_energy < 1, kl_terms, or kl_method = \"numerical\"")
    quad = _int(raw, "kl_quadrature", p, d.kl_quadrature, lo=16, hi=20000)
    tol = _num(raw, "kl_cluster_tolerance", p, d.kl_cluster_tolerance, nonneg=True, hi=0.1)
    assert tol is not None
    dist = _choice(raw, "distribution", p, d.distribution, DISTRIBUTIONS)
    return ConductivitySpec(std, corr, cov, nu, terms, energy, method, quad,  # type: ignore[arg-type]
                            tol, dist)


def _chaos(raw: Any) -> ChaosSpec:
    raw = _check_keys(raw, "chaos", _fields(ChaosSpec))
    order = _int(raw, "order", "chaos", ChaosSpec().order, lo=0, hi=12)
    return ChaosSpec(order)  # type: ignore[arg-type]


def _initial(raw: Any) -> InitialSpec:
    raw = _check_keys(raw, "initial", _fields(InitialSpec))
    t = _num(raw, "temperature", "initial", InitialSpec().temperature, lo=-273.15,
             hi=MAX_TEMPERATURE)
    return InitialSpec(t)  # type: ignore[arg-type]


def _side(raw: Any, side: str) -> BoundarySpec:
    p = f"boundary.{side}"
    raw = _check_keys(raw, p, _fields(BoundarySpec))
    kind = _choice(raw, "type", p, "", ("dirichlet", "neumann")) if "type" in raw else None
    if kind is None:
        raise _fail(f"{p}.type", "missing; allowed: dirichlet (with temperature), "
                    "neumann (with heat_flux)")
    if kind == "dirichlet":
        if "heat_flux" in raw:
            raise _fail(f"{p}.heat_flux", "not allowed on a dirichlet boundary; "
                        "set type = \"neumann\" or give only temperature")
        if "temperature" not in raw:
            raise _fail(f"{p}.temperature", "missing; a dirichlet boundary needs a "
                        "temperature [°C]")
        t = _num(raw, "temperature", p, None, lo=-273.15, hi=MAX_TEMPERATURE)
        return BoundarySpec("dirichlet", t, None)
    if "temperature" in raw:
        raise _fail(f"{p}.temperature", "not allowed on a neumann boundary; "
                    "set type = \"dirichlet\" or give only heat_flux")
    q = _num(raw, "heat_flux", p, 0.0)
    return BoundarySpec("neumann", None, q)


def _boundary(raw: Any) -> BoundarySet:
    raw = _check_keys(raw, "boundary", SIDES)
    sides = {s: (_side(raw[s], s) if s in raw else BoundarySpec("neumann", None, 0.0))
             for s in SIDES}
    return BoundarySet(**sides)


def _time(raw: Any) -> TimeSpec:
    p = "time"
    raw = _check_keys(raw, p, _fields(TimeSpec))
    d = TimeSpec()
    end = _num(raw, "end", p, d.end, positive=True)
    interval = _num(raw, "output_interval", p, d.output_interval, positive=True)
    assert end is not None and interval is not None
    if interval > end * (1 + 1e-12):
        raise _fail("time.output_interval", f"({interval:g} s) is longer than time.end "
                    f"({end:g} s)")
    n_out = end / interval
    if not n_out <= MAX_OUTPUTS:
        raise _fail("time.output_interval", f"({interval:g} s) gives {n_out:.3g} outputs "
                    f"up to time.end ({end:g} s); at most {MAX_OUTPUTS}")
    if abs(n_out - round(n_out)) > 1e-9 * max(1.0, n_out):
        raise _fail("time.output_interval", f"must divide time.end: {end:g} / "
                    f"{interval:g} = {n_out:g} is not an integer")
    integ = _choice(raw, "integrator", p, d.integrator, _registry_names("integrator"))
    dt = _num(raw, "dt", p, None, positive=True, optional=True)
    if dt is not None and dt > interval * (1 + 1e-12):
        raise _fail("time.dt", f"({dt:g} s) is longer than time.output_interval "
                    f"({interval:g} s)")
    if dt is not None and not end / dt <= MAX_STEPS:
        raise _fail("time.dt", f"({dt:g} s) gives {end / dt:.3g} steps up to time.end "
                    f"({end:g} s); at most {MAX_STEPS:.0e}")
    courant = _num(raw, "courant", p, d.courant, positive=True, hi=1.0)
    tol = _num(raw, "tolerance", p, d.tolerance, positive=True, hi=1e-2)
    startup = _int(raw, "startup_steps", p, d.startup_steps, lo=0, hi=100)
    if startup is not None and startup % 2:
        raise _fail("time.startup_steps", f"must be even, got {startup}: the start-up takes "
                    f"each of the first steps as two implicit-Euler half steps; use "
                    f"{startup - 1} or {startup + 1}")
    return TimeSpec(end, interval, integ, dt, courant, tol, startup)  # type: ignore[arg-type]


def _sph(raw: Any) -> SphSpec:
    p = "sph"
    raw = _check_keys(raw, p, _fields(SphSpec))
    d = SphSpec()
    mean = _choice(raw, "conductivity_mean", p, d.conductivity_mean, CONDUCTIVITY_MEANS)
    corr = _bool(raw, "laplacian_correction", p, d.laplacian_correction)
    art = _num(raw, "artificial_diffusion", p, d.artificial_diffusion, nonneg=True)
    vsig = _num(raw, "signal_velocity", p, None, positive=True, optional=True)
    op = _choice(raw, "operator", p, d.operator, _registry_names("operator"))
    return SphSpec(mean, corr, art, vsig, op)  # type: ignore[arg-type]


def _output(raw: Any) -> OutputSpec:
    p = "output"
    raw = _check_keys(raw, p, _fields(OutputSpec))
    d = OutputSpec()
    formats = d.formats
    if "formats" in raw:
        v = raw["formats"]
        if isinstance(v, str):
            v = [v]
        if not isinstance(v, list) or any(not isinstance(f, str) or f not in OUTPUT_FORMATS
                                          for f in v):
            raise _fail("output.formats", f"expected a list drawn from "
                        f"{', '.join(OUTPUT_FORMATS)}, got {_show(raw['formats'])}")
        formats = tuple(dict.fromkeys(v))
    thr = _num(raw, "threshold", p, None, optional=True)
    samples = _int(raw, "exceedance_samples", p, d.exceedance_samples, lo=100, hi=10**8)
    seed = _int(raw, "seed", p, d.seed, lo=0)
    ckpt = _num(raw, "checkpoint_interval", p, None, positive=True, optional=True)
    return OutputSpec(formats, thr, samples, seed, ckpt)  # type: ignore[arg-type]


def _method(raw: Any) -> MethodSpec:
    p = "method"
    raw = _check_keys(raw, p, _fields(MethodSpec))
    d = MethodSpec()
    name = _choice(raw, "name", p, d.name, METHODS)
    samples = _int(raw, "samples", p, d.samples, lo=2, hi=10**8)
    seed = _int(raw, "seed", p, d.seed, lo=0)
    sampling = _choice(raw, "sampling", p, d.sampling, SAMPLINGS)
    level = _int(raw, "level", p, d.level, lo=1, hi=12)
    grid = _choice(raw, "grid", p, d.grid, GRIDS)
    sched = _string(raw, "scheduler", p, "an address string such as 'tcp://127.0.0.1:8786'")
    batch = _int(raw, "batch_size", p, None, lo=1, hi=10**8)
    workers = _int(raw, "workers", p, None, lo=1, hi=1024)
    cache = _string(raw, "cache_dir", p, "a directory path or \"off\"")
    return MethodSpec(name, samples, seed, sampling, level, grid, sched, batch,  # type: ignore[arg-type]
                      workers, cache)


_SECTIONS: dict[str, Any] = {
    "domain": _domain,
    "material": _material,
    "conductivity": _conductivity,
    "chaos": _chaos,
    "initial": _initial,
    "boundary": _boundary,
    "time": _time,
    "sph": _sph,
    "output": _output,
    "method": _method,
}


def case_from_dict(raw: Mapping[str, Any], name: str | None = None) -> Case:
    """Validate a nested dict (as read from TOML) into a :class:`Case`.

    Missing keys take their defaults; unknown keys and bad values raise
    :class:`~sssph.errors.CaseError`.
    """
    raw = _check_keys(raw, "", ["name", "description", *_SECTIONS])
    nm = raw.get("name", name or "case")
    if (not isinstance(nm, str) or not nm or nm in (".", "..") or len(nm) > 200
            or not nm.isprintable() or any(c in nm for c in "/\\")):
        raise _fail("name", f"expected a non-empty printable string without slashes (it "
                    f"names the output directory), got {_show(nm)}")
    desc = raw.get("description", "")
    if not isinstance(desc, str):
        raise _fail("description", f"expected a string, got {_show(desc)}")
    sections: dict[str, Any] = {key: parse(raw.get(key, {})) for key, parse in _SECTIONS.items()}
    case = Case(name=nm, description=desc, **sections)
    _cross_checks(case)
    return case


def _check_kl_clusters(c: ConductivitySpec, size: tuple[float, float]) -> None:
    """Refuse an analytic ``kl_terms`` inside a cluster of tied eigenvalues.

    The analytic eigenvalues are products of 1-D ones (two sets of roots, no
    eigenfunctions), so this runs at validation, before any particle is built; the
    numerical KL checks the same rule in :func:`sssph.uq.randomfield.kl.numerical_kl`.
    """
    from sssph.uq.randomfield.kl import (
        CLUSTER_LOOKAHEAD,
        KLTruncationError,
        analytic_product_eigenvalues,
        check_cluster_split,
    )

    assert c.kl_terms is not None
    bx, by = c.correlation_length
    lam = analytic_product_eigenvalues(size, c.std, (bx, by), c.kl_terms + CLUSTER_LOOKAHEAD)
    try:
        check_cluster_split(lam, c.kl_terms, c.kl_cluster_tolerance)
    except KLTruncationError as err:
        raise _fail(err.key, str(err)) from None


def _cross_checks(case: Case) -> None:
    """Checks that involve keys of several tables (each section is valid on its own)."""
    c = case.conductivity
    mat = case.material
    if c.std >= mat.conductivity:
        raise _fail("conductivity.std", f"({c.std:g}) must be smaller than the mean "
                    f"material.conductivity ({mat.conductivity:g})")
    d = case.domain
    lx, ly = d.size
    if d.smoothing_ratio * 2 * lx / d.resolution > min(lx, ly) / 2:
        raise _fail("domain.resolution", f"({d.resolution}) is too coarse: the kernel "
                    f"support 2h = {d.smoothing_ratio * 2 * lx / d.resolution:.3g} m is larger "
                    f"than half the domain ({min(lx, ly) / 2:g} m); raise domain.resolution")
    ny = _rows(d.size, d.resolution)
    n_particles = d.resolution * ny
    if c.std > 0 and c.kl_method == "numerical" and c.kl_terms is not None:
        q = min(c.kl_quadrature, n_particles)
        if c.kl_terms > q:
            raise _fail("conductivity.kl_terms", f"({c.kl_terms}) exceeds the {q} quadrature "
                        f"points of the numerical KL (the smaller of conductivity."
                        f"kl_quadrature and the {n_particles} particles); lower kl_terms")
    if c.std > 0:
        ratios = [b / s for b, s in zip(c.correlation_length, d.size)]
        if not all(1e-6 <= r <= 1e6 for r in ratios):
            raise _fail("conductivity.correlation_length", f"{list(c.correlation_length)} "
                        f"must be between 1e-6 and 1e6 times domain.size {list(d.size)}")
        var_area = c.std * c.std * lx * ly
        if not 1e-250 < var_area < 1e250:
            raise _fail("conductivity.std", f"({c.std:g}) is out of the range of the KL "
                        f"expansion: std^2 × Lx × Ly = {var_area:g} (between 1e-250 and "
                        f"1e250); use conductivity.std = 0 for a deterministic conductivity")
        if c.kl_method == "analytic" and c.kl_terms is not None:
            _check_kl_clusters(c, d.size)
    if case.method.name != "galerkin" and c.std <= 0:
        raise _fail("conductivity.std", f"method '{case.method.name}' needs a random "
                    f"conductivity (conductivity.std > 0), got {c.std:g}")
    # Physical scales: the products below are what the operator and the time step are
    # made of; refuse units that overflow or underflow them.
    rho_c = mat.density * mat.specific_heat
    if not (math.isfinite(rho_c) and rho_c > 0):
        raise _fail("material.density", f"({mat.density:g}) × material.specific_heat "
                    f"({mat.specific_heat:g}) = {rho_c:g} J/(m^3 K) is not a finite positive "
                    f"number; check the units (SI: kg/m^3 and J/(kg K))")
    h = d.smoothing_ratio * max(lx / d.resolution, ly / ny)
    rate = mat.conductivity / rho_c / h / h if h > 0 else math.inf
    if not (math.isfinite(rate) and rate > 0):
        raise _fail("material.conductivity", f"the diffusion rate k / (rho c h^2) = "
                    f"{mat.conductivity:g} / ({rho_c:g} × {h:g}^2) is not a finite positive "
                    f"number; check the units of [material] (SI) and domain.size (m)")
    sph = case.sph
    if not sph.laplacian_correction:
        from sssph.sph.conduction import lattice_conduction_rates
        from sssph.sph.smoothing import get_kernel

        rates = lattice_conduction_rates(get_kernel(d.kernel), h, (lx / d.resolution, ly / ny))
        worst = max((float(r) for r in rates), key=lambda r: abs(r - 1.0))
        if abs(worst - 1.0) > UNCORRECTED_RATE_TOLERANCE:
            raise _fail("domain.smoothing_ratio", f"({d.smoothing_ratio:g}) with "
                        f"sph.laplacian_correction = false: the uncorrected SPH Laplacian "
                        f"conducts {worst:.3g} times the right rate on this lattice (more "
                        f"than {UNCORRECTED_RATE_TOLERANCE:.0%} off); raise "
                        f"domain.smoothing_ratio (1.3 is the default) or set "
                        f"sph.laplacian_correction = true")
    if sph.artificial_diffusion > 0:
        from sssph.sph.conduction import artificial_diffusion

        # rho c alpha v_sig, and its equivalent conductivity in the explicit step bound,
        # about h times that (at least h/2 of it)
        k_art = 0.5 * artificial_diffusion(sph.artificial_diffusion, rho_c, mat.conductivity,
                                           d.size, sph.signal_velocity) * h
        key = "sph.signal_velocity" if sph.signal_velocity else "sph.artificial_diffusion"
        if not k_art <= 1e6 * mat.conductivity:
            raise _fail(key, f"({getattr(sph, key.split('.')[1]):g}) gives an artificial "
                        f"diffusion equivalent to a conductivity of {k_art:.3g} W/(m K), "
                        f"more than 1e6 times material.conductivity "
                        f"({mat.conductivity:g}); lower it")
        rate += k_art / rho_c / h / h
    else:
        k_art, key = 0.0, ""
    from sssph.solvers.timestepping import get_integrator

    if case.time.dt is None and get_integrator(case.time.integrator).explicit:
        # dt = C rho c h^2 / k_max with k_max >= k: at least end * rate / C steps
        steps = case.time.end * rate / case.time.courant
        if not steps <= MAX_STEPS:
            dt_max = case.time.courant / rate
            fix = (f"lower {key}, use " if k_art > mat.conductivity else "use ")
            raise _fail(key if k_art > mat.conductivity else "time.integrator",
                        f"the explicit {case.time.integrator!r} scheme needs at least "
                        f"{steps:.3g} steps (dt <= {dt_max:.3g} s) to reach time.end "
                        f"({case.time.end:g} s); at most {MAX_STEPS:.0e}: {fix}"
                        f"time.integrator = \"crank-nicolson\", a shorter time.end or a "
                        f"coarser domain.resolution")


# --------------------------------------------------------------------------- overrides
def parse_override(text: str) -> tuple[list[str], Any]:
    """Split ``KEY=VALUE`` into a dotted key path and a value.

    The value is read as TOML (``50``, ``[0.1, 0.06]``, ``true``,
    ``{type = "dirichlet", temperature = 20.0}``); text that is not valid TOML is
    taken as a plain string (``crank-nicolson``), unless it starts like a TOML array,
    table or string (``[``, ``{``, a quote), which is an error that shows the value.

    >>> parse_override("domain.size=[0.1,0.06]")
    (['domain', 'size'], [0.1, 0.06])
    >>> parse_override("time.integrator=crank-nicolson")
    (['time', 'integrator'], 'crank-nicolson')
    """
    if "=" not in text:
        raise CaseError(_name(text), "an override must look like KEY=VALUE, e.g. "
                        "domain.resolution=50")
    key, _, value = text.partition("=")
    key = key.strip()
    path = [part.strip() for part in key.split(".")]
    if not key or any(not part for part in path):
        raise CaseError(_name(key or text), "an override needs a dotted key, e.g. time.end=30")
    if any(not part.isprintable() for part in path):
        raise CaseError(_name(key), "a key has only printable characters, e.g. time.end=30")
    key = ".".join(path)
    value = value.strip()
    try:
        doc = tomllib.loads(f"v = {value}")
    except ValueError as err:       # TOMLDecodeError, or an integer of > 4300 digits
        if value[:1] in "[{\"'":
            why = str(err).split(" (at line")[0]
            raise CaseError(key, f"value {_show(value)} is not valid TOML ({why}); quote "
                            f"strings in arrays and tables, e.g. [\"netcdf\", \"vtk\"]") from None
        return path, value
    if list(doc) != ["v"]:
        raise CaseError(key, f"value {_show(value)} is not a single TOML value")
    return path, doc["v"]


#: Keys that exclude each other: an override of one removes the others.
EXCLUSIVE_KEYS = ({("conductivity", "kl_terms"), ("conductivity", "kl_energy")},)


def apply_overrides(raw: Mapping[str, Any], overrides: Sequence[str]) -> dict[str, Any]:
    """Return a deep copy of ``raw`` with each ``KEY=VALUE`` applied in order (later wins).

    Setting one of a group of mutually exclusive keys (``conductivity.kl_terms`` and
    ``conductivity.kl_energy``) removes the others.

    >>> apply_overrides({"conductivity": {"kl_terms": 4}}, ["conductivity.kl_energy=0.9"])
    {'conductivity': {'kl_energy': 0.9}}
    """
    out = _deepcopy(raw)
    for text in overrides:
        if not isinstance(text, str):
            raise CaseError(_name(text), "an override must be a KEY=VALUE string")
        path, value = parse_override(text)
        for group in EXCLUSIVE_KEYS:
            if tuple(path) in group:
                for other in group - {tuple(path)}:
                    table = out.get(other[0])
                    if isinstance(table, dict):
                        table.pop(other[1], None)
        node = out
        for i, part in enumerate(path[:-1]):
            nxt = node.get(part)
            if nxt is None:
                nxt = node[part] = {}
            elif not isinstance(nxt, dict):
                raise CaseError(".".join(path[: i + 1]), f"is a value ({_show(nxt)}), not a "
                                f"table, so '{'.'.join(path)}' cannot be set")
            node = nxt
        node[path[-1]] = value
    return out


def _deepcopy(obj: Any) -> Any:
    if isinstance(obj, Mapping):
        return {k: _deepcopy(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_deepcopy(v) for v in obj]
    return obj


# --------------------------------------------------------------------------- loading
def builtin_cases() -> dict[str, str]:
    """Names of the built-in cases with their one-line descriptions."""
    out: dict[str, str] = {}
    for entry in sorted(resources.files("sssph.config.cases").iterdir(), key=lambda e: e.name):
        if entry.name.endswith(".toml"):
            raw = tomllib.loads(entry.read_text(encoding="utf-8"))
            out[entry.name[:-5]] = str(raw.get("description", ""))
    return out


def _probe(path: Path) -> tuple[bool, bool]:
    """(is a file, is a directory); a path the system refuses (too long, a NUL byte)
    is neither."""
    try:
        return path.is_file(), path.is_dir()
    except (OSError, ValueError):
        return False, False


def _read_raw(case: str | Path) -> tuple[dict[str, Any], str]:
    text = str(case)
    shown = _show(text, 1000)
    path = Path(text)
    is_file, is_dir = _probe(path)
    if is_file or is_dir or path.suffix == ".toml" \
            or any(c in text for c in "/\\"):
        if not is_file:
            what = "a directory" if is_dir else "no such file"
            raise CaseError("CASE", f"no case file {shown} ({what}); give a TOML case file "
                            f"or one of the built-in cases: {', '.join(builtin_cases())}")
        try:
            content = path.read_text(encoding="utf-8")
        except UnicodeDecodeError as err:
            raise CaseError("CASE", f"{shown} is not a UTF-8 text file ({err.reason} at "
                            f"byte {err.start})") from None
        except OSError as err:
            raise CaseError("CASE", f"{shown} cannot be read: {err.strerror or err}") \
                from None
        try:
            raw = tomllib.loads(content)
        except ValueError as err:   # TOMLDecodeError, or an integer of > 4300 digits
            raise CaseError("CASE", f"{shown} is not valid TOML: {err}") from None
        return raw, path.stem
    names = builtin_cases()
    if text not in names:
        close = difflib.get_close_matches(text, list(names), n=1)
        hint = f" (did you mean '{close[0]}'?)" if close else ""
        raise CaseError("CASE", f"unknown case {_show(text)}{hint}; built-in cases: "
                        f"{', '.join(names)}, or give a path to a .toml file")
    entry = resources.files("sssph.config.cases").joinpath(f"{text}.toml")
    return tomllib.loads(entry.read_text(encoding="utf-8")), text


def load_case(case: str | Path | Mapping[str, Any] | Case = "paper-dirichlet",
              overrides: Sequence[str] = ()) -> Case:
    """Load, override and validate a case.

    Parameters
    ----------
    case : str, Path, mapping or Case
        A TOML file, the name of a built-in case (see :func:`builtin_cases`), a nested
        dict with the TOML structure, or an existing :class:`Case`.
    overrides : sequence of str
        ``KEY=VALUE`` strings applied in order, the later winning.

    Raises
    ------
    CaseError
        For every bad input: an unreadable or invalid file, an unknown key, a value of
        the wrong type or out of range, keys that contradict each other.
    """
    if isinstance(case, Case):
        raw, name = case.to_dict(), case.name
    elif isinstance(case, Mapping):
        raw, name = _deepcopy(case), "case"
    else:
        raw, name = _read_raw(case)
    if isinstance(overrides, str):
        overrides = [overrides]
    raw = apply_overrides(raw, overrides)
    return case_from_dict(raw, name=name)
