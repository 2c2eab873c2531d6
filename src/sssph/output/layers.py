"""The layers of a particle lattice along one axis: its distinct coordinates.

Examples
--------
>>> import numpy as np
>>> values, index = coordinate_layers(np.array([0.3, 0.1, 0.3, 0.2]))
>>> values.tolist(), index.tolist()
([0.1, 0.2, 0.3], [2, 0, 2, 1])
"""

from __future__ import annotations

import numpy as np

from sssph._typing import FloatArray, IntArray

__all__ = ["coordinate_layers"]


def coordinate_layers(c: FloatArray, tol: float | None = None
                      ) -> tuple[FloatArray, IntArray]:
    """The distinct values of one coordinate (values closer than ``tol`` to the previous
    one in sorted order are the same; default 1e-9 of their range), ascending, and each
    particle's index among them: the lattice layers along that axis."""
    order = np.argsort(c, kind="stable")
    sc = c[order]
    if tol is None:
        tol = 1e-9 * max(float(sc[-1] - sc[0]), 1e-300)
    new = np.concatenate(([True], np.diff(sc) > tol))
    rank = np.cumsum(new) - 1
    idx = np.empty(c.size, np.int64)
    idx[order] = rank
    return sc[new], idx
