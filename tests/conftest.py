"""Shared fixtures: headless matplotlib and small cases."""

import os

os.environ.setdefault("MPLBACKEND", "Agg")

import pytest  # noqa: E402

from sssph.case import load_case  # noqa: E402


@pytest.fixture
def small_dirichlet():
    """Deterministic paper-dirichlet at resolution 16."""
    return load_case("paper-dirichlet", ["domain.resolution=16", "chaos.order=0"])
