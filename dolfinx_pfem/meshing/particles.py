"""The PFEM particle mesh as plain data (no DOLFINx here).

A :class:`ParticleMesh` is what the meshing side of the code owns between solves: particle
positions, a counter-clockwise triangulation, the oriented boundary edges with their markers and
a stable identity per particle.  Only :mod:`dolfinx_pfem.meshing.to_dolfinx` turns it into a
DOLFINx mesh.

Coordinates are ``(x, y)`` in plane strain and ``(r, z)`` in axisymmetry.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["ParticleMesh", "signed_areas", "boundary_edges_of", "edge_structure", "element_size",
           "edge_lengths"]


def signed_areas(points: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Signed area of each triangle, positive when its vertices run counter-clockwise."""
    p = np.asarray(points, dtype=np.float64)
    t = np.asarray(triangles, dtype=np.int64).reshape(-1, 3)
    a, b, c = p[t[:, 0]], p[t[:, 1]], p[t[:, 2]]
    return 0.5 * ((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))


def edge_structure(triangles: np.ndarray, n: int):
    """The edges of a triangulation from one sort: ``(boundary, owner, unique)``.

    ``boundary``: the edges used by exactly one triangle, oriented as in that triangle (material on the left
    for counter-clockwise triangles) and sorted by (first node, second node); ``owner``: the slot ``3 t + i``
    of each boundary edge (the edge opposite vertex ``i`` of triangle ``t``); ``unique``: every undirected
    edge ``(low, high)``, sorted.  ``n`` is any bound above the largest node row.
    """
    t = np.asarray(triangles, dtype=np.int64).reshape(-1, 3)
    if t.shape[0] == 0:
        e = np.empty((0, 2), np.int64)
        return e, np.empty(0, np.int64), e
    u = np.stack([t[:, 1], t[:, 2], t[:, 0]], axis=1).reshape(-1)    # slot 3t+i: opposite vertex i
    v = np.stack([t[:, 2], t[:, 0], t[:, 1]], axis=1).reshape(-1)
    key = np.minimum(u, v) * n + np.maximum(u, v)
    order = np.argsort(key)
    sorted_keys = key[order]
    first = np.ones(sorted_keys.size, dtype=bool)
    first[1:] = sorted_keys[1:] != sorted_keys[:-1]
    last = np.ones(sorted_keys.size, dtype=bool)
    last[:-1] = sorted_keys[1:] != sorted_keys[:-1]
    unique_keys = sorted_keys[first]
    unique = np.stack([unique_keys // n, unique_keys % n], axis=1)
    owner = order[first & last]
    boundary = np.stack([u[owner], v[owner]], axis=1)
    by_nodes = np.argsort(boundary[:, 0] * n + boundary[:, 1])
    return np.ascontiguousarray(boundary[by_nodes]), owner[by_nodes], unique


def boundary_edges_of(triangles: np.ndarray, return_triangle: bool = False):
    """Edges used by exactly one triangle, oriented so that the material is on their left.

    For counter-clockwise triangles ``(a, b, c)`` the directed edges ``(a, b)``, ``(b, c)``,
    ``(c, a)`` have the triangle on their left, so a boundary edge keeps the direction it has in
    its only triangle.  The result is sorted by (first node, second node) for determinism
    (:func:`edge_structure`, the one boundary extraction of the package).

    Returns ``edges (E, 2) int64`` and, if ``return_triangle``, also ``owner (E,) int64``, the row
    of the triangle each edge belongs to.
    """
    t = np.asarray(triangles, dtype=np.int64).reshape(-1, 3)
    edges, slots, _ = edge_structure(t, int(t.max()) + 1 if t.size else 1)
    return (edges, slots // 3) if return_triangle else edges


def edge_lengths(points: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """Length of each edge ``(E, 2)`` (node pairs)."""
    p = np.asarray(points, dtype=np.float64)
    e = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    return np.hypot(*(p[e[:, 1]] - p[e[:, 0]]).T)


def element_size(points: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Size of each triangle: its **longest edge** (the max vertex distance, as DOLFINx's ``cpp.mesh.h``).

    For an equilateral triangle of side ``h`` this is ``h``, which is the convention the gmsh
    size fields in :mod:`dolfinx_pfem.meshing.initial` use.
    """
    p = np.asarray(points, dtype=np.float64)
    t = np.asarray(triangles, dtype=np.int64).reshape(-1, 3)
    a, b, c = p[t[:, 0]], p[t[:, 1]], p[t[:, 2]]
    l0 = np.hypot(*(b - a).T)
    l1 = np.hypot(*(c - b).T)
    l2 = np.hypot(*(a - c).T)
    return np.maximum(np.maximum(l0, l1), l2)


@dataclass
class ParticleMesh:
    """Particles plus their triangulation, as plain numpy arrays.

    Attributes:
        points: ``(N, 2) float64`` particle positions, ``(x, y)`` or ``(r, z)``.
        triangles: ``(M, 3) int64`` rows of ``points``, counter-clockwise.
        boundary_edges: ``(E, 2) int64`` rows of ``points``; material on the left of each edge.
        boundary_markers: ``(E,) int32`` marker of each boundary edge.
        particle_id: ``(N,) int64`` stable identity of each material particle (survives
            remeshing; *not* necessarily ``arange(N)``).

    Connectivity (``triangles``, ``boundary_edges``) always refers to **rows** of ``points``;
    ``particle_id`` maps rows to identities.
    """

    points: np.ndarray
    triangles: np.ndarray
    boundary_edges: np.ndarray = field(default_factory=lambda: np.empty((0, 2), np.int64))
    boundary_markers: np.ndarray = field(default_factory=lambda: np.empty(0, np.int32))
    particle_id: np.ndarray | None = None

    def __post_init__(self):
        self.points = np.ascontiguousarray(np.asarray(self.points, dtype=np.float64).reshape(-1, 2))
        self.triangles = np.ascontiguousarray(np.asarray(self.triangles, dtype=np.int64).reshape(-1, 3))
        self.boundary_edges = np.ascontiguousarray(
            np.asarray(self.boundary_edges, dtype=np.int64).reshape(-1, 2))
        self.boundary_markers = np.ascontiguousarray(
            np.asarray(self.boundary_markers, dtype=np.int32).reshape(-1))
        if self.particle_id is None:
            self.particle_id = np.arange(self.points.shape[0], dtype=np.int64)
        self.particle_id = np.ascontiguousarray(np.asarray(self.particle_id, dtype=np.int64).reshape(-1))
        if self.particle_id.shape[0] != self.points.shape[0]:
            raise ValueError(f"particle_id has {self.particle_id.shape[0]} entries for "
                             f"{self.points.shape[0]} points")
        if self.boundary_markers.shape[0] != self.boundary_edges.shape[0]:
            raise ValueError(f"{self.boundary_markers.shape[0]} boundary markers for "
                             f"{self.boundary_edges.shape[0]} boundary edges")

    # ------------------------------------------------------------------ constructors
    @classmethod
    def empty(cls) -> "ParticleMesh":
        """A mesh with no particles (what ranks other than 0 hold)."""
        return cls(np.empty((0, 2)), np.empty((0, 3), np.int64))

    # ------------------------------------------------------------------ sizes
    @property
    def num_points(self) -> int:
        return int(self.points.shape[0])

    @property
    def num_triangles(self) -> int:
        return int(self.triangles.shape[0])

    # ------------------------------------------------------------------ geometry
    def areas(self) -> np.ndarray:
        """Signed area of each triangle (positive for counter-clockwise)."""
        return signed_areas(self.points, self.triangles)

    def centroids(self) -> np.ndarray:
        """``(M, 2)`` centroid of each triangle."""
        return self.points[self.triangles].mean(axis=1)

    def volume(self, axisymmetric: bool) -> float:
        """Material volume: ``2π ∫ r dA`` in axisymmetry, the area in plane strain.

        Exact for linear triangles (Pappus): ``2π Σ A_e r_centroid,e``.
        """
        a = self.areas()
        if not axisymmetric:
            return float(a.sum())
        return float(2.0 * np.pi * np.dot(a, self.centroids()[:, 0]))

    def element_size(self) -> np.ndarray:
        """Longest edge of each triangle (see :func:`element_size`)."""
        return element_size(self.points, self.triangles)

    def boundary_edge_lengths(self) -> np.ndarray:
        """Length of each boundary edge."""
        return edge_lengths(self.points, self.boundary_edges)

    def boundary_lengths(self) -> dict[int, float]:
        """Total boundary length per marker ``{marker: length}``."""
        lengths = self.boundary_edge_lengths()
        return {int(m): float(lengths[self.boundary_markers == m].sum())
                for m in np.unique(self.boundary_markers)}

    def boundary_nodes(self, marker: int | None = None) -> np.ndarray:
        """Sorted unique rows of the nodes on boundary edges (of one marker, if given)."""
        e = self.boundary_edges if marker is None else self.boundary_edges[self.boundary_markers == marker]
        return np.unique(e)

    def check(self) -> None:
        """Raise ``ValueError`` unless the data are consistent: indices in range, triangles CCW,
        ``boundary_edges`` equal to :func:`boundary_edges_of` (as a set, with orientation)."""
        n = self.num_points
        if self.triangles.size and (self.triangles.min() < 0 or self.triangles.max() >= n):
            raise ValueError("triangle index out of range")
        if self.boundary_edges.size and (self.boundary_edges.min() < 0 or self.boundary_edges.max() >= n):
            raise ValueError("boundary edge index out of range")
        bad = int(np.count_nonzero(self.areas() <= 0.0))
        if bad:
            raise ValueError(f"{bad} triangles with non-positive area")
        expected = boundary_edges_of(self.triangles)
        have = self.boundary_edges[np.lexsort((self.boundary_edges[:, 1], self.boundary_edges[:, 0]))]
        if expected.shape != have.shape or not np.array_equal(expected, have):
            raise ValueError("boundary_edges differ from the oriented boundary of the triangles")
        if np.unique(self.particle_id).shape[0] != n:
            raise ValueError("particle ids are not unique")
