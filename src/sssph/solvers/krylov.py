r"""Krylov solvers of the implicit steps on (N, Pp) blocks.

:class:`BlockPCG` runs preconditioned conjugate gradients over all chaos coefficients at
once in compiled loops: one fused operator pass per iteration (which also returns
p·Ap), the mean-block preconditioner on all columns, and the vector updates fused in
pairs. :func:`extrapolate` gives the initial guess of a solve from past states.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from sssph._kernels.blas import combine, residual_start, update_p, update_xr
from sssph.operator.galerkin import GalerkinOperator
from sssph.solvers.preconditioners import MeanBlockPreconditioner

__all__ = ["BlockPCG", "extrapolate"]

FloatArray = NDArray[np.float64]


class BlockPCG:
    r"""Preconditioned conjugate gradients for :math:`V(M - \theta G)\,x = b` on (N, Pp)
    blocks (P chaos coefficients padded to whole 8-lane vectors; the padding stays 0).

    One iteration is one fused operator pass (which returns p·Ap), one preconditioner
    application to all columns (which returns r·z) and two fused vector updates.
    Converged when ‖r‖ ≤ tolerance ‖b‖ (as ``scipy.sparse.linalg.cg`` with ``rtol``).
    """

    def __init__(self, op: GalerkinOperator, theta: float, tolerance: float,
                 method: str = "auto", maxiter: int = 2000) -> None:
        self.op, self.theta, self.tolerance, self.maxiter = op, theta, tolerance, maxiter
        self.pre = MeanBlockPreconditioner(op, theta, method)
        n, Pp = op.n, self.pre.Pp
        self.Pp = Pp
        self.r, self.z, self.p, self.q = (np.zeros((n, Pp)) for _ in range(4))
        self.vrc = op.volumes * op.rho_c
        self.mtheta_v = -theta * op.volumes
        self.iterations: list[int] = []

    def prime(self) -> None:
        """Compile (or load from numba's cache) every kernel of :meth:`solve`: each is
        called once on the workspace, which every solve overwrites before reading."""
        op, r, z, p, q = self.op, self.r, self.z, self.p, self.q
        p[...] = 0.0
        op.fused(p, q, cx=1.0, X=p, xs=self.vrc, xp=op.norms, gs=self.mtheta_v)
        residual_start(z.reshape(-1), q.reshape(-1), r.reshape(-1))
        self.pre.apply(r, z)
        update_xr(p.reshape(-1), r.reshape(-1), z.reshape(-1), q.reshape(-1), 0.0)
        update_p(p.reshape(-1), z.reshape(-1), 0.0)

    def solve(self, b: FloatArray, x: FloatArray) -> FloatArray:
        """Solve in place: x (N, Pp) holds the initial guess on entry, the solution on exit."""
        op, r, z, p, q = self.op, self.r, self.z, self.p, self.q
        # q = −V M x + θ V G x = −A x;  r = b − A x
        op.fused(x, q, cx=-1.0, X=x, xs=self.vrc, xp=op.norms, gs=-self.mtheta_v)
        rr, bb = residual_start(b.reshape(-1), q.reshape(-1), r.reshape(-1))
        stop = (self.tolerance ** 2) * bb
        its = 0
        if rr > stop:
            rz = self.pre.apply(r, z)
            p[...] = z
            while True:
                pq = op.fused(p, q, cx=1.0, X=p, xs=self.vrc, xp=op.norms, gs=self.mtheta_v)
                its += 1
                alpha = rz / pq
                rr = update_xr(x.reshape(-1), r.reshape(-1), p.reshape(-1), q.reshape(-1),
                                alpha)
                if rr <= stop:
                    break
                if its >= self.maxiter or not math.isfinite(rr):
                    raise RuntimeError(f"the implicit solve did not converge in {its} "
                                       f"iterations (tolerance {self.tolerance:g})")
                rz_new = self.pre.apply(r, z)
                update_p(p.reshape(-1), z.reshape(-1), rz_new / rz)
                rz = rz_new
        self.iterations.append(its)
        return x


def extrapolate(out: FloatArray, T: FloatArray, t: float,
                 hist: list[tuple[float, FloatArray]], t_new: float) -> None:
    """out = Lagrange extrapolation to t_new of the states (hist..., (t, T))."""
    pts = hist + [(t, T)]
    ts = [p[0] for p in pts]
    weights = np.ones(len(pts))
    for j, tj in enumerate(ts):
        for m, tm in enumerate(ts):
            if m != j:
                weights[j] *= (t_new - tm) / (tj - tm)
    combine(out.reshape(-1), tuple(p[1].reshape(-1) for p in pts), weights)
