"""The case-file schema as data: every key with its type, unit, default and allowed values.

Read from the dataclasses of :mod:`sssph.config.schema` (the annotations give the types,
the defaults the defaults, the field metadata the units, meanings and the values that
:mod:`sssph.config.validate` accepts; registries such as the kernels are listed from the
registries themselves), so that the case reference (``docs/case-reference.md``, written by
``docs/gen_case_reference.py``) cannot drift from the code. Nothing here reads or
writes files.

Examples
--------
>>> rows = {row.key: row for row in schema()}
>>> rows["domain.resolution"].type, rows["domain.resolution"].default
('int', '`50`')
>>> rows["domain.smoothing_ratio"].allowed.split(";")[0]
'(0.5, 4]'
>>> rows["boundary.<side>.heat_flux"].unit
'W/m²'
>>> "cubic_spline" in rows["domain.kernel"].allowed
True
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from dataclasses import dataclass
from typing import Any, Iterator

from sssph.config.schema import (FACES, RANDOM_INPUT_KEYS, Bounds, Case, Registry, Text, Uncertain,
                                 registry)

__all__ = [
    "KeyInfo",
    "schema",
    "sections",
    "case_reference_markdown",
    "replace_generated",
    "BEGIN_MARKER",
    "END_MARKER",
]

#: The generated part of ``docs/case-reference.md`` lies between these two lines.
BEGIN_MARKER = ("<!-- BEGIN GENERATED: the key tables below are written by "
                "docs/gen_case_reference.py from src/sssph/config/schema.py; do not edit them here -->")
END_MARKER = "<!-- END GENERATED -->"

#: Placeholder for the four edges in the keys of ``[boundary]``.
SIDE = "<side>"


@dataclass(frozen=True)
class KeyInfo:
    """One case key, ready to be shown.

    Attributes
    ----------
    key : str
        Dotted key as ``--set`` takes it (``"domain.size"``); the boundary keys use
        ``<side>`` for any of ``left``, ``right``, ``bottom``, ``top`` (and ``back``,
        ``front`` in 3-D, or a shape's boundary names).
    section : str
        TOML table (``"domain"``), ``""`` for the top-level keys.
    type : str
        TOML type: ``float``, ``int``, ``str``, ``bool``, ``[float, float]``, ``[str, ...]``.
    unit : str
        SI unit, ``"-"`` when the key has none.
    default : str
        Markdown: the default as a TOML literal, or a description where it is computed.
    allowed : str
        Markdown: allowed values or range, and further rules the validation enforces.
    doc : str
        Markdown: what the key does.
    field : dataclasses.Field
        The dataclass field with the raw metadata.
    """

    key: str
    section: str
    type: str
    unit: str
    default: str
    allowed: str
    doc: str
    field: dataclasses.Field[Any] = dataclasses.field(repr=False, compare=False)


# --------------------------------------------------------------------------- formatting
_SUPERSCRIPT = str.maketrans("0123456789", "⁰¹²³⁴⁵⁶⁷⁸⁹")


def _number(v: float) -> str:
    if float(v).is_integer() and abs(v) >= 10**4:
        k = math.log10(abs(v))
        if k.is_integer():
            return ("-" if v < 0 else "") + "10" + str(int(k)).translate(_SUPERSCRIPT)
    return f"{v:g}"


def _bounds_text(b: Bounds) -> str:
    if b.lo is not None and b.hi is not None:
        return f"{'(' if b.lo_open else '['}{_number(b.lo)}, {_number(b.hi)}]"
    if b.lo is not None:
        return f"{'>' if b.lo_open else '≥'} {_number(b.lo)}"
    if b.hi is not None:
        return f"≤ {_number(b.hi)}"
    return "any finite number"


def _literal(v: Any) -> str:
    """A value as TOML writes it."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (tuple, list)):
        return "[" + ", ".join(_literal(x) for x in v) + "]"
    return repr(v)


def _choice(v: Any) -> str:
    return f"`{v}`" if isinstance(v, str) else f"`{_literal(v)}`"


def _type_text(tp: Any) -> str:
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):
        rest = [a for a in args if a is not type(None)]
        return " or ".join(_type_text(a) for a in rest)
    if origin is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            return f"[{_type_text(args[0])}, ...]"
        return "[" + ", ".join(_type_text(a) for a in args) + "]"
    if dataclasses.is_dataclass(tp):
        return "table"
    return getattr(tp, "__name__", str(tp))


def _allowed_text(f: dataclasses.Field[Any], tp: Any) -> str:
    allowed = f.metadata.get("allowed")
    if isinstance(allowed, Bounds):
        text = _bounds_text(allowed)
        if typing.get_origin(tp) is tuple:
            text = f"each {text}"
    elif isinstance(allowed, Registry):
        text = ", ".join(_choice(n) for n in registry(allowed.kind))
    elif isinstance(allowed, tuple):
        text = ", ".join(_choice(v) for v in allowed)
    elif isinstance(allowed, Text):
        text = allowed.shown
    elif isinstance(allowed, str):
        text = allowed
    elif tp is bool:
        text = "`true`, `false`"
    else:
        text = ""
    rule = f.metadata.get("rule")
    if rule:
        text = f"{text}; {rule}" if text else rule
    return text or "–"


def _default_text(f: dataclasses.Field[Any]) -> str:
    shown = f.metadata.get("shown")
    if shown:
        return str(shown)
    if f.default is None:
        return "–"
    return f"`{_literal(f.default)}`"


# --------------------------------------------------------------------------- walking
def _walk(cls: type, prefix: str, section: str) -> Iterator[KeyInfo]:
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        if f.metadata.get("hidden"):
            continue
        tp = hints[f.name]
        if isinstance(tp, type) and dataclasses.is_dataclass(tp):
            inner = {typing.get_type_hints(tp)[g.name] for g in dataclasses.fields(tp)
                     if not g.metadata.get("hidden")}
            (only,) = inner if len(inner) == 1 else (None,)
            if isinstance(only, type) and dataclasses.is_dataclass(only):
                # a table of like sub-tables ([boundary]): one set of keys for all of them
                yield from _walk(only, f"{prefix}{f.name}.{SIDE}.", f.name)
            else:
                yield from _walk(tp, f"{prefix}{f.name}.", f.name)
            continue
        yield KeyInfo(
            key=f"{prefix}{f.name}",
            section=section,
            type=_type_text(tp),
            unit=str(f.metadata.get("unit", "")),
            default=_default_text(f),
            allowed=_allowed_text(f, tp),
            doc=str(f.metadata.get("doc", "")),
            field=f,
        )


def schema() -> list[KeyInfo]:
    """Every key of a case file, in the order of the dataclasses of :mod:`sssph.config.schema`.

    Returns
    -------
    list of KeyInfo
        The top-level keys (``name``, ``description``) first, then each table's keys.
    """
    return list(_walk(Case, "", ""))


def sections() -> list[tuple[str, str]]:
    """``(table, description)`` of each TOML table of a case, in file order."""
    hints = typing.get_type_hints(Case)
    return [(f.name, str(f.metadata.get("doc", ""))) for f in dataclasses.fields(Case)
            if dataclasses.is_dataclass(hints[f.name])]


# --------------------------------------------------------------------------- markdown
_HEADER = ("| key | type | unit | default | allowed | meaning |\n"
           "|---|---|---|---|---|---|\n")


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def _table(rows: list[KeyInfo]) -> str:
    lines = [f"| `{r.key}` | {_cell(r.type)} | {_cell('–' if r.unit == '-' else r.unit)} | "
             f"{_cell(r.default)} | {_cell(r.allowed)} | {_cell(r.doc)} |" for r in rows]
    return _HEADER + "\n".join(lines) + "\n"


def case_reference_markdown() -> str:
    """The key tables of the case reference (Markdown), one per TOML table.

    Returns
    -------
    str
        The text that ``docs/case-reference.md`` holds between :data:`BEGIN_MARKER` and
        :data:`END_MARKER`.
    """
    rows = schema()
    parts = ["## Top level\n\n", _table([r for r in rows if r.section == ""])]
    for name, doc in sections():
        parts.append(f"\n## `[{name}]`\n\n{doc}\n\n")
        parts.append(_table([r for r in rows if r.section == name]))
    def side(key: str) -> str:
        parts = key.split(".")
        return ".".join([parts[0], "<side>", *parts[2:]]) if parts[1] in FACES else key

    keys = ", ".join(f"`{k}`" for k in dict.fromkeys(side(k) for k in RANDOM_INPUT_KEYS))
    parts.append(f"\n## Uncertain inputs: `{{mean, std, distribution}}`\n\n"
                 f"{_doc_line(Uncertain)} The keys that take such a table: {keys}.\n\n")
    parts.append(_table(list(_walk(Uncertain, "<key>.", "uncertain"))))
    return "".join(parts)


def _doc_line(cls: type) -> str:
    return " ".join(str(cls.__doc__ or "").split())


def replace_generated(text: str, generated: str | None = None) -> str:
    """`text` with the part between the markers replaced by the generated tables.

    Parameters
    ----------
    text : str
        The whole of ``docs/case-reference.md``: hand-written prose around the markers.
    generated : str, optional
        The tables (default: :func:`case_reference_markdown`).

    Raises
    ------
    ValueError
        If the markers are missing or out of order.

    Examples
    --------
    >>> page = f"# Title\\n\\n{BEGIN_MARKER}\\nold\\n{END_MARKER}\\n\\nAfter.\\n"
    >>> replace_generated(page, "new\\n").splitlines()[4]
    'new'
    """
    begin, end = text.find(BEGIN_MARKER), text.find(END_MARKER)
    if begin < 0 or end < begin:
        raise ValueError(f"the page lacks the markers {BEGIN_MARKER!r} ... {END_MARKER!r}")
    body = case_reference_markdown() if generated is None else generated
    head = text[: begin + len(BEGIN_MARKER)]
    return f"{head}\n\n{body.strip()}\n\n{text[end:]}"
