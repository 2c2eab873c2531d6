"""Shared fixtures: headless matplotlib and small cases."""

import os

os.environ.setdefault("MPLBACKEND", "Agg")
# BLAS threads on top of numba's threads oversubscribe a 2-core machine: dense
# eigensolvers (KL) slow down by orders of magnitude under load. One BLAS thread.
for _var in ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "OMP_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import signal  # noqa: E402

import pytest  # noqa: E402

from sssph.config import load_case  # noqa: E402

# A shell's background job (``pytest &``) inherits SIGINT ignored, and Python then keeps
# it ignored: the tests that interrupt a run (in this process or in a child, which
# inherits the disposition) would then test nothing. They get Python's usual handler.
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)


@pytest.fixture
def sigint_during(monkeypatch):
    """``sigint_during(module, name)``: every call of ``module.name`` first sends SIGINT
    to this process (a Ctrl-C that lands inside that phase of a run)."""
    def patch(module, name):
        real = getattr(module, name)

        def interrupted(*args, **kwargs):
            os.kill(os.getpid(), signal.SIGINT)
            return real(*args, **kwargs)

        monkeypatch.setattr(module, name, interrupted)
    return patch


@pytest.fixture
def small_dirichlet():
    """Deterministic paper-dirichlet at resolution 16."""
    return load_case("paper-dirichlet", ["domain.resolution=16", "chaos.order=0"])


@pytest.fixture(scope="session")
def galerkin():
    """The Galerkin reference of the non-intrusive tests (tests/sampling_cases.py)."""
    from sampling_cases import BASE

    from sssph.driver.dispatch import run

    return run(load_case("paper-dirichlet", BASE), progress=False).dataset
