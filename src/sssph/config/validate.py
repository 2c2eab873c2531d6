"""Validation of a case: one table validator driven by the schema, and the rules between keys.

:func:`validate_table` checks a TOML table against its dataclass of
:mod:`sssph.config.schema`. Every key must be a field of it (an unknown key is refused
with the closest known one); a missing key takes the field's default; a given value is
checked by the field's type (float, int, bool, str, a pair of floats, a list of choices,
an optional value, a nested table) and its allowed values (a
:class:`~sssph.config.schema.Bounds`, a :class:`~sssph.config.schema.Registry` of a lower
layer, a tuple of choices, a :class:`~sssph.config.schema.Text`), and a group of
:data:`~sssph.config.schema.EXCLUSIVE_KEYS` may have one member only. Nothing of this is
written per key: it is read from the field metadata, the same data that the case
reference shows.

What one key's metadata cannot say is a named rule. The rules within a table
(:data:`TABLE_RULES`) run as soon as the last key they read has been checked, so that a
table reports its errors in field order; the rules between tables (:data:`CASE_RULES`)
run on the assembled :class:`~sssph.config.schema.Case`. They compute with the lower
layers' functions (:func:`~sssph.sph.domain.lattice_shape`,
:func:`~sssph.sph.conduction.artificial_diffusion`,
:func:`~sssph.sph.conduction.lattice_conduction_rates`, the integrator's ``explicit``
flag, the KL cluster helpers of :mod:`sssph.uq.randomfield.kl`) instead of restating them.

Every failure is a :class:`~sssph.errors.CaseError` whose one-line message names the key.

Examples
--------
>>> from sssph.config.schema import TimeSpec
>>> validate_table(TimeSpec, {"end": 30, "integrator": "crank-nicolson"}, "time").end
30.0
>>> validate_table(TimeSpec, {"end": 30, "output_interval": 7}, "time")
Traceback (most recent call last):
...
sssph.errors.CaseError: case key 'time.output_interval': must divide time.end: 30 / 7 = 4.28571 is not an integer
"""

from __future__ import annotations

import dataclasses
import difflib
import functools
import math
import types
import typing
from typing import Any, Callable, Iterable, Mapping, TypeVar

import numpy as np

from sssph.config.schema import (
    EXCLUSIVE_KEYS,
    MAX_RESOLUTION,
    INSULATED,
    BoundarySet,
    BoundarySpec,
    Bounds,
    Case,
    ConductivitySpec,
    DomainSpec,
    Registry,
    Text,
    TimeSpec,
    Uncertain,
    mean_of,
    registry,
)
from sssph.config.geometry import SHAPE_KEYS, domain_shape
from sssph.errors import CaseError
from sssph.sph.domain import FACES, lattice_shape, smoothing_length

__all__ = [
    "validate_case",
    "validate_table",
    "check_case",
    "format_value",
    "format_key",
    "TABLE_RULES",
    "CASE_RULES",
    "BELOW_LOWER_BOUND",
    "INT_MAX",
    "MAX_ROWS",
    "MAX_OUTPUTS",
    "MAX_STEPS",
    "UNCORRECTED_RATE_TOLERANCE",
]

T = TypeVar("T")

#: Largest integer a case key accepts (TOML integers are 64-bit).
INT_MAX = 2**63 - 1
#: At most this many particle rows along y (as ``domain.resolution`` along x).
MAX_ROWS = 20000
#: At most this many output times (``time.end / time.output_interval + 1``).
MAX_OUTPUTS = 10**6
#: At most this many time steps (a given ``time.dt``, or the explicit stability bound).
MAX_STEPS = 10**9
#: Largest relative error of the uncorrected lattice Laplacian's conduction rate that
#: ``sph.laplacian_correction = false`` accepts (:func:`sssph.sph.conduction.lattice_conduction_rates`).
UNCORRECTED_RATE_TOLERANCE = 0.05


# --------------------------------------------------------------------------- messages
def format_value(v: Any, width: int = 60) -> str:
    """The bad value as the user wrote it, on one line and at most ``width`` characters
    (``repr`` escapes newlines and control characters).

    >>> format_value(10**400)
    'an integer of about 401 digits'
    """
    if isinstance(v, int) and not isinstance(v, bool) and v.bit_length() > 4 * width:
        return f"an integer of about {int(v.bit_length() * math.log10(2)) + 1} digits"
    try:
        text = repr(v)
    except Exception:  # pragma: no cover - a user object with a broken repr
        text = f"<{type(v).__name__}>"
    return text if len(text) <= width else text[: width - 3] + "..."


def format_key(k: Any) -> str:
    """A key as it appears in a message: as written when it is plain printable text,
    else quoted as a TOML key with escapes (``"a\\nb"``, ``""``), on one line."""
    if not isinstance(k, str):
        return format_value(k, 40)
    if 0 < len(k) <= 40 and k.isprintable() and k.strip() == k \
            and not any(c in k for c in "'\"\\"):
        return k
    inner = "".join(c if c.isprintable() and c not in "\"\\" else
                    ("\\" + c if c in "\"\\" else repr(c)[1:-1]) for c in k)
    return f'"{inner}"' if len(inner) <= 40 else f'"{inner[:37]}..."'


def _no_neighbour(ratio: float) -> str | None:
    if ratio < 0:
        return None
    return f"the kernel support 2h = {2 * ratio:g} dx reaches no neighbour (r < 2h)"


#: Why a value below a key's lower bound is refused, where the bound alone does not
#: say it: appended to the bound's message.
BELOW_LOWER_BOUND: dict[str, Callable[[float], str | None]] = {
    "domain.smoothing_ratio": _no_neighbour,
}


# --------------------------------------------------------------------------- one value
def _float(v: Any) -> float | None:
    """``v`` as a float, or None if it is not a number (bools are not numbers)."""
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return None
    try:
        return float(v)
    except OverflowError:                      # an int beyond the float range
        return math.inf if v > 0 else -math.inf


def _number(v: Any, key: str) -> float:
    f = _float(v)
    if f is None:
        raise CaseError(key, f"expected a number, got {format_value(v)}")
    if not math.isfinite(f):
        raise CaseError(key, f"expected a finite number, got {format_value(v)}")
    return f


def _below(b: Bounds, x: float) -> bool:
    return b.lo is not None and (x <= b.lo if b.lo_open else x < b.lo)


def _above(b: Bounds, x: float) -> bool:
    return b.hi is not None and x > b.hi


def _in_bounds(b: Bounds | None, f: float, key: str) -> float:
    if b is None:
        return f
    if _below(b, f):
        why = BELOW_LOWER_BOUND[key](f) if key in BELOW_LOWER_BOUND else None
        raise CaseError(key, f"must be {'>' if b.lo_open else '>='} {b.lo:g}, got {f:g}"
                        + (f": {why}" if why else ""))
    if _above(b, f):
        raise CaseError(key, f"must be <= {b.hi:g}, got {f:g}")
    return f


def _as_int(x: float) -> int | float:
    return int(x) if float(x).is_integer() else x


def _integer(v: Any, b: Bounds | None, key: str) -> int:
    if isinstance(v, float) and v.is_integer():
        v = int(v)
    if isinstance(v, bool) or not isinstance(v, int):
        raise CaseError(key, f"expected an integer, got {format_value(v)}")
    if b is not None and _below(b, v):
        raise CaseError(key, f"must be {'>' if b.lo_open else '>='} {_as_int(b.lo or 0)}, "
                        f"got {format_value(v)}")
    hi = INT_MAX if b is None or b.hi is None else _as_int(b.hi)
    if v > hi:
        raise CaseError(key, f"must be <= {hi}, got {format_value(v)}")
    return v


def _vector(v: Any, b: Bounds | None, key: str, lengths: tuple[int, ...] = (2,)
            ) -> tuple[float, ...]:
    """A list of numbers ``[x, y]`` (``lengths``: the lengths allowed, e.g. (2, 3) for
    ``[x, y, z]`` too); a single number means ``[x, x]``."""
    vec = [v, v] if _float(v) is not None else v
    shape = " or ".join({2: "two numbers [x, y]", 3: "three numbers [x, y, z]"}[n]
                        for n in lengths)
    if not isinstance(vec, list) or len(vec) not in lengths or any(_float(x) is None
                                                                    for x in vec):
        raise CaseError(key, f"expected {shape}, got {format_value(v)}")
    values = tuple(float(x) for x in vec)
    bounds = b or Bounds()
    if not all(math.isfinite(x) and not _below(bounds, x) and not _above(bounds, x)
               for x in values):
        words = ["finite"]
        if bounds.lo is not None:
            words.append(f"{'>' if bounds.lo_open else '>='} {bounds.lo:g}")
        if bounds.hi is not None:
            words.append(f"<= {bounds.hi:g}")
        every = "both values" if len(values) == 2 else "all values"
        raise CaseError(key, f"{every} must be {' and '.join(words)}, got {format_value(v)}")
    return values


def _pair(v: Any, b: Bounds | None, key: str) -> tuple[float, float]:
    """Two numbers ``[x, y]``; a single number means both."""
    x, y = _vector(v, b, key)
    return (x, y)


def _numbers(v: Any, b: Bounds | None, key: str) -> tuple[float, ...]:
    """A non-empty list of numbers, each within ``b``; returned sorted, without repeats."""
    items = [v] if _float(v) is not None else v
    if not isinstance(items, list) or not items or any(_float(x) is None for x in items):
        raise CaseError(key, f"expected a list of numbers, got {format_value(v)}")
    return tuple(sorted({_in_bounds(b, _number(x, key), key) for x in items}))


def _points(v: Any, key: str, lengths: tuple[int, ...] = (2,)) -> tuple[tuple[float, ...], ...]:
    """A list of points ``[[x, y], ...]`` (possibly empty; ``lengths`` (2, 3): also
    ``[x, y, z]``)."""
    if not isinstance(v, list):
        raise CaseError(key, f"expected a list of points [[x, y], ...], got {format_value(v)}")
    shape = " or ".join({2: "two finite numbers [x, y]", 3: "three [x, y, z]"}[n]
                        for n in lengths)
    out = []
    for k, pt in enumerate(v):
        if (not isinstance(pt, list) or len(pt) not in lengths
                or any(_float(x) is None for x in pt)
                or not all(math.isfinite(float(x)) for x in pt)):
            raise CaseError(key, f"point {k} must be {shape}, got {format_value(pt)}")
        out.append(tuple(float(x) for x in pt))
    return tuple(out)


def _names(v: Any, text: Text, key: str) -> tuple[str, ...]:
    """A list of distinct free strings (possibly empty)."""
    if not isinstance(v, list):
        raise CaseError(key, f"expected a list of names, got {format_value(v)}")
    names = tuple(_text(x, text, key) for x in v)
    dup = [x for x in dict.fromkeys(names) if names.count(x) > 1]
    if dup:
        raise CaseError(key, f"names must differ; {dup[0]!r} is given {names.count(dup[0])} "
                        f"times")
    return names


def _choice(v: Any, choices: Iterable[str], key: str) -> str:
    names = sorted(choices)
    if not isinstance(v, str) or v not in names:
        hint = ""
        if isinstance(v, str):
            close = difflib.get_close_matches(v, names, n=1)
            hint = f" (did you mean '{close[0]}'?)" if close else ""
        raise CaseError(key, f"unknown value {format_value(v)}{hint}; allowed: {', '.join(names)}")
    return v


def _choices_of(v: Any, choices: tuple[str, ...], key: str) -> tuple[str, ...]:
    """A list drawn from ``choices`` (a single string is a list of one), without repeats."""
    items = [v] if isinstance(v, str) else v
    if not isinstance(items, list) or any(not isinstance(x, str) or x not in choices
                                          for x in items):
        raise CaseError(key, f"expected a list drawn from {', '.join(choices)}, got "
                        f"{format_value(v)}")
    return tuple(dict.fromkeys(items))


def _text(v: Any, text: Text, key: str) -> str:
    if not isinstance(v, str) or (text.printable and not v.isprintable()):
        raise CaseError(key, f"expected {text.expected}, got {format_value(v)}")
    return v


def _alternatives(values: list[Any]) -> str:
    shown = [f"{x:g}" for x in values]
    return " or ".join(shown) if len(shown) <= 2 else f"{', '.join(shown[:-1])} or {shown[-1]}"


def _bounds_words(b: Bounds) -> str:
    lo = "" if b.lo is None else f"{'>' if b.lo_open else '>='} {b.lo:g}"
    hi = "" if b.hi is None else f"<= {b.hi:g}"
    return " and ".join(x for x in (lo, hi) if x)


def _uncertain(v: Mapping[str, Any], f: dataclasses.Field[Any], key: str) -> Any:
    """A random scalar table ``{mean, std, distribution}`` for the key of field ``f``:
    its mean within the key's bounds, a uniform range mean ± √3 std too, a lognormal
    mean positive. A std of 0 gives the plain number (a deterministic input)."""
    u = validate_table(Uncertain, v, key)
    if "mean" not in v:
        raise CaseError(f"{key}.mean", "missing; an uncertain input is a table "
                        "{mean = ..., std = ..., distribution = \"gaussian\" | \"uniform\" "
                        "| \"lognormal\"}")
    allowed = f.metadata.get("allowed")
    bounds = allowed if isinstance(allowed, Bounds) else None
    _in_bounds(bounds, u.mean, f"{key}.mean")
    if u.distribution == "uniform" and u.std > 0 and bounds is not None:
        half = math.sqrt(3.0) * u.std
        for end in (u.mean - half, u.mean + half):
            if _below(bounds, end) or _above(bounds, end):
                raise CaseError(f"{key}.std", f"the uniform range mean ± √3 std = "
                                f"[{u.mean - half:g}, {u.mean + half:g}] leaves the allowed "
                                f"values of {key} ({_bounds_words(bounds)}); lower the std")
    if u.distribution == "lognormal" and u.std > 0 and not u.mean > 0:
        raise CaseError(f"{key}.mean", f"a lognormal input needs a positive mean, got "
                        f"{u.mean:g}; use distribution = \"gaussian\" or \"uniform\"")
    return u if u.random else float(u.mean)


def _check_value(tp: Any, f: dataclasses.Field[Any], v: Any, key: str) -> Any:
    """``v`` checked against the type and the allowed values of field ``f``."""
    if typing.get_origin(tp) in (typing.Union, types.UnionType):       # X | None
        members = [a for a in typing.get_args(tp) if a is not type(None)]
        if Uncertain in members:                  # float | Uncertain: a number or a table
            if isinstance(v, Mapping):
                return _uncertain(v, f, key)
            members = [a for a in members if a is not Uncertain]
        (tp,) = members
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):
        return validate_table(tp, v, key)
    allowed = f.metadata.get("allowed")
    bounds = allowed if isinstance(allowed, Bounds) else None
    choices = (registry(allowed.kind) if isinstance(allowed, Registry)
               else list(allowed) if isinstance(allowed, tuple) else None)
    if tp is bool:
        if not isinstance(v, bool):
            raise CaseError(key, f"expected true or false, got {format_value(v)}")
        return v
    if tp is float:
        x = _number(v, key)
        if choices is not None and x not in choices:
            raise CaseError(key, f"must be {_alternatives(choices)}, got {x:g}")
        return _in_bounds(bounds, x, key)
    if tp is int:
        return _integer(v, bounds, key)
    if tp is str:
        if choices is not None:
            return _choice(v, choices, key)
        return _text(v, allowed if isinstance(allowed, Text) else Text(), key)
    args = typing.get_args(tp)
    if f.metadata.get("lengths"):
        return _vector(v, bounds, key, f.metadata["lengths"])
    if typing.get_origin(tp) is tuple and args == (float, float):
        return _pair(v, bounds, key)
    if typing.get_origin(tp) is tuple and args == (str, Ellipsis) and choices is not None:
        return _choices_of(v, tuple(choices), key)
    if typing.get_origin(tp) is tuple and args == (str, Ellipsis):
        return _names(v, allowed if isinstance(allowed, Text) else Text(), key)
    if typing.get_origin(tp) is tuple and args == (float, Ellipsis):
        return _numbers(v, bounds, key)
    if typing.get_origin(tp) is tuple and args == (tuple[float, float], Ellipsis):
        return _points(v, key)
    if typing.get_origin(tp) is tuple and args == (tuple[float, ...], Ellipsis):
        return _points(v, key, (2, 3))
    if (typing.get_origin(tp) is tuple and len(args) == 2 and args[1] is Ellipsis
            and dataclasses.is_dataclass(args[0])):
        if not isinstance(v, list):
            raise CaseError(key, f"expected a list of tables, got {format_value(v)}")
        item: Any = args[0]
        return tuple(validate_table(item, x, f"{key}[{k}]") for k, x in enumerate(v))
    raise TypeError(f"{key}: the schema has no validation for the type {tp!r}")  # pragma: no cover


#: The key of a table that decides which other keys it takes (checked before them).
DISCRIMINATORS: dict[type, str] = {BoundarySpec: "type"}


# --------------------------------------------------------------------------- one table
@functools.cache
def _hints(cls: Any) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _check_keys(raw: Any, prefix: str, allowed: list[str]) -> Mapping[str, Any]:
    if not isinstance(raw, Mapping):
        raise CaseError(prefix or "CASE", f"expected a table, got {format_value(raw)}")
    for k in raw:
        if k not in allowed:
            close = difflib.get_close_matches(str(k), allowed, n=1)
            hint = ""
            if close:
                hint = f" (did you mean '{prefix}.{close[0]}'?)" if prefix else \
                    f" (did you mean '{close[0]}'?)"
            name = f"{prefix}.{format_key(k)}" if prefix else format_key(k)
            raise CaseError(name, f"unknown key{hint}; allowed in [{prefix or 'top level'}]: "
                            f"{', '.join(allowed)}")
    return raw


def _exclusive(prefix: str, names: list[str]) -> list[list[str]]:
    """The groups of :data:`EXCLUSIVE_KEYS` in table ``prefix``, in field order."""
    return [[n for n in names if (prefix, n) in group] for group in EXCLUSIVE_KEYS
            if any(table == prefix for table, _ in group)]


def validate_table(cls: type[T], raw: Any, prefix: str) -> T:
    """Check the TOML table ``raw`` against the dataclass ``cls`` and build it.

    Parameters
    ----------
    cls : type
        A dataclass of :mod:`sssph.config.schema` (:class:`~sssph.config.schema.Case`
        for a whole case: its tables are checked in turn).
    raw : object
        The table as read from TOML (anything: a non-table is refused).
    prefix : str
        The table's dotted key (``"time"``, ``"boundary.left"``; ``""`` for the top level).

    Raises
    ------
    CaseError
        The first bad key in field order: an unknown key, a value of the wrong type or
        outside its allowed values, two exclusive keys, or a broken rule of the table
        (:data:`TABLE_RULES`).
    """
    dc: Any = cls                                 # a dataclass of the schema
    fields = dataclasses.fields(dc)
    names = [f.name for f in fields]
    kind = DISCRIMINATORS.get(cls)
    if kind is not None and isinstance(raw, Mapping) and kind in raw:
        # a bad kind is the error, not the keys that such a kind would take
        f = fields[names.index(kind)]
        _check_value(_hints(dc)[kind], f, raw[kind], f"{prefix}.{kind}")
    table = _check_keys(raw, prefix, [f.name for f in fields if not f.metadata.get("hidden")])
    hints = _hints(dc)
    rules = TABLE_RULES.get(cls, {})
    groups = _exclusive(prefix, names)
    values: dict[str, Any] = {}
    for f in fields:
        key = f"{prefix}.{f.name}" if prefix else f.name
        # None is "not set" (TOML has no null) for a key whose default is unset
        if cls is Case and f.name == "boundary":
            _faces_of_dimension(table.get("boundary", {}), values["domain"])
        if (cls is Case and f.name == "boundary"
                and values["domain"].shape != "rectangle"):
            values[f.name] = _named_boundaries(table.get("boundary", {}), values["domain"])
        elif f.name in table and not (table[f.name] is None and f.default is None):
            values[f.name] = _check_value(hints[f.name], f, table[f.name], key)
            if cls is Case and f.name == "boundary":
                for side in FACES:
                    if values[f.name].side(side).edges is not None:
                        raise CaseError(f"boundary.{side}.edges", "only a polygon's tables "
                                        "group edges (domain.shape = 'rectangle')")
        else:
            values.setdefault(f.name, f.default)    # a rule may have set the default
        for group in groups:
            given = [n for n in group if table.get(n) is not None]
            if f.name == group[-1] and len(given) > 1:
                raise CaseError(f"{prefix}.{given[-1]}",
                                f"give either {' or '.join(given)}, not both")
        if cls is Case and f.name == "conductivity":
            values[f.name] = _lengths_of_dimension(values[f.name], table.get(f.name),
                                                   values["domain"].dim)
        for rule in rules.get(f.name, ()):
            rule(values, table, prefix)
    return cls(**values)


def _lengths_of_dimension(c: ConductivitySpec, raw: Any, dim: int) -> ConductivitySpec:
    """``conductivity.correlation_length`` has one length per axis of the domain: a single
    number (or the default) is the same along every axis; a list must match."""
    given = raw.get("correlation_length") if isinstance(raw, Mapping) else None
    if isinstance(given, list):
        if len(given) != dim:
            need = "[bx, by, bz] on a 3-D domain" if dim == 3 else (
                "[bx, by] on a 2-D domain (a 3-D one has three numbers in domain.size, or "
                "domain.thickness)")
            raise CaseError("conductivity.correlation_length", f"expected one length per "
                            f"axis, {need}, got {format_value(given)}")
        return c
    if len(c.correlation_length) != dim:
        return dataclasses.replace(c, correlation_length=(c.correlation_length[0],) * dim)
    return c


def _faces_of_dimension(raw: Any, domain: DomainSpec) -> None:
    """``[boundary.back]`` and ``[boundary.front]`` (the faces z = ∓Lz/2) exist on a 3-D
    domain only (a 2-D shape's own boundary or edge group may have those names)."""
    if domain.dim == 3 or domain.shape != "rectangle" or not isinstance(raw, Mapping):
        return
    sides = [f for f in FACES if f not in ("back", "front")]
    for k in raw:
        if k not in FACES:     # suggest only this domain's edges
            close = difflib.get_close_matches(str(k), sides, n=1)
            hint = f" (did you mean 'boundary.{close[0]}'?)" if close else ""
            raise CaseError(f"boundary.{format_key(k)}", f"unknown key{hint}; allowed in "
                            f"[boundary] on a 2-D rectangle: {', '.join(sides)}")
    for face in ("back", "front"):
        if face in raw:
            raise CaseError(f"boundary.{face}", "only a 3-D domain has the faces back and "
                            "front (give domain.size = [Lx, Ly, Lz], or domain.thickness to "
                            "extrude a 2-D shape)")


# --------------------------------------------------------------------------- table rules
# Each takes the values checked so far, the raw table and its dotted key; it raises a
# CaseError or completes the values.
def _directory_name(v: dict[str, Any], table: Mapping[str, Any], prefix: str) -> None:
    """``name`` names the output directory: one path component of at most 200 characters."""
    nm = v["name"]
    if not nm or nm in (".", "..") or len(nm) > 200 or any(c in nm for c in "/\\"):
        text = next(f for f in dataclasses.fields(Case) if f.name == "name").metadata["allowed"]
        raise CaseError("name", f"expected {text.expected}, got {format_value(nm)}")


def _lattice_rows(v: dict[str, Any], table: Mapping[str, Any], prefix: str) -> None:
    """``domain.size`` and ``domain.resolution`` give 2 to :data:`MAX_ROWS` rows along y
    (:func:`~sssph.sph.domain.lattice_shape`; the rectangle's, other shapes are checked
    by :func:`_domain_shape`)."""
    if v["shape"] != "rectangle":
        return
    size, res = v["size"], v["resolution"]
    try:
        ny: float = lattice_shape(size, res)[1]
    except (ZeroDivisionError, OverflowError):      # Ly / dx is not finite
        ny = math.inf
    if not ny <= MAX_ROWS:
        raise CaseError("domain.size", f"{format_value(list(size))} at domain.resolution = "
                        f"{res} gives {ny:.3g} particle rows along y; at most {MAX_ROWS} "
                        f"(Ly / Lx * resolution)")
    if ny < 2:
        raise CaseError("domain.resolution", f"({res}) gives {ny} particle row(s) along y "
                        f"for size {list(size)}; need at least 2 (raise domain.resolution)")


def _domain_dimension(v: dict[str, Any], table: Mapping[str, Any], prefix: str) -> None:
    """A 3-D domain is a box (three numbers in ``size``) or an extrusion (``thickness``),
    not both; its z axis holds 2 to :data:`MAX_ROWS` layers, and it takes no
    ``jitter``."""
    three = len(v["size"]) == 3
    if three and v["thickness"] is not None:
        raise CaseError(f"{prefix}.thickness", "not allowed with a three-number "
                        f"domain.size {format_value(list(v['size']))}, whose Lz is the box's "
                        "depth; give domain.size = [Lx, Ly] with the thickness, or leave the "
                        "thickness out")
    if not (three or v["thickness"] is not None):
        return
    if v["jitter"] > 0:
        raise CaseError(f"{prefix}.jitter", "is not available on a 3-D domain (disordered "
                        "particles are 2-D only); set it to 0")
    if three:
        depth, dx = v["size"][2], v["size"][0] / v["resolution"]
    else:
        if v["shape"] == "rectangle":
            width = v["size"][0]
        else:
            geo = domain_shape(v["shape"], tuple(v["size"]), v.get("radius"),
                               v.get("inner_radius"), v.get("center"), v.get("vertices"),
                               tuple(v.get("holes") or ()), v.get("file"))
            clash = [n for n in geo.names if n in ("back", "front")]
            if clash:
                raise CaseError(f"{prefix}.file", f"the mesh names a boundary {clash[0]!r}, "
                                "which is a face of the extrusion (domain.thickness): "
                                "rename its physical group")
            width = geo.width
        depth, dx = v["thickness"], width / v["resolution"]
    key = f"{prefix}.size" if three else f"{prefix}.thickness"
    try:
        nz: float = max(1, int(round(depth / dx)))
    except (ZeroDivisionError, OverflowError):
        nz = math.inf
    if not nz <= MAX_ROWS:
        raise CaseError(key, f"gives {nz:.3g} particle layers along z at domain.resolution "
                        f"= {v['resolution']}; at most {MAX_ROWS} (Lz / Lx * resolution)")
    if nz < 2:
        raise CaseError("domain.resolution", f"({v['resolution']}) gives {nz} particle "
                        f"layer(s) along z for a depth of {depth:g} m; need at least 2 "
                        "(raise domain.resolution)")


def _kl_truncation(v: dict[str, Any], table: Mapping[str, Any], prefix: str) -> None:
    """``kl_energy`` replaces ``kl_terms``; a random field needs at least one KL term."""
    if v["kl_energy"] is not None:
        v["kl_terms"] = None
    elif v["kl_terms"] == 0 and v["std"] > 0:
        raise CaseError("conductivity.kl_terms", f"must be >= 1 when conductivity.std > 0 "
                        f"(std = {v['std']:g}), got 0; give the number of KL terms, or "
                        f"conductivity.std = 0 for a deterministic conductivity")


def _analytic_kl_method(v: dict[str, Any], table: Mapping[str, Any], prefix: str) -> None:
    """The analytic KL exists for the separable exponential covariance, with finitely
    many terms (:func:`~sssph.uq.randomfield.kl.analytic_kl`)."""
    if v["kl_method"] != "analytic":
        return
    if v["covariance"] != "exponential":
        raise CaseError("conductivity.kl_method", f"'analytic' exists only for the separable "
                        f"'exponential' covariance, not {v['covariance']!r}; use kl_method = "
                        f"\"numerical\"")
    if v["kl_energy"] is not None and v["kl_energy"] >= 1.0:
        raise CaseError("conductivity.kl_energy", "1 needs infinitely many analytic KL terms; "
                        "give kl_energy < 1, kl_terms, or kl_method = \"numerical\"")


def _domain_shape(v: dict[str, Any], table: Mapping[str, Any], prefix: str) -> None:
    """Each shape takes its own keys (:data:`~sssph.config.geometry.SHAPE_KEYS`), the
    required ones given; the shape is then built (its geometry errors name the key) and
    the resolution must put particles across it."""
    shape = v["shape"]
    own = SHAPE_KEYS[shape]
    required = {"disk": ("radius",), "annulus": ("radius", "inner_radius"),
                "polygon": ("vertices",), "mesh": ("file",)}.get(shape, ())
    for k in ("size",) + tuple(k for ks in SHAPE_KEYS.values() for k in ks if k != "size"):
        if k in table and table[k] is not None and k not in own:
            takes = ", ".join(f"domain.{x}" for x in own)
            raise CaseError(f"{prefix}.{k}", f"not allowed with domain.shape = {shape!r}, "
                            f"which takes {takes}")
    for k in required:
        if v.get(k) is None:
            raise CaseError(f"{prefix}.{k}", f"missing; domain.shape = {shape!r} needs "
                            f"{' and '.join(f'domain.{x}' for x in required)}")
    if shape == "rectangle":
        return
    geo = domain_shape(shape, tuple(v["size"]), v.get("radius"), v.get("inner_radius"),
                       v.get("center"), v.get("vertices"), tuple(v.get("holes") or ()),
                       v.get("file"))
    dx = geo.width / v["resolution"]
    rows = math.ceil(geo.extent[1] / dx)
    if rows > MAX_ROWS:
        raise CaseError(f"{prefix}.resolution", f"({v['resolution']}) gives {rows} lattice "
                        f"rows across the shape's height; at most {MAX_ROWS}")
    if geo.area / (dx * dx) < 4:
        raise CaseError(f"{prefix}.resolution", f"({v['resolution']}) puts fewer than 4 "
                        f"particles in the shape (area {geo.area:.3g} m², dx = {dx:.3g} m); "
                        "raise domain.resolution")


def _whole_edges(v: dict[str, Any], table: Mapping[str, Any], prefix: str) -> None:
    """``edges`` are whole, finite edge numbers (which edges the polygon has is checked
    with the shape, :func:`_named_boundaries`)."""
    for e in v.get("edges") or ():
        if not (math.isfinite(e) and e == int(e)):
            raise CaseError(f"{prefix}.edges", f"{format_value(e)} is not an edge number "
                            "(whole numbers from 0)")


def _named_boundaries(raw: Any, domain: Any) -> BoundarySet:
    """The ``[boundary.NAME]`` tables of a shape other than the rectangle: NAME one of the
    shape's boundary names, or (polygon) a label with ``edges``."""
    if not isinstance(raw, Mapping):
        raise CaseError("boundary", f"expected a table, got {format_value(raw)}")
    geo = domain.geometry()
    names = geo.names + (("back", "front") if domain.thickness is not None else ())
    out = []
    taken: dict[str, str] = {}
    for label, tab in raw.items():
        key = f"boundary.{format_key(label)}"
        b = validate_table(BoundarySpec, tab, key)
        if b.edges is not None and domain.thickness is not None and label in ("back", "front"):
            raise CaseError(key, f"{label!r} is the extrusion's face z = "
                            f"{'−' if label == 'back' else '+'}Lz/2 (domain.thickness); give "
                            "the edge group another name")
        if b.edges is not None:
            if domain.shape != "polygon":
                raise CaseError(f"{key}.edges", f"only a polygon's tables group edges "
                                f"(domain.shape = {domain.shape!r})")
            n_edges = sum(1 for n in names if n.startswith("edge"))
            for e in b.edges:
                if e != int(e) or not 0 <= e < n_edges:
                    raise CaseError(f"{key}.edges", f"{format_value(e)} is not an edge: "
                                    f"allowed 0 to {n_edges - 1} (the polygon has {n_edges} "
                                    f"edges)")
            pieces = [f"edge{int(e)}" for e in b.edges]
        else:
            if label in taken:
                raise CaseError(key, f"boundary {label!r} is already given by "
                                f"[boundary.{taken[label]}]")
            if label not in names:
                close = difflib.get_close_matches(str(label), list(names), n=1)
                hint = f" (did you mean 'boundary.{close[0]}'?)" if close else ""
                raise CaseError(key, f"unknown boundary{hint}; the {domain.shape}'s "
                                f"boundaries are: {', '.join(names)}"
                                + ("; a table with `edges = [...]` may group polygon edges "
                                   "under a label of its own" if domain.shape == "polygon"
                                   else ""))
            pieces = [str(label)]
        for p in pieces:
            if p in taken:
                raise CaseError(key, f"boundary {p!r} is already given by "
                                f"[boundary.{taken[p]}]")
            taken[p] = str(label)
        out.append((str(label), b))
    return BoundarySet(named=tuple(out))


#: The value keys each boundary type takes (all required).
BOUNDARY_KEYS = {"dirichlet": ("temperature",), "neumann": ("heat_flux",),
                 "convection": ("heat_transfer_coefficient", "ambient_temperature")}


def _boundary_kind(v: dict[str, Any], table: Mapping[str, Any], prefix: str) -> None:
    """A side table names its type; a dirichlet edge takes a temperature, a neumann edge
    a heat flux (default :data:`~sssph.config.schema.INSULATED`), a convection edge a
    film coefficient and an ambient temperature (:data:`BOUNDARY_KEYS`)."""
    if "type" not in table:
        raise CaseError(f"{prefix}.type", "missing; allowed: dirichlet (with temperature), "
                        "neumann (with heat_flux), convection (with heat_transfer_coefficient "
                        "and ambient_temperature)")
    kind = v["type"]
    own = BOUNDARY_KEYS[kind]
    given = [k for keys in BOUNDARY_KEYS.values() for k in keys if table.get(k) is not None]
    for k in given:
        if k not in own:
            raise CaseError(f"{prefix}.{k}", f"not allowed on a {kind} boundary; give "
                            f"{' and '.join(own)}, or set the type that takes {k}")
    if kind == "neumann":
        if "heat_flux" not in given:
            v["heat_flux"] = INSULATED.heat_flux
        return
    units = {"temperature": "a temperature [°C]",
             "heat_transfer_coefficient": "a heat_transfer_coefficient [W/(m² K)]",
             "ambient_temperature": "an ambient_temperature [°C]"}
    for k in own:
        if k not in given:
            raise CaseError(f"{prefix}.{k}", f"missing; a {kind} boundary needs "
                            f"{' and '.join(units[o] for o in own)}")


#: A Gaussian film coefficient must stay this many standard deviations above 0 (its
#: lever is projected with Gauss points up to |ξ| ≈ 5.5).
FILM_SIGMAS = 6.0


def _film_spread(v: dict[str, Any], table: Mapping[str, Any], prefix: str) -> None:
    """A Gaussian film coefficient h stays positive where its lever is projected:
    std ≤ mean / :data:`FILM_SIGMAS`."""
    h = v.get("heat_transfer_coefficient")
    if isinstance(h, Uncertain) and h.distribution == "gaussian" \
            and h.std * FILM_SIGMAS > h.mean:
        raise CaseError(f"{prefix}.heat_transfer_coefficient.std", f"a Gaussian film "
                        f"coefficient needs std <= mean / {FILM_SIGMAS:g} = "
                        f"{h.mean / FILM_SIGMAS:.4g} (it must stay positive), got "
                        f"{h.std:g}; use distribution = \"lognormal\" or \"uniform\" for a "
                        f"wider spread")


def _output_times(v: dict[str, Any], table: Mapping[str, Any], prefix: str) -> None:
    """``time.output_interval`` divides ``time.end`` into at most :data:`MAX_OUTPUTS`."""
    end, interval = v["end"], v["output_interval"]
    if interval > end * (1 + 1e-12):
        raise CaseError("time.output_interval", f"({interval:g} s) is longer than time.end "
                        f"({end:g} s)")
    n_out = end / interval
    if not n_out <= MAX_OUTPUTS:
        raise CaseError("time.output_interval", f"({interval:g} s) gives {n_out:.3g} outputs "
                        f"up to time.end ({end:g} s); at most {MAX_OUTPUTS}")
    if abs(n_out - round(n_out)) > 1e-9 * max(1.0, n_out):
        raise CaseError("time.output_interval", f"must divide time.end: {end:g} / "
                        f"{interval:g} = {n_out:g} is not an integer")


def _step_size(v: dict[str, Any], table: Mapping[str, Any], prefix: str) -> None:
    """A given ``time.dt`` is at most the output interval, and at most :data:`MAX_STEPS`."""
    dt, end, interval = v["dt"], v["end"], v["output_interval"]
    if dt is None:
        return
    if dt > interval * (1 + 1e-12):
        raise CaseError("time.dt", f"({dt:g} s) is longer than time.output_interval "
                        f"({interval:g} s)")
    if not end / dt <= MAX_STEPS:
        raise CaseError("time.dt", f"({dt:g} s) gives {end / dt:.3g} steps up to time.end "
                        f"({end:g} s); at most {MAX_STEPS:.0e}")


def _startup_pairs(v: dict[str, Any], table: Mapping[str, Any], prefix: str) -> None:
    """``time.startup_steps`` is even: the half steps come in pairs."""
    startup = v["startup_steps"]
    if startup % 2:
        raise CaseError("time.startup_steps", f"must be even, got {startup}: the start-up "
                        f"takes each of the first steps as two implicit-Euler half steps; "
                        f"use {startup - 1} or {startup + 1}")


_Rule = Callable[[dict[str, Any], Mapping[str, Any], str], None]

#: The rules within a table, by the key after whose check each runs (after the keys it
#: reads, where the hand-written parsers checked it).
TABLE_RULES: dict[type, dict[str, tuple[_Rule, ...]]] = {
    Case: {"name": (_directory_name,)},
    DomainSpec: {"smoothing_ratio": (_lattice_rows,), "file": (_domain_shape,),
                 "thickness": (_domain_dimension,)},
    ConductivitySpec: {"kl_energy": (_kl_truncation,), "kl_method": (_analytic_kl_method,)},
    BoundarySpec: {"type": (_boundary_kind,), "heat_transfer_coefficient": (_film_spread,),
                   "edges": (_whole_edges,)},
    TimeSpec: {"output_interval": (_output_times,), "dt": (_step_size,),
               "startup_steps": (_startup_pairs,)},
}


# --------------------------------------------------------------------------- case rules
def _lattice(case: Case) -> tuple[int, float, float, float]:
    """(particles, dx, dy, h) of the case's lattice (:func:`~sssph.sph.domain.lattice_shape`;
    h = smoothing_ratio * max(dx, dy), as :func:`sssph.sph.particles.lattice` builds it)."""
    d = case.domain
    n, dx, dy = d.lattice_size()
    return n, dx, dy, smoothing_length(d.smoothing_ratio, *d.spacing)


def _std_below_mean(case: Case) -> None:
    c, mat = case.conductivity, case.material
    if c.std >= mat.conductivity and c.distribution == "gaussian":
        raise CaseError("conductivity.std", f"({c.std:g}) must be smaller than the mean "
                        f"material.conductivity ({mat.conductivity:g})")


def _conductivity_field(case: Case) -> None:
    """A conductivity field file is readable, has one column per axis and the values,
    all positive, and stands for a deterministic conductivity."""
    path = case.material.conductivity_field
    if path is None:
        return
    key = "material.conductivity_field"
    if case.conductivity.std > 0:
        raise CaseError(key, "is a deterministic conductivity; it is not taken with a "
                        f"random field (conductivity.std = {case.conductivity.std:g}): set "
                        "conductivity.std = 0 or remove the field")
    from sssph.config.fields import read_point_values

    _, values = read_point_values(path, case.domain.dim, key)
    if not (values > 0).all():
        raise CaseError(key, f"{path!r}: every conductivity must be > 0, got "
                        f"{float(values.min()):g}")


def _support(case: Case) -> float:
    """The kernel support 2h [m] the support rule compares (2-D: along x; 3-D: h =
    smoothing_ratio · max(dx, dy, dz), dz up to 1.25 dx)."""
    d = case.domain
    _, dx, _, h = _lattice(case)
    return 2 * (d.smoothing_ratio * dx if d.dim == 2 else h)


def _support_fits_domain(case: Case) -> None:
    """The kernel support 2h along x is at most half the shorter side; the message names
    the smallest resolution that fits."""
    d = case.domain
    support, half = _support(case), min(d.extent) / 2
    if support > half:
        # the first resolution whose lattice fits (the rounding of the rows along y and
        # z makes 2h not quite monotone in the resolution)
        r = d.resolution + 1
        while r < MAX_RESOLUTION and _support(case.replace(
                domain=dataclasses.replace(d, resolution=r))) > half:
            r += 1
        raise CaseError("domain.resolution", f"({d.resolution}) is too coarse: the kernel "
                        f"support 2h = {support:.3g} m is larger than half the domain "
                        f"({half:g} m); raise domain.resolution to at least {r}")


def _numerical_kl_quadrature(case: Case) -> None:
    """The numerical KL has at most as many terms as quadrature points."""
    c = case.conductivity
    if c.std > 0 and c.kl_method == "numerical" and c.kl_terms is not None:
        n_particles = _lattice(case)[0]
        q = min(c.kl_quadrature, n_particles)
        if c.kl_terms > q:
            raise CaseError("conductivity.kl_terms", f"({c.kl_terms}) exceeds the {q} "
                            f"quadrature points of the numerical KL (the smaller of "
                            f"conductivity.kl_quadrature and the {n_particles} particles); "
                            f"lower kl_terms")


def _kl_scales(case: Case) -> None:
    """Correlation lengths and variance within the range of the KL expansion."""
    c, d = case.conductivity, case.domain
    if c.std <= 0:
        return
    ext = d.extent
    ratios = [b / s for b, s in zip(c.correlation_length, ext)]
    if not all(1e-6 <= r <= 1e6 for r in ratios):
        raise CaseError("conductivity.correlation_length", f"{list(c.correlation_length)} "
                        f"must be between 1e-6 and 1e6 times the domain's extent "
                        f"{[round(x, 12) for x in ext]}")
    var_area = c.std * c.std * math.prod(ext)
    if not 1e-250 < var_area < 1e250:
        lengths = " × ".join(("Lx", "Ly", "Lz")[:len(ext)])
        raise CaseError("conductivity.std", f"({c.std:g}) is out of the range of the KL "
                        f"expansion: std^2 × {lengths} = {var_area:g} (between 1e-250 and "
                        f"1e250); use conductivity.std = 0 for a deterministic conductivity")


def _analytic_kl_clusters(case: Case) -> None:
    """Refuse an analytic ``kl_terms`` inside a cluster of tied eigenvalues.

    The analytic eigenvalues are products of 1-D ones (two sets of roots, no
    eigenfunctions), so this runs at validation, before any particle is built; the
    numerical KL checks the same rule in :func:`sssph.uq.randomfield.kl.numerical_kl`.
    """
    c = case.conductivity
    if c.std > 0 and c.kl_method == "analytic" and case.domain.shape != "rectangle":
        raise CaseError("conductivity.kl_method", f"'analytic' exists only on the rectangle "
                        f"(domain.shape = {case.domain.shape!r}); use kl_method = "
                        f"\"numerical\" (Nyström on the particles)")
    if not (c.std > 0 and c.kl_method == "analytic" and c.kl_terms is not None):
        return
    from sssph.uq.randomfield.kl import (
        CLUSTER_LOOKAHEAD,
        KLTruncationError,
        analytic_product_eigenvalues,
        check_cluster_split,
    )

    lam = analytic_product_eigenvalues(case.domain.box, c.std, c.correlation_length,
                                       c.kl_terms + CLUSTER_LOOKAHEAD)
    try:
        check_cluster_split(lam, c.kl_terms, c.kl_cluster_tolerance)
    except KLTruncationError as err:
        raise CaseError(err.key, str(err)) from None


def _sampling_needs_random(case: Case) -> None:
    c = case.conductivity
    if case.method.name != "galerkin" and c.std <= 0 and not case.random_inputs():
        raise CaseError("conductivity.std", f"method '{case.method.name}' needs a random "
                        f"input: a random conductivity (conductivity.std > 0, got {c.std:g}) "
                        f"or an uncertain scalar ({{mean, std, distribution}} table)")


def _material_scales(case: Case) -> None:
    """Physical scales: rho c and the diffusion rate k / (rho c h^2), what the operator
    and the time step are made of, are finite and positive (units that overflow or
    underflow them are refused)."""
    mat = case.material
    rho_c = mat.rho_c
    if not (math.isfinite(rho_c) and rho_c > 0):
        raise CaseError("material.density", f"({mean_of(mat.density):g}) × "
                        f"material.specific_heat ({mean_of(mat.specific_heat):g}) = "
                        f"{rho_c:g} J/(m^3 K) is not a finite "
                        f"positive number; check the units (SI: kg/m^3 and J/(kg K))")
    h = _lattice(case)[3]
    rate = mat.conductivity / rho_c / h / h if h > 0 else math.inf
    if not (math.isfinite(rate) and rate > 0):
        raise CaseError("material.conductivity", f"the diffusion rate k / (rho c h^2) = "
                        f"{mat.conductivity:g} / ({rho_c:g} × {h:g}^2) is not a finite "
                        f"positive number; check the units of [material] (SI) and "
                        f"domain.size (m)")


def _uncorrected_laplacian(case: Case) -> None:
    """Without the Laplacian correction, the lattice Laplacian conducts within
    :data:`UNCORRECTED_RATE_TOLERANCE` of the right rate; a shape other than the
    rectangle needs the correction (its particles' volume |Ω|/N is not dx², a factor
    that the correction takes out)."""
    if case.sph.laplacian_correction:
        return
    if case.domain.shape != "rectangle":
        raise CaseError("sph.laplacian_correction", f"must be true with domain.shape = "
                        f"{case.domain.shape!r}: the particles' volume |Ω|/N is not dx², "
                        "and the correction is what takes that factor out")
    from sssph.sph.conduction import lattice_conduction_rates
    from sssph.sph.smoothing import get_kernel

    d = case.domain
    _, dx, dy, h = _lattice(case)
    rates = lattice_conduction_rates(get_kernel(d.kernel), h, d.spacing)
    worst = max((float(r) for r in rates), key=lambda r: abs(r - 1.0))
    if abs(worst - 1.0) > UNCORRECTED_RATE_TOLERANCE:
        raise CaseError("domain.smoothing_ratio", f"({d.smoothing_ratio:g}) with "
                        f"sph.laplacian_correction = false: the uncorrected SPH Laplacian "
                        f"conducts {worst:.3g} times the right rate on this lattice (more "
                        f"than {UNCORRECTED_RATE_TOLERANCE:.0%} off); raise "
                        f"domain.smoothing_ratio (1.3 is the default) or set "
                        f"sph.laplacian_correction = true")


def _artificial_conductivity(case: Case) -> tuple[float, str]:
    """The conductivity equivalent of the artificial diffusion in the explicit step bound
    [W/(m K)], about h times rho c alpha v_sig (at least h/2 of it,
    :func:`~sssph.sph.conduction.artificial_diffusion`), and the key that sets it."""
    sph, mat = case.sph, case.material
    if not sph.artificial_diffusion > 0:
        return 0.0, ""
    from sssph.sph.conduction import artificial_diffusion

    rho_c = mat.rho_c
    k_art = 0.5 * artificial_diffusion(sph.artificial_diffusion, rho_c, mat.conductivity,
                                       case.domain.extent, sph.signal_velocity) * _lattice(case)[3]
    return k_art, "sph.signal_velocity" if sph.signal_velocity else "sph.artificial_diffusion"


def _artificial_diffusion_bound(case: Case) -> None:
    """The artificial diffusion is at most 1e6 times the conduction."""
    k_art, key = _artificial_conductivity(case)
    k = case.material.conductivity
    if key and not k_art <= 1e6 * k:
        raise CaseError(key, f"({getattr(case.sph, key.split('.')[1]):g}) gives an artificial "
                        f"diffusion equivalent to a conductivity of {k_art:.3g} W/(m K), "
                        f"more than 1e6 times material.conductivity ({k:g}); lower it")


def _explicit_steps(case: Case) -> None:
    """An explicit scheme (``get_integrator(name).explicit``) with the default dt reaches
    ``time.end`` in at most :data:`MAX_STEPS` steps of dt = C rho c h^2 / k_max."""
    from sssph.solvers.timestepping import get_integrator

    t, mat = case.time, case.material
    if t.dt is not None or t.integrator == "auto" or not get_integrator(t.integrator).explicit:
        return
    rho_c = mat.rho_c
    h = _lattice(case)[3]
    k_art, key = _artificial_conductivity(case)
    rate = mat.conductivity / rho_c / h / h
    rate += k_art / rho_c / h / h
    # dt = C rho c h^2 / k_max with k_max >= k: at least end * rate / C steps
    steps = t.end * rate / t.courant
    if not steps <= MAX_STEPS:
        dt_max = t.courant / rate
        fix = (f"lower {key}, use " if k_art > mat.conductivity else "use ")
        raise CaseError(key if k_art > mat.conductivity else "time.integrator",
                        f"the explicit {t.integrator!r} scheme needs at least {steps:.3g} "
                        f"steps (dt <= {dt_max:.3g} s) to reach time.end ({t.end:g} s); at "
                        f"most {MAX_STEPS:.0e}: {fix}time.integrator = \"crank-nicolson\", "
                        f"a shorter time.end or a coarser domain.resolution")


def _probes(case: Case) -> None:
    """Every probe lies in the domain (its closure), and names, if given, are one per
    probe; probes and the quantile map are made by the Galerkin method."""
    out = case.output
    if case.domain.shape != "rectangle" and out.probes:
        geo = case.domain.geometry()
        pts = np.asarray([p[:2] for p in out.probes], np.float64)
        tol = 1e-12 * max(geo.extent)
        ok = geo.contains(pts) | (geo.closest(pts)[1] <= tol)
        if not np.all(ok):
            k = int(np.flatnonzero(~ok)[0])
            raise CaseError("output.probes", f"probe {k} at ({pts[k, 0]:g}, {pts[k, 1]:g}) m "
                            f"is outside the domain (domain.shape = {case.domain.shape!r})")
    dim = case.domain.dim
    for k, pt in enumerate(out.probes):
        if len(pt) != dim:
            raise CaseError("output.probes", f"probe {k} {format_value(list(pt))} needs "
                            f"{dim} coordinates on this {dim}-D domain")
    if dim == 3:
        half_z = case.domain.extent[2] / 2 * (1 + 1e-12)
        for k, pt in enumerate(out.probes):
            if abs(pt[2]) > half_z:
                raise CaseError("output.probes", f"probe {k} at z = {pt[2]:g} m is outside "
                                f"the domain's depth [{-half_z:g}, {half_z:g}] m")
    lx, ly = case.domain.size[:2]
    for k, (x, y, *_) in enumerate(out.probes if case.domain.shape == "rectangle" else ()):
        if abs(x) > lx / 2 * (1 + 1e-12) or abs(y) > ly / 2 * (1 + 1e-12):
            raise CaseError("output.probes", f"probe {k} at ({x:g}, {y:g}) m is outside the "
                            f"domain [{-lx / 2:g}, {lx / 2:g}] x [{-ly / 2:g}, {ly / 2:g}] m")
    for key, given in (("output.probes", bool(out.probes)),
                       ("output.quantile_map", out.quantile_map)):
        if given and case.method.name != "galerkin":
            raise CaseError(key, f"is made by the galerkin method only, not "
                            f"method.name = {case.method.name!r}")
    if out.probe_names and len(out.probe_names) != len(out.probes):
        raise CaseError("output.probe_names", f"gives {len(out.probe_names)} name(s) for "
                        f"{len(out.probes)} probe(s) in output.probes")


def _error_estimate(case: Case) -> None:
    """The truncation estimate (and the adaptive order, which uses it): a Galerkin run
    with the symmetric conductivity form; the adaptive order needs its tolerance."""
    ch = case.chaos
    if ch.adaptive and ch.tolerance is None:
        raise CaseError("chaos.tolerance", "is needed with chaos.adaptive = true: the "
                        "target of the estimated truncation error of the std [°C], e.g. "
                        "chaos.tolerance = 0.01")
    if ch.adaptive and ch.order < 1:
        raise CaseError("chaos.order", "must be at least 1 with chaos.adaptive = true (the "
                        "start of the enrichment)")
    if not (ch.error_estimate or ch.adaptive):
        return
    key = "chaos.adaptive" if ch.adaptive else "chaos.error_estimate"
    if not case.stochastic:
        raise CaseError(key, "a deterministic run (conductivity.std = 0 or chaos.order = "
                        "0) has no chaos truncation to estimate")
    if case.method.name != "galerkin":
        raise CaseError(key, f"is made by the galerkin method only, not "
                        f"method.name = {case.method.name!r}")
    # where the estimate is not validated yet: a shape's interpolated ghosts, jittered
    # particles (the operator of either is not symmetric)
    why = (f"domain.shape = {case.domain.shape!r} yet (not validated on its interpolated "
           f"ghosts)" if case.domain.shape != "rectangle" else
           "domain.jitter > 0 yet (not validated on the consistent Laplacian of "
           "disordered particles)" if case.domain.jitter > 0 else "")
    if why:
        raise CaseError(key, f"is not available with {why}; set it to false")
    if case.sph.conductivity_mean != "arithmetic":
        raise CaseError(key, f"needs sph.conductivity_mean = "
                        f"\"arithmetic\" (the estimate is validated with the symmetric "
                        f"form only), not "
                        f"{case.sph.conductivity_mean!r}")


#: The rules between tables, in the order they are checked (each table is valid).
CASE_RULES: tuple[Callable[[Case], None], ...] = (
    _std_below_mean,
    _conductivity_field,
    _support_fits_domain,
    _numerical_kl_quadrature,
    _kl_scales,
    _analytic_kl_clusters,
    _sampling_needs_random,
    _material_scales,
    _uncorrected_laplacian,
    _artificial_diffusion_bound,
    _explicit_steps,
    _probes,
    _error_estimate,
)


def check_case(case: Case) -> None:
    """Run the rules between tables (:data:`CASE_RULES`) on a case whose tables are valid."""
    for rule in CASE_RULES:
        rule(case)


def validate_case(raw: Any) -> Case:
    """A whole case: every table (:func:`validate_table`), then the rules between them."""
    case = validate_table(Case, raw, "")
    check_case(case)
    return case
