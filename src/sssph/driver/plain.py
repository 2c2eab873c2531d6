r"""Plain deterministic runs at given values of a case's random inputs.

A stochastic case's random inputs at one point ξ of their germs are ordinary numbers:
a wall temperature, a film coefficient, the specific heat, …, and the conductivity
field :math:`k(x, \xi)`. :func:`plain_case` writes them into the case itself (the
numbers as ``--set`` overrides, the field as a ``material.conductivity_field`` file) and
makes it deterministic (``chaos.order = 0``), so that :func:`plain_runs` solves it
through the same path as any user's deterministic case: no chaos basis, coupling,
change of variables or sample operator is involved. This is the reference that
``sssph verify`` compares a surrogate with, and what the validation's independent
oracles use.
"""

from __future__ import annotations

import dataclasses
import os
import tempfile
from typing import Callable, Mapping, Sequence

import numpy as np
from numpy.typing import NDArray

from sssph.config import Case, load_case

__all__ = ["plain_overrides", "plain_case", "plain_runs", "write_field"]

FloatArray = NDArray[np.float64]

#: What a plain run leaves out: the chaos and everything made from it.
DETERMINISTIC = ("chaos.order=0", "conductivity.std=0.0", "chaos.error_estimate=false",
                 "chaos.adaptive=false", "method.name=\"galerkin\"", "output.probes=[]",
                 "output.probe_names=[]",
                 "output.quantile_map=false", "output.formats=[]")


def plain_overrides(values: Mapping[str, float]) -> list[str]:
    """``KEY=VALUE`` overrides that set each random input ``key`` to its number (exact:
    the shortest repr that reads back to the same float)."""
    return [f"{key}={float(v)!r}" for key, v in values.items()]


def write_field(path: str, positions: FloatArray, values: FloatArray) -> str:
    """Write a field file (:mod:`sssph.config.fields`) of ``values`` (N,) at
    ``positions`` (N, d), to 17 significant digits (read back exactly); returns ``path``."""
    pos = np.asarray(positions, np.float64)
    cols = ["x", "y", "z"][:pos.shape[1]] + ["k"]
    np.savetxt(path, np.column_stack([pos, np.asarray(values, np.float64)]), fmt="%.17g",
               delimiter=",", header=",".join(cols), comments="")
    return path


def plain_case(case: Case, values: Mapping[str, float], field: str | None = None,
               dt: float | None = None, extra: Sequence[str] = ()) -> Case:
    """The deterministic case of ``case`` with its random inputs set to ``values``
    (key → number), the conductivity field file ``field`` (None: the uniform
    ``material.conductivity``), the step ``dt`` (None: the case's) and ``extra``
    overrides."""
    over = list(DETERMINISTIC)
    over += plain_overrides(values)
    if field is not None:
        over.append(f"material.conductivity_field={field!r}")
    if dt is not None:
        over.append(f"time.dt={float(dt)!r}")
    plain = load_case(case, over + list(extra))
    if plain.output.threshold is not None:      # no exceedance of a deterministic run
        plain = plain.replace(output=dataclasses.replace(plain.output, threshold=None))
    return plain


def plain_runs(case: Case, values: Sequence[Mapping[str, float]],
               fields: FloatArray | None = None, positions: FloatArray | None = None,
               dt: float | None = None, done: Callable[[int], None] | None = None
               ) -> FloatArray:
    """The mean temperatures (n_out, N, S) [°C] of S plain runs of ``case``: run s with
    the inputs ``values[s]`` and, given ``fields`` (N, S) at ``positions`` (N, d), the
    conductivity field ``fields[:, s]`` (written to a file in a temporary directory);
    ``done(1)`` is called after each run.

    Raises
    ------
    CaseError
        When a run's inputs are not a valid case (a sample outside an input's range, an
        explicit ``dt`` above a sample's stability limit); the message names the key.
    """
    from sssph.driver.dispatch import run

    out = []
    with tempfile.TemporaryDirectory(prefix="sssph-plain-") as tmp:
        for s, vals in enumerate(values):
            field = None
            if fields is not None:
                assert positions is not None
                field = write_field(os.path.join(tmp, f"k{s}.csv"), positions, fields[:, s])
            res = run(plain_case(case, vals, field, dt), progress=False)
            out.append(np.asarray(res.dataset["mean"].values, np.float64))
            if done is not None:
                done(1)
    return np.stack(out, axis=-1)
