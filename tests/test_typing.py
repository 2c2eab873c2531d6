"""The public API is typed (py.typed) and the type checker passes on the package."""

import pytest
import subprocess
import sys
from pathlib import Path

import sssph

SRC = Path(sssph.__file__).resolve().parent


def test_package_is_marked_typed():
    assert (SRC / "py.typed").exists()


@pytest.mark.slow
def test_mypy_passes():
    root = Path(__file__).resolve().parents[1]
    r = subprocess.run([sys.executable, "-m", "mypy", "-p", "sssph"],
                       capture_output=True, text=True, cwd=root, timeout=900)
    assert r.returncode == 0, r.stdout + r.stderr
