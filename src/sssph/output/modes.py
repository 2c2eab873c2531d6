"""The chaos modes of a results dataset that are linear in one random variable.

A results dataset (:mod:`sssph.output.dataset`) labels its chaos modes by
``multi_index(mode, variable)`` (``(mode, kl)`` before random scalar inputs) and
``mode_degree(mode)``; :func:`variable_modes` reads from them the first-order mode of
each random variable (:func:`variable_names`), :func:`first_order_modes` those of the KL
variables, for the writers that show one field per variable (:mod:`sssph.output.vtk`,
:mod:`sssph.output.figures`). This module imports
no other module of :mod:`sssph.output`, so that :mod:`sssph.output.dataset`, whose
:class:`~sssph.output.dataset.Result` writes through :mod:`sssph.output.write`, sits
above the writers.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import xarray as xr

__all__ = ["first_order_modes", "variable_modes", "variable_names", "multi_index_of", "basis_of",
           "families_of"]


def multi_index_of(ds: xr.Dataset) -> np.ndarray:
    """``multi_index`` as a (mode, variable) int array, from a results dataset of this
    version (dims ``mode``, ``variable``) or of one before random scalar inputs (dims
    ``mode``, ``kl``)."""
    da = ds["multi_index"]
    other = [d for d in da.dims if d != "mode"]
    return np.asarray(da.transpose("mode", *other).values, np.int64).reshape(da.sizes["mode"], -1)


def families_of(ds: xr.Dataset) -> tuple[str, ...] | None:
    """The polynomial family of each germ (``variable_family``), None for all Hermite
    (or a dataset from before random scalar inputs)."""
    if "variable_family" not in ds.coords and "variable_family" not in ds:
        return None
    fam = tuple(str(f) for f in np.asarray(ds["variable_family"].values).tolist())
    return None if all(f == "hermite" for f in fam) else fam


def basis_of(ds: xr.Dataset) -> Any:
    """The :class:`~sssph.uq.chaos.basis.ChaosBasis` of a results dataset (its
    ``multi_index``, in its order, with the families of its germs)."""
    from sssph.uq.chaos.basis import ChaosBasis

    return ChaosBasis.of(multi_index_of(ds), families_of(ds))


def variable_names(ds: xr.Dataset) -> list[str]:
    """The random variables' names, one per column of ``multi_index``: the ``variable``
    coordinate (``kl1`` ... ``klM``, then the random scalar inputs' case keys), or
    ``kl1`` ... for a dataset from before random scalar inputs."""
    count = multi_index_of(ds).shape[1] if "multi_index" in ds else int(ds.sizes.get("kl", 0))
    if "variable" in ds.coords and ds["variable"].size == count:
        return [str(v) for v in np.asarray(ds["variable"].values).tolist()]
    numbers = np.asarray(ds["kl"].values) if "kl" in ds.coords else np.arange(1, count + 1)
    return [f"kl{int(numbers[j])}" if j < numbers.size else f"variable{j + 1}"
            for j in range(count)]


def variable_modes(ds: xr.Dataset) -> list[tuple[int, int]]:
    """The first-order chaos mode of each random variable, in mode order.

    A mode is first order when its degree (``mode_degree``, or the row sum of
    ``multi_index``) is 1; its coefficient is the linear response to one germ.

    Returns
    -------
    list of (int, int)
        ``(position, j)``: the mode's position along ``mode`` and its variable's column
        j of ``multi_index`` (its position in :func:`variable_names`). Empty for a
        deterministic dataset.

    Examples
    --------
    >>> ds = xr.Dataset({"multi_index": (("mode", "variable"),
    ...                                  [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])},
    ...                 coords={"kl": [1, 2], "variable": ["kl1", "kl2", "initial.temperature"]})
    >>> variable_modes(ds), variable_names(ds)[2]
    ([(1, 0), (2, 1), (3, 2)], 'initial.temperature')
    """
    if "multi_index" not in ds:
        return []
    multi = multi_index_of(ds)
    degree = np.asarray(ds["mode_degree"].values) if "mode_degree" in ds else multi.sum(axis=1)
    if multi.shape[1] == 0:
        return []
    return [(int(p), int(np.argmax(multi[p]))) for p in np.flatnonzero(degree == 1)]


def first_order_modes(ds: xr.Dataset) -> list[tuple[int, int]]:
    """The first-order chaos modes of the KL variables of a results dataset, in mode
    order.

    Those of :func:`variable_modes` whose variable is a KL variable ξ_m (the first
    ``kl`` columns of ``multi_index``), as ``(position, m)`` pairs: the mode's position
    along ``mode`` and the ``kl`` coordinate value m of its variable (numbered 1.. when
    ``multi_index`` is absent).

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
    >>> ds = xr.Dataset({"multi_index": (("mode", "variable"),
    ...                                  [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]]),
    ...                  "mode_degree": ("mode", [0, 1, 1, 1])}, coords={"kl": [1, 2]})
    >>> first_order_modes(ds)
    [(1, 1), (2, 2)]
    """
    if "multi_index" not in ds:
        if "mode_degree" not in ds:
            return []
        positions = np.flatnonzero(np.asarray(ds["mode_degree"].values) == 1)
        return [(int(p), j + 1) for j, p in enumerate(positions)]
    n_kl = int(ds.sizes.get("kl", multi_index_of(ds).shape[1]))
    kl_values = np.asarray(ds["kl"].values) if "kl" in ds.coords else np.arange(1, n_kl + 1)
    return [(p, int(kl_values[j])) for p, j in variable_modes(ds) if j < n_kl]
