r"""Plane shapes with named boundary pieces: rectangles, disks, annuli, polygons with holes
and boundaries read from meshes.

A :class:`Shape` is bounded by straight segments (closed loops) and whole circles; every
segment and circle belongs to a named boundary piece (``left`` … of the rectangle,
``outer``/``inner`` of a disk or annulus, ``edge0``, ``edge1`` … and ``hole0`` … of a
polygon, the physical names of a mesh). A point is inside when it is inside an odd
number of loops and circles (so holes are loops inside the outer one). The shape knows
its exact area, the exact length of each piece, and for any point the closest boundary
point (:meth:`Shape.closest`), from which the particles' distance to the wall and the
ghosts' mirror points follow (:mod:`sssph.sph.particles`).

Geometry errors raise :class:`~sssph.errors.CaseError` naming the ``domain`` key.

Examples
--------
>>> s = annulus(0.05, 0.02)
>>> s.names, round(s.area, 6)
(('inner', 'outer'), 0.006597)
>>> s.contains(np.array([[0.0, 0.0], [0.03, 0.0], [0.06, 0.0]])).tolist()
[False, True, False]
>>> foot, dist, piece = s.closest(np.array([[0.03, 0.0]]))
>>> round(float(dist[0]), 6), s.names[int(piece[0])]
(0.01, 'inner')
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import sssph._kernels  # noqa: F401  (sets the OpenMP spin count before numba loads it)
import numba
import numpy as np
from numpy.typing import NDArray

from sssph.errors import CaseError
from sssph.sph.domain import SHAPES

__all__ = ["Shape", "SHAPES", "rectangle", "disk", "annulus", "polygon", "from_segments",
           "polygon_area"]

FloatArray = NDArray[np.float64]



@dataclass(frozen=True, eq=False)
class Shape:
    """A plane region bounded by named pieces.

    Attributes
    ----------
    kind : str
        One of :data:`SHAPES`.
    names : tuple of str
        Boundary piece names; ``piece`` arrays index into it.
    seg_a, seg_b : (S, 2) float64
        End points of the boundary segments [m] (closed loops).
    seg_piece : (S,) int64
        Piece of each segment.
    circ_center : (C, 2) float64; circ_radius : (C,) float64; circ_piece : (C,) int64
        Boundary circles.
    area : float
        Exact area [m²].
    lengths : (len(names),) float64
        Exact length of each piece [m].
    """

    kind: str
    names: tuple[str, ...]
    seg_a: FloatArray
    seg_b: FloatArray
    seg_piece: NDArray[np.int64]
    circ_center: FloatArray
    circ_radius: FloatArray
    circ_piece: NDArray[np.int64]
    area: float
    lengths: FloatArray

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax) of the shape [m]."""
        pts = [self.seg_a, self.seg_b, self.circ_center - self.circ_radius[:, None],
               self.circ_center + self.circ_radius[:, None]]
        allp = np.vstack([p for p in pts if p.size])
        lo, hi = allp.min(axis=0), allp.max(axis=0)
        return float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])

    @property
    def width(self) -> float:
        """Extent along x [m] (``domain.resolution`` particles across it)."""
        b = self.bounds
        return b[2] - b[0]

    @property
    def extent(self) -> tuple[float, float]:
        """(width, height) of the bounding box [m]."""
        b = self.bounds
        return b[2] - b[0], b[3] - b[1]

    def piece(self, name: str) -> int:
        """Index of the piece ``name``."""
        return self.names.index(name)

    def contains(self, points: FloatArray) -> NDArray[np.bool_]:
        """True for points strictly inside (odd number of enclosing loops and circles)."""
        pts = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 2)
        count = _crossings(pts, np.ascontiguousarray(self.seg_a), np.ascontiguousarray(
            self.seg_b)) if self.seg_a.size else np.zeros(pts.shape[0], np.int64)
        for c, r in zip(self.circ_center, self.circ_radius):
            count = count + (np.sum((pts - c) ** 2, axis=1) < r * r)
        return np.asarray(count % 2 == 1)

    def closest(self, points: FloatArray) -> tuple[FloatArray, FloatArray, NDArray[np.int64]]:
        """Closest boundary point of each point.

        Returns
        -------
        foot : (n, 2) float64
            The closest point on the boundary [m].
        distance : (n,) float64
            Distance to it [m] (≥ 0, on either side).
        piece : (n,) int64
            Its boundary piece.
        """
        return self._closest(points)[:3]

    def _closest(self, points: FloatArray) -> tuple[FloatArray, FloatArray, NDArray[np.int64],
                                                    NDArray[np.int64], FloatArray]:
        """:meth:`closest` with the closest segment (-1: a circle) and the position t in
        [0, 1] of the foot along it."""
        pts = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 2)
        n = pts.shape[0]
        foot = np.zeros((n, 2))
        dist = np.full(n, np.inf)
        piece = np.full(n, -1, np.int64)
        seg = np.full(n, -1, np.int64)
        t = np.zeros(n)
        if self.seg_a.size:
            _closest_segments(pts, np.ascontiguousarray(self.seg_a),
                              np.ascontiguousarray(self.seg_b), self.seg_piece, foot, dist, piece,
                              seg, t)
        for c, r, p in zip(self.circ_center, self.circ_radius, self.circ_piece):
            v = pts - c
            rho = np.sqrt(np.sum(v * v, axis=1))
            d = np.abs(rho - r)
            better = d < dist
            if np.any(better):
                u = np.where(rho[:, None] > 0, v / np.where(rho > 0, rho, 1.0)[:, None],
                             np.array([1.0, 0.0]))
                foot[better] = c + r * u[better]
                dist[better] = d[better]
                piece[better] = p
                seg[better] = -1
        return foot, dist, piece, seg, t

    def piece_distances(self, points: FloatArray) -> FloatArray:
        """(n, B) distance of each point to each boundary piece [m] (∞ for none)."""
        pts = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 2)
        n = pts.shape[0]
        out = np.full((n, len(self.names)), np.inf)
        for b in range(len(self.names)):
            on = np.flatnonzero(self.seg_piece == b)
            if on.size:
                foot = np.zeros((n, 2))
                dist = np.full(n, np.inf)
                piece = np.full(n, -1, np.int64)
                seg = np.full(n, -1, np.int64)
                t = np.zeros(n)
                _closest_segments(pts, np.ascontiguousarray(self.seg_a[on]),
                                  np.ascontiguousarray(self.seg_b[on]), self.seg_piece[on],
                                  foot, dist, piece, seg, t)
                out[:, b] = np.minimum(out[:, b], dist)
            for c, r in zip(self.circ_center[self.circ_piece == b],
                            self.circ_radius[self.circ_piece == b]):
                out[:, b] = np.minimum(out[:, b], np.abs(np.hypot(*(pts - c).T) - r))
        return out

    def curvature(self, piece: NDArray[np.int64]) -> FloatArray:
        """Signed curvature of each piece at its points [1/m]: 0 on straight segments,
        −1/ρ on a circle that bounds the shape from outside (a disk, an annulus's outer
        circle: convex), +1/ρ on one that bounds a hole (concave). With s the distance
        into the shape along the normal, a field constant along the wall then has
        ∇²T = T_ss + κ T_s there."""
        piece = np.asarray(piece, np.int64)
        out = np.zeros(piece.size)
        for c, r, p in zip(self.circ_center, self.circ_radius, self.circ_piece):
            # the shape lies on the centre's side of its outer circle
            probe = c + np.array([r * (1 - 1e-6), 0.0])
            convex = bool(self.contains(probe[None, :])[0])
            out[piece == p] = (-1.0 if convex else 1.0) / r
        return out

    def corners(self, points: FloatArray, sharpest: float = 150.0
                ) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        """For each point beyond a convex vertex of a loop, outside both of its edges'
        lines, whose interior angle is below ``sharpest`` degrees: the two segments that
        meet there (the point's own first); (-1, -1) elsewhere."""
        pts = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 2)
        n = pts.shape[0]
        out1 = np.full(n, -1, np.int64)
        out2 = np.full(n, -1, np.int64)
        if not self.seg_a.size:
            return out1, out2
        _, _, _, seg, t = self._closest(pts)
        at_end = (seg >= 0) & ((t <= 0.0) | (t >= 1.0))
        if not np.any(at_end):
            return out1, out2
        nxt, prv = _neighbours(self.seg_a, self.seg_b)
        k = np.flatnonzero(at_end)
        s1 = seg[k]
        s2 = np.where(t[k] >= 1.0, nxt[s1], prv[s1])
        a, b = self.seg_a, self.seg_b
        # the vertex, the directions away from it along both edges
        v = np.where((t[k] >= 1.0)[:, None], b[s1], a[s1])
        u1 = np.where((t[k] >= 1.0)[:, None], a[s1], b[s1]) - v
        u2 = np.where((t[k] >= 1.0)[:, None], b[s2], a[s2]) - v
        cosang = np.sum(u1 * u2, axis=1) / (np.hypot(*u1.T) * np.hypot(*u2.T))
        sharp = np.degrees(np.arccos(np.clip(cosang, -1, 1))) < sharpest
        # beyond both lines: on the far side of each edge from the other edge's direction
        x = pts[k] - v

        def side(u: FloatArray, w: FloatArray) -> FloatArray:
            return u[:, 0] * w[:, 1] - u[:, 1] * w[:, 0]
        beyond = (side(u1, x) * side(u1, u2) < 0) & (side(u2, x) * side(u2, u1) < 0)
        convex = self.contains(v + 1e-6 * (u1 + u2))
        ok = sharp & beyond & convex
        out1[k[ok]], out2[k[ok]] = s1[ok], s2[ok]
        return out1, out2

    def outlines(self, spacing: float) -> list[FloatArray]:
        """The boundary as closed polylines (first point repeated at the end), one per
        loop and circle, with points at most ``spacing`` apart along the circles [m]."""
        out = []
        a, b = self.seg_a, self.seg_b
        for run in _loop_runs(a, b):
            out.append(np.vstack([a[run], b[run[-1]][None, :]]))
        for c, r in zip(self.circ_center, self.circ_radius):
            m = max(16, int(math.ceil(2 * math.pi * r / spacing)))
            t = 2 * math.pi * np.arange(m + 1) / m
            out.append(c + r * np.column_stack([np.cos(t), np.sin(t)]))
        return out

    def cell_areas(self, centres: FloatArray, spacing: float) -> tuple[FloatArray, FloatArray]:
        r"""Exact area and first moments of the part of square cells inside the shape.

        For the cell :math:`C = [x - \Delta/2, x + \Delta/2] \times [y - \Delta/2,
        y + \Delta/2]` around each centre (Δ = ``spacing``), with Green's theorem on
        each boundary loop and circle :math:`\ell` (oriented with the region on its
        left, signed +1 for an outer loop and −1 for a hole by nesting parity):

        .. math:: |C \cap \Omega| = -\sum_\ell \pm \oint_\ell P\, dx, \qquad
                  P(x, y) = 1_{[x_0, x_1]}(x)\,(\mathrm{clamp}(y, y_0, y_1) - y_0),

        since :math:`\partial P/\partial y = 1_C`; the moments
        :math:`\int_{C \cap \Omega} x\, dA` and :math:`\int_{C \cap \Omega} y\, dA`
        take :math:`x P` and :math:`\tfrac12(\mathrm{clamp}(y, y_0, y_1)^2 - y_0^2)`.
        Along a segment the integrands are piecewise polynomials (integrated exactly by
        Simpson's rule between the points where the segment crosses y0 and y1), along a
        circle piecewise closed forms of :math:`\sqrt{r^2 - (x - c_x)^2}`.

        Returns
        -------
        area : (n,) float64
            :math:`|C \cap \Omega|` [m²].
        moment : (n, 2) float64
            :math:`\int_{C \cap \Omega} (x, y)\, dA` [m³].

        Examples
        --------
        >>> s = disk(1.0)
        >>> a, m = s.cell_areas(np.array([[0.9, 0.0], [0.0, 0.0]]), 0.4)
        >>> round(float(a[1]), 12), bool(0.0 < a[0] < 0.16)
        (0.16, True)
        """
        pts = np.ascontiguousarray(centres, dtype=np.float64).reshape(-1, 2)
        h = 0.5 * float(spacing)
        x0, x1 = pts[:, 0] - h, pts[:, 0] + h
        y0, y1 = pts[:, 1] - h, pts[:, 1] + h
        out = np.zeros((pts.shape[0], 3))
        a, b = self.seg_a, self.seg_b
        sign = self._loop_signs()
        for run, sg in zip(_loop_runs(a, b), sign[:len(_loop_runs(a, b))]):
            part = np.zeros((pts.shape[0], 3))
            _segment_cell_integrals(np.ascontiguousarray(a[run]), np.ascontiguousarray(b[run]),
                                    x0, x1, y0, y1, part)
            # -∮ P dx with the loop as stored; a clockwise loop gives minus its area
            orient = 1.0 if polygon_area(np.vstack([a[run]])) > 0 else -1.0
            out -= sg * orient * part
        for (c, r), sg in zip(zip(self.circ_center, self.circ_radius),
                              sign[len(_loop_runs(a, b)):]):
            out += sg * _circle_cell_integrals(c, float(r), x0, x1, y0, y1)
        return out[:, 0], out[:, 1:]

    def _loop_signs(self) -> FloatArray:
        """+1 for each loop (then circle) inside an even number of the others (outer), −1
        for one inside an odd number (a hole)."""
        loops = [self.seg_a[run] for run in _loop_runs(self.seg_a, self.seg_b)]
        probes = [_inner_point(lp) for lp in loops] + [
            c + np.array([r, 0.0]) * (1 - 1e-9) for c, r in zip(self.circ_center,
                                                             self.circ_radius)]
        out = np.ones(len(probes))
        for k, pr in enumerate(probes):
            depth = sum(int(_crossings(pr[None, :], np.ascontiguousarray(lp),
                                       np.ascontiguousarray(np.roll(lp, -1, axis=0)))[0] % 2)
                        for m, lp in enumerate(loops) if m != k)
            depth += sum(int(np.sum((pr - c) ** 2) < r * r)
                         for m, (c, r) in enumerate(zip(self.circ_center, self.circ_radius))
                         if len(loops) + m != k)
            out[k] = -1.0 if depth % 2 else 1.0
        return out

    def sample(self, spacing: float) -> tuple[FloatArray, NDArray[np.int64]]:
        """Points along the boundary at most ``spacing`` apart [m], with their pieces."""
        pts, pcs = [], []
        for a, b, p in zip(self.seg_a, self.seg_b, self.seg_piece):
            m = max(1, int(math.ceil(np.hypot(*(b - a)) / spacing)))
            t = (np.arange(m) + 0.5) / m
            pts.append(a + t[:, None] * (b - a))
            pcs.append(np.full(m, p))
        for c, r, p in zip(self.circ_center, self.circ_radius, self.circ_piece):
            m = max(8, int(math.ceil(2 * math.pi * r / spacing)))
            t = 2 * math.pi * (np.arange(m) + 0.5) / m
            pts.append(c + r * np.column_stack([np.cos(t), np.sin(t)]))
            pcs.append(np.full(m, p))
        return np.vstack(pts), np.concatenate(pcs).astype(np.int64)


@numba.njit(parallel=True, cache=True)
def _crossings(pts, a, b):  # pragma: no cover - compiled
    """Number of loops around each point (crossing number of a ray towards +x)."""
    n = pts.shape[0]
    out = np.zeros(n, np.int64)
    for i in numba.prange(n):
        x, y = pts[i, 0], pts[i, 1]
        c = 0
        for s in range(a.shape[0]):
            ya, yb = a[s, 1], b[s, 1]
            if (ya > y) != (yb > y):
                xc = a[s, 0] + (y - ya) * (b[s, 0] - a[s, 0]) / (yb - ya)
                if xc > x:
                    c += 1
        out[i] = c
    return out


@numba.njit(parallel=True, cache=True)
def _closest_segments(pts, a, b, piece_of, foot, dist, piece, seg, tt):  # pragma: no cover
    n = pts.shape[0]
    for i in numba.prange(n):
        x, y = pts[i, 0], pts[i, 1]
        best = np.inf
        fx = fy = 0.0
        bp = -1
        bs = -1
        bt = 0.0
        for s in range(a.shape[0]):
            ex, ey = b[s, 0] - a[s, 0], b[s, 1] - a[s, 1]
            ll = ex * ex + ey * ey
            t = ((x - a[s, 0]) * ex + (y - a[s, 1]) * ey) / ll
            t = min(1.0, max(0.0, t))
            px, py = a[s, 0] + t * ex, a[s, 1] + t * ey
            d = (x - px) ** 2 + (y - py) ** 2
            if d < best:
                best, fx, fy, bp, bs, bt = d, px, py, piece_of[s], s, t
        foot[i, 0], foot[i, 1] = fx, fy
        dist[i] = math.sqrt(best)
        piece[i] = bp
        seg[i] = bs
        tt[i] = bt


@numba.njit(cache=True)
def _segment_cell_integrals(a, b, x0, x1, y0, y1, out):  # pragma: no cover - compiled
    """Add ∮ (P, x P, Q) dx along the segments a→b to out (n, 3) for each cell
    [x0, x1] × [y0, y1] (Shape.cell_areas): P = clamp(y) − y0, Q = (clamp(y)² − y0²)/2,
    for x in [x0, x1]; exact (Simpson's rule on the pieces where clamp(y) is linear)."""
    n = x0.shape[0]
    for s in range(a.shape[0]):
        xa, ya, xb, yb = a[s, 0], a[s, 1], b[s, 0], b[s, 1]
        if xa == xb:
            continue
        sgn = 1.0 if xb > xa else -1.0
        lo_s, hi_s = min(xa, xb), max(xa, xb)
        slope = (yb - ya) / (xb - xa)
        for i in range(n):
            lo = max(lo_s, x0[i])
            hi = min(hi_s, x1[i])
            if hi <= lo:
                continue
            c0, c1 = y0[i], y1[i]
            # the points where the segment crosses y0 and y1 (if it does inside [lo, hi])
            pts = np.empty(4)
            pts[0], pts[1] = lo, hi
            k = 2
            if slope != 0.0:
                for yc in (c0, c1):
                    xc = xa + (yc - ya) / slope
                    if lo < xc < hi:
                        pts[k] = xc
                        k += 1
            q = np.sort(pts[:k])
            for j in range(k - 1):
                u, v = q[j], q[j + 1]
                if v <= u:
                    continue
                m = 0.5 * (u + v)
                f = np.empty(3)
                g = np.empty(3)
                e = np.empty(3)
                for t, x in enumerate((u, m, v)):
                    y = min(max(ya + slope * (x - xa), c0), c1)
                    f[t] = y - c0
                    g[t] = x * (y - c0)
                    e[t] = 0.5 * (y * y - c0 * c0)
                w = (v - u) / 6.0
                out[i, 0] += sgn * w * (f[0] + 4.0 * f[1] + f[2])
                out[i, 1] += sgn * w * (g[0] + 4.0 * g[1] + g[2])
                out[i, 2] += sgn * w * (e[0] + 4.0 * e[1] + e[2])


def _arc_integrals(cx: float, r: float, u: FloatArray, v: FloatArray
                   ) -> tuple[FloatArray, FloatArray, FloatArray]:
    """∫ s, ∫ x s and ∫ s² over [u, v] (elementwise), s = √(r² − (x − cx)²)."""
    def prim(x: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        z = np.clip(x - cx, -r, r)
        # (r - z)(r + z) and atan2 rather than asin(z/r): accurate next to z = ±r
        s = np.sqrt(np.maximum((r - z) * (r + z), 0.0))
        f1 = 0.5 * (z * s + r * r * np.arctan2(z, s))
        f2 = -(s ** 3) / 3.0 + cx * f1
        f3 = r * r * z - z ** 3 / 3.0
        return f1, f2, f3
    p, q = prim(u), prim(v)
    return q[0] - p[0], q[1] - p[1], q[2] - p[2]


def _circle_cell_integrals(c: FloatArray, r: float, x0: FloatArray, x1: FloatArray,
                           y0: FloatArray, y1: FloatArray) -> FloatArray:
    """(n, 3): area and first moments of each cell [x0, x1] × [y0, y1] inside the disk
    |x − c| < r, in closed form: ∫ (h⁺ − h⁻), ∫ x (h⁺ − h⁻), ∫ ((h⁺)² − (h⁻)²)/2 over x,
    h± = clamp(c_y ± s(x), y0, y1)."""
    cx, cy = float(c[0]), float(c[1])
    n = x0.size
    out = np.zeros((n, 3))
    lo = np.maximum(x0, cx - r)
    hi = np.minimum(x1, cx + r)
    on = np.flatnonzero(hi > lo)
    if on.size == 0:
        return out
    lo, hi, a0, a1 = lo[on], hi[on], y0[on], y1[on]
    # breakpoints: where c_y ± s = y0 or y1, i.e. x = cx ± √(r² − (y − c_y)²)
    cand = [lo, hi]
    for yc in (a0, a1):
        d2 = r * r - (yc - cy) ** 2
        root = np.sqrt(np.maximum(d2, 0.0))
        for sg in (-1.0, 1.0):
            xc = cx + sg * root
            cand.append(np.where((d2 > 0) & (xc > lo) & (xc < hi), xc, lo))
    q = np.sort(np.column_stack(cand), axis=1)
    res = np.zeros((on.size, 3))
    for j in range(q.shape[1] - 1):
        u, v = q[:, j], q[:, j + 1]
        ok = v > u
        if not np.any(ok):
            continue
        mid = 0.5 * (u + v)
        s_mid = np.sqrt(np.maximum((r - (mid - cx)) * (r + (mid - cx)), 0.0))
        i1, ix, i2 = _arc_integrals(cx, r, u, v)
        length, xm, x2 = v - u, 0.5 * (v * v - u * u), (v ** 3 - u ** 3) / 3.0
        tol = 1e-12 * r
        for sg in (1.0, -1.0):
            # the piece's regime from its midpoint; where the arc only touches y0 or y1
            # there (its top or bottom, no breakpoint), it lies on the centre's side
            ym = cy + sg * s_mid
            below = (ym < a0 - tol) | ((np.abs(ym - a0) <= tol) & (cy < a0))
            above = (ym > a1 + tol) | ((np.abs(ym - a1) <= tol) & (cy > a1))
            # h = y0, y1 or c_y ± s on this piece
            h0 = np.where(below, a0 * length, np.where(above, a1 * length,
                                                       cy * length + sg * i1))
            h1 = np.where(below, a0 * xm, np.where(above, a1 * xm, cy * xm + sg * ix))
            sq = np.where(below, a0 * a0 * length, np.where(above, a1 * a1 * length,
                          cy * cy * length + 2 * sg * cy * i1 + i2))
            res[ok, 0] += sg * h0[ok]
            res[ok, 1] += sg * h1[ok]
            res[ok, 2] += sg * 0.5 * sq[ok]
    out[on] = res
    return out


def _loop_runs(a: FloatArray, b: FloatArray) -> list[NDArray[np.int64]]:
    """The segment indices of each closed loop (loops are stored one after another: a
    new one starts where a segment does not begin at the previous one's end)."""
    if a.shape[0] == 0:
        return []
    jump = np.any(np.abs(a[1:] - b[:-1]) > 1e-12 * max(float(np.ptp(a)), 1e-300), axis=1)
    return np.split(np.arange(a.shape[0], dtype=np.int64), np.flatnonzero(jump) + 1)


def _neighbours(a: FloatArray, b: FloatArray) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Next and previous segment of each segment in its closed loop."""
    S = a.shape[0]
    nxt = np.arange(1, S + 1)
    prv = np.arange(-1, S - 1)
    for run in _loop_runs(a, b):
        nxt[run[-1]] = run[0]
        prv[run[0]] = run[-1]
    return nxt.astype(np.int64), prv.astype(np.int64)


def polygon_area(vertices: FloatArray) -> float:
    """Signed area of a closed polygon (positive counter-clockwise), the shoelace formula
    :math:`\\tfrac12 \\sum_k (x_k y_{k+1} - x_{k+1} y_k)` [m²]."""
    v = np.asarray(vertices, np.float64)
    w = np.roll(v, -1, axis=0)
    return 0.5 * float(np.sum(v[:, 0] * w[:, 1] - w[:, 0] * v[:, 1]))


def _segments_cross(a1: FloatArray, b1: FloatArray, a2: FloatArray,
                    b2: FloatArray) -> NDArray[np.bool_]:
    """(n1, n2) True where segment 1 and segment 2 touch or cross (closed segments)."""
    def orient(p: FloatArray, q: FloatArray, r: FloatArray) -> FloatArray:
        return ((q[..., 0] - p[..., 0]) * (r[..., 1] - p[..., 1])
                - (q[..., 1] - p[..., 1]) * (r[..., 0] - p[..., 0]))
    A1, B1 = a1[:, None, :], b1[:, None, :]
    A2, B2 = a2[None, :, :], b2[None, :, :]
    scale = max(float(np.ptp(np.vstack([a1, b1, a2, b2]))), 1e-300)
    eps = 1e-12 * scale * scale
    o1, o2 = orient(A1, B1, A2), orient(A1, B1, B2)
    o3, o4 = orient(A2, B2, A1), orient(A2, B2, B1)
    proper = (o1 * o2 < -eps * eps) & (o3 * o4 < -eps * eps)

    def on(p: FloatArray, q: FloatArray, r: FloatArray, o: FloatArray) -> NDArray[np.bool_]:
        return ((np.abs(o) <= eps) & (np.minimum(p[..., 0], q[..., 0]) - 1e-12 * scale
                                      <= r[..., 0])
                & (r[..., 0] <= np.maximum(p[..., 0], q[..., 0]) + 1e-12 * scale)
                & (np.minimum(p[..., 1], q[..., 1]) - 1e-12 * scale <= r[..., 1])
                & (r[..., 1] <= np.maximum(p[..., 1], q[..., 1]) + 1e-12 * scale))
    touch = on(A1, B1, A2, o1) | on(A1, B1, B2, o2) | on(A2, B2, A1, o3) | on(A2, B2, B1, o4)
    return np.asarray(proper | touch)


def _check_loop(v: FloatArray, key: str, what: str) -> FloatArray:
    """A simple polygon's vertices (n, 2), or a one-line error naming ``key``."""
    v = np.asarray(v, np.float64)
    if v.ndim != 2 or v.shape[1] != 2 or v.shape[0] < 3:
        raise CaseError(key, f"{what} needs at least 3 vertices [[x, y], ...]")
    if not np.all(np.isfinite(v)):
        raise CaseError(key, f"{what} has a vertex that is not a finite number")
    if np.allclose(v[0], v[-1]) and v.shape[0] > 3:
        v = v[:-1]                           # a closing vertex repeated: drop it
    w = np.roll(v, -1, axis=0)
    size = float(np.ptp(v))
    lens = np.hypot(*(w - v).T)
    if np.any(lens <= 1e-12 * size):
        k = int(np.argmin(lens))
        raise CaseError(key, f"{what} is degenerate: vertices {k} and {(k + 1) % len(v)} "
                        f"coincide at {v[k].tolist()}")
    n = v.shape[0]
    cross = _segments_cross(v, w, v, w)
    i, j = np.triu_indices(n, 1)
    adjacent = (j == i + 1) | ((i == 0) & (j == n - 1))
    bad = cross[i, j] & ~adjacent
    # adjacent edges may only share their vertex: folding back is also a self-intersection
    d1 = w - v
    d0 = np.roll(d1, 1, axis=0)
    cosang = np.sum(d0 * d1, axis=1) / (np.hypot(*d0.T) * np.hypot(*d1.T))
    crossv = d0[:, 0] * d1[:, 1] - d0[:, 1] * d1[:, 0]
    folded = (cosang < -1 + 1e-12) & (np.abs(crossv) <= 1e-12 * size * size)
    if np.any(bad) or np.any(folded):
        if np.any(bad):
            k = int(np.flatnonzero(bad)[0])
            where = f"edges {i[k]} and {j[k]}"
        else:
            where = f"at vertex {int(np.flatnonzero(folded)[0])}"
        raise CaseError(key, f"{what} intersects itself ({where}); give the vertices in "
                        "order along the boundary")
    if abs(polygon_area(v)) <= 1e-12 * size * size:
        raise CaseError(key, f"{what} is degenerate: it encloses no area")
    return v


def _shape(kind: str, names: Sequence[str], loops: Sequence[tuple[FloatArray, Sequence[int]]],
           circles: Sequence[tuple[FloatArray, float, int]]) -> Shape:
    a = [lp for lp, _ in loops]
    seg_a = np.vstack(a) if a else np.zeros((0, 2))
    seg_b = np.vstack([np.roll(lp, -1, axis=0) for lp in a]) if a else np.zeros((0, 2))
    seg_piece = (np.concatenate([np.asarray(p, np.int64) for _, p in loops])
                 if loops else np.zeros(0, np.int64))
    cc = np.array([c for c, _, _ in circles], np.float64).reshape(-1, 2)
    cr = np.array([r for _, r, _ in circles], np.float64)
    cp = np.array([p for _, _, p in circles], np.int64)
    lengths = np.zeros(len(names))
    np.add.at(lengths, seg_piece, np.hypot(*(seg_b - seg_a).T))
    np.add.at(lengths, cp, 2 * math.pi * cr)
    # area by parity: a loop or circle inside an odd number of others is a hole
    areas = [abs(polygon_area(lp)) for lp in a] + [math.pi * r * r for r in cr]
    probes = [_inner_point(lp) for lp in a] + [c + np.array([r, 0.0]) * (1 - 1e-9)
                                                for c, r in zip(cc, cr)]
    area = 0.0
    for k, (ar, pr) in enumerate(zip(areas, probes)):
        depth = sum(int(_crossings(pr[None, :], np.ascontiguousarray(lp),
                                   np.ascontiguousarray(np.roll(lp, -1, axis=0)))[0] % 2)
                    for m, lp in enumerate(a) if m != k)
        depth += sum(int(np.sum((pr - c) ** 2) < r * r)
                     for m, (c, r) in enumerate(zip(cc, cr)) if len(a) + m != k)
        area += ar if depth % 2 == 0 else -ar
    return Shape(kind, tuple(names), seg_a, seg_b, seg_piece, cc, cr, cp, float(area), lengths)


def _inner_point(loop: FloatArray) -> FloatArray:
    """A point just inside a loop, next to its first edge's midpoint."""
    a, b = loop[0], loop[1]
    mid = 0.5 * (a + b)
    nrm = np.array([-(b - a)[1], (b - a)[0]])
    nrm /= np.hypot(*nrm)
    step = 1e-7 * float(np.ptp(loop))
    sgn = 1.0 if polygon_area(loop) > 0 else -1.0
    return np.asarray(mid + sgn * step * nrm)


def _center(center: Sequence[float] | None) -> FloatArray:
    c = np.zeros(2) if center is None else np.asarray(center, np.float64)
    if c.shape != (2,) or not np.all(np.isfinite(c)):
        raise CaseError("domain.center", "must be a point [x, y] of two finite numbers")
    return c


def rectangle(size: Sequence[float], center: Sequence[float] | None = None) -> Shape:
    """The rectangle of ``size`` (Lx, Ly) centred at ``center`` (default the origin), its
    edges ``left`` (x = −Lx/2), ``right``, ``bottom`` (y = −Ly/2), ``top``."""
    lx, ly = float(size[0]), float(size[1])
    c = _center(center)
    v = c + np.array([[-lx, -ly], [lx, -ly], [lx, ly], [-lx, ly]]) / 2
    return _shape("rectangle", ("left", "right", "bottom", "top"), [(v, [2, 1, 3, 0])], [])


def disk(radius: float, center: Sequence[float] | None = None) -> Shape:
    """The disk of ``radius`` [m] around ``center``; its boundary ``outer``."""
    r = float(radius)
    if not r > 0:
        raise CaseError("domain.radius", f"must be > 0 (got {radius})")
    return _shape("disk", ("outer",), [], [(_center(center), r, 0)])


def annulus(radius: float, inner_radius: float,
            center: Sequence[float] | None = None) -> Shape:
    """The ring inner_radius < |x − center| < radius; boundaries ``inner`` and ``outer``."""
    r, ri = float(radius), float(inner_radius)
    if not r > 0:
        raise CaseError("domain.radius", f"must be > 0 (got {radius})")
    if not ri > 0:
        raise CaseError("domain.inner_radius", f"must be > 0 (got {inner_radius})")
    if not ri < r:
        raise CaseError("domain.inner_radius", f"({ri:g} m) must be smaller than "
                        f"domain.radius ({r:g} m)")
    c = _center(center)
    return _shape("annulus", ("inner", "outer"), [], [(c, ri, 0), (c, r, 1)])


def polygon(vertices: Sequence[Sequence[float]],
            holes: Sequence[Mapping[str, object]] = ()) -> Shape:
    """A simple polygon (``vertices`` in order; edge k from vertex k to k + 1, named
    ``edgek``) with holes ``{center, radius}`` (circles) or ``{vertices}`` (polygons),
    named ``hole0``, ``hole1``, …: each strictly inside the polygon, none touching
    another."""
    outer = _check_loop(np.asarray(vertices, dtype=np.float64) if len(vertices) else
                        np.zeros((0, 2)), "domain.vertices", "the polygon")
    n = outer.shape[0]
    names = [f"edge{k}" for k in range(n)] + [f"hole{k}" for k in range(len(holes))]
    loops: list[tuple[FloatArray, Sequence[int]]] = [(outer, list(range(n)))]
    circles: list[tuple[FloatArray, float, int]] = []
    ow = np.roll(outer, -1, axis=0)
    base = _shape("polygon", names[:n], [(outer, list(range(n)))], [])
    kinds: list[tuple[str, Any]] = []
    for k, h in enumerate(holes):
        key = f"domain.holes[{k}]"
        if not isinstance(h, Mapping):
            raise CaseError(key, "must be a table {center = [x, y], radius = r} or "
                            "{vertices = [[x, y], ...]}")
        extra = set(h) - {"center", "radius", "vertices"}
        if extra or not (("vertices" in h) ^ ("radius" in h or "center" in h)):
            raise CaseError(key, "must be a table {center = [x, y], radius = r} or "
                            "{vertices = [[x, y], ...]}" + (f" (unknown key "
                                                           f"{sorted(extra)[0]!r})" if extra
                                                           else ""))
        if "vertices" in h:
            v = _check_loop(np.asarray(h["vertices"], np.float64), key, f"hole {k}")
            if not np.all(base.contains(v)) or np.any(
                    _segments_cross(v, np.roll(v, -1, axis=0), outer, ow)):
                raise CaseError(key, f"hole {k} is not strictly inside the polygon "
                                "(domain.vertices)")
            loops.append((v, [n + k] * v.shape[0]))
            kinds.append(("poly", v))
        else:
            if "center" not in h or "radius" not in h:
                raise CaseError(key, "a circular hole needs both center = [x, y] and radius")
            c = np.asarray(h["center"], np.float64)
            r = float(h["radius"])  # type: ignore[arg-type]
            if c.shape != (2,) or not np.all(np.isfinite(c)):
                raise CaseError(key, "center must be a point [x, y]")
            if not r > 0:
                raise CaseError(key, f"radius must be > 0 (got {r:g})")
            _, d, _ = base.closest(c[None, :])
            if not base.contains(c[None, :])[0] or d[0] <= r:
                raise CaseError(key, f"hole {k} (circle at {c.tolist()}, radius {r:g}) is not "
                                "strictly inside the polygon (domain.vertices)")
            circles.append((c, r, n + k))
            kinds.append(("circle", (c, r)))
    for i in range(len(kinds)):
        for j in range(i):
            if _overlap(kinds[i], kinds[j]):
                raise CaseError(f"domain.holes[{i}]", f"hole {i} overlaps or touches hole {j}")
    return _shape("polygon", names, loops, circles)


def _overlap(p: tuple[str, Any], q: tuple[str, Any]) -> bool:
    """True when two holes (("circle", (c, r)) or ("poly", vertices)) share a point."""
    if p[0] == "circle" and q[0] == "circle":
        (c1, r1), (c2, r2) = p[1], q[1]
        return bool(np.hypot(*(c1 - c2)) <= r1 + r2)
    if p[0] == "poly" and q[0] == "poly":
        v, w = np.asarray(p[1]), np.asarray(q[1])
        sv, sw = _shape("polygon", ("a",), [(v, [0] * len(v))], []), \
            _shape("polygon", ("b",), [(w, [0] * len(w))], [])
        return bool(np.any(_segments_cross(v, np.roll(v, -1, axis=0), w, np.roll(w, -1, axis=0)))
                    or sv.contains(w[:1])[0] or sw.contains(v[:1])[0])
    circ, poly = (p, q) if p[0] == "circle" else (q, p)
    (c, r), v = circ[1], np.asarray(poly[1])
    sv = _shape("polygon", ("a",), [(v, [0] * len(v))], [])
    _, d, _ = sv.closest(np.asarray(c)[None, :])
    return bool(d[0] <= r or sv.contains(np.asarray(c)[None, :])[0]
                or np.any(np.hypot(*(v - c).T) <= r))


def from_segments(points: FloatArray, lines: NDArray[np.int64], line_names: Sequence[str],
                  key: str = "domain.file") -> Shape:
    """A shape from boundary line elements (a mesh's): ``points`` (n, 2), ``lines`` (L, 2)
    node indices, each line with its piece name. The lines must form closed loops (each
    node used by exactly two lines); the region is inside an odd number of loops."""
    pts = np.asarray(points, np.float64)
    lines = np.asarray(lines, np.int64).reshape(-1, 2)
    if lines.shape[0] < 3:
        raise CaseError(key, "has fewer than 3 boundary line elements with a physical name")
    use = np.bincount(lines.ravel(), minlength=pts.shape[0])
    if np.any((use != 0) & (use != 2)):
        node = int(np.flatnonzero((use != 0) & (use != 2))[0])
        raise CaseError(key, f"its named boundary lines do not close: node {node} at "
                        f"{pts[node].tolist()} ends {int(use[node])} of them (each node "
                        "must join exactly two)")
    names = tuple(dict.fromkeys(line_names))
    bad = [n for n in names if not n or "." in n or not n.isprintable()]
    if bad:
        raise CaseError(key, f"has a boundary named {bad[0]!r}: physical names are the "
                        "[boundary.NAME] tables' names, and may not be empty or contain a "
                        "'.'")
    pid = np.array([names.index(n) for n in line_names], np.int64)
    # walk the loops
    nbr: dict[int, list[int]] = {}
    for e, (u, v) in enumerate(lines):
        nbr.setdefault(int(u), []).append(e)
        nbr.setdefault(int(v), []).append(e)
    seen = np.zeros(lines.shape[0], bool)
    loops: list[tuple[FloatArray, Sequence[int]]] = []
    for e0 in range(lines.shape[0]):
        if seen[e0]:
            continue
        order, pieces = [int(lines[e0, 0])], []
        e, node = e0, int(lines[e0, 1])
        while True:
            seen[e] = True
            pieces.append(int(pid[e]))
            if node == order[0]:
                break
            order.append(node)
            e = next(f for f in nbr[node] if not seen[f])
            u, v = lines[e]
            node = int(v) if int(u) == node else int(u)
        loops.append((pts[order], pieces))
    return _shape("mesh", names, loops, [])
