"""sssph: stochastic spectral smoothed particle hydrodynamics for heat conduction.

Heat conduction on fixed SPH particles with a random (Karhunen–Loève) conductivity,
the temperature expanded in Hermite polynomial chaos and projected onto the chaos
basis (intrusive stochastic Galerkin).

The names below are imported on first use (PEP 562), so that ``import sssph`` and the
command line's ``--help``, ``cases`` and ``show`` do not load numba, xarray or
matplotlib.

Examples
--------
>>> import sssph
>>> res = sssph.run("paper-dirichlet", overrides=["domain.resolution=12", "time.end=15"],
...                 progress=False)
>>> sorted(res.dataset["std"].dims)
['particle', 'time']
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from sssph._version import __version__

if TYPE_CHECKING:
    from sssph.config import Case, builtin_cases, load_case
    from sssph.driver.dispatch import run
    from sssph.driver.problem import Problem, build_problem
    from sssph.driver.sampling import run_sampling
    from sssph.errors import CaseError, IllPosedError, SssphError
    from sssph.output.dataset import Result
    from sssph.output.surrogate import Surrogate

#: Public name -> the module that defines it.
_LAZY = {
    "Case": "sssph.config",
    "builtin_cases": "sssph.config",
    "load_case": "sssph.config",
    "CaseError": "sssph.errors",
    "IllPosedError": "sssph.errors",
    "SssphError": "sssph.errors",
    "Result": "sssph.output.dataset",
    "Surrogate": "sssph.output.surrogate",
    "run_sampling": "sssph.driver.sampling",
    "Problem": "sssph.driver.problem",
    "build_problem": "sssph.driver.problem",
    "run": "sssph.driver.dispatch",
}

__all__ = ["Case", "CaseError", "IllPosedError", "Problem", "Result", "SssphError", "Surrogate",
           "__version__", "build_problem", "builtin_cases", "load_case", "run", "run_sampling"]
assert sorted(__all__) == sorted([*_LAZY, "__version__"])


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'sssph' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value          # later lookups skip this function
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))
