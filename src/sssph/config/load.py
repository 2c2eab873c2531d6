"""Loading a case: case files, the built-in cases, ``--set`` overrides.

A case is read once (a TOML file, a built-in case of ``sssph/config/cases/``, a nested
dict or an existing :class:`~sssph.config.schema.Case`), the overrides are applied to its
raw tables, and :func:`sssph.config.validate.validate_case` turns it into frozen
dataclasses; nothing is read at import time and no string is evaluated. Every bad input
raises :class:`~sssph.errors.CaseError` whose one-line message names the key and what is
allowed.

Examples
--------
>>> case = load_case("paper-dirichlet", overrides=["domain.resolution=20", "chaos.order=0"])
>>> case.domain.resolution, case.chaos.order
(20, 0)
>>> case.boundary.left.temperature
100.0
"""

from __future__ import annotations

import difflib
import tomllib
from importlib import resources
from pathlib import Path
from typing import Any, Mapping, Sequence

from sssph.config.schema import EXCLUSIVE_KEYS, Case
from sssph.config.validate import format_key, format_value, validate_case
from sssph.errors import CaseError, CaseFileError

__all__ = [
    "load_case",
    "builtin_cases",
    "parse_override",
    "apply_overrides",
    "case_from_dict",
    "EXCLUSIVE_KEYS",
]

#: The package that holds the built-in cases, one ``<name>.toml`` each.
CASES = "sssph.config.cases"


def case_from_dict(raw: Mapping[str, Any], name: str | None = None) -> Case:
    """Validate a nested dict (as read from TOML) into a :class:`~sssph.config.schema.Case`.

    Missing keys take their defaults (``name``: the given ``name``, else ``"case"``);
    unknown keys and bad values raise :class:`~sssph.errors.CaseError`.

    >>> case_from_dict({"chaos": {"order": 1}}, name="demo").name
    'demo'
    """
    if name and isinstance(raw, Mapping) and "name" not in raw:
        raw = {**raw, "name": name}
    return validate_case(raw)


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
        raise CaseError(format_key(text), "an override must look like KEY=VALUE, e.g. "
                        "domain.resolution=50")
    key, _, value = text.partition("=")
    key = key.strip()
    path = [part.strip() for part in key.split(".")]
    if not key or any(not part for part in path):
        raise CaseError(format_key(key or text), "an override needs a dotted key, e.g. time.end=30")
    if any(not part.isprintable() for part in path):
        raise CaseError(format_key(key), "a key has only printable characters, e.g. time.end=30")
    key = ".".join(path)
    value = value.strip()
    try:
        doc = tomllib.loads(f"v = {value}")
    except ValueError as err:       # TOMLDecodeError, or an integer of > 4300 digits
        if value[:1] in "[{\"'":
            why = str(err).split(" (at line")[0]
            raise CaseError(key, f"value {format_value(value)} is not valid TOML ({why}); quote "
                            f"strings in arrays and tables, e.g. [\"netcdf\", \"vtk\"]") from None
        return path, value
    if list(doc) != ["v"]:
        raise CaseError(key, f"value {format_value(value)} is not a single TOML value")
    return path, doc["v"]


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
            raise CaseError(format_key(text), "an override must be a KEY=VALUE string")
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
                raise CaseError(".".join(path[: i + 1]), f"is a value ({format_value(nxt)}), not a "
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
    for entry in sorted(resources.files(CASES).iterdir(), key=lambda e: e.name):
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


def case_source(case: str | Path) -> tuple[str, Path | None, str]:
    """The TOML text of a case file or built-in case, its path (None for a built-in
    case) and its name (the file stem).

    Raises
    ------
    CaseFileError
        No such file or built-in case, or a file that is not UTF-8 text.
    """
    text = str(case)
    shown = format_value(text, 1000)
    path = Path(text)
    is_file, is_dir = _probe(path)
    if is_file or is_dir or path.suffix == ".toml" \
            or any(c in text for c in "/\\"):
        if not is_file:
            what = "a directory" if is_dir else "no such file"
            raise CaseFileError(f"no case file {shown} ({what}); give a TOML case file "
                                f"or one of the built-in cases: {', '.join(builtin_cases())}")
        try:
            return path.read_text(encoding="utf-8"), path, path.stem
        except UnicodeDecodeError as err:
            raise CaseFileError(f"{shown} is not a UTF-8 text file ({err.reason} at "
                                f"byte {err.start})") from None
        except OSError as err:
            raise CaseFileError(f"{shown} cannot be read: {err.strerror or err}") \
                from None
    names = builtin_cases()
    if text not in names:
        close = difflib.get_close_matches(text, list(names), n=1)
        hint = f" (did you mean '{close[0]}'?)" if close else ""
        raise CaseFileError(f"unknown case {format_value(text)}{hint}; built-in cases: "
                            f"{', '.join(names)}, or give a path to a .toml file")
    entry = resources.files(CASES).joinpath(f"{text}.toml")
    return entry.read_text(encoding="utf-8"), None, text


def _read_raw(case: str | Path) -> tuple[dict[str, Any], str]:
    content, path, name = case_source(case)
    if path is not None:
        shown = format_value(str(case), 1000)
        try:
            raw = tomllib.loads(content)
        except ValueError as err:   # TOMLDecodeError, or an integer of > 4300 digits
            raise CaseFileError(f"{shown} is not valid TOML: {err}") from None
        for table, key in (("domain", "file"), ("material", "conductivity_field")):
            tab = raw.get(table)
            if isinstance(tab, dict) and isinstance(tab.get(key), str) \
                    and not Path(tab[key]).is_absolute():
                # a mesh or field file next to the case file: its path is taken from the
                # case's folder
                tab[key] = str((path.parent / tab[key]).resolve())
        return raw, name
    return tomllib.loads(content), name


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
