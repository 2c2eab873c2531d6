"""The documentation cannot drift from the code.

* ``docs/case-reference.md`` holds exactly what ``docs/gen_case_reference.py`` writes;
* every case key has a unit and a meaning;
* the ranges and choices the reference shows are the ones the validation enforces;
* every page in the mkdocs navigation exists.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from pathlib import Path

import pytest

from sssph.config import load_case
from sssph.config.reference import END_MARKER, BEGIN_MARKER, SIDE, replace_generated, schema
from sssph.config.schema import Bounds, Case, Registry, registry
from sssph.config.validate import validate_table
from sssph.errors import CaseError

ROOT = Path(__file__).resolve().parents[1]
PAGE = ROOT / "docs" / "case-reference.md"


def _section_classes() -> list[type]:
    """Case and every dataclass reachable from its fields."""
    seen: list[type] = []
    todo: list[type] = [Case]
    while todo:
        cls = todo.pop()
        if cls in seen:
            continue
        seen.append(cls)
        for tp in typing.get_type_hints(cls).values():
            if isinstance(tp, type) and dataclasses.is_dataclass(tp):
                todo.append(tp)
    return seen


def test_case_reference_is_generated_from_the_schema():
    page = PAGE.read_text(encoding="utf-8")
    assert BEGIN_MARKER in page and END_MARKER in page
    assert replace_generated(page) == page, (
        "docs/case-reference.md is out of date: run python docs/gen_case_reference.py")


def test_every_key_is_in_the_reference():
    page = PAGE.read_text(encoding="utf-8")
    for row in schema():
        assert f"| `{row.key}` |" in page


@pytest.mark.parametrize("cls", _section_classes(), ids=lambda c: c.__name__)
def test_every_field_has_unit_and_doc(cls):
    for f in dataclasses.fields(cls):
        for key in ("unit", "doc"):
            value = f.metadata.get(key)
            assert isinstance(value, str) and value.strip(), \
                f"{cls.__name__}.{f.name} has no {key!r} metadata"


def test_registry_keys_list_the_registry():
    rows = {r.key: r for r in schema()}
    for key, kind in [("domain.kernel", "kernel"), ("time.integrator", "integrator"),
                      ("conductivity.covariance", "covariance"), ("sph.operator", "operator"),
                      ("conductivity.kl_method", "kl_method"), ("conductivity.nu", "matern_nu")]:
        assert rows[key].field.metadata["allowed"] == Registry(kind)
        for name in registry(kind):
            assert f"`{name}`" in rows[key].allowed


# --------------------------------------------------------------------------- ranges
def _context(key: str, value: object) -> dict[str, object]:
    """Other keys of the same table that a probe of ``key = value`` needs to be valid."""
    if key in ("conductivity.covariance", "conductivity.kl_energy"):
        return {"kl_method": "numerical"}
    if key == "boundary.<side>.temperature":
        return {"type": "dirichlet"}
    if key == "boundary.<side>.heat_flux":
        return {"type": "neumann"}
    if key == "boundary.<side>.heat_transfer_coefficient":
        return {"type": "convection", "ambient_temperature": 20.0}
    if key == "boundary.<side>.ambient_temperature":
        return {"type": "convection", "heat_transfer_coefficient": 10.0}
    if key == "boundary.<side>.edges":
        return {"type": "neumann"}
    if key == "domain.radius":
        return {"shape": "disk"}
    if key == "domain.inner_radius":
        return {"shape": "annulus", "radius": 1e6}
    if key == "domain.shape":
        return {"disk": {"radius": 0.05}, "annulus": {"radius": 0.05, "inner_radius": 0.02},
                "polygon": {"vertices": [[0.0, 0.0], [0.1, 0.0], [0.0, 0.1]]},
                "mesh": {"file": str(ROOT / "tests" / "data" / "plate_hole.msh")}
                }.get(value, {})  # type: ignore[call-overload]
    if key == "boundary.<side>.type" and value == "dirichlet":
        return {"temperature": 20.0}
    if key == "boundary.<side>.type" and value == "convection":
        return {"heat_transfer_coefficient": 10.0, "ambient_temperature": 20.0}
    if key == "time.end" and isinstance(value, float) and value > 0:
        return {"output_interval": value}
    # a thin extrusion needs a lattice fine enough for two layers along z
    if key == "domain.thickness" and isinstance(value, float) and 0 < value < 1e300:
        return {"size": [10 * value, 10 * value], "resolution": 20}
    # a tiny interval or step needs a short end time (at most 10^6 outputs, 10^9 steps)
    if key == "time.output_interval" and isinstance(value, float) and 0 < value < 1e-3:
        return {"end": value}
    if key == "time.dt" and isinstance(value, float) and 0 < value < 1e-3:
        return {"end": value, "output_interval": value}
    return {}


def _parse(key: str, value: object) -> None:
    """Run the validator of ``key``'s table on a table that sets ``key = value``."""
    parts = key.split(".")
    section, name = parts[0], parts[-1]
    table = _context(key, value)
    table[name] = value
    raw: dict[str, object] = {"left": table} if SIDE in key else table
    validate_table(typing.get_type_hints(Case)[section], raw, section)


def _refused(key: str, value: object) -> None:
    with pytest.raises(CaseError) as err:
        _parse(key, value)
    assert err.value.key == key.replace(SIDE, "left"), str(err.value)


def _rows_with(kind: type) -> list:
    return [r for r in schema() if r.section and isinstance(r.field.metadata.get("allowed"), kind)]


@pytest.mark.parametrize("row", _rows_with(Bounds), ids=lambda r: r.key)
def test_documented_bounds_are_enforced(row):
    b: Bounds = row.field.metadata["allowed"]
    is_int = row.type == "int"
    pair = row.type.startswith("[")

    def value(v: float) -> object:
        v = int(v) if is_int else float(v)
        return [v, v] if pair else v

    if b.lo is not None:
        step = 1 if is_int else max(abs(b.lo) * 1e-6, 1e-9)
        if b.lo_open:
            _refused(row.key, value(b.lo))
            _parse(row.key, value(b.lo + step))
        else:
            _refused(row.key, value(b.lo - step))
            _parse(row.key, value(b.lo))
    if b.hi is not None:
        step = 1 if is_int else max(abs(b.hi) * 1e-6, 1e-9)
        _parse(row.key, value(b.hi))
        _refused(row.key, value(b.hi + step))
    if b.lo is None and b.hi is None:  # any finite number
        _parse(row.key, value(0.0))
    if not is_int:
        _refused(row.key, value(math.inf) if not pair else [math.inf, 1.0])


@pytest.mark.parametrize("row", _rows_with(tuple) + _rows_with(Registry), ids=lambda r: r.key)
def test_documented_choices_are_the_accepted_ones(row):
    allowed = row.field.metadata["allowed"]
    choices = (registry(allowed.kind) if isinstance(allowed, Registry)
               else list(allowed))
    as_list = row.type.startswith("[")
    for choice in choices:
        _parse(row.key, [choice] if as_list else choice)
    wrong: object = "no-such-value" if isinstance(choices[0], str) else 2.0
    _refused(row.key, [wrong] if as_list else wrong)


def test_defaults_lie_in_the_documented_ranges():
    for row in _rows_with(Bounds):
        default = row.field.default
        if default is None:
            continue
        b: Bounds = row.field.metadata["allowed"]
        for v in (default if isinstance(default, tuple) else (default,)):
            assert b.lo is None or (v > b.lo if b.lo_open else v >= b.lo), row.key
            assert b.hi is None or v <= b.hi, row.key


# --------------------------------------------------------------------------- site
def _nav_pages(nav: object) -> list[str]:
    if isinstance(nav, str):
        return [nav] if nav.endswith(".md") else []
    if isinstance(nav, list):
        return [p for item in nav for p in _nav_pages(item)]
    if isinstance(nav, dict):
        return [p for item in nav.values() for p in _nav_pages(item)]
    return []


def test_every_navigation_page_exists():
    yaml = pytest.importorskip("yaml")
    config = yaml.safe_load((ROOT / "mkdocs.yml").read_text(encoding="utf-8"))
    pages = _nav_pages(config["nav"])
    assert "case-reference.md" in pages
    for page in pages:
        assert (ROOT / "docs" / page).is_file(), page


# --------------------------------------------------------------------------- pages
def _fenced(text: str, lang: str) -> list[str]:
    blocks, inside, current = [], False, []
    for line in text.splitlines():
        if not inside and line.strip() == f"```{lang}":
            inside, current = True, []
        elif inside and line.strip() == "```":
            inside = False
            blocks.append("\n".join(current))
        elif inside:
            current.append(line)
    return blocks


def test_the_benchmarks_page_is_the_benchmarks_readme():
    """docs/benchmarks.md is a copy (readable in the repository, no include line)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("gen_benchmarks_page",
                                                  ROOT / "docs" / "gen_benchmarks_page.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    text = (ROOT / "docs" / "benchmarks.md").read_text(encoding="utf-8")
    assert text == mod.page(), ("docs/benchmarks.md is out of date: run "
                                "python docs/gen_benchmarks_page.py")
    assert "--8<--" not in text


def test_the_complete_case_file_in_the_reference_is_the_built_in_one():
    """The reference shows paper-dirichlet inline (readable without the docs build)."""
    built_in = (ROOT / "src/sssph/config/cases/paper-dirichlet.toml").read_text().strip()
    assert built_in in [b.strip() for b in _fenced(PAGE.read_text(encoding="utf-8"), "toml")]


def test_case_files_in_the_docs_are_valid():
    import tomllib

    found = 0
    for page in sorted((ROOT / "docs").glob("*.md")):
        for block in _fenced(page.read_text(encoding="utf-8"), "toml"):
            if "--8<--" in block:  # an included file (a built-in case, loaded elsewhere)
                continue
            load_case(tomllib.loads(block))
            found += 1
    assert found >= 1


_TINY = ["domain.resolution=12", "time.end=15", "chaos.order=1"]
_RUNS = {
    "galerkin-implicit": [*_TINY, "time.integrator=crank-nicolson", "output.threshold=30"],
    "monte-carlo": [*_TINY, "method.name=monte-carlo", "method.samples=20", "method.workers=1"],
    "collocation": [*_TINY, "method.name=collocation", "method.level=2", "method.workers=1"],
}


@pytest.mark.parametrize("overrides", list(_RUNS.values()), ids=list(_RUNS))
def test_results_page_lists_every_variable_attribute_and_vtk_array(overrides, tmp_path):
    import re

    import sssph
    from sssph.output.vtk import write_vtk

    text = (ROOT / "docs" / "results.md").read_text(encoding="utf-8")
    ds = sssph.run("paper-dirichlet", overrides, progress=False).dataset
    names = [str(n) for n in ds.variables] + list(ds.attrs)
    missing = [n for n in names if f"`{n}`" not in text]
    assert not missing, f"docs/results.md does not describe {missing}"
    for dim in ds.dims:
        assert f"`{dim}`" in text, dim
    import meshio

    arrays = meshio.read(write_vtk(ds, tmp_path)[0]).point_data
    shown = {re.sub(r"_\d+$", "_<m>", name) for name in arrays}
    missing = [n for n in sorted(shown) if f"`{n}`" not in text]
    assert not missing, f"docs/results.md does not list the VTK arrays {missing}"


def test_docstring_math_becomes_arithmatex_math():
    """The API pages' griffe extension turns Sphinx math into MathJax-ready \\( \\) and
    \\[ \\] spans (pymdownx.arithmatex) and cross-references into code spans."""
    import importlib.util

    spec = importlib.util.spec_from_file_location(
        "griffe_sphinx_roles", Path(__file__).resolve().parents[1] / "docs" /
        "griffe_sphinx_roles.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    text = ("The :math:`\\lambda_m` of :func:`~sssph.run`.\n\n"
            ".. math:: a = b\n    + c\n\nend")
    out = mod.markdown(text)
    assert "\\(\\lambda_m\\)" in out and "`run`" in out and "\\[a = b + c\\]" in out


def test_the_surrogate_page_is_a_true_session(tmp_path, monkeypatch):
    """docs/surrogate.md's session runs as a doctest and prints what the page shows."""
    import doctest
    import re

    text = (Path(__file__).resolve().parents[1] / "docs" / "surrogate.md").read_text(
        encoding="utf-8")
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    monkeypatch.chdir(tmp_path)
    test = doctest.DocTestParser().get_doctest("\n".join(blocks), {}, "surrogate.md",
                                               "docs/surrogate.md", 0)
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    runner.run(test)
    assert runner.summarize(verbose=False).failed == 0
