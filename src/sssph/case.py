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

from .errors import CaseError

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

SIDES = ("left", "right", "bottom", "top")
OUTPUT_FORMATS = ("netcdf", "vtk", "png")
KL_METHODS = ("analytic", "numerical")
CONDUCTIVITY_MEANS = ("arithmetic", "neighbour")
METHODS = ("galerkin", "monte-carlo", "collocation")
SAMPLINGS = ("random", "latin-hypercube", "sobol")
GRIDS = ("tensor", "smolyak")
DISTRIBUTIONS = ("gaussian",)


# --------------------------------------------------------------------------- sections
@dataclass(frozen=True)
class DomainSpec:
    """Rectangle [-Lx/2, Lx/2] x [-Ly/2, Ly/2] filled with a particle lattice.

    size : (Lx, Ly) [m]; resolution : particles along x (dx = Lx / resolution);
    smoothing_ratio : h / dx; kernel : smoothing kernel name (registry in
    :mod:`sssph.kernels`).
    """

    size: tuple[float, float] = (0.1, 0.1)
    resolution: int = 50
    smoothing_ratio: float = 1.3
    kernel: str = "cubic_spline"


@dataclass(frozen=True)
class MaterialSpec:
    """Density rho [kg/m^3], specific heat c [J/(kg K)], mean conductivity k [W/(m K)]."""

    density: float = 7850.0
    specific_heat: float = 490.0
    conductivity: float = 50.0


@dataclass(frozen=True)
class ConductivitySpec:
    """Random part of the conductivity: a Gaussian field written as a KL expansion.

    std [W/(m K)] (0 = deterministic), correlation_length (bx, by) [m], covariance name,
    nu (Matérn smoothness), kl_terms (M) or kl_energy (smallest M whose captured
    variance fraction reaches it), kl_method, kl_quadrature (largest Nyström set).
    """

    std: float = 0.0
    correlation_length: tuple[float, float] = (0.1, 0.1)
    covariance: str = "exponential"
    nu: float = 1.5
    kl_terms: int | None = 4
    kl_energy: float | None = None
    kl_method: str = "analytic"
    kl_quadrature: int = 2500
    distribution: str = "gaussian"


@dataclass(frozen=True)
class ChaosSpec:
    """Total degree p of the Hermite chaos (0 = deterministic run with the mean field)."""

    order: int = 2


@dataclass(frozen=True)
class InitialSpec:
    """Uniform initial temperature [°C]."""

    temperature: float = 20.0


@dataclass(frozen=True)
class BoundarySpec:
    """One edge: ``dirichlet`` with a temperature [°C] or ``neumann`` with a heat flux
    [W/m^2], positive into the plate (0 = insulated)."""

    type: str = "neumann"
    temperature: float | None = None
    heat_flux: float | None = None


@dataclass(frozen=True)
class BoundarySet:
    """The four edges of the rectangle."""

    left: BoundarySpec = BoundarySpec()
    right: BoundarySpec = BoundarySpec()
    bottom: BoundarySpec = BoundarySpec()
    top: BoundarySpec = BoundarySpec()

    def side(self, name: str) -> BoundarySpec:
        """The boundary on side ``name`` (one of :data:`SIDES`)."""
        return getattr(self, name)  # type: ignore[no-any-return]


@dataclass(frozen=True)
class TimeSpec:
    """Time stepping: end time and output interval [s], integrator name, optional dt [s].

    courant : C in dt = C rho c h^2 / k_max for explicit steps; tolerance : relative
    residual of the implicit solves; startup_steps : implicit-Euler half steps that
    start Crank-Nicolson.
    """

    end: float = 60.0
    output_interval: float = 15.0
    integrator: str = "predictor-corrector"
    dt: float | None = None
    courant: float = 0.1
    tolerance: float = 1e-10
    startup_steps: int = 4


@dataclass(frozen=True)
class SphSpec:
    """SPH options: pair conductivity ``arithmetic`` ((k_i+k_j)/2, conservative) or
    ``neighbour`` (the paper's k_j), the Laplacian correction, and the artificial
    diffusion coefficient alpha_u of the paper's eq. (18) (0 = off) with its signal
    velocity [m/s] (default: thermal diffusivity / shorter side)."""

    conductivity_mean: str = "arithmetic"
    laplacian_correction: bool = True
    artificial_diffusion: float = 0.0
    signal_velocity: float | None = None
    operator: str = "compiled"


@dataclass(frozen=True)
class OutputSpec:
    """Output: formats (netcdf, vtk, png), optional exceedance threshold [°C] and the
    number of surrogate samples that estimate P(T > threshold), and its seed;
    checkpoint_interval [s of simulated time] between restart checkpoints written to
    the output directory (None: only when the run is interrupted)."""

    formats: tuple[str, ...] = OUTPUT_FORMATS
    threshold: float | None = None
    exceedance_samples: int = 20000
    seed: int = 12345
    checkpoint_interval: float | None = None


@dataclass(frozen=True)
class MethodSpec:
    """How the stochastic problem is solved: intrusive ``galerkin`` (default),
    ``monte-carlo`` or ``collocation`` over the same particles and operators."""

    name: str = "galerkin"
    samples: int = 1000
    seed: int = 2024
    sampling: str = "random"
    level: int = 3
    grid: str = "tensor"
    scheduler: str | None = None
    batch_size: int | None = None
    workers: int | None = None
    cache_dir: str | None = None


@dataclass(frozen=True)
class Case:
    """A fully resolved, validated case."""

    name: str = "case"
    description: str = ""
    domain: DomainSpec = DomainSpec()
    material: MaterialSpec = MaterialSpec()
    conductivity: ConductivitySpec = ConductivitySpec()
    chaos: ChaosSpec = ChaosSpec()
    initial: InitialSpec = InitialSpec()
    boundary: BoundarySet = BoundarySet()
    time: TimeSpec = TimeSpec()
    sph: SphSpec = SphSpec()
    output: OutputSpec = OutputSpec()
    method: MethodSpec = MethodSpec()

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
def _fail(key: str, msg: str) -> CaseError:
    return CaseError(key, msg)


def _num(raw: Mapping[str, Any], key: str, prefix: str, default: float | None, *,
         positive: bool = False, nonneg: bool = False, optional: bool = False,
         lo: float | None = None, hi: float | None = None) -> float | None:
    full = f"{prefix}.{key}"
    if key not in raw:
        return default
    v = raw[key]
    if v is None and optional:
        return None
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise _fail(full, f"expected a number, got {v!r}")
    v = float(v)
    if not math.isfinite(v):
        raise _fail(full, f"expected a finite number, got {v!r}")
    if positive and v <= 0:
        raise _fail(full, f"must be > 0, got {v:g}")
    if nonneg and v < 0:
        raise _fail(full, f"must be >= 0, got {v:g}")
    if lo is not None and v < lo:
        raise _fail(full, f"must be >= {lo:g}, got {v:g}")
    if hi is not None and v > hi:
        raise _fail(full, f"must be <= {hi:g}, got {v:g}")
    return v


def _int(raw: Mapping[str, Any], key: str, prefix: str, default: int | None, *,
         lo: int | None = None, hi: int | None = None) -> int | None:
    full = f"{prefix}.{key}"
    if key not in raw:
        return default
    v = raw[key]
    if isinstance(v, float) and v.is_integer():
        v = int(v)
    if isinstance(v, bool) or not isinstance(v, int):
        raise _fail(full, f"expected an integer, got {v!r}")
    if lo is not None and v < lo:
        raise _fail(full, f"must be >= {lo}, got {v}")
    if hi is not None and v > hi:
        raise _fail(full, f"must be <= {hi}, got {v}")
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
        raise _fail(full, f"unknown value {v!r}{hint}; allowed: {', '.join(choices)}")
    return v


def _bool(raw: Mapping[str, Any], key: str, prefix: str, default: bool) -> bool:
    if key not in raw:
        return default
    v = raw[key]
    if not isinstance(v, bool):
        raise _fail(f"{prefix}.{key}", f"expected true or false, got {v!r}")
    return v


def _pair(raw: Mapping[str, Any], key: str, prefix: str,
          default: tuple[float, float]) -> tuple[float, float]:
    full = f"{prefix}.{key}"
    if key not in raw:
        return default
    v = raw[key]
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        v = [v, v]
    if (not isinstance(v, list) or len(v) != 2
            or any(isinstance(x, bool) or not isinstance(x, (int, float)) for x in v)):
        raise _fail(full, f"expected two numbers [x, y], got {v!r}")
    a, b = float(v[0]), float(v[1])
    if not (a > 0 and b > 0 and math.isfinite(a) and math.isfinite(b)):
        raise _fail(full, f"both values must be finite and > 0, got {v!r}")
    return (a, b)


def _check_keys(raw: Any, prefix: str, allowed: Iterable[str]) -> Mapping[str, Any]:
    if not isinstance(raw, Mapping):
        raise _fail(prefix, f"expected a table, got {raw!r}")
    allowed = list(allowed)
    for k in raw:
        if k not in allowed:
            close = difflib.get_close_matches(str(k), allowed, n=1)
            hint = f" (did you mean '{prefix}.{close[0]}'?)" if close else ""
            name = f"{prefix}.{k}" if prefix else str(k)
            raise _fail(name, f"unknown key{hint}; allowed in [{prefix or 'top level'}]: "
                        f"{', '.join(allowed)}")
    return raw


def _fields(cls: type) -> list[str]:
    return [f.name for f in dataclasses.fields(cls)]


def _registry_names(kind: str) -> list[str]:
    # Imported lazily: the registries live with the numerics they name.
    if kind == "kernel":
        from .kernels import KERNELS
        return sorted(KERNELS)
    if kind == "integrator":
        from .integrators import INTEGRATORS
        return sorted(INTEGRATORS)
    if kind == "covariance":
        from .randomfield.covariance import COVARIANCES
        return sorted(COVARIANCES)
    if kind == "operator":
        from .galerkin import OPERATOR_BACKENDS
        return sorted(OPERATOR_BACKENDS)
    raise KeyError(kind)


def _domain(raw: Any) -> DomainSpec:
    p = "domain"
    raw = _check_keys(raw, p, _fields(DomainSpec))
    d = DomainSpec()
    size = _pair(raw, "size", p, d.size)
    res = _int(raw, "resolution", p, d.resolution, lo=2, hi=20000)
    assert res is not None
    ratio = _num(raw, "smoothing_ratio", p, d.smoothing_ratio, lo=0.5, hi=4.0)
    assert ratio is not None
    ny = round(size[1] / (size[0] / res))
    if ny < 2:
        raise _fail("domain.resolution", f"gives {ny} particle row(s) along y for size "
                    f"{list(size)}; need at least 2 (raise domain.resolution)")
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
    corr = _pair(raw, "correlation_length", p, d.correlation_length)
    cov = _choice(raw, "covariance", p, d.covariance, _registry_names("covariance"))
    nu = _num(raw, "nu", p, d.nu)
    if "nu" in raw and nu not in (1.5, 2.5):
        raise _fail("conductivity.nu", f"Matérn smoothness must be 1.5 or 2.5, got {nu:g}")
    terms = _int(raw, "kl_terms", p, d.kl_terms, lo=1, hi=500)
    energy = _num(raw, "kl_energy", p, None, positive=True, hi=1.0)
    if energy is not None:
        if "kl_terms" in raw:
            raise _fail("conductivity.kl_energy", "give either kl_terms or kl_energy, not both")
        terms = None
    method = _choice(raw, "kl_method", p, d.kl_method, KL_METHODS)
    if method == "analytic" and cov != "exponential":
        raise _fail("conductivity.kl_method", f"'analytic' exists only for the separable "
                    f"'exponential' covariance, not {cov!r}; use kl_method = \"numerical\"")
    quad = _int(raw, "kl_quadrature", p, d.kl_quadrature, lo=16, hi=20000)
    dist = _choice(raw, "distribution", p, d.distribution, DISTRIBUTIONS)
    return ConductivitySpec(std, corr, cov, nu, terms, energy, method, quad,  # type: ignore[arg-type]
                            dist)


def _chaos(raw: Any) -> ChaosSpec:
    raw = _check_keys(raw, "chaos", _fields(ChaosSpec))
    order = _int(raw, "order", "chaos", ChaosSpec().order, lo=0, hi=12)
    return ChaosSpec(order)  # type: ignore[arg-type]


def _initial(raw: Any) -> InitialSpec:
    raw = _check_keys(raw, "initial", _fields(InitialSpec))
    t = _num(raw, "temperature", "initial", InitialSpec().temperature, lo=-273.15)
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
        t = _num(raw, "temperature", p, None, lo=-273.15)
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
    if abs(n_out - round(n_out)) > 1e-9 * max(1.0, n_out):
        raise _fail("time.output_interval", f"must divide time.end: {end:g} / "
                    f"{interval:g} = {n_out:g} is not an integer")
    integ = _choice(raw, "integrator", p, d.integrator, _registry_names("integrator"))
    dt = _num(raw, "dt", p, None, positive=True, optional=True)
    if dt is not None and dt > interval * (1 + 1e-12):
        raise _fail("time.dt", f"({dt:g} s) is longer than time.output_interval "
                    f"({interval:g} s)")
    courant = _num(raw, "courant", p, d.courant, positive=True, hi=1.0)
    tol = _num(raw, "tolerance", p, d.tolerance, positive=True, hi=1e-2)
    startup = _int(raw, "startup_steps", p, d.startup_steps, lo=0, hi=100)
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
        if not isinstance(v, list) or any(f not in OUTPUT_FORMATS for f in v):
            raise _fail("output.formats", f"expected a list drawn from "
                        f"{', '.join(OUTPUT_FORMATS)}, got {raw['formats']!r}")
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
    sched = raw.get("scheduler")
    if sched is not None and not isinstance(sched, str):
        raise _fail("method.scheduler", f"expected an address string such as "
                    f"'tcp://127.0.0.1:8786', got {sched!r}")
    batch = _int(raw, "batch_size", p, None, lo=1)
    workers = _int(raw, "workers", p, None, lo=1, hi=1024)
    cache = raw.get("cache_dir")
    if cache is not None and not isinstance(cache, str):
        raise _fail("method.cache_dir", f"expected a directory path or \"off\", got {cache!r}")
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
    if not isinstance(nm, str) or not nm or any(c in nm for c in "/\\\0"):
        raise _fail("name", f"expected a non-empty string without slashes, got {nm!r}")
    desc = raw.get("description", "")
    if not isinstance(desc, str):
        raise _fail("description", f"expected a string, got {desc!r}")
    sections: dict[str, Any] = {key: parse(raw.get(key, {})) for key, parse in _SECTIONS.items()}
    case = Case(name=nm, description=desc, **sections)
    _cross_checks(case)
    return case


def _cross_checks(case: Case) -> None:
    c = case.conductivity
    if c.std >= case.material.conductivity:
        raise _fail("conductivity.std", f"({c.std:g}) must be smaller than the mean "
                    f"material.conductivity ({case.material.conductivity:g})")
    lx, ly = case.domain.size
    if case.domain.smoothing_ratio * 2 * lx / case.domain.resolution > min(lx, ly) / 2:
        raise _fail("domain.resolution", "too coarse: the kernel support is larger than "
                    "half the domain; raise domain.resolution")


# --------------------------------------------------------------------------- overrides
def parse_override(text: str) -> tuple[list[str], Any]:
    """Split ``KEY=VALUE`` into a dotted key path and a value.

    The value is read as TOML (``50``, ``[0.1, 0.06]``, ``true``,
    ``{type = "dirichlet", temperature = 20.0}``); text that is not valid TOML is
    taken as a plain string (``crank-nicolson``).

    >>> parse_override("domain.size=[0.1,0.06]")
    (['domain', 'size'], [0.1, 0.06])
    >>> parse_override("time.integrator=crank-nicolson")
    (['time', 'integrator'], 'crank-nicolson')
    """
    if "=" not in text:
        raise CaseError(text, "an override must look like KEY=VALUE, e.g. domain.resolution=50")
    key, _, value = text.partition("=")
    key = key.strip()
    path = key.split(".")
    if not key or any(not part for part in path):
        raise CaseError(key or text, "an override needs a dotted key, e.g. time.end=30")
    value = value.strip()
    try:
        parsed: Any = tomllib.loads(f"v = {value}")["v"]
    except tomllib.TOMLDecodeError:
        parsed = value
    return path, parsed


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
                raise CaseError(".".join(path[: i + 1]), f"is a value ({nxt!r}), not a "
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
    for entry in sorted(resources.files("sssph.cases").iterdir(), key=lambda e: e.name):
        if entry.name.endswith(".toml"):
            raw = tomllib.loads(entry.read_text(encoding="utf-8"))
            out[entry.name[:-5]] = str(raw.get("description", ""))
    return out


def _read_raw(case: str | Path) -> tuple[dict[str, Any], str]:
    text = str(case)
    path = Path(text)
    if path.suffix == ".toml" or path.exists():
        if not path.is_file():
            raise CaseError("CASE", f"no case file {text!r}; give a TOML file or one of "
                            f"the built-in cases: {', '.join(builtin_cases())}")
        try:
            raw = tomllib.loads(path.read_text(encoding="utf-8"))
        except tomllib.TOMLDecodeError as err:
            raise CaseError("CASE", f"{text} is not valid TOML: {err}") from None
        return raw, path.stem
    names = builtin_cases()
    if text not in names:
        close = difflib.get_close_matches(text, list(names), n=1)
        hint = f" (did you mean '{close[0]}'?)" if close else ""
        raise CaseError("CASE", f"unknown case {text!r}{hint}; built-in cases: "
                        f"{', '.join(names)}, or give a path to a .toml file")
    entry = resources.files("sssph.cases").joinpath(f"{text}.toml")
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
    """
    if isinstance(case, Case):
        raw, name = case.to_dict(), case.name
    elif isinstance(case, Mapping):
        raw, name = _deepcopy(case), str(case.get("name", "case"))
    else:
        raw, name = _read_raw(case)
    raw = apply_overrides(raw, overrides)
    return case_from_dict(raw, name=name)
