"""Every docstring example of the installed package runs (DESIGN: CI runs the doctests).

The examples are collected from the imported package rather than from ``src/`` so that
they test what ``pip install`` put on the path.
"""

import doctest
import importlib
import pkgutil

import pytest

import sssph

MODULES = sorted(m.name for m in pkgutil.walk_packages(sssph.__path__, "sssph.")
                 if m.name != "sssph.__main__")
FLAGS = doctest.NORMALIZE_WHITESPACE | doctest.ELLIPSIS


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    module = importlib.import_module(name)
    finder = doctest.DocTestFinder()
    runner = doctest.DocTestRunner(optionflags=FLAGS)
    tests = [t for t in finder.find(module, name) if t.examples]
    for t in tests:
        runner.run(t)
    result = runner.summarize(verbose=False)
    assert result.failed == 0, f"{result.failed} doctest failure(s) in {name}"
