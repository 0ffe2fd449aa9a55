"""Topology of triangulations as integer arrays: edge keys and look-ups, vertex stars, directed edges, pinches.

An edge ``(u, v)`` of a mesh of ``n`` nodes has the directed key ``u n + v`` and the undirected key
``min n + max``; the boundary edges themselves come from :func:`~..particles.edge_structure`, the one
extraction (material on the left of each, sorted by nodes).
"""

from __future__ import annotations

import numpy as np

from ..initial import FREE_SURFACE
from ..particles import boundary_edges_of


def undirected_keys(edges: np.ndarray, n: int) -> np.ndarray:
    """``min(u, v) n + max(u, v)`` of each edge ``(u, v)``."""
    e = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    return np.minimum(e[:, 0], e[:, 1]) * n + np.maximum(e[:, 0], e[:, 1])


def lookup_sorted(sorted_keys: np.ndarray, values: np.ndarray, query: np.ndarray, default):
    """``(values[k] where sorted_keys[k] == query else default, hit)``."""
    if sorted_keys.size == 0:
        return np.full(query.shape, default, dtype=np.int64), np.zeros(query.shape, dtype=bool)
    i = np.clip(np.searchsorted(sorted_keys, query), 0, sorted_keys.size - 1)
    hit = sorted_keys[i] == query
    return np.where(hit, values[i], default), hit


def lookup(keys: np.ndarray, values: np.ndarray, query: np.ndarray, default, stable: bool = True):
    """:func:`lookup_sorted` for unsorted ``keys`` (of a repeated key, the first with ``stable``)."""
    order = np.argsort(keys, kind="stable" if stable else None)
    return lookup_sorted(keys[order], values[order], query, default)


def markers_in_order(edges: np.ndarray, markers: np.ndarray, sorted_edges: np.ndarray, n: int) -> np.ndarray:
    """The markers of ``(edges, markers)`` for the same edges in the order of ``sorted_edges`` (int32)."""
    found, _ = lookup(edges[:, 0] * n + edges[:, 1], markers, sorted_edges[:, 0] * n + sorted_edges[:, 1],
                      FREE_SURFACE, stable=False)
    return found.astype(np.int32)


def vertex_triangles(triangles: np.ndarray, n: int):
    """CSR ``(ptr, triangle)`` of the triangles around each vertex."""
    flat = triangles.reshape(-1)
    order = np.argsort(flat, kind="stable")
    ptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(flat, minlength=n), out=ptr[1:])
    return ptr, order // 3


class DirectedEdges:
    """The directed edges of counter-clockwise triangles, sorted once for look-ups.

    Slot ``3 t + i`` is the edge opposite vertex ``i`` of triangle ``t``, which has ``t`` on its left."""

    def __init__(self, triangles: np.ndarray, n: int):
        self.n = n
        u = np.stack([triangles[:, 1], triangles[:, 2], triangles[:, 0]], axis=1).reshape(-1)
        v = np.stack([triangles[:, 2], triangles[:, 0], triangles[:, 1]], axis=1).reshape(-1)
        key = u * n + v
        self.order = np.argsort(key)
        self.keys = key[self.order]

    def find(self, u, v) -> np.ndarray:
        """Slot of the directed edge ``u → v``, or ``-1``."""
        q = np.asarray(u, np.int64) * self.n + np.asarray(v, np.int64)
        if self.keys.size == 0:
            return np.full(q.shape, -1, np.int64)
        i = np.clip(np.searchsorted(self.keys, q), 0, self.keys.size - 1)
        return np.where(self.keys[i] == q, self.order[i], -1)


def pinch_vertices(triangles: np.ndarray, n: int) -> np.ndarray:
    """Mask of the vertices where the triangles meet at a point only (more than two boundary edges).

    DOLFINx's parallel mesh duplicates such a vertex when its two fans fall on different ranks (its shared
    vertices come from shared facets), and the gathered state would no longer match the particles
    (tests/test_meshing.py::test_pinch_vertex_stays_one_vertex).  Merging and tearing never make a new one
    (:func:`.merge.without_new_pinches`)."""
    if triangles.shape[0] == 0:
        return np.zeros(n, dtype=bool)
    return np.bincount(boundary_edges_of(triangles).reshape(-1), minlength=n) > 2
