"""Marking: the markers of the new mesh's boundary edges.

A new boundary edge that is an edge of the carried boundary (the reference boundary with its splits) keeps that
edge's marker; one that is not (an alpha-shape edge, or one a merge, a tear or the centroid fallback exposed)
takes the marker of the reference boundary segment (after the coarsening) within ``0.1·h`` of its midpoint, else
``FREE_SURFACE``
(tests/test_remesh.py::test_boundary_recovery_and_fallback, ::test_sink_centroid_rule_and_marker).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..initial import FREE_SURFACE
from ..particles import ParticleMesh
from .geometry import canonical_triangles, nearest_segment
from .topology import lookup
from .work import WorkMesh

#: A boundary edge takes the marker of a reference segment within this many ``h`` of its midpoint.
SEGMENT_DISTANCE = 0.1


@dataclass(frozen=True)
class BoundarySegments:
    """The reference boundary after the coarsening, as segments ``start → end`` (m) with their markers."""

    start: np.ndarray
    end: np.ndarray
    markers: np.ndarray

    @classmethod
    def of(cls, reference: WorkMesh) -> "BoundarySegments":
        edges = reference.boundary_edges
        return cls(reference.points[edges[:, 0]].copy(), reference.points[edges[:, 1]].copy(),
                   reference.markers.copy())


def boundary_markers(mesh: WorkMesh, edges: np.ndarray, segments: BoundarySegments, size) -> np.ndarray:
    """``(E,) int32`` markers of the boundary ``edges`` of ``mesh`` (whose ``boundary_edges`` and ``markers``
    are the carried boundary)."""
    marks = np.full(edges.shape[0], FREE_SURFACE, dtype=np.int32)
    if edges.shape[0] == 0:
        return marks
    n, carried = mesh.num_points, mesh.boundary_edges
    found, hit = lookup(carried[:, 0] * n + carried[:, 1], mesh.markers, edges[:, 0] * n + edges[:, 1],
                        FREE_SURFACE)
    marks[hit] = found[hit]
    miss = np.nonzero(~hit)[0]
    if miss.size and segments.markers.size:
        mid = 0.5 * (mesh.points[edges[miss, 0]] + mesh.points[edges[miss, 1]])
        distance, nearest = nearest_segment(mid, segments.start, segments.end)
        on = distance <= SEGMENT_DISTANCE * size(mid)
        marks[miss[on]] = segments.markers[nearest[on]]
    return marks


def output_mesh(mesh: WorkMesh, edges: np.ndarray, segments: BoundarySegments, size) -> ParticleMesh:
    """The particle mesh of the final work mesh: triangles in canonical order, boundary ``edges`` marked."""
    return ParticleMesh(points=mesh.points, triangles=canonical_triangles(mesh.triangles), boundary_edges=edges,
                        boundary_markers=boundary_markers(mesh, edges, segments, size),
                        particle_id=mesh.particle_id)
