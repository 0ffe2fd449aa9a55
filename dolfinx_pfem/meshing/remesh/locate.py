"""Point location in a (possibly non-convex) triangulation: which triangle holds each point.

A uniform grid of the triangles' bounding boxes gives the candidates, barycentric tests decide, exact up to a
relative tolerance on the barycentric coordinates.  No Delaunay assumption
(tests/test_remesh.py::test_locate_non_convex).
"""

from __future__ import annotations

import numpy as np


class Locator:
    """Point location in ``(points, triangles)``; the grid is built at the first query."""

    def __init__(self, points: np.ndarray, triangles: np.ndarray):
        self.p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        self.t = np.asarray(triangles, dtype=np.int64).reshape(-1, 3)
        self.ptr = None

    def _build(self) -> None:
        m = self.t.shape[0]
        v = self.p[self.t]                                   # (M, 3, 2)
        lo, hi = v.min(axis=1), v.max(axis=1)
        self.origin = lo.min(axis=0)
        ext = hi.max(axis=0) - self.origin
        cell = float(np.median(np.max(hi - lo, axis=1)))
        if not cell > 0:
            cell = float(max(ext.max(), 1.0))
        cell = max(cell, float(ext.max()) / 2048.0)
        self.cell = cell
        self.nx, self.ny = (np.floor(ext / cell).astype(np.int64) + 1)
        i0 = np.floor((lo - self.origin) / cell).astype(np.int64)
        i1 = np.floor((hi - self.origin) / cell).astype(np.int64)
        i0 = np.minimum(i0, [self.nx - 1, self.ny - 1])
        i1 = np.minimum(i1, [self.nx - 1, self.ny - 1])
        wx, wy = i1[:, 0] - i0[:, 0] + 1, i1[:, 1] - i0[:, 1] + 1
        cnt = wx * wy
        tri = np.repeat(np.arange(m), cnt)
        start = np.repeat(np.cumsum(cnt) - cnt, cnt)
        local = np.arange(tri.size) - start
        cx = i0[tri, 0] + local % wx[tri]
        cy = i0[tri, 1] + local // wx[tri]
        key = cy * self.nx + cx
        order = np.lexsort((tri, key))
        self.cell_tri = tri[order]
        self.ptr = np.zeros(self.nx * self.ny + 1, dtype=np.int64)
        np.cumsum(np.bincount(key, minlength=self.nx * self.ny), out=self.ptr[1:])
        a, b, c = v[:, 0], v[:, 1], v[:, 2]
        self.a = a
        self.e1, self.e2 = b - a, c - a
        self.det = self.e1[:, 0] * self.e2[:, 1] - self.e1[:, 1] * self.e2[:, 0]

    def _candidates(self, q: np.ndarray):
        """``(query row, triangle row)`` pairs whose grid cells meet."""
        ij = np.floor((q - self.origin) / self.cell).astype(np.int64)
        inside = (ij[:, 0] >= 0) & (ij[:, 1] >= 0) & (ij[:, 0] < self.nx) & (ij[:, 1] < self.ny)
        qi = np.nonzero(inside)[0]
        key = ij[qi, 1] * self.nx + ij[qi, 0]
        s, e = self.ptr[key], self.ptr[key + 1]
        cnt = e - s
        qq = np.repeat(qi, cnt)
        pos = np.repeat(s - (np.cumsum(cnt) - cnt), cnt) + np.arange(qq.size)
        return qq, self.cell_tri[pos]

    def locate(self, q: np.ndarray, tol: float = 1e-12, exclude: np.ndarray | None = None) -> np.ndarray:
        """Row of a triangle containing each point (the lowest such row), ``-1`` if none; with
        ``exclude`` (a vertex per point), triangles having that vertex are ignored."""
        q = np.asarray(q, dtype=np.float64).reshape(-1, 2)
        out = np.full(q.shape[0], -1, dtype=np.int64)
        if q.shape[0] == 0 or self.t.shape[0] == 0:
            return out
        if self.ptr is None:
            self._build()
        qq, tt = self._candidates(q)
        d = q[qq] - self.a[tt]
        det = self.det[tt]
        with np.errstate(divide="ignore", invalid="ignore"):
            l1 = (d[:, 0] * self.e2[tt, 1] - d[:, 1] * self.e2[tt, 0]) / det
            l2 = (self.e1[tt, 0] * d[:, 1] - self.e1[tt, 1] * d[:, 0]) / det
        hit = (det != 0) & (l1 >= -tol) & (l2 >= -tol) & (l1 + l2 <= 1.0 + tol)
        if exclude is not None:
            ex = np.asarray(exclude, dtype=np.int64)[qq]
            hit &= (self.t[tt] != ex[:, None]).all(axis=1)
        qq, tt = qq[hit], tt[hit]
        best = np.full(q.shape[0], np.iinfo(np.int64).max, dtype=np.int64)
        np.minimum.at(best, qq, tt)
        found = best != np.iinfo(np.int64).max
        out[found] = best[found]
        return out


def locate(points: np.ndarray, triangles: np.ndarray, queries: np.ndarray, tol: float = 1e-12) -> np.ndarray:
    """Row of the triangle of ``(points, triangles)`` containing each query point, ``-1`` outside.

    Works for non-convex triangulations; the lowest row wins when a point lies on a shared edge.  Useful to
    carry cell data to a new mesh (the old cell containing each new centroid).
    """
    return Locator(points, triangles).locate(queries, tol)
