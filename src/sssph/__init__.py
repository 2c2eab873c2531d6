"""sssph: stochastic spectral smoothed particle hydrodynamics for heat conduction.

Heat conduction on fixed SPH particles with a random (Karhunen–Loève) conductivity,
the temperature expanded in Hermite polynomial chaos and projected onto the chaos
basis (intrusive stochastic Galerkin).

Examples
--------
>>> import sssph
>>> res = sssph.run("paper-dirichlet", overrides=["domain.resolution=12", "time.end=15"],
...                 progress=False)
>>> sorted(res.dataset["std"].dims)
['particle', 'time']
"""

from sssph.config import Case, builtin_cases, load_case
from sssph.errors import CaseError, IllPosedError, SssphError
from sssph.output.dataset import Result
from sssph.driver.sampling import run_sampling
from sssph.driver.problem import Problem, build_problem
from sssph.driver.dispatch import run

from sssph._version import __version__

__all__ = [
    "Case",
    "CaseError",
    "IllPosedError",
    "Problem",
    "Result",
    "SssphError",
    "__version__",
    "build_problem",
    "builtin_cases",
    "load_case",
    "run",
    "run_sampling",
]
