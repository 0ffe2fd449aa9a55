"""Merging, pinches, compaction of the free surface and torn slivers: the kept set where boundary portions meet.

Merging (``merge_factor > 0``, material surface only): void triangles across gaps narrower than
``merge_factor·h`` between two boundary portions, and small enclosed pockets, join the material (a cascade
landing on the bed, a slit closing); never inside an obstacle (a rigid tool) and never so that two portions then
meet at a single vertex.  The gap held air: after the second pass the free surface near the merge moves inward
by the merged volume (at most :data:`COMPACTION_MAX_MOVE`·h per node), so the material's volume is kept
(tests/test_remesh.py::test_merging_closes_a_narrow_gap, ::test_merging_leaves_wide_gaps_dents_and_obstacles,
::test_merging_fills_an_enclosed_pocket_only_when_small).

Tearing: a kept triangle of three boundary nodes flatter than :data:`TEAR_SHAPE` is a film thinner than the mesh
resolves (a layer left on a lifter, a filament); it leaves, its volume reported
(tests/test_remesh.py::test_a_film_too_thin_to_mesh_tears).
"""

from __future__ import annotations

from typing import Callable, Sequence

import numpy as np
from scipy.sparse import coo_matrix, identity
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from ..particles import boundary_edges_of
from .geometry import shape_of, triangle_volumes
from .options import RemeshOptions
from .report import RemeshReport
from .topology import pinch_vertices
from .triangulate import Triangulation

#: Two boundary nodes of one loop are of different portions when at least this many boundary edges apart along
#: it (three consecutive nodes of a concave stretch are 2 apart: a dent, never filled).
MERGE_CHAIN_GAP = 4
#: Largest inward move of a free-surface node by the compaction, in local sizes ``h``.
COMPACTION_MAX_MOVE = 0.05
#: Radius, in local sizes ``h``, around the merged triangles within which the free surface compensates a merge
#: (doubled until the nodes there can take the volume at :data:`COMPACTION_MAX_MOVE`).
COMPACTION_RADIUS = 4.0
#: A kept triangle whose three vertices are boundary nodes and whose shape is below this is a film of material
#: thinner than the mesh resolves: it tears.
TEAR_SHAPE = 0.02


def in_obstacles(obstacles: Sequence[Callable], probes: np.ndarray) -> np.ndarray:
    """Mask of the probe points (m) inside any obstacle."""
    blocked = np.zeros(probes.shape[0], dtype=bool)
    for inside_obstacle in obstacles:
        blocked |= np.asarray(inside_obstacle(probes), dtype=bool).reshape(-1)
    return blocked


def boundary_neighbourhood(boundary: np.ndarray, n: int):
    """Sparse ``(n, n)`` matrix, nonzero where two nodes are fewer than :data:`MERGE_CHAIN_GAP` edges of the
    oriented boundary apart (itself included); a node where two loops touch reaches along both
    (tests/test_remesh.py::test_boundary_neighbourhood_through_a_pinch)."""
    adjacency = coo_matrix((np.ones(boundary.shape[0]), (boundary[:, 0], boundary[:, 1])), shape=(n, n))
    adjacency = (adjacency + adjacency.T + identity(n, format="coo")).tocsr()
    adjacency.data[:] = 1.0
    reach = adjacency
    for _ in range(MERGE_CHAIN_GAP - 2):
        reach = reach @ adjacency
    return reach


def without_new_pinches(triangles: np.ndarray, kept: np.ndarray, change: np.ndarray, n: int,
                        drop: bool = False, rounds: int = 6) -> np.ndarray:
    """``change`` (triangles to add to ``kept``, or with ``drop`` to take from it) without those that would touch
    a vertex where the result meets at a point only and ``kept`` alone did not (two portions joined, or left,
    at a single vertex)."""
    before = pinch_vertices(triangles[kept], n)
    for _ in range(rounds):
        if not change.any():
            break
        new = pinch_vertices(triangles[kept & ~change if drop else kept | change], n) & ~before
        touching = change & new[triangles].any(axis=1)
        if not touching.any():
            break
        change = change & ~touching
    return change


def _bridges(tri: Triangulation, void: np.ndarray, size, merge_factor: float, insert_factor: float) -> np.ndarray:
    """Of the void triangles, those of element size spanning a gap narrower than ``merge_factor·h`` (smallest
    altitude) between two boundary portions."""
    points = tri.points
    reach = boundary_neighbourhood(tri.boundary_edges, points.shape[0])
    v = tri.triangles[void]
    h = size(points[v].mean(axis=1))
    longest = np.sqrt(((points[v[:, [1, 2, 0]]] - points[v]) ** 2).sum(axis=2)).max(axis=1)
    far = np.zeros(v.shape[0], dtype=bool)
    for i, j in ((0, 1), (1, 2), (2, 0)):
        far |= np.asarray(reach[v[:, i], v[:, j]]).ravel() == 0
    width = 2.0 * tri.areas[void] / longest
    return far & (width < merge_factor * h) & (longest < insert_factor * h)


def _small_pockets(tri: Triangulation, rest: np.ndarray, size, merge_factor: float) -> np.ndarray:
    """Mask of the triangles of ``rest`` (real, not kept) in void components enclosed by material (touching no
    ghost triangle, no flat triangle) of area below ``(merge_factor·h)²``.  A pocket that reaches the outside
    through a flat triangle is open."""
    m, real = tri.triangles.shape[0], tri.real
    rows = np.repeat(np.arange(m), 3)
    nb = tri.neighbors.reshape(-1)
    link = rest[rows] & (nb >= 0) & rest[np.maximum(nb, 0)]
    g = coo_matrix((np.ones(int(link.sum()), dtype=np.int8), (rows[link], nb[link])), shape=(m, m)).tocsr()
    ncomp, label = connected_components(g, directed=False)
    opens = rest[rows] & ((nb < 0) | ~real[np.maximum(nb, 0)])
    open_component = np.bincount(label[rows[opens]], minlength=ncomp) > 0
    flat_component = np.bincount(label[rest & ~tri.good], minlength=ncomp) > 0
    component_area = np.bincount(label[rest], weights=tri.areas[rest], minlength=ncomp)
    component_h = np.zeros(ncomp)
    np.maximum.at(component_h, label[rest], size(tri.points[tri.triangles[rest]].mean(axis=1)))
    small = ~open_component & ~flat_component & (component_area < (merge_factor * component_h) ** 2)
    return rest & small[label]


def merged_triangles(tri: Triangulation, size, merge_factor: float, insert_factor: float,
                     obstacles: Sequence[Callable]) -> np.ndarray:
    """Mask over the triangles of the void ones to merge: bridges and small pockets, none with its centroid or an
    edge midpoint in an obstacle, none making a pinch."""
    void = tri.real & tri.good & ~tri.kept
    merged = np.zeros(tri.triangles.shape[0], dtype=bool)
    if not void.any():
        return merged
    merged[np.nonzero(void)[0][_bridges(tri, void, size, merge_factor, insert_factor)]] = True
    merged |= _small_pockets(tri, tri.real & ~tri.kept & ~merged, size, merge_factor)
    if obstacles and merged.any():
        rows = np.nonzero(merged)[0]
        corners = tri.points[tri.triangles[rows]]
        blocked = in_obstacles(obstacles, np.concatenate(
            [corners.mean(axis=1), 0.5 * (corners + corners[:, [1, 2, 0]]).reshape(-1, 2)]))
        k = rows.size
        merged[rows[blocked[:k] | blocked[k:].reshape(k, 3).any(axis=1)]] = False
    return without_new_pinches(tri.triangles, tri.kept, merged, tri.points.shape[0])


def merge_gaps(tri: Triangulation, size, options: RemeshOptions, obstacles: Sequence[Callable],
               report: RemeshReport) -> np.ndarray:
    """Add the merged triangles to ``tri.kept``; their volume and count go to ``report``.  Returns their
    centroids (m), where the compaction gives the volume back."""
    merged = merged_triangles(tri, size, options.merge_factor, options.insert_factor, obstacles)
    report.volume_merged = float(tri.volumes(merged, options.axisymmetric).sum())
    report.merged_triangles = int(merged.sum())
    tri.kept = tri.kept | merged
    return tri.points[tri.triangles[merged]].mean(axis=1)


def tear_films(tri: Triangulation, axisymmetric: bool, report: RemeshReport) -> None:
    """Drop from ``tri.kept`` the triangles of shape below :data:`TEAR_SHAPE` with all three vertices on the
    boundary (across a film one element thick, or an ear of a folded boundary), never so that two portions
    then meet at a single vertex; their volume and count go to ``report``."""
    on_boundary = np.zeros(tri.points.shape[0], dtype=bool)
    on_boundary[tri.boundary_edges.reshape(-1)] = True
    candidate = tri.kept & on_boundary[tri.triangles].all(axis=1)
    if not candidate.any():
        return
    rows = np.nonzero(candidate)[0]
    torn = np.zeros(tri.triangles.shape[0], dtype=bool)
    torn[rows[np.abs(shape_of(tri.points[tri.triangles[rows]])) < TEAR_SHAPE]] = True
    torn = without_new_pinches(tri.triangles, tri.kept, torn, tri.points.shape[0], drop=True)
    if torn.any():
        report.volume_torn = float(tri.volumes(torn, axisymmetric).sum())
        report.torn_triangles = int(torn.sum())
        tri.kept = tri.kept & ~torn


def _free_surface_nodes(points: np.ndarray, triangles: np.ndarray, size, obstacles: Sequence[Callable]):
    """The boundary nodes with two boundary edges (no pinch) whose outward probe at ``0.5·h`` is in no obstacle:
    ``(nodes, h at them, unit inward vertex normals (n, 2), half the boundary length at each node (n,))``."""
    n = points.shape[0]
    edges = boundary_edges_of(triangles)
    degree = np.bincount(edges.reshape(-1), minlength=n)
    tangent = points[edges[:, 1]] - points[edges[:, 0]]
    inward_edge = np.stack([-tangent[:, 1], tangent[:, 0]], axis=1)      # material on the left: left normal
    normal = np.zeros((n, 2))
    np.add.at(normal, edges[:, 0], inward_edge)
    np.add.at(normal, edges[:, 1], inward_edge)
    length = np.hypot(*normal.T)
    nodes = np.nonzero((degree == 2) & (length > 0.0))[0]
    normal[nodes] /= length[nodes, None]
    h = size(points[nodes])
    if obstacles and nodes.size:
        blocked = in_obstacles(obstacles, points[nodes] - 0.5 * h[:, None] * normal[nodes])
        nodes, h = nodes[~blocked], h[~blocked]
    half_edges = np.zeros(n)
    edge_length = np.hypot(*tangent.T)
    np.add.at(half_edges, edges[:, 0], 0.5 * edge_length)
    np.add.at(half_edges, edges[:, 1], 0.5 * edge_length)
    return nodes, h, normal, half_edges


def _move_inward(points, triangles, nodes, step, normal, volume: float, capacity_per_fraction: float,
                 axisymmetric: bool):
    """Move ``nodes`` by the same fraction (at most :data:`COMPACTION_MAX_MOVE`) of ``step`` along ``normal`` so
    that the triangles around them lose ``volume``: secant iterations on the exact volume.  Returns the moved
    points, the volume removed and the mask of the triangles (of those around) that lost over half their
    volume."""
    around = triangles[np.isin(triangles, nodes).any(axis=1)]
    before = triangle_volumes(points, around, axisymmetric)

    def lost(fraction):
        moved = points.copy()
        moved[nodes] += fraction * step[:, None] * normal[nodes]
        return float(before.sum() - triangle_volumes(moved, around, axisymmetric).sum()), moved

    previous, previous_removed = 0.0, 0.0
    fraction = min(COMPACTION_MAX_MOVE, volume / capacity_per_fraction)
    removed, moved = lost(fraction)
    for _ in range(8):                      # secant on a quadratic (cubic in axisymmetry) in the fraction
        if abs(removed - volume) <= 1e-12 * volume or removed == previous_removed:
            break
        previous, previous_removed, fraction = fraction, removed, min(
            COMPACTION_MAX_MOVE, fraction + (volume - removed) * (fraction - previous) / (removed - previous_removed))
        removed, moved = lost(fraction)
    shrunk = triangle_volumes(moved, around, axisymmetric) < 0.5 * before
    return moved, removed, around[shrunk]


def compact_free_surface(points: np.ndarray, triangles: np.ndarray, volume: float, near: np.ndarray, size,
                         obstacles: Sequence[Callable], axisymmetric: bool):
    """Move free-surface nodes inward so that the triangles lose ``volume`` (m², or m³ in axisymmetry): the air a
    merge closed is squeezed out of the landed material instead of becoming material.

    The nodes moved are those of :func:`_free_surface_nodes` within :data:`COMPACTION_RADIUS`·h of a point of
    ``near`` (the merged triangles' centroids; the radius doubles until their capacity suffices); each moves by
    the same fraction of its local ``h`` along its inward vertex normal; a node whose triangles would lose more
    than half their volume is left out (three tries).  Returns ``(points, moved_nodes, volume_removed)``."""
    none = (points, np.zeros(0, dtype=np.int64), 0.0)
    if volume <= 0.0 or triangles.shape[0] == 0 or near.shape[0] == 0:
        return none
    candidates, h, normal, half_edges = _free_surface_nodes(points, triangles, size, obstacles)
    if candidates.size == 0:
        return none
    distance = cKDTree(near).query(points[candidates])[0]
    weight = 2.0 * np.pi * points[:, 0] if axisymmetric else np.ones(points.shape[0])
    radius = COMPACTION_RADIUS
    while True:
        chosen = distance < radius * h
        capacity = float((COMPACTION_MAX_MOVE * h[chosen] * half_edges[candidates[chosen]]
                          * weight[candidates[chosen]]).sum())
        if capacity >= volume or chosen.all():
            break
        radius *= 2.0
    nodes, step = candidates[chosen], h[chosen]
    for _ in range(3):
        capacity_per_fraction = float((step * half_edges[nodes] * weight[nodes]).sum())
        moved, removed, shrunk = _move_inward(points, triangles, nodes, step, normal, volume,
                                              capacity_per_fraction, axisymmetric)
        if shrunk.shape[0] == 0:
            return moved, nodes, removed
        keep = ~np.isin(nodes, shrunk)
        nodes, step = nodes[keep], step[keep]
        if nodes.size == 0:
            return none
    return none
