"""Arguments that the compiled operator kernels share, grouped as NamedTuples.

numba receives each group as one typed tuple (a kernel's entry point unpacks it), so a
call site names every array by its field and two arrays cannot be swapped silently.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

__all__ = ["KernelCoupling", "Epilogue"]

FloatArray = NDArray[np.float64]


class KernelCoupling(NamedTuple):
    """The chaos coupling as the kernels read it.

    ek, ea, eb : (E,) uint32 — k, α, β of each entry (sorted by β, every β present);
    ev : (E,) float64 — its value c_{kαβ}; a_half, b_half : ½, ½ for the arithmetic
    pair mean, 0, 1 for the neighbour form; P : modes; Pp : P rounded up to whole
    8-lane vectors.
    """

    ek: NDArray[np.uint32]
    ea: NDArray[np.uint32]
    eb: NDArray[np.uint32]
    ev: FloatArray
    a_half: float
    b_half: float
    P: int
    Pp: int


class Epilogue(NamedTuple):
    r"""The state, the output and the fused epilogue of one operator pass:

    .. math:: out_{iβ} = c_x\, x_i\, x_β\, X_{iβ} + g_i\, g_β\,((G T)_{iβ} + c_s s_{iβ}),

    with flat C arrays and their row strides (Tf, ldt), (outf, ldo), (Xf, ldx) ≥ P;
    xs, gs : (N,); xp, gp : (Pp,) padded with zeros; srow : (N,) int64, the row of each
    particle in the stored source rows svf (flat, Pp lanes per row; the last row zero).
    """

    Tf: FloatArray
    ldt: int
    outf: FloatArray
    ldo: int
    cx: float
    Xf: FloatArray
    ldx: int
    xs: FloatArray
    xp: FloatArray
    gs: FloatArray
    gp: FloatArray
    cs: float
    srow: NDArray[np.int64]
    svf: FloatArray
