"""Insertion: new nodes where the mesh is coarser than the target size.

Boundary edges longer than ``insert_factor·h`` are split into equal pieces before the triangulation (the new
nodes lie *on* the boundary, so the domain does not change); interior nodes are inserted at the midpoint of the
longest edge (the centroid if that edge is on the boundary) of every new triangle larger than
``insert_factor·h``, none closer than ``remove_factor·h`` to a node or to a better candidate.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from .options import RemeshOptions
from .report import RemeshReport
from .topology import undirected_keys
from .work import WorkMesh


def _split_edges(points: np.ndarray, edges: np.ndarray, pieces: np.ndarray, first_row: int):
    """Split each edge ``(a, b)`` into ``pieces`` equal parts: the new points and the chains
    ``a -> new_1 -> ... -> new_{k-1} -> b`` that replace the edges (first links, then last links)."""
    count = edges.shape[0]
    per_edge = np.repeat(np.arange(count), pieces - 1)
    j = np.arange(per_edge.size) - np.repeat(np.cumsum(pieces - 1) - (pieces - 1), pieces - 1) + 1
    fraction = (j / pieces[per_edge])[:, None]
    start_points, end_points = points[edges[per_edge, 0]], points[edges[per_edge, 1]]
    new = start_points + fraction * (end_points - start_points)
    ids = first_row + np.arange(new.shape[0])
    first = np.cumsum(pieces - 1) - (pieces - 1)
    start = np.roll(ids, 1)
    start[first] = edges[:, 0]
    chains = np.concatenate([np.stack([start, ids], axis=1),
                             np.stack([ids[first + pieces - 2], edges[:, 1]], axis=1)])
    return new, chains, per_edge


def split_boundary(reference: WorkMesh, size, options: RemeshOptions, report: RemeshReport) -> WorkMesh:
    """The new node set: the nodes of ``reference`` still alive, in order, then the nodes splitting its long
    boundary edges; its boundary is the reference boundary with those edges split (markers inherited)."""
    rows = np.nonzero(reference.alive)[0]
    new_row = np.full(reference.num_points, -1, dtype=np.int64)
    new_row[rows] = np.arange(rows.size)
    points = reference.points[rows]
    boundary, markers = new_row[reference.boundary_edges], reference.markers
    length = np.hypot(*(points[boundary[:, 1]] - points[boundary[:, 0]]).T)
    h = size(0.5 * (points[boundary[:, 0]] + points[boundary[:, 1]]))
    split = length > options.insert_factor * h
    added = [np.empty((0, 2))]
    if split.any():
        pieces = np.maximum(2, np.rint(length[split] / h[split]).astype(np.int64))
        new, chains, per_edge = _split_edges(points, boundary[split], pieces, points.shape[0])
        markers = np.concatenate([markers[~split], markers[split][per_edge], markers[split]])
        boundary = np.concatenate([boundary[~split], chains])
        added.append(new)
        report.inserted_boundary = int(new.shape[0])
    points = np.concatenate([points] + added)
    fresh = points.shape[0] - rows.size
    return WorkMesh(points=points, triangles=np.empty((0, 3), np.int64), boundary_edges=boundary, markers=markers,
                    particle_id=np.concatenate([reference.particle_id[rows], np.full(fresh, -1, np.int64)]),
                    source=np.concatenate([reference.source[rows], np.full(fresh, -1, np.int64)]),
                    moved=np.concatenate([reference.moved[rows], np.zeros(fresh, bool)]))


def _drop_conflicts(candidates: np.ndarray, h: np.ndarray, remove_factor: float) -> np.ndarray:
    """Of candidates closer than ``remove_factor·h`` to each other, the first (the better) stays."""
    pairs = cKDTree(candidates).query_pairs(remove_factor * float(h.max()), output_type="ndarray")
    if pairs.shape[0]:
        d = np.hypot(*(candidates[pairs[:, 0]] - candidates[pairs[:, 1]]).T)
        pairs = pairs[d < remove_factor * np.minimum(h[pairs[:, 0]], h[pairs[:, 1]])]
    if pairs.shape[0] == 0:
        return candidates
    pairs = np.sort(pairs, axis=1)
    pairs = pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]
    drop = np.zeros(candidates.shape[0], dtype=bool)
    for a, b in pairs:          # a < b: a has priority; only the few conflicting pairs loop
        if not drop[a]:
            drop[b] = True
    return candidates[~drop]


def interior_candidates(points, triangles, kept, boundary, size, insert_factor: float, remove_factor: float,
                        element_sizes: np.ndarray):
    """New interior nodes (m) for the kept triangles larger than ``insert_factor·h``, or None.

    ``boundary`` (or None for the alpha shape) are the material's boundary edges: a longest edge on it gets the
    centroid instead of its midpoint."""
    inside = triangles[kept]
    if inside.shape[0] == 0:
        return None
    centroids = points[inside].mean(axis=1)
    ratio = element_sizes[kept] / size(centroids)
    big = np.nonzero(ratio > insert_factor)[0]
    if big.size == 0:
        return None
    n = points.shape[0]
    tb = inside[big]
    c = points[tb]
    lengths = np.stack([np.hypot(*(c[:, 1] - c[:, 0]).T), np.hypot(*(c[:, 2] - c[:, 1]).T),
                        np.hypot(*(c[:, 0] - c[:, 2]).T)], axis=1)
    j = np.argmax(lengths, axis=1)
    u, v = tb[np.arange(big.size), j], tb[np.arange(big.size), (j + 1) % 3]
    key = np.minimum(u, v) * n + np.maximum(u, v)
    on_boundary = np.isin(key, undirected_keys(boundary, n)) if boundary is not None else np.zeros(big.size, bool)
    candidates = np.where(on_boundary[:, None], centroids[big], 0.5 * (points[u] + points[v]))
    key = np.where(on_boundary, -1 - np.arange(big.size), key)     # centroids are unique per triangle
    _, first = np.unique(key, return_index=True)
    first = np.sort(first)
    candidates, priority = candidates[first], ratio[big][first]
    order = np.lexsort((np.arange(priority.size), -priority))           # largest triangles first
    candidates, h = candidates[order], size(candidates[order])
    nearest, _ = cKDTree(points).query(candidates)
    far = nearest >= remove_factor * h
    candidates, h = candidates[far], h[far]
    if candidates.shape[0] == 0:
        return None
    candidates = _drop_conflicts(candidates, h, remove_factor)
    return candidates if candidates.shape[0] else None
