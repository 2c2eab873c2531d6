"""The package's layering as a contract (DESIGN.md "Layout"; docs/theory.md's module map).

- import-linter's contracts in pyproject.toml: each layer imports only the layers below
  it (``__main__`` → ``cli`` → ``driver`` → ``output`` → ``config`` → ``solvers`` →
  ``operator`` → ``sph | uq`` → ``_kernels`` → ``errors | _version | _typing``), ``sph``
  and ``uq`` independent, and no import cycle between the modules of any package,
  imports made inside functions and under TYPE_CHECKING included;
- no private name crosses a module boundary: nothing imports ``_name`` from another
  sssph module (inside ``_kernels`` names are public to the package), in src, tests or
  benchmarks;
- llvmlite and numba's extension API are imported by ``_kernels`` only.
"""

import ast
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src"
LOW_LEVEL = ("llvmlite", "numba.extending", "numba.core")


def _module(path: Path) -> str:
    parts = list(path.relative_to(SRC).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path: Path, package: str):
    """(line, imported module, names) of every import in a file, relative ones resolved."""
    tree = ast.parse(path.read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield node.lineno, a.name, []
        elif isinstance(node, ast.ImportFrom):
            mod = node.module or ""
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                mod = ".".join(base + ([mod] if mod else []))
            yield node.lineno, mod, [a.name for a in node.names]


@pytest.mark.slow
def test_import_linter_contracts_are_kept():
    exe = shutil.which("lint-imports")
    assert exe is not None, "import-linter is a test dependency (pip install '.[test]')"
    r = subprocess.run([exe, "--config", str(ROOT / "pyproject.toml")], capture_output=True,
                       text=True, cwd=ROOT, timeout=300)
    assert r.returncode == 0, r.stdout[-4000:] + r.stderr[-2000:]
    assert "2 kept, 0 broken" in r.stdout, r.stdout[-2000:]


def _python_files():
    for folder in (SRC / "sssph", ROOT / "tests", ROOT / "benchmarks", ROOT / "docs"):
        yield from sorted(folder.rglob("*.py"))


@pytest.mark.parametrize("path", list(_python_files()),
                         ids=lambda p: str(p.relative_to(ROOT)))
def test_no_private_name_crosses_a_module_boundary(path):
    inside = path.is_relative_to(SRC)
    package = _module(path) if inside else ""
    if inside and path.name != "__init__.py":
        package = package.rsplit(".", 1)[0]
    here = _module(path) if inside else None
    bad = []
    for line, mod, names in _imports(path, package):
        if not mod.startswith("sssph") or mod.startswith("sssph._kernels") or mod == here:
            continue
        for name in names:
            if name.startswith("_") and not name.startswith("__"):
                bad.append(f"{path.relative_to(ROOT)}:{line}: from {mod} import {name}")
    assert not bad, "\n".join(bad)


@pytest.mark.parametrize("path", sorted((SRC / "sssph").rglob("*.py")),
                         ids=lambda p: str(p.relative_to(SRC)))
def test_low_level_numba_only_in_kernels(path):
    if path.is_relative_to(SRC / "sssph" / "_kernels"):
        return
    mod = _module(path)
    package = mod if path.name == "__init__.py" else mod.rsplit(".", 1)[0]
    bad = [f"{mod}:{line}: {m}" for line, m, _ in _imports(path, package)
           if m.startswith(LOW_LEVEL)]
    assert not bad, "\n".join(bad)


@pytest.mark.slow
def test_the_contract_catches_an_upward_import(tmp_path):
    """The contract can fail: a copy of the package where sph imports the driver."""
    exe = shutil.which("lint-imports")
    assert exe is not None
    copy = tmp_path / "src"
    shutil.copytree(SRC / "sssph", copy / "sssph",
                    ignore=shutil.ignore_patterns("__pycache__", "*.nbi", "*.nbc"))
    target = copy / "sssph" / "sph" / "domain.py"
    target.write_text(target.read_text() + "\n\ndef _bad():\n"
                      "    from sssph.driver import problem  # noqa: F401\n")
    cfg = tmp_path / "pyproject.toml"
    cfg.write_text((ROOT / "pyproject.toml").read_text())
    env = {"PYTHONPATH": str(copy), "PATH": str(Path(sys.executable).parent)}
    r = subprocess.run([exe, "--config", str(cfg), "--no-cache"], capture_output=True,
                       text=True, cwd=tmp_path, env=env, timeout=300)
    assert r.returncode != 0 and "sssph.sph.domain -> sssph.driver.problem" in r.stdout, \
        r.stdout[-3000:]
