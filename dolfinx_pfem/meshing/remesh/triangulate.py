"""Triangulation and classification: the Delaunay triangulation of the new nodes, the material's part of it.

scipy's Delaunay of all nodes is redone in batch after each round of added points (faster than Qhull's
incremental ``add_points`` when a round adds many).  Four far *ghost* nodes keep every real node off the convex
hull, so Qhull never fills a dent of nearly collinear hull nodes with flat triangles and every real triangle
comes out counter-clockwise.

``boundary="material_surface"``: every boundary edge missing from the triangulation is split at its midpoint and
the new nodes added (conforming Delaunay, a few rounds); once all of the boundary is present every Delaunay
triangle is inside or outside the domain D, and the triangles are classified *exactly* by flood fill (connected
components of the triangle adjacency with the boundary cut; the triangle on the left of a boundary edge is inside,
on its right outside).  Boundary edges that cross or touch another, or end at a node that has penetrated another
part of the material, are never split (splitting would never end).  Only where recovery fails are the triangles
of conflicting components located by their centroid in the reference mesh
(tests/test_remesh.py::test_boundary_recovery_and_fallback, ::test_overlapping_parts).  The kept set covers D
exactly: the volume changes only by the (reported) coarsening term and by unrecovered edges.

``boundary="alpha_shape"``: keep the Delaunay triangles whose circumradius is below ``alpha·h``; the volume created
(kept triangles outside D) and lost (triangles of D not kept) are measured by centroid location in the reference.

Between classifications, up to three rounds insert interior nodes into the kept triangles (:mod:`.insert`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import Delaunay, cKDTree

from ..particles import element_size
from .geometry import circumradius, orient, volumes_from_areas
from .insert import interior_candidates
from .locate import Locator
from .options import RemeshOptions
from .report import RemeshReport, timed
from .topology import DirectedEdges
from .work import WorkMesh

#: The ghost nodes are rows 0 to 3 of the triangulation's points.
NUM_GHOSTS = 4
#: A triangle of area below this times its size squared is flat: it seeds no classification.
FLAT_AREA = 1e-10
#: Missing boundary edges shorter than this share of ``remove_factor·h`` are not split.
RECOVERY_MIN_SHARE = 0.05
#: Rounds of interior insertion.
INSERTION_ROUNDS = 3
#: A boundary node this far inside (barycentric tolerance) a triangle not its own has penetrated it.
PENETRATION_TOLERANCE = -1e-9


@dataclass
class Triangulation:
    """A Delaunay triangulation of the ghosts and the new nodes, with the material's boundary and what is kept.

    Rows below :data:`NUM_GHOSTS` of ``points`` are ghosts; ``boundary_edges`` are rows of ``points``."""

    points: np.ndarray
    triangles: np.ndarray        # counter-clockwise
    neighbors: np.ndarray        # per triangle, the triangle across the edge opposite each vertex (-1: none)
    areas: np.ndarray            # m², non-negative
    real: np.ndarray             # no ghost vertex
    good: np.ndarray             # real and not flat
    sizes: np.ndarray            # longest edge, m
    boundary_edges: np.ndarray
    markers: np.ndarray
    kept: np.ndarray | None = None
    inside: np.ndarray | None = None
    conflict: np.ndarray | None = None

    @classmethod
    def of(cls, delaunay: Delaunay, boundary_edges: np.ndarray, markers: np.ndarray) -> "Triangulation":
        points = delaunay.points
        triangles, neighbors, areas = orient(points, delaunay.simplices.astype(np.int64),
                                             delaunay.neighbors.astype(np.int64))
        real = (triangles >= NUM_GHOSTS).all(axis=1)
        sizes = element_size(points, triangles)
        good = real & (areas > FLAT_AREA * sizes ** 2)
        return cls(points, triangles, neighbors, areas, real, good, sizes, boundary_edges, markers)

    def volumes(self, mask: np.ndarray, axisymmetric: bool) -> np.ndarray:
        """Volumes of the triangles of ``mask``, m² or m³."""
        return volumes_from_areas(self.points, self.triangles[mask], self.areas[mask], axisymmetric)

    def kept_mesh(self, nodes: WorkMesh) -> WorkMesh:
        """The kept triangles on the node set (``nodes`` and the nodes added here, which have no source)."""
        points = self.points[NUM_GHOSTS:]
        added = points.shape[0] - nodes.num_points
        return WorkMesh(points=points, triangles=self.triangles[self.kept] - NUM_GHOSTS,
                        boundary_edges=self.boundary_edges - NUM_GHOSTS, markers=self.markers,
                        particle_id=np.concatenate([nodes.particle_id, np.full(added, -1, np.int64)]),
                        source=np.concatenate([nodes.source, np.full(added, -1, np.int64)]),
                        moved=np.concatenate([nodes.moved, np.zeros(added, bool)]))


def _ghosts(points: np.ndarray) -> np.ndarray:
    """Four nodes on a box twice the size of the points' bounding box, m."""
    lo, hi = points.min(axis=0), points.max(axis=0)
    extent = float(max((hi - lo).max(), 1e-300))
    return 0.5 * (lo + hi) + 2.0 * extent * np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])


def touching_edges(points: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """Mask of the segments ``edges`` (rows of ``points``) that cross or touch another segment they share
    no node with (a self-intersecting or self-touching boundary: such edges cannot all be edges
    of one triangulation)."""
    mask = np.zeros(edges.shape[0], dtype=bool)
    if edges.shape[0] < 2:
        return mask
    a, b = points[edges[:, 0]], points[edges[:, 1]]
    L = np.hypot(*(b - a).T)
    pairs = cKDTree(0.5 * (a + b)).query_pairs(float(L.max()) * (1.0 + 1e-9), output_type="ndarray")
    if pairs.shape[0] == 0:
        return mask
    i, j = pairs[:, 0], pairs[:, 1]
    share = (edges[i, 0] == edges[j, 0]) | (edges[i, 0] == edges[j, 1]) | (edges[i, 1] == edges[j, 0]) \
        | (edges[i, 1] == edges[j, 1])
    i, j = i[~share], j[~share]

    def side(p, q, r):
        s = (q[:, 0] - p[:, 0]) * (r[:, 1] - p[:, 1]) - (q[:, 1] - p[:, 1]) * (r[:, 0] - p[:, 0])
        return np.where(np.abs(s) <= tol, 0, np.sign(s))

    tol = 1e-12 * np.maximum(L[i], L[j]) ** 2
    s1, s2 = side(a[i], b[i], a[j]), side(a[i], b[i], b[j])
    s3, s4 = side(a[j], b[j], a[i]), side(a[j], b[j], b[i])
    hit = (s1 * s2 <= 0) & (s3 * s4 <= 0)
    collinear = (s1 == 0) & (s2 == 0)
    if collinear.any():                              # collinear: touch only if the spans overlap
        d = (b[i] - a[i]) / np.maximum(L[i], 1e-300)[:, None]
        t0 = np.einsum("ij,ij->i", a[j] - a[i], d)
        t1 = np.einsum("ij,ij->i", b[j] - a[i], d)
        lo, hi = np.minimum(t0, t1), np.maximum(t0, t1)
        over = (hi >= -1e-12 * L[i]) & (lo <= L[i] * (1 + 1e-12))
        hit = np.where(collinear, over, hit)
    mask[i[hit]] = True
    mask[j[hit]] = True
    return mask


def _hopeless_edges(reference: WorkMesh, points: np.ndarray, boundary: np.ndarray, locator: Locator) -> np.ndarray:
    """Mask of the boundary edges (rows of the triangulation's ``points``) never to split: those crossing or
    touching another, and, where there are such, those ending at a reference boundary node strictly inside a
    reference triangle not its own (a node that has penetrated another part of the material)."""
    hopeless = touching_edges(points, boundary)
    if not hopeless.any():
        return hopeless
    nodes = np.unique(reference.boundary_edges.reshape(-1))
    inner = locator.locate(reference.points[nodes], tol=PENETRATION_TOLERANCE, exclude=nodes) >= 0
    if inner.any():
        penetrated = np.zeros(reference.num_points, dtype=bool)
        penetrated[nodes[inner]] = True
        rows = np.nonzero(reference.alive)[0]            # the first rows of the new node set, in order
        penetrated_new = np.zeros(points.shape[0], dtype=bool)
        penetrated_new[NUM_GHOSTS:NUM_GHOSTS + rows.size] = penetrated[rows]
        hopeless |= penetrated_new[boundary].any(axis=1)
    return hopeless


def _classify(tri: Triangulation, edges: DirectedEdges):
    """Inside/outside of the triangles by flood fill with the boundary cut; only good triangles seed (the
    orientation of a flat one means nothing).  Returns ``inside``, ``conflict`` (components seeded both ways:
    only where a boundary edge is missing or the reference is invalid) and the number of missing edges."""
    m, boundary = tri.triangles.shape[0], tri.boundary_edges
    left = edges.find(boundary[:, 0], boundary[:, 1])       # slot whose triangle is on the left: inside
    right = edges.find(boundary[:, 1], boundary[:, 0])      # slot whose triangle is on the right: outside
    seed_in = np.zeros(m, dtype=bool)
    seed_out = np.zeros(m, dtype=bool)
    seed_in[left[left >= 0] // 3] = True
    seed_out[right[right >= 0] // 3] = True
    seed_in &= tri.good
    seed_out &= tri.good
    cut = np.zeros(3 * m, dtype=bool)
    cut[left[left >= 0]] = True
    cut[right[right >= 0]] = True
    rows = np.repeat(np.arange(m), 3)
    nb = tri.neighbors.reshape(-1)
    ok = (nb >= 0) & ~cut
    g = coo_matrix((np.ones(int(ok.sum()), dtype=np.int8), (rows[ok], nb[ok])), shape=(m, m)).tocsr()
    ncomp, label = connected_components(g, directed=False)
    component_in = np.bincount(label[seed_in], minlength=ncomp) > 0
    component_out = np.bincount(label[seed_out], minlength=ncomp) > 0
    missing = int(np.count_nonzero((left < 0) & (right < 0)))
    return (component_in & ~component_out)[label], (component_in & component_out)[label], missing


@dataclass
class _Recovery:
    """The boundary being recovered: its edges (rows of the triangulation), markers, the edges never to split
    and the budget of splits (against pathologies)."""

    boundary: np.ndarray
    markers: np.ndarray
    hopeless: np.ndarray | None
    budget: int


def _recovery_points(tri: Triangulation, edges: DirectedEdges, recovery: _Recovery, size,
                     options: RemeshOptions, report: RemeshReport):
    """Midpoints of the missing boundary edges to add (the edges split in ``recovery``), or None when none can
    be split any more."""
    points, boundary = tri.points, recovery.boundary
    present = (edges.find(boundary[:, 0], boundary[:, 1]) >= 0) | (edges.find(boundary[:, 1], boundary[:, 0]) >= 0)
    is_vertex = np.zeros(points.shape[0], dtype=bool)
    is_vertex[tri.triangles.reshape(-1)] = True              # Qhull leaves out exact duplicates
    length = np.hypot(*(points[boundary[:, 1]] - points[boundary[:, 0]]).T)
    splittable = ~present & ~recovery.hopeless & is_vertex[boundary[:, 0]] & is_vertex[boundary[:, 1]] \
        & (length > RECOVERY_MIN_SHARE * options.remove_factor
           * size(0.5 * (points[boundary[:, 0]] + points[boundary[:, 1]])))
    missing = np.nonzero(splittable)[0]
    if not (missing.size and report.rounds < options.max_rounds and report.inserted_recovery < recovery.budget):
        return None
    e = boundary[missing]
    ids = points.shape[0] + np.arange(missing.size)
    recovery.boundary = np.concatenate([np.delete(boundary, missing, axis=0),
                                        np.stack([e[:, 0], ids], 1), np.stack([ids, e[:, 1]], 1)])
    markers = recovery.markers
    recovery.markers = np.concatenate([np.delete(markers, missing), markers[missing], markers[missing]])
    recovery.hopeless = np.concatenate([np.delete(recovery.hopeless, missing), np.zeros(2 * missing.size, bool)])
    report.inserted_recovery += int(missing.size)
    return 0.5 * (points[e[:, 0]] + points[e[:, 1]])


def _classified(delaunay: Delaunay, recovery: _Recovery, size, options: RemeshOptions, report: RemeshReport):
    """The triangulation and the points to add for boundary recovery (None once it is classified)."""
    tri = Triangulation.of(delaunay, recovery.boundary, recovery.markers)
    if not options.material_surface:
        cr = circumradius(tri.points, tri.triangles, tri.areas)
        tri.kept = tri.good & (cr < options.alpha * size(tri.points[tri.triangles].mean(axis=1)))
        return tri, None
    edges = DirectedEdges(tri.triangles, tri.points.shape[0])
    added = _recovery_points(tri, edges, recovery, size, options, report)
    if added is None:
        tri.inside, tri.conflict, report.unrecovered_edges = _classify(tri, edges)
        tri.kept = tri.inside & tri.good
    return tri, added


def triangulate(reference: WorkMesh, nodes: WorkMesh, locator: Locator, size, options: RemeshOptions,
                report: RemeshReport) -> Triangulation:
    """Delaunay rounds over ``nodes`` (boundary recovery, then insertion) until the kept triangles need no node;
    the last round's triangulation, classified."""
    timings = report.timings
    with timed(timings, "triangulation"):
        delaunay = Delaunay(np.concatenate([_ghosts(nodes.points), nodes.points]))
        boundary = nodes.boundary_edges + NUM_GHOSTS
        hopeless = _hopeless_edges(reference, delaunay.points, boundary, locator) \
            if options.material_surface else None
        recovery = _Recovery(boundary, nodes.markers, hopeless, max(64, boundary.shape[0]))
    report.rounds = 1
    insertion_rounds = 0
    while True:
        with timed(timings, "classification"):
            tri, added = _classified(delaunay, recovery, size, options, report)
        if added is None and insertion_rounds < INSERTION_ROUNDS and report.rounds < options.max_rounds:
            with timed(timings, "insertion"):
                added = interior_candidates(tri.points, tri.triangles, tri.kept,
                                            recovery.boundary if options.material_surface else None, size,
                                            options.insert_factor, options.remove_factor, tri.sizes)
                if added is not None:
                    insertion_rounds += 1
                    report.inserted_interior += int(added.shape[0])
        if added is None:
            return tri            # points Qhull left out (exact duplicates) are in no triangle: orphans
        with timed(timings, "triangulation"):
            delaunay = Delaunay(np.concatenate([delaunay.points, added]))
            report.rounds += 1


def locate_conflicts(tri: Triangulation, locator: Locator, report: RemeshReport) -> None:
    """Triangles of components seeded both ways are inside where their centroid is in the reference mesh."""
    if tri.conflict.any():
        centroids = tri.points[tri.triangles[tri.conflict]].mean(axis=1)
        tri.inside = tri.inside.copy()
        tri.inside[tri.conflict] = locator.locate(centroids) >= 0
        report.located_fallback = int(tri.conflict.sum())
    tri.kept = tri.inside & tri.good


def alpha_shape_volumes(tri: Triangulation, locator: Locator, axisymmetric: bool, report: RemeshReport) -> None:
    """The alpha shape's volume created (kept, centroid outside the reference) and lost (not kept, inside)."""
    in_reference = locator.locate(tri.points[tri.triangles].mean(axis=1)) >= 0
    volumes = volumes_from_areas(tri.points, tri.triangles, tri.areas, axisymmetric)
    report.volume_created = float(volumes[tri.kept & ~in_reference & tri.good].sum())
    report.volume_lost = float(volumes[~tri.kept & in_reference & tri.good].sum())
