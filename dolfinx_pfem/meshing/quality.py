"""Vectorised triangle quality measures (numpy only).

- :func:`min_angles`: smallest interior angle of each triangle, degrees (orientation-blind).
- :func:`shape_metric`: Knupp's shape metric ``q = 4√3 A / (l0² + l1² + l2²)`` with the *signed*
  area ``A``: 1 for an equilateral triangle, 0 for a degenerate one, negative when inverted.
- :func:`signed_areas` (re-exported from :mod:`.particles`): positive for counter-clockwise.
- :func:`quality_report`: the summary the remesher and the diagnostics log.
"""

from __future__ import annotations

import numpy as np

from .particles import signed_areas

__all__ = ["signed_areas", "min_angles", "shape_metric", "inverted_count", "quality_report"]


def _edges(points, triangles):
    p = np.asarray(points, dtype=np.float64)
    t = np.asarray(triangles, dtype=np.int64).reshape(-1, 3)
    a, b, c = p[t[:, 0]], p[t[:, 1]], p[t[:, 2]]
    return a, b, c


def min_angles(points: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Smallest interior angle of each triangle in degrees (0 for a degenerate triangle)."""
    a, b, c = _edges(points, triangles)

    def angle(p, q, r):  # angle at p between p->q and p->r
        u, v = q - p, r - p
        cross = np.abs(u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0])
        dot = u[:, 0] * v[:, 0] + u[:, 1] * v[:, 1]
        return np.arctan2(cross, dot)

    ang = np.minimum(np.minimum(angle(a, b, c), angle(b, c, a)), angle(c, a, b))
    return np.degrees(ang)


def shape_metric(points: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Knupp shape metric ``4√3·A / Σ edge²`` with signed ``A`` (1 equilateral, ≤ 0 degenerate/inverted)."""
    a, b, c = _edges(points, triangles)
    s = ((b - a) ** 2).sum(axis=1) + ((c - b) ** 2).sum(axis=1) + ((a - c) ** 2).sum(axis=1)
    area = signed_areas(points, triangles)
    with np.errstate(divide="ignore", invalid="ignore"):
        q = np.where(s > 0.0, 4.0 * np.sqrt(3.0) * area / np.where(s > 0.0, s, 1.0), 0.0)
    return q


def inverted_count(points: np.ndarray, triangles: np.ndarray) -> int:
    """Number of triangles with signed area ≤ 0 (inverted or degenerate)."""
    return int(np.count_nonzero(signed_areas(points, triangles) <= 0.0))


def quality_report(points: np.ndarray, triangles: np.ndarray) -> dict:
    """``{"min_angle_deg", "min_shape", "mean_shape", "inverted"}`` over all triangles.

    An empty triangulation gives ``min_angle_deg = min_shape = inf``, ``mean_shape = nan``,
    ``inverted = 0`` (so reductions over ranks with ``min`` still work).
    """
    t = np.asarray(triangles, dtype=np.int64).reshape(-1, 3)
    if t.shape[0] == 0:
        return {"min_angle_deg": float("inf"), "min_shape": float("inf"),
                "mean_shape": float("nan"), "inverted": 0}
    q = shape_metric(points, t)
    return {
        "min_angle_deg": float(min_angles(points, t).min()),
        "min_shape": float(q.min()),
        "mean_shape": float(q.mean()),
        "inverted": inverted_count(points, t),
    }
