"""The chaos modes of a results dataset that are linear in one KL variable.

A results dataset (:mod:`sssph.output.dataset`) labels its chaos modes by
``multi_index(mode, kl)`` and ``mode_degree(mode)``; :func:`first_order_modes` reads
from them which modes are first order, for the writers that show one field per KL
variable (:mod:`sssph.output.vtk`, :mod:`sssph.output.figures`). This module imports
no other module of :mod:`sssph.output`, so that :mod:`sssph.output.dataset`, whose
:class:`~sssph.output.dataset.Result` writes through :mod:`sssph.output.write`, sits
above the writers.
"""

from __future__ import annotations

import numpy as np
import xarray as xr

__all__ = ["first_order_modes"]


def first_order_modes(ds: xr.Dataset) -> list[tuple[int, int]]:
    """The first-order chaos modes of a results dataset, in mode order.

    A mode is first order when its degree (``mode_degree``, or the row sum of
    ``multi_index``) is 1; its coefficient is the linear response to one KL variable
    ξ_m. Returns ``(position, m)`` pairs: the mode's position along ``mode`` and the
    ``kl`` coordinate value m of its variable (numbered 1.. when ``multi_index`` is
    absent).

    Parameters
    ----------
    ds : xarray.Dataset
        Results dataset.

    Returns
    -------
    list of (int, int)
        Empty for a deterministic dataset (one mode).

    Examples
    --------
    >>> ds = xr.Dataset({"multi_index": (("mode", "kl"), [[0, 0], [1, 0], [0, 1], [2, 0]]),
    ...                  "mode_degree": ("mode", [0, 1, 1, 2])}, coords={"kl": [1, 2]})
    >>> first_order_modes(ds)
    [(1, 1), (2, 2)]
    """
    if "mode_degree" in ds:
        degree = np.asarray(ds["mode_degree"].values)
    elif "multi_index" in ds:
        degree = np.asarray(ds["multi_index"].transpose("mode", "kl").values).sum(axis=1)
    else:
        return []
    positions = [int(p) for p in np.flatnonzero(degree == 1)]
    if "multi_index" in ds and ds.sizes.get("kl", 0) > 0:
        multi = np.asarray(ds["multi_index"].transpose("mode", "kl").values)
        kl_values = (
            np.asarray(ds["kl"].values) if "kl" in ds.coords else np.arange(1, multi.shape[1] + 1)
        )
        return [(p, int(kl_values[int(np.argmax(multi[p]))])) for p in positions]
    return [(p, j + 1) for j, p in enumerate(positions)]
