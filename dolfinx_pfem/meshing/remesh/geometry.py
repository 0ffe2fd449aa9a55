"""Geometry of points, segments and triangles (vectorised, numpy only).

Coordinates are ``(x, y)`` in plane strain and ``(r, z)`` in axisymmetry, in metres; areas in m², volumes in m²
(plane strain, per metre of depth) or m³ (``2π ∫ r dA``, axisymmetry).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import cKDTree

from ..particles import signed_areas

SQRT3 = math.sqrt(3.0)


def triangle_volumes(points: np.ndarray, triangles: np.ndarray, axisymmetric: bool = False) -> np.ndarray:
    """Signed area of each triangle, or ``2π A r_centroid`` (its volume of revolution, Pappus)."""
    a = signed_areas(points, triangles)
    if not axisymmetric:
        return a
    t = np.asarray(triangles, dtype=np.int64).reshape(-1, 3)
    return 2.0 * np.pi * a * np.asarray(points, float)[t, 0].mean(axis=1)


def volumes_from_areas(points: np.ndarray, triangles: np.ndarray, areas: np.ndarray,
                       axisymmetric: bool) -> np.ndarray:
    """The volumes of triangles whose (non-negative) areas are known: the areas, or ``2π A r_centroid``."""
    if not axisymmetric:
        return areas
    return 2.0 * np.pi * areas * points[triangles, 0].mean(axis=1)


def point_segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance from each point ``p`` to the segment ``a → b`` of its row (rows broadcast), m."""
    ab = b - a
    den = np.einsum("ij,ij->i", ab, ab)
    t = np.einsum("ij,ij->i", p - a, ab) / np.where(den > 0, den, 1.0)
    t = np.clip(t, 0.0, 1.0)
    q = a + t[:, None] * ab
    return np.hypot(p[:, 0] - q[:, 0], p[:, 1] - q[:, 1])


def nearest_segment(p: np.ndarray, a: np.ndarray, b: np.ndarray, k: int = 6):
    """Distance from points ``p`` to the nearest of the segments ``a → b`` (m) and its row.

    The ``k`` segments with the nearest midpoints are tested, so the answer is exact for segments of similar
    lengths."""
    if p.shape[0] == 0 or a.shape[0] == 0:
        return np.full(p.shape[0], np.inf), np.zeros(p.shape[0], np.int64)
    k = min(k, a.shape[0])
    _, j = cKDTree(0.5 * (a + b)).query(p, k=k)
    j = j.reshape(p.shape[0], k)
    valid = j < a.shape[0]
    j = np.where(valid, j, 0)
    d = np.full(p.shape[0], np.inf)
    best = np.zeros(p.shape[0], np.int64)
    for c in range(k):
        dc = np.where(valid[:, c], point_segment_distance(p, a[j[:, c]], b[j[:, c]]), np.inf)
        better = dc < d
        d[better], best[better] = dc[better], j[better, c]
    return d, best


def circumradius(points: np.ndarray, triangles: np.ndarray, areas: np.ndarray) -> np.ndarray:
    """Circumradius of each triangle, m (``inf`` for a flat one), from its area ``areas`` (m², any sign)."""
    a, b, c = points[triangles[:, 0]], points[triangles[:, 1]], points[triangles[:, 2]]
    la = np.hypot(*(b - c).T)
    lb = np.hypot(*(c - a).T)
    lc = np.hypot(*(a - b).T)
    area = np.abs(areas)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(area > 0, la * lb * lc / (4.0 * np.where(area > 0, area, 1.0)), np.inf)


def shape_of(coords: np.ndarray) -> np.ndarray:
    """Knupp shape ``4√3 A / Σ edge²`` of triangles given as ``(K, 3, 2)`` coordinates (signed, 1 equilateral)."""
    a, b, c = coords[:, 0], coords[:, 1], coords[:, 2]
    s = ((b - a) ** 2).sum(1) + ((c - b) ** 2).sum(1) + ((a - c) ** 2).sum(1)
    area = 0.5 * ((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(s > 0, 4.0 * SQRT3 * area / np.where(s > 0, s, 1.0), 0.0)


def orient(points: np.ndarray, triangles: np.ndarray, neighbors: np.ndarray):
    """The triangles made counter-clockwise (columns 1 and 2 swapped, and the neighbours with them).

    Returns ``(triangles, neighbors, areas)`` with the (now non-negative) areas, m²."""
    area = signed_areas(points, triangles)
    negative = area < 0
    if negative.any():
        triangles = triangles.copy()
        triangles[negative] = triangles[negative][:, [0, 2, 1]]
        area = np.abs(area)
        neighbors = neighbors.copy()
        neighbors[negative] = neighbors[negative][:, [0, 2, 1]]
    return triangles, neighbors, area


def canonical_triangles(triangles: np.ndarray) -> np.ndarray:
    """Each (counter-clockwise) triangle rotated to start at its smallest vertex, the rows sorted.

    A rotation keeps every directed edge, so the boundary edges (and their order) do not change."""
    if triangles.shape[0] == 0:
        return triangles
    r = np.argmin(triangles, axis=1)
    idx = (r[:, None] + np.arange(3)[None, :]) % 3
    t = np.take_along_axis(triangles, idx, axis=1)
    n = int(t.max()) + 1
    if n ** 3 < 2 ** 62:
        order = np.argsort((t[:, 0] * n + t[:, 1]) * n + t[:, 2])     # rows are distinct
    else:  # pragma: no cover - over 1.6 million nodes
        order = np.lexsort((t[:, 2], t[:, 1], t[:, 0]))
    return np.ascontiguousarray(t[order])
