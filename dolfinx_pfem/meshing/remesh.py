"""The geometric PFEM remesh pass (numpy/scipy only, no DOLFINx).

:func:`remesh` takes a :class:`~.particles.ParticleMesh` whose nodes have moved with the material
(its triangles are the *old* connectivity, moved with the nodes) and returns a new one plus a
:class:`RemeshReport`.  The steps (DESIGN §6, paper Sect. 2.1/3.2):

1. **Sinks.**  Triangles in a sink region are removed *before* anything else: with
   ``sink_rule="node"`` (default) every triangle with a vertex in a sink, with ``"centroid"``
   those whose centroid is in one.  The volume leaving is the exact volume of those triangles,
   so ``remaining + removed`` is exactly the volume before.  Nodes no triangle uses any more are
   removed.  The result is the *reference mesh* ``R``: a valid triangulation of the material
   domain ``D``; its oriented boundary ``B`` (material on the left) carries the markers.
2. **Boundary coarsening.**  A boundary edge shorter than ``remove_factor·h`` is collapsed: its
   two nodes are merged into one placed so that the volume of ``D`` is unchanged (area-preserving
   in plane strain, volume-preserving in axisymmetry: the closest such point to the midpoint),
   only if every triangle of ``R`` around it stays positive and the link condition holds; ``R``
   and ``B`` are updated, so the domain is still exactly known.  Corners are kept: a node where
   the marker changes is never moved (a short edge ending at one merges its other end with the
   next node instead), and nodes turning by more than ``corner_angle`` are merged only for edges
   below ``0.7·remove_factor·h`` (no longer resolved; never beyond a 120° turn).
3. **Interior removal.**  Of every mesh edge of ``R`` shorter than ``remove_factor·h`` with an
   interior end, one interior end is removed (the newer particle; shortest edges first, each
   pair once); so is an interior node closer than ``boundary_factor·h`` to the boundary edge
   opposite it.  Boundary nodes are removed only by step 2.
4. **Insertion.**  Boundary edges of ``B`` longer than ``insert_factor·h`` are split into equal
   pieces (the new nodes lie *on* ``B``, so ``D`` does not change); interior nodes are inserted
   at the midpoint of the longest edge (or the centroid) of every new triangle larger than
   ``insert_factor·h``.
5. **Triangulation.**  scipy's Delaunay of all nodes, redone in batch after each round of added points
   (Qhull's incremental ``add_points`` was measured 1.6× slower at 100k nodes with ~20 % new points;
   four far "ghost" nodes keep every real node off the convex hull, so Qhull never fills a dent
   of nearly collinear hull nodes with flat triangles).
   ``boundary="material_surface"`` (default): every edge of ``B`` missing from the triangulation
   is split at its midpoint and the new nodes added (conforming Delaunay, a few rounds); once
   all of ``B`` is present every Delaunay triangle is either inside or outside ``D``, and the
   triangles are classified *exactly* by flood fill (connected components of the triangle
   adjacency with ``B`` cut; a triangle on the left of a ``B`` edge is inside, on the right
   outside).  Only if recovery fails are the triangles of conflicting components located by
   their centroid in ``R`` (:func:`locate`).  The kept set therefore covers ``D`` exactly: the
   volume changes only by the (reported) boundary-coarsening term and by unrecovered edges.
   ``boundary="alpha_shape"``: keep the Delaunay triangles whose circumradius is below
   ``alpha·h``; the volume created (kept triangles outside ``D``) and lost (triangles of ``D``
   not kept) are measured by centroid location in ``R``.
6. **Smoothing.**  Interior nodes of triangles whose Knupp shape metric is below
   ``smooth_quality`` are moved to the mean of their neighbours (Laplacian), in independent sets,
   accepting a move only if every adjacent triangle stays positive and the worst shape of the
   patch improves.  Interior moves do not change the union of the triangles, so no volume.
7. **Merging** (``merge_factor > 0``, material surface only): void triangles across gaps narrower than
   ``merge_factor·h`` between two boundary portions, and small enclosed pockets, join the material
   (:func:`_merge_triangles`; a cascade landing on the bed); a second pass then cleans the slivers, and the
   free surface near the merge moves inward by the merged volume (:func:`_compact_free_surface`, at most
   ``0.05·h`` per node): the gap held air, and the material's volume is kept.
8. **Output.**  Boundary edges and markers (a new boundary edge inherits the marker of the ``B``
   edge it lies on, else ``FREE_SURFACE``), particle ids (old particles keep theirs; new ones get
   fresh ids from ``next_id``, above any id used so far), a map ``source`` from new rows to old
   rows (``-1`` for inserted nodes) and the mask ``moved`` of kept particles whose position the
   remesh changed (boundary coarsening, smoothing).

Sizes: ``h`` is the local target size from ``target_size`` (a number, a :class:`SizeField` or
any callable ``points -> sizes``), measured as the *longest edge* of a triangle, the convention
of :func:`~.particles.element_size` and of the gmsh fields in :mod:`.initial`.

Everything is deterministic (no random numbers, deterministic sorts, Qhull with fixed options,
triangles in a canonical order): the same input gives bit-identical output, so a rank-0 remesh
under MPI equals the serial one.  Loops in Python run only over the few changed items (short
edges, collapse and insertion conflicts), never over the whole mesh.
Volumes are areas in plane strain and ``2π ∫ r dA`` with ``axisymmetric=True``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np
from scipy.sparse import coo_matrix, identity
from scipy.sparse.csgraph import connected_components
from scipy.spatial import Delaunay, cKDTree

from .initial import FREE_SURFACE, SILO_FINE_DISTANCE, SILO_TRANSITION
from .particles import ParticleMesh, element_size, signed_areas
from .quality import quality_report, shape_metric

__all__ = ["SizeField", "HalfPlane", "Box", "below", "RemeshReport", "remesh", "locate",
           "triangle_volumes"]

_SQRT3 = math.sqrt(3.0)


# ============================================================================ size field
@dataclass(frozen=True)
class SizeField:
    """Target element size as a function of position (the convention of :func:`.initial.polygon`).

    ``size`` everywhere, or, with ``fine_size`` and ``fine_near`` (points ``(x, y)`` and/or
    segments ``((x0, y0), (x1, y1))``): ``fine_size`` within ``fine_distance`` of the nearest
    feature, growing linearly to ``size`` over a further ``transition`` (default
    ``10 * fine_size``), ``size`` beyond.  Calling it on ``(N, 2)`` points gives ``(N,)`` sizes.
    """

    size: float
    fine_size: float | None = None
    fine_near: tuple = ()
    fine_distance: float = 0.0
    transition: float | None = None

    def __post_init__(self):
        if not self.size > 0:
            raise ValueError(f"size must be positive, got {self.size}")
        pts, segs = [], []
        for item in self.fine_near or ():
            a = np.asarray(item, dtype=np.float64)
            if a.shape == (2,):
                pts.append(tuple(map(float, a)))
            elif a.shape == (2, 2):
                segs.append((tuple(map(float, a[0])), tuple(map(float, a[1]))))
            else:
                raise ValueError(f"fine_near entries are points or segments, got {item!r}")
        object.__setattr__(self, "fine_near", tuple(pts) + tuple(segs))
        object.__setattr__(self, "_points", np.asarray(pts, dtype=np.float64).reshape(-1, 2))
        object.__setattr__(self, "_segments", np.asarray(segs, dtype=np.float64).reshape(-1, 2, 2))
        if self.fine_size is not None:
            if not 0 < self.fine_size <= self.size:
                raise ValueError(f"fine_size must be in (0, size], got {self.fine_size}")
            if self.transition is None:
                object.__setattr__(self, "transition", 10.0 * float(self.fine_size))
            if self.fine_distance < 0 or self.transition < 0:
                raise ValueError("fine_distance and transition must be >= 0")

    @classmethod
    def uniform(cls, size: float) -> "SizeField":
        return cls(float(size))

    @classmethod
    def silo(cls, outlet_radius: float, size: float, fine_size: float, *,
             fine_distance: float | None = None, transition: float | None = None) -> "SizeField":
        """The field of :func:`.initial.silo_fill` (fine near the outlet edge and the outlet)."""
        ro = float(outlet_radius)
        return cls(float(size), float(fine_size), fine_near=((ro, 0.0), ((0.0, 0.0), (ro, 0.0))),
                   fine_distance=SILO_FINE_DISTANCE * ro if fine_distance is None else fine_distance,
                   transition=SILO_TRANSITION * ro if transition is None else transition)

    def distance(self, points: np.ndarray) -> np.ndarray:
        """Distance from each point to the nearest feature (``inf`` without features)."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        d = np.full(p.shape[0], np.inf)
        for q in self._points:
            d = np.minimum(d, np.hypot(p[:, 0] - q[0], p[:, 1] - q[1]))
        for a, b in self._segments:
            d = np.minimum(d, _point_segment_distance(p, a[None, :], b[None, :]))
        return d

    def __call__(self, points: np.ndarray) -> np.ndarray:
        p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        if self.fine_size is None or not self.fine_near:
            return np.full(p.shape[0], float(self.size))
        d = self.distance(p)
        lo, hi = float(self.fine_size), float(self.size)
        if self.transition > 0:
            s = np.clip((d - self.fine_distance) / self.transition, 0.0, 1.0)
        else:
            s = (d > self.fine_distance).astype(np.float64)
        return lo + s * (hi - lo)


def _size_function(target) -> Callable[[np.ndarray], np.ndarray]:
    if callable(target):
        def h(p):
            p = np.asarray(p, dtype=np.float64).reshape(-1, 2)
            out = np.broadcast_to(np.asarray(target(p), dtype=np.float64), (p.shape[0],)).copy()
            if out.size and not np.all(out > 0):
                raise ValueError("target_size must be positive everywhere")
            return out
        return h
    value = float(target)
    if not value > 0:
        raise ValueError(f"target_size must be positive, got {target}")
    return lambda p: np.full(np.asarray(p).reshape(-1, 2).shape[0], value)


# ============================================================================ sinks
@dataclass(frozen=True)
class HalfPlane:
    """The sink ``{x : (x - point)·normal > 0}`` (``normal`` points into the sink)."""

    point: tuple
    normal: tuple

    def __call__(self, points: np.ndarray) -> np.ndarray:
        p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        q, n = np.asarray(self.point, float), np.asarray(self.normal, float)
        return (p - q) @ n > 0.0


@dataclass(frozen=True)
class Box:
    """The open box ``xmin < x < xmax, ymin < y < ymax`` as a sink (bounds default to ±inf).

    The silo outlet slot is ``Box(xmax=outlet_radius, ymax=0.0)`` (``r < r_o`` and ``z < 0``).
    """

    xmin: float = -np.inf
    xmax: float = np.inf
    ymin: float = -np.inf
    ymax: float = np.inf

    def __call__(self, points: np.ndarray) -> np.ndarray:
        p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        return (p[:, 0] > self.xmin) & (p[:, 0] < self.xmax) & (p[:, 1] > self.ymin) & (p[:, 1] < self.ymax)


def below(level: float, axis: int = 1) -> HalfPlane:
    """The sink ``x[axis] < level`` (default: below the plane ``y = level``)."""
    n = [0.0, 0.0]
    n[axis] = -1.0
    q = [0.0, 0.0]
    q[axis] = float(level)
    return HalfPlane(tuple(q), tuple(n))


# ============================================================================ report
@dataclass
class RemeshReport:
    """What one :func:`remesh` did, with the volume bookkeeping.

    ``volume_before - volume_sink + volume_change == volume_after`` exactly (by definition of
    ``volume_change``, the change made by the remesh itself); ``volume_collapse`` is the part of
    it made by the boundary coarsening (zero up to rounding by construction).  With the alpha
    shape, ``volume_created``/``volume_lost`` are the volumes of the kept triangles outside the
    old domain and of the old domain not covered (centroid classification).  ``volume_merged`` is what merging
    added, ``volume_compacted`` what the free surface near it then gave back (:func:`_compact_free_surface`),
    ``volume_torn`` that of the flat slivers across films too thin to mesh (:func:`_torn_slivers`).
    """

    boundary: str
    axisymmetric: bool
    nodes_before: int = 0
    nodes_after: int = 0
    triangles_before: int = 0
    triangles_after: int = 0
    removed_sink: int = 0
    removed_unused: int = 0
    removed_close: int = 0
    removed_boundary: int = 0
    removed_orphan: int = 0
    inserted_interior: int = 0
    inserted_boundary: int = 0
    inserted_recovery: int = 0
    unrecovered_edges: int = 0
    located_fallback: int = 0
    smoothed: int = 0
    rounds: int = 0
    volume_before: float = 0.0
    volume_after: float = 0.0
    volume_sink: float = 0.0
    volume_change: float = 0.0
    volume_collapse: float = 0.0
    volume_created: float = 0.0
    volume_lost: float = 0.0
    volume_merged: float = 0.0
    volume_compacted: float = 0.0
    compacted_nodes: int = 0
    volume_torn: float = 0.0
    torn_triangles: int = 0
    merged_triangles: int = 0
    inverted_before: int = 0
    quality_before: dict = field(default_factory=dict)
    quality: dict = field(default_factory=dict)
    quality_ok: bool = True
    next_id: int = 0
    source: np.ndarray = field(default_factory=lambda: np.empty(0, np.int64), repr=False)
    moved: np.ndarray = field(default_factory=lambda: np.empty(0, bool), repr=False)
    timings: dict = field(default_factory=dict)

    @property
    def removed(self) -> int:
        return self.removed_sink + self.removed_unused + self.removed_close + self.removed_boundary \
            + self.removed_orphan

    @property
    def inserted(self) -> int:
        return self.inserted_interior + self.inserted_boundary + self.inserted_recovery

    @property
    def relative_volume_change(self) -> float:
        return self.volume_change / self.volume_before if self.volume_before else 0.0

    def as_dict(self) -> dict:
        """The scalar fields (no arrays), for logs and JSON."""
        out = {}
        for k, v in self.__dict__.items():
            if isinstance(v, np.ndarray):
                continue
            out[k] = dict(v) if isinstance(v, dict) else v
        out["removed"], out["inserted"] = self.removed, self.inserted
        out["relative_volume_change"] = self.relative_volume_change
        return out


# ============================================================================ geometry helpers
def triangle_volumes(points: np.ndarray, triangles: np.ndarray, axisymmetric: bool = False) -> np.ndarray:
    """Signed area of each triangle, or ``2π A r_centroid`` (its volume of revolution)."""
    a = signed_areas(points, triangles)
    if not axisymmetric:
        return a
    t = np.asarray(triangles, dtype=np.int64).reshape(-1, 3)
    return 2.0 * np.pi * a * np.asarray(points, float)[t, 0].mean(axis=1)


def _point_segment_distance(p, a, b):
    ab = b - a
    den = np.einsum("ij,ij->i", ab, ab)
    t = np.einsum("ij,ij->i", p - a, ab) / np.where(den > 0, den, 1.0)
    t = np.clip(t, 0.0, 1.0)
    q = a + t[:, None] * ab
    return np.hypot(p[:, 0] - q[:, 0], p[:, 1] - q[:, 1])


def _nearest_segment(p, a, b, k=6, upper=np.inf):
    """Distance from points ``p`` to the nearest of the segments ``a→b`` and its row (the ``k``
    segments with the nearest midpoints are tested, so exact for segments of similar lengths)."""
    if p.shape[0] == 0 or a.shape[0] == 0:
        return np.full(p.shape[0], np.inf), np.zeros(p.shape[0], np.int64)
    k = min(k, a.shape[0])
    tree = cKDTree(0.5 * (a + b))
    _, j = tree.query(p, k=k, distance_upper_bound=upper)
    j = j.reshape(p.shape[0], k)
    valid = j < a.shape[0]
    j = np.where(valid, j, 0)
    d = np.full(p.shape[0], np.inf)
    best = np.zeros(p.shape[0], np.int64)
    for c in range(k):
        dc = np.where(valid[:, c], _point_segment_distance(p, a[j[:, c]], b[j[:, c]]), np.inf)
        better = dc < d
        d[better], best[better] = dc[better], j[better, c]
    return d, best


def _circumradius(points, tris, area=None):
    a, b, c = points[tris[:, 0]], points[tris[:, 1]], points[tris[:, 2]]
    la = np.hypot(*(b - c).T)
    lb = np.hypot(*(c - a).T)
    lc = np.hypot(*(a - b).T)
    area = np.abs(signed_areas(points, tris)) if area is None else np.abs(area)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(area > 0, la * lb * lc / (4.0 * np.where(area > 0, area, 1.0)), np.inf)


def _undirected_keys(e, n):
    e = np.asarray(e, dtype=np.int64).reshape(-1, 2)
    return np.minimum(e[:, 0], e[:, 1]) * n + np.maximum(e[:, 0], e[:, 1])


def _lookup(sorted_keys, values, query, default):
    """``(values[k] where sorted_keys[k] == query else default, hit)``."""
    if sorted_keys.size == 0:
        return np.full(query.shape, default, dtype=np.int64), np.zeros(query.shape, dtype=bool)
    i = np.clip(np.searchsorted(sorted_keys, query), 0, sorted_keys.size - 1)
    hit = sorted_keys[i] == query
    return np.where(hit, values[i], default), hit


def _edge_structure(tris, n):
    """Edges of a triangulation from one sort: ``(boundary, owner, unique)``.

    ``boundary``: the edges used once, oriented as in their triangle (material on the left for
    CCW triangles) and sorted by (first, second) like :func:`~.particles.boundary_edges_of`;
    ``owner``: the slot ``3 t + i`` of each (edge opposite vertex ``i`` of triangle ``t``);
    ``unique``: all undirected edges ``(low, high)``, sorted.
    """
    t = np.asarray(tris, dtype=np.int64).reshape(-1, 3)
    m = t.shape[0]
    if m == 0:
        e = np.empty((0, 2), np.int64)
        return e, np.empty(0, np.int64), e
    u = np.stack([t[:, 1], t[:, 2], t[:, 0]], axis=1).reshape(-1)    # slot 3t+i: opposite vertex i
    v = np.stack([t[:, 2], t[:, 0], t[:, 1]], axis=1).reshape(-1)
    key = np.minimum(u, v) * n + np.maximum(u, v)
    o = np.argsort(key)
    ks = key[o]
    first = np.ones(ks.size, dtype=bool)
    first[1:] = ks[1:] != ks[:-1]
    last = np.ones(ks.size, dtype=bool)
    last[:-1] = ks[1:] != ks[:-1]
    uk = ks[first]
    unique = np.stack([uk // n, uk % n], axis=1)
    owner = o[first & last]
    bnd = np.stack([u[owner], v[owner]], axis=1)
    order = np.argsort(bnd[:, 0] * n + bnd[:, 1])
    return np.ascontiguousarray(bnd[order]), owner[order], unique


def _boundary_edges(tris, n):
    """:func:`~.particles.boundary_edges_of` with 1-D integer keys (same result, faster)."""
    return _edge_structure(tris, n)[0]


def _reorder_like(B, M, B_sorted, n):
    """``(B_sorted, markers)``: the markers of ``(B, M)`` looked up for the (same) edges in the
    order of ``B_sorted``; an edge not found gets ``FREE_SURFACE``."""
    k = B[:, 0] * n + B[:, 1]
    o = np.argsort(k)
    got, _ = _lookup(k[o], M[o], B_sorted[:, 0] * n + B_sorted[:, 1], FREE_SURFACE)
    return B_sorted, got.astype(np.int32)


def _touching_edges(X, E):
    """Mask of the segments ``E`` (rows of ``X``) that cross or touch another segment they share
    no node with (a self-intersecting or self-touching boundary: such edges cannot all be edges
    of one triangulation, so splitting them would never end)."""
    mask = np.zeros(E.shape[0], dtype=bool)
    if E.shape[0] < 2:
        return mask
    a, b = X[E[:, 0]], X[E[:, 1]]
    L = np.hypot(*(b - a).T)
    pairs = cKDTree(0.5 * (a + b)).query_pairs(float(L.max()) * (1.0 + 1e-9), output_type="ndarray")
    if pairs.shape[0] == 0:
        return mask
    i, j = pairs[:, 0], pairs[:, 1]
    share = (E[i, 0] == E[j, 0]) | (E[i, 0] == E[j, 1]) | (E[i, 1] == E[j, 0]) | (E[i, 1] == E[j, 1])
    i, j = i[~share], j[~share]

    def orient(p, q, r):
        return (q[:, 0] - p[:, 0]) * (r[:, 1] - p[:, 1]) - (q[:, 1] - p[:, 1]) * (r[:, 0] - p[:, 0])

    tol = 1e-12 * np.maximum(L[i], L[j]) ** 2
    o1, o2 = orient(a[i], b[i], a[j]), orient(a[i], b[i], b[j])
    o3, o4 = orient(a[j], b[j], a[i]), orient(a[j], b[j], b[i])
    s1 = np.where(np.abs(o1) <= tol, 0, np.sign(o1))
    s2 = np.where(np.abs(o2) <= tol, 0, np.sign(o2))
    s3 = np.where(np.abs(o3) <= tol, 0, np.sign(o3))
    s4 = np.where(np.abs(o4) <= tol, 0, np.sign(o4))
    hit = (s1 * s2 <= 0) & (s3 * s4 <= 0)
    colinear = (s1 == 0) & (s2 == 0)
    if colinear.any():                              # collinear: touch only if the spans overlap
        d = (b[i] - a[i]) / np.maximum(L[i], 1e-300)[:, None]
        t0 = np.einsum("ij,ij->i", a[j] - a[i], d)
        t1 = np.einsum("ij,ij->i", b[j] - a[i], d)
        lo, hi = np.minimum(t0, t1), np.maximum(t0, t1)
        over = (hi >= -1e-12 * L[i]) & (lo <= L[i] * (1 + 1e-12))
        hit = np.where(colinear, over, hit)
    mask[i[hit]] = True
    mask[j[hit]] = True
    return mask


def _vertex_triangles(tris, n):
    """CSR (ptr, tri) of the triangles around each vertex."""
    flat = tris.reshape(-1)
    order = np.argsort(flat, kind="stable")
    ptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(flat, minlength=n), out=ptr[1:])
    return ptr, order // 3


def _orient(points, tris, neighbors=None):
    """Make triangles counter-clockwise (swapping columns 1, 2, and the neighbours with them);
    returns ``(tris, neighbors, areas)`` with the (now non-negative) areas."""
    area = signed_areas(points, tris)
    neg = area < 0
    if neg.any():
        tris = tris.copy()
        tris[neg] = tris[neg][:, [0, 2, 1]]
        area = np.abs(area)
        if neighbors is not None:
            neighbors = neighbors.copy()
            neighbors[neg] = neighbors[neg][:, [0, 2, 1]]
    return tris, neighbors, area


def _canonical_triangles(tris):
    """Rotate each (CCW) triangle so its smallest vertex comes first and sort the rows."""
    if tris.shape[0] == 0:
        return tris
    r = np.argmin(tris, axis=1)
    idx = (r[:, None] + np.arange(3)[None, :]) % 3
    t = np.take_along_axis(tris, idx, axis=1)
    n = int(t.max()) + 1
    if n ** 3 < 2 ** 62:
        order = np.argsort((t[:, 0] * n + t[:, 1]) * n + t[:, 2])     # rows are distinct
    else:  # pragma: no cover - over 1.6 million nodes
        order = np.lexsort((t[:, 2], t[:, 1], t[:, 0]))
    return np.ascontiguousarray(t[order])


# ============================================================================ point location
class _Locator:
    """Point location in a (possibly non-convex) triangulation: a uniform grid of triangle
    bounding boxes, then barycentric tests on the candidates.  Vectorised and exact up to a
    relative tolerance ``tol`` on the barycentric coordinates."""

    def __init__(self, points, triangles):
        self.p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        self.t = np.asarray(triangles, dtype=np.int64).reshape(-1, 3)
        m = self.t.shape[0]
        if m == 0:
            return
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

    def locate(self, q, tol=1e-12, exclude=None):
        """Row of a triangle containing each point (the lowest such row), ``-1`` if none; with
        ``exclude`` (a vertex per point), triangles having that vertex are ignored."""
        q = np.asarray(q, dtype=np.float64).reshape(-1, 2)
        out = np.full(q.shape[0], -1, dtype=np.int64)
        if q.shape[0] == 0 or self.t.shape[0] == 0:
            return out
        ij = np.floor((q - self.origin) / self.cell).astype(np.int64)
        inside = (ij[:, 0] >= 0) & (ij[:, 1] >= 0) & (ij[:, 0] < self.nx) & (ij[:, 1] < self.ny)
        qi = np.nonzero(inside)[0]
        key = ij[qi, 1] * self.nx + ij[qi, 0]
        s, e = self.ptr[key], self.ptr[key + 1]
        cnt = e - s
        qq = np.repeat(qi, cnt)
        pos = np.repeat(s - (np.cumsum(cnt) - cnt), cnt) + np.arange(qq.size)
        tt = self.cell_tri[pos]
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

    Works for non-convex triangulations (no Delaunay assumption); the lowest row wins when a
    point lies on a shared edge.  Useful to carry cell data to a new mesh (old cell containing
    each new centroid).
    """
    return _Locator(points, triangles).locate(queries, tol)


# ============================================================================ step 2: boundary coarsening
def _collapse_position(a, b, c, d, axisymmetric):
    """Where to put the node replacing ``b, c`` on the chain ``a→b→c→d`` so that the region
    between the chain and the chord ``a–d`` keeps its area (or volume of revolution)."""
    e = d - a
    L = math.hypot(e[0], e[1])
    m0 = 0.5 * (b + c)
    if L == 0.0:
        return m0
    n = np.array([e[1], -e[0]]) / L

    def cross(u, v):
        return u[0] * v[1] - u[1] * v[0]

    area_abc = 0.5 * cross(b - a, c - a)
    area_acd = 0.5 * cross(c - a, d - a)
    a0 = 0.5 * cross(m0 - a, e)                 # signed area of (a, m0, d)
    t = (2.0 * (area_abc + area_acd - a0)) / L  # area(a, m0 + t n, d) = a0 + t L / 2
    if axisymmetric:
        target = area_abc * (a[0] + b[0] + c[0]) + area_acd * (a[0] + c[0] + d[0])
        s = a[0] + d[0] + m0[0]
        # (a0 + L t / 2)(s + n_r t) = target
        qa, qb, qc = 0.5 * L * n[0], a0 * n[0] + 0.5 * L * s, a0 * s - target
        if abs(qa) * max(abs(t), 1e-300) ** 2 > 1e-14 * max(abs(qb * t), abs(qc), 1e-300):
            disc = qb * qb - 4.0 * qa * qc
            if disc >= 0.0:
                r = math.sqrt(disc)
                q = -0.5 * (qb + math.copysign(r, qb))
                roots = [q / qa, qc / q] if q != 0.0 else [-qb / (2 * qa)]
                t = min(roots, key=lambda x: abs(x - t))
        elif qb != 0.0:
            t = -qc / qb
    return m0 + t * n


def _boundary_coarsen(P, T, B, M, pid, h_of, remove_factor, corner_angle, axisymmetric):
    """Collapse short boundary edges of the reference mesh (see module doc, step 2).

    Returns ``(P, T, B, M, keep_mask, moved_mask, count)`` in the *old* numbering (``P`` is
    modified in place for the surviving nodes; removed rows are flagged in ``keep_mask``).
    """
    n = P.shape[0]
    keep = np.ones(n, dtype=bool)
    moved = np.zeros(n, dtype=bool)
    E = B.shape[0]
    if E < 5 or T.shape[0] == 0:
        return P, T, B, M, keep, moved, 0
    cout = np.bincount(B[:, 0], minlength=n)
    cin = np.bincount(B[:, 1], minlength=n)
    nxt = np.full(n, -1, dtype=np.int64)
    prv = np.full(n, -1, dtype=np.int64)
    e_out = np.full(n, -1, dtype=np.int64)
    e_in = np.full(n, -1, dtype=np.int64)
    nxt[B[:, 0]], e_out[B[:, 0]] = B[:, 1], np.arange(E)
    prv[B[:, 1]], e_in[B[:, 1]] = B[:, 0], np.arange(E)
    bn = np.nonzero((cout == 1) & (cin == 1))[0]
    fixed = np.ones(n, dtype=bool)              # marker changes, non-manifold nodes: never
    sharp = np.ones(n, dtype=bool)              # turning more than corner_angle
    u, w = P[bn] - P[prv[bn]], P[nxt[bn]] - P[bn]
    turn = np.degrees(np.abs(np.arctan2(u[:, 0] * w[:, 1] - u[:, 1] * w[:, 0],
                                        u[:, 0] * w[:, 0] + u[:, 1] * w[:, 1])))
    fixed[bn] = M[e_in[bn]] != M[e_out[bn]]
    sharp[bn] = turn > corner_angle
    L = np.hypot(*(P[B[:, 1]] - P[B[:, 0]]).T)
    hmid = h_of(0.5 * (P[B[:, 0]] + P[B[:, 1]]))
    short = L < remove_factor * hmid
    if not short.any():
        return P, T, B, M, keep, moved, 0
    spike = np.ones(n, dtype=bool)              # turning more than 120°: never
    spike[bn] = turn > 120.0
    # The pair of nodes merged for a short edge b→c: (b, c) itself, or, when exactly one end is
    # fixed (a corner), the free end and its other neighbour, so that the corner stays and the
    # short edge still disappears.
    b, c = B[:, 0].copy(), B[:, 1].copy()
    fb, fc = fixed[b], fixed[c]
    redirect_fwd = fb & ~fc                     # corner b: merge c with the next node
    redirect_bwd = fc & ~fb                     # corner c: merge the previous node with b
    b[redirect_fwd], c[redirect_fwd] = c[redirect_fwd], nxt[c[redirect_fwd]]
    b[redirect_bwd], c[redirect_bwd] = prv[b[redirect_bwd]], b[redirect_bwd]
    ok = (b >= 0) & (c >= 0)
    b, c = np.where(ok, b, 0), np.where(ok, c, 0)
    # short edges between smooth nodes; edges shorter than 0.7 remove_factor h (no longer
    # resolved by the mesh: slivers that smoothing cannot fix) also at corners of one marker
    cand = short & ok & ~fixed[b] & ~fixed[c] & (
        (~sharp[b] & ~sharp[c]) | ((L < 0.7 * remove_factor * hmid) & ~spike[b] & ~spike[c]))
    if not cand.any():
        return P, T, B, M, keep, moved, 0
    a, d = prv[b], nxt[c]
    cand &= (a >= 0) & (d >= 0) & (a != c) & (d != b) & (a != d)
    cand &= np.where(d >= 0, nxt[np.maximum(d, 0)] != a, False)
    idx = np.nonzero(cand)[0]
    if idx.size == 0:
        return P, T, B, M, keep, moved, 0
    idx = idx[np.argsort(L[idx], kind="stable")]
    ptr, vt = _vertex_triangles(T, n)
    locked = np.zeros(n, dtype=bool)
    replace = np.arange(n)
    count = 0
    for ei in idx:
        bb, cc = int(b[ei]), int(c[ei])
        if locked[bb] or locked[cc]:
            continue
        tb, tc = vt[ptr[bb]:ptr[bb + 1]], vt[ptr[cc]:ptr[cc + 1]]
        both = np.intersect1d(tb, tc)
        if both.size != 1:
            continue
        x = (set(T[both[0]].tolist()) - {bb, cc})
        nb_b = set(T[tb].ravel().tolist()) - {bb}
        nb_c = set(T[tc].ravel().tolist()) - {cc}
        if (nb_b & nb_c) != x:                   # link condition
            continue
        m = _collapse_position(P[a[ei]], P[bb], P[cc], P[d[ei]], axisymmetric)
        if math.hypot(*(m - 0.5 * (P[bb] + P[cc]))) > 0.5 * hmid[ei]:
            continue                             # e.g. a thin tip: the node would shoot out
        star = np.setdiff1d(np.union1d(tb, tc), both)
        tri = T[star]
        coords = P[tri].copy()
        coords[(tri == bb) | (tri == cc)] = m
        if np.any(_shape_of(coords) <= 0.01):    # keep every triangle of R clearly positive
            continue
        s, r = (bb, cc) if pid[bb] <= pid[cc] else (cc, bb)
        P[s] = m
        moved[s] = True
        keep[r] = False
        replace[r] = s
        locked[list(nb_b | nb_c | {bb, cc})] = True
        count += 1
    if count == 0:
        return P, T, B, M, keep, moved, 0
    T = replace[T]
    T = T[(T[:, 0] != T[:, 1]) & (T[:, 1] != T[:, 2]) & (T[:, 2] != T[:, 0])]
    B2 = replace[B]
    ok = B2[:, 0] != B2[:, 1]
    return P, T, B2[ok], M[ok], keep, moved, count


# ============================================================================ step 5: classification
class _DirectedEdges:
    """The directed edges of CCW triangles ``S`` (slot ``3 t + i`` is the edge opposite vertex
    ``i`` of triangle ``t``, which has ``t`` on its left), sorted once for look-ups."""

    def __init__(self, S, n):
        self.n = n
        U = np.stack([S[:, 1], S[:, 2], S[:, 0]], axis=1).reshape(-1)
        V = np.stack([S[:, 2], S[:, 0], S[:, 1]], axis=1).reshape(-1)
        key = U * n + V
        self.order = np.argsort(key)
        self.keys = key[self.order]

    def find(self, u, v):
        """Slot of the directed edge ``u→v`` or ``-1``."""
        q = np.asarray(u, np.int64) * self.n + np.asarray(v, np.int64)
        if self.keys.size == 0:
            return np.full(q.shape, -1, np.int64)
        i = np.clip(np.searchsorted(self.keys, q), 0, self.keys.size - 1)
        return np.where(self.keys[i] == q, self.order[i], -1)


def _classify(S, NB, edges, Bx, good):
    """Inside/outside of the Delaunay triangles ``S`` (CCW, neighbours ``NB``) from the oriented
    boundary edges ``Bx`` (material on the left), by flood fill with ``Bx`` cut; only the
    ``good`` triangles (not flat) seed, as the orientation of a flat one means nothing.

    Returns ``inside (T,) bool``, ``conflict (T,) bool`` (components seeded both ways: only when a
    boundary edge is missing or the reference is invalid) and the number of missing edges."""
    m = S.shape[0]
    fwd = edges.find(Bx[:, 0], Bx[:, 1])         # slot whose triangle is on the left: inside
    rev = edges.find(Bx[:, 1], Bx[:, 0])         # slot whose triangle is on the right: outside
    seed_in = np.zeros(m, dtype=bool)
    seed_out = np.zeros(m, dtype=bool)
    seed_in[fwd[fwd >= 0] // 3] = True
    seed_out[rev[rev >= 0] // 3] = True
    seed_in &= good
    seed_out &= good
    cut = np.zeros(3 * m, dtype=bool)
    cut[fwd[fwd >= 0]] = True
    cut[rev[rev >= 0]] = True
    rows = np.repeat(np.arange(m), 3)
    nb = NB.reshape(-1)
    ok = (nb >= 0) & ~cut
    g = coo_matrix((np.ones(int(ok.sum()), dtype=np.int8), (rows[ok], nb[ok])), shape=(m, m)).tocsr()
    ncomp, lab = connected_components(g, directed=False)
    cin = np.bincount(lab[seed_in], minlength=ncomp) > 0
    cout = np.bincount(lab[seed_out], minlength=ncomp) > 0
    missing = int(np.count_nonzero((fwd < 0) & (rev < 0)))
    return (cin & ~cout)[lab], (cin & cout)[lab], missing


#: Merging: two boundary nodes of one loop are of different portions when at least this many boundary edges
#: apart along it (three consecutive nodes of a concave stretch are 2 apart: a dent, never filled).
MERGE_CHAIN_GAP = 4


def _boundary_neighbourhood(Bx, n):
    """Sparse ``(n, n)`` matrix, nonzero where two nodes are fewer than :data:`MERGE_CHAIN_GAP` edges of the
    oriented boundary ``Bx`` apart (itself included); a node where two loops touch reaches along both."""
    adjacency = coo_matrix((np.ones(Bx.shape[0]), (Bx[:, 0], Bx[:, 1])), shape=(n, n))
    adjacency = (adjacency + adjacency.T + identity(n, format="coo")).tocsr()
    adjacency.data[:] = 1.0
    reach = adjacency
    for _ in range(MERGE_CHAIN_GAP - 2):
        reach = reach @ adjacency
    return reach


def _merge_triangles(Y, S, NB, area, kept, good, real, Bx, h_of, merge_factor, insert_factor, obstacles):
    """The void triangles that join the material where two boundary portions meet (DESIGN §6: falling material
    landing on the bed, closing a slit or a crater), as a mask over ``S``.

    A void triangle (real, not flat, not kept) is merged when (1) it spans a gap narrower than
    ``merge_factor * h`` (its smallest altitude), is no larger than a mesh element (longest edge below
    ``insert_factor * h``) and two of its vertices are of different boundary portions (:data:`MERGE_CHAIN_GAP`),
    or (2) it belongs to a void pocket enclosed by material (its void component touches no ghost triangle)
    of area below ``(merge_factor * h)**2``; in both cases only if no centroid or edge midpoint lies inside
    an obstacle.  Merged volume is material created: the caller reports it."""
    m = S.shape[0]
    void = real & good & ~kept
    merged = np.zeros(m, dtype=bool)
    if not void.any():
        return merged
    reach = _boundary_neighbourhood(Bx, Y.shape[0])
    V = S[void]
    cen = Y[V].mean(axis=1)
    h = h_of(cen)
    longest = np.sqrt(((Y[V[:, [1, 2, 0]]] - Y[V]) ** 2).sum(axis=2)).max(axis=1)
    far = np.zeros(V.shape[0], dtype=bool)
    for i, j in ((0, 1), (1, 2), (2, 0)):
        far |= np.asarray(reach[V[:, i], V[:, j]]).ravel() == 0
    width = 2.0 * area[void] / longest
    bridge = far & (width < merge_factor * h) & (longest < insert_factor * h)
    merged[np.nonzero(void)[0][bridge]] = True
    # enclosed pockets: components of the remaining non-kept real triangles (flat ones included, so a pocket
    # that reaches the outside through a flat triangle is open) that touch no ghost triangle
    rest = real & ~kept & ~merged
    rows = np.repeat(np.arange(m), 3)
    nb = NB.reshape(-1)
    link = rest[rows] & (nb >= 0) & rest[np.maximum(nb, 0)]
    g = coo_matrix((np.ones(int(link.sum()), dtype=np.int8), (rows[link], nb[link])), shape=(m, m)).tocsr()
    ncomp, lab = connected_components(g, directed=False)
    opens = rest[rows] & ((nb < 0) | ~real[np.maximum(nb, 0)])
    open_comp = np.bincount(lab[rows[opens]], minlength=ncomp) > 0
    flat_comp = np.bincount(lab[rest & ~good], minlength=ncomp) > 0
    comp_area = np.bincount(lab[rest], weights=area[rest], minlength=ncomp)
    comp_h = np.zeros(ncomp)
    np.maximum.at(comp_h, lab[rest], h_of(Y[S[rest]].mean(axis=1)))
    small = ~open_comp & ~flat_comp & (comp_area < (merge_factor * comp_h) ** 2)
    merged |= rest & small[lab]
    if obstacles and merged.any():
        idx = np.nonzero(merged)[0]
        T3 = Y[S[idx]]
        probes = np.concatenate([T3.mean(axis=1), 0.5 * (T3 + T3[:, [1, 2, 0]]).reshape(-1, 2)])
        blocked = np.zeros(probes.shape[0], dtype=bool)
        for inside_obstacle in obstacles:
            blocked |= np.asarray(inside_obstacle(probes), dtype=bool).reshape(-1)
        k = idx.size
        hit = blocked[:k] | blocked[k:].reshape(k, 3).any(axis=1)
        merged[idx[hit]] = False
    return _without_new_pinches(S, kept, merged, Y.shape[0])


def pinch_vertices(tris, n):
    """Vertices where the triangles meet at a point only (more than two boundary edges): DOLFINx's parallel mesh
    duplicates such a vertex when its two fans fall on different ranks (its shared vertices come from shared
    facets), and the gathered state no longer matches the particles."""
    if tris.shape[0] == 0:
        return np.zeros(n, dtype=bool)
    return np.bincount(_boundary_edges(tris, n).reshape(-1), minlength=n) > 2


def _without_new_pinches(S, kept, change, n, drop: bool = False, rounds: int = 6):
    """`change` (triangles to add to `kept`, or with `drop` to take from it) without those that would touch a
    vertex where the result meets at a point only and kept alone did not (two portions joined, or left, at a
    single vertex)."""
    before = pinch_vertices(S[kept], n)
    for _ in range(rounds):
        if not change.any():
            break
        new = pinch_vertices(S[kept & ~change if drop else kept | change], n) & ~before
        touching = change & new[S].any(axis=1)
        if not touching.any():
            break
        change = change & ~touching
    return change


#: Largest inward move of a free-surface node by :func:`_compact_free_surface`, in local sizes ``h``.
COMPACTION_MAX_MOVE = 0.05
#: Radius, in local sizes ``h``, around the merged triangles within which the free surface compensates a merge
#: (doubled until the nodes there can take the volume at :data:`COMPACTION_MAX_MOVE`).
COMPACTION_RADIUS = 4.0


def _compact_free_surface(X, K, volume, near, h_of, obstacles, axisymmetric):
    """Move free-surface nodes inward so that the triangles lose ``volume`` (m², or m³ in axisymmetry): the air a
    merge closed is squeezed out of the landed material instead of becoming material.

    The nodes moved are the boundary nodes with two boundary edges (no pinch) whose outward probe at ``0.5·h``
    is in no obstacle (not at a tool), within :data:`COMPACTION_RADIUS`·h of a point of ``near`` (the merged
    triangles' centroids; the radius doubles until their capacity suffices); each moves by the same fraction
    of its local ``h`` (at most :data:`COMPACTION_MAX_MOVE`) along its inward vertex normal.  The fraction is
    found by secant iterations on the exact volume of the triangles around them; a node whose triangles would
    lose more than half their area is left out.  Returns ``(X, moved_nodes, volume_removed)``."""
    n = X.shape[0]
    none = (X, np.zeros(0, dtype=np.int64), 0.0)
    if volume <= 0.0 or K.shape[0] == 0 or near.shape[0] == 0:
        return none
    edges = _boundary_edges(K, n)
    degree = np.bincount(edges.reshape(-1), minlength=n)
    tangent = X[edges[:, 1]] - X[edges[:, 0]]
    inward_edge = np.stack([-tangent[:, 1], tangent[:, 0]], axis=1)      # material on the left: left normal
    normal = np.zeros((n, 2))
    np.add.at(normal, edges[:, 0], inward_edge)
    np.add.at(normal, edges[:, 1], inward_edge)
    length = np.hypot(*normal.T)
    candidates = np.nonzero((degree == 2) & (length > 0.0))[0]
    normal[candidates] /= length[candidates, None]
    h = h_of(X[candidates])
    if obstacles and candidates.size:
        probes = X[candidates] - 0.5 * h[:, None] * normal[candidates]
        blocked = np.zeros(candidates.size, dtype=bool)
        for inside_obstacle in obstacles:
            blocked |= np.asarray(inside_obstacle(probes), dtype=bool).reshape(-1)
        candidates, h = candidates[~blocked], h[~blocked]
    if candidates.size == 0:
        return none
    distance = cKDTree(near).query(X[candidates])[0]
    half_edges = np.zeros(n)
    edge_length = np.hypot(*tangent.T)
    np.add.at(half_edges, edges[:, 0], 0.5 * edge_length)
    np.add.at(half_edges, edges[:, 1], 0.5 * edge_length)
    weight = 2.0 * np.pi * X[:, 0] if axisymmetric else np.ones(n)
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
        touched = np.isin(K, nodes).any(axis=1)
        T = K[touched]
        before = triangle_volumes(X, T, axisymmetric)

        def lost(fraction):
            Y = X.copy()
            Y[nodes] += fraction * step[:, None] * normal[nodes]
            return float(before.sum() - triangle_volumes(Y, T, axisymmetric).sum()), Y

        previous, previous_removed = 0.0, 0.0
        fraction = min(COMPACTION_MAX_MOVE, volume / float((step * half_edges[nodes] * weight[nodes]).sum()))
        removed, Y = lost(fraction)
        for _ in range(8):                      # secant on a quadratic (cubic in axisymmetry) in the fraction
            if abs(removed - volume) <= 1e-12 * volume or removed == previous_removed:
                break
            previous, previous_removed, fraction = fraction, removed, min(
                COMPACTION_MAX_MOVE, fraction + (volume - removed) * (fraction - previous) / (removed - previous_removed))
            removed, Y = lost(fraction)
        shrunk = triangle_volumes(Y, T, axisymmetric) < 0.5 * before
        if not shrunk.any():
            return Y, nodes, removed
        nodes_keep = ~np.isin(nodes, T[shrunk])
        nodes, step = nodes[nodes_keep], step[nodes_keep]
        if nodes.size == 0:
            return none
    return none


# ============================================================================ smoothing
#: A kept triangle whose three vertices are boundary nodes and whose shape is below this is a film of material
#: thinner than the mesh resolves (a layer left on a lifter, a filament): it tears (:func:`_torn_slivers`).
TEAR_SHAPE = 0.02


def _torn_slivers(Y, S, kept, Bx):
    """Mask over ``S`` of the kept triangles to drop: shape below :data:`TEAR_SHAPE` with all three vertices on the
    reference boundary ``Bx`` (across a film one element thick, or an ear of a folded boundary), never so that
    two portions then meet at a single vertex.  Their volume leaves the material (reported)."""
    on_boundary = np.zeros(Y.shape[0], dtype=bool)
    on_boundary[Bx.reshape(-1)] = True
    candidate = kept & on_boundary[S].all(axis=1)
    torn = np.zeros(S.shape[0], dtype=bool)
    if not candidate.any():
        return torn
    idx = np.nonzero(candidate)[0]
    torn[idx[np.abs(_shape_of(Y[S[idx]])) < TEAR_SHAPE]] = True
    return _without_new_pinches(S, kept, torn, Y.shape[0], drop=True)


def _shape_of(coords):
    """Knupp shape of triangles given as ``(K, 3, 2)`` coordinates."""
    a, b, c = coords[:, 0], coords[:, 1], coords[:, 2]
    s = ((b - a) ** 2).sum(1) + ((c - b) ** 2).sum(1) + ((a - c) ** 2).sum(1)
    area = 0.5 * ((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(s > 0, 4.0 * _SQRT3 * area / np.where(s > 0, s, 1.0), 0.0)


def _smooth(X, K, fixed, threshold, iterations):
    """Laplacian smoothing of the free nodes of poor triangles (independent sets, guarded)."""
    n, m = X.shape[0], K.shape[0]
    moved = np.zeros(n, dtype=bool)
    if m == 0 or iterations <= 0:
        return X, moved, 0
    q = shape_metric(X, K)
    if not (q < threshold).any():
        return X, moved, 0
    # neighbour sums from the triangles: around a free (interior) node every neighbour is in
    # exactly two of its triangles and there are as many triangles as neighbours
    ntri = np.bincount(K.reshape(-1), minlength=n).astype(np.float64)
    inc_v = K.reshape(-1)
    inc_t = np.repeat(np.arange(m), 3)
    inc_c = np.tile(np.arange(3), m)
    nmoves = 0
    for _ in range(iterations):
        poor = q < threshold
        if not poor.any():
            break
        cand = np.zeros(n, dtype=bool)
        cand[K[poor].reshape(-1)] = True
        cand &= ~fixed
        if not cand.any():
            break
        sel = cand[inc_v]
        v, t, c = inc_v[sel], inc_t[sel], inc_c[sel]
        others = X[K[t]].sum(axis=1) - X[v]              # the two other vertices of each triangle
        with np.errstate(divide="ignore", invalid="ignore"):
            target = np.stack([np.bincount(v, others[:, 0], n), np.bincount(v, others[:, 1], n)],
                              axis=1) / (2.0 * ntri[:, None])
        worst_old = np.full(n, np.inf)
        np.minimum.at(worst_old, v, q[t])
        best_pos = X.copy()
        best_worst = worst_old.copy()
        for step in (1.0, 0.5):
            trial = X + step * (target - X)
            coords = X[K[t]]
            coords[np.arange(v.size), c] = trial[v]
            qn = _shape_of(coords)
            worst = np.full(n, np.inf)
            np.minimum.at(worst, v, qn)
            better = cand & (worst > best_worst + 1e-9) & (worst > 0.0)
            best_pos[better] = trial[better]
            best_worst[better] = worst[better]
        ok = cand & (best_worst > worst_old)
        if not ok.any():
            break
        # independent set: in each triangle only the node with the worst old patch may move
        okv = np.nonzero(ok)[0]
        pri = np.full(n, -1, dtype=np.int64)
        order = np.lexsort((okv, -worst_old[okv]))      # best priority = worst patch (last)
        pri[okv[order]] = np.arange(okv.size)
        tmax = pri[K].max(axis=1)
        lose = np.zeros(n, dtype=bool)
        sel2 = ok[inc_v]
        lose_idx = inc_v[sel2][tmax[inc_t[sel2]] != pri[inc_v[sel2]]]
        lose[lose_idx] = True
        win = ok & ~lose
        X = X.copy()
        X[win] = best_pos[win]
        moved |= win
        nmoves += int(win.sum())
        touched = np.unique(inc_t[win[inc_v]])
        q[touched] = shape_metric(X, K[touched])
    return X, moved, nmoves


# ============================================================================ insertion
def _insertion_candidates(X, S, kept, Bx, h_of, insert_factor, remove_factor, esize=None):
    """New interior nodes for the kept triangles larger than ``insert_factor * h``: the midpoint of
    the longest edge (the centroid if that edge is on the material boundary ``Bx``), dropping
    candidates closer than ``remove_factor * h`` to a node or to a better candidate."""
    K = S[kept]
    if K.shape[0] == 0:
        return None
    sz = element_size(X, K) if esize is None else esize[kept]
    cen = X[K].mean(axis=1)
    ratio = sz / h_of(cen)
    big = np.nonzero(ratio > insert_factor)[0]
    if big.size == 0:
        return None
    n = X.shape[0]
    tb = K[big]
    c = X[tb]
    l = np.stack([np.hypot(*(c[:, 1] - c[:, 0]).T), np.hypot(*(c[:, 2] - c[:, 1]).T),
                  np.hypot(*(c[:, 0] - c[:, 2]).T)], axis=1)
    j = np.argmax(l, axis=1)
    u, v = tb[np.arange(big.size), j], tb[np.arange(big.size), (j + 1) % 3]
    key = np.minimum(u, v) * n + np.maximum(u, v)
    on_b = np.isin(key, _undirected_keys(Bx, n)) if Bx is not None else np.zeros(big.size, bool)
    cand = np.where(on_b[:, None], cen[big], 0.5 * (X[u] + X[v]))
    key = np.where(on_b, -1 - np.arange(big.size), key)     # centroids are unique per triangle
    _, first = np.unique(key, return_index=True)
    first = np.sort(first)
    cand, pr = cand[first], ratio[big][first]
    order = np.lexsort((np.arange(pr.size), -pr))           # largest triangles first
    cand, hc = cand[order], h_of(cand[order])
    dmin, _ = cKDTree(X).query(cand)
    ok = dmin >= remove_factor * hc
    cand, hc = cand[ok], hc[ok]
    if cand.shape[0] == 0:
        return None
    pairs = cKDTree(cand).query_pairs(remove_factor * float(hc.max()), output_type="ndarray")
    if pairs.shape[0]:
        d = np.hypot(*(cand[pairs[:, 0]] - cand[pairs[:, 1]]).T)
        pairs = pairs[d < remove_factor * np.minimum(hc[pairs[:, 0]], hc[pairs[:, 1]])]
    if pairs.shape[0]:
        pairs = np.sort(pairs, axis=1)
        pairs = pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]
        drop = np.zeros(cand.shape[0], dtype=bool)
        for a, b in pairs:          # a < b: a has priority; only the few conflicting pairs loop
            if not drop[a]:
                drop[b] = True
        cand = cand[~drop]
    return cand if cand.shape[0] else None


# ============================================================================ the remesh
def remesh(particles: ParticleMesh, target_size, *, sinks: Sequence[Callable] | Callable = (),
           boundary: str = "material_surface", alpha: float = 1.4, min_quality: float = 0.3,
           smoothing: bool = True, axisymmetric: bool = False, next_id: int | None = None,
           sink_rule: str = "node", sink_marker: int = FREE_SURFACE,
           remove_factor: float = 0.5, boundary_factor: float = 0.25, insert_factor: float = 1.5,
           corner_angle: float = 30.0, smooth_quality: float = 0.7, smoothing_iterations: int = 6,
           max_rounds: int = 12, merge_factor: float = 0.0, compact: bool = True,
           obstacles: Sequence[Callable] = ()) -> tuple[ParticleMesh, RemeshReport]:
    """One PFEM remesh of ``particles`` (moved nodes, old connectivity); see the module doc.

    Args:
        particles: the current particles and their (moved) triangulation.  The material-surface
            method takes the domain from the oriented boundary of the triangles, so inverted
            triangles inside a non-self-intersecting boundary are tolerated (reported as
            ``inverted_before``); a self-intersecting boundary is not.
        target_size: a number, a :class:`SizeField` or a callable ``(N, 2) points -> (N,) sizes``.
        sinks: predicates ``(N, 2) points -> (N,) bool`` (e.g. :class:`HalfPlane`, :class:`Box`,
            :func:`below`); material in them leaves the domain.
        boundary: ``"material_surface"`` (default) or ``"alpha_shape"``.
        alpha: alpha-shape factor: keep triangles with circumradius ``< alpha * h``.
        min_quality: shape-metric threshold reported as ``quality_ok`` (the remesh trigger).
        smoothing: Laplacian smoothing of poor patches (shape below ``smooth_quality``).
        axisymmetric: volumes are ``2π ∫ r dA`` (coordinates ``(r, z)``).
        next_id: first particle id for new particles (default: max id + 1); the report's
            ``next_id`` is the value to pass next time.
        sink_rule: ``"node"`` (triangles with a vertex in a sink leave) or ``"centroid"``.
        sink_marker: marker of boundary edges exposed by the sink removal.
        remove_factor, boundary_factor, insert_factor: node removal below ``remove_factor * h``
            (node–node) and ``boundary_factor * h`` (interior node – boundary edge); insertion
            above ``insert_factor * h`` (triangle longest edge, boundary edge length).
        corner_angle: boundary nodes turning more than this (degrees) are corners: removed only
            when one of their edges is shorter than ``0.7 * remove_factor * h`` (and never at a
            marker change or a turn above 120°).
        smooth_quality: triangles with a shape metric below ``max(smooth_quality, min_quality)``
            have their free nodes smoothed, for at most ``smoothing_iterations`` sweeps.
        max_rounds: Delaunay rounds (boundary recovery and up to 3 insertion rounds).
        merge_factor: material-surface merging (0: off): a void triangle of element size joins the material
            when it spans a gap narrower than ``merge_factor * h`` between two boundary portions (vertices at
            least :data:`MERGE_CHAIN_GAP` boundary edges apart, or on different loops), and so do enclosed void
            pockets of area below ``(merge_factor * h)**2``; see :func:`_merge_triangles`.
        compact: after a merge, move the free surface near it inward by the merged volume
            (:func:`_compact_free_surface`): a merge closes air, not creates material.
        obstacles: predicates ``(N, 2) points -> (N,) bool``, true inside rigid bodies (tools at the remesh
            time): no merged triangle has its centroid or an edge midpoint there.

    Returns:
        ``(ParticleMesh, RemeshReport)``.
    """
    if boundary not in ("material_surface", "alpha_shape"):
        raise ValueError(f"boundary must be 'material_surface' or 'alpha_shape', got {boundary!r}")
    if sink_rule not in ("node", "centroid"):
        raise ValueError(f"sink_rule must be 'node' or 'centroid', got {sink_rule!r}")
    if callable(sinks):
        sinks = (sinks,)
    h_of = _size_function(target_size)
    clock = time.perf_counter
    tim = {}
    t0 = clock()

    P = particles.points.copy()
    T = particles.triangles.copy()
    pid = particles.particle_id.copy()
    n0 = P.shape[0]
    rep = RemeshReport(boundary=boundary, axisymmetric=bool(axisymmetric), nodes_before=n0,
                       triangles_before=T.shape[0])
    nid = int(pid.max()) + 1 if n0 else 0
    if next_id is not None:
        nid = max(nid, int(next_id))
    vols = triangle_volumes(P, T, axisymmetric)
    rep.volume_before = float(vols.sum())
    rep.quality_before = quality_report(P, T)
    rep.inverted_before = int(rep.quality_before["inverted"])

    # old boundary markers, by undirected edge key in the old numbering
    ob, om = particles.boundary_edges, particles.boundary_markers
    okeys = _undirected_keys(ob, max(n0, 1))
    oo = np.argsort(okeys, kind="stable")
    okeys, om = okeys[oo], om[oo]

    # ---------------------------------------------------------------- 1. sinks
    if sinks and T.shape[0]:
        if sink_rule == "node":
            insink = np.zeros(n0, dtype=bool)
            for s in sinks:
                insink |= np.asarray(s(P), dtype=bool).reshape(-1)
            drop = insink[T].any(axis=1)
        else:
            C = P[T].mean(axis=1)
            drop = np.zeros(T.shape[0], dtype=bool)
            for s in sinks:
                drop |= np.asarray(s(C), dtype=bool).reshape(-1)
        rep.volume_sink = float(vols[drop].sum())
        vols = vols[~drop]
        used_before = np.zeros(n0, dtype=bool)
        used_before[T.reshape(-1)] = True
        T = T[~drop]
    else:
        used_before = np.zeros(n0, dtype=bool)
        used_before[T.reshape(-1)] = True
    used = np.zeros(n0, dtype=bool)
    used[T.reshape(-1)] = True
    rep.removed_unused = int(n0 - used_before.sum())
    rep.removed_sink = int(used_before.sum() - used.sum())
    src = np.nonzero(used)[0]
    renum = np.full(n0, -1, dtype=np.int64)
    renum[src] = np.arange(src.size)
    P, pid, T = P[src], pid[src], renum[T]
    n = P.shape[0]
    B, B_owner, R_edges = _edge_structure(T, n)
    if B.shape[0]:
        M, _ = _lookup(okeys, om, _undirected_keys(src[B], max(n0, 1)), sink_marker)
        M = M.astype(np.int32)
    else:
        M = np.empty(0, np.int32)
    tim["sink"] = clock() - t0

    if T.shape[0] == 0:                                # nothing left (or nothing given)
        rep.next_id = nid
        rep.volume_change = rep.volume_after - rep.volume_before + rep.volume_sink
        rep.quality = quality_report(P[:0], T)
        tim["total"] = clock() - t0
        rep.timings = tim
        return ParticleMesh.empty(), rep

    # ---------------------------------------------------------------- 2. boundary coarsening
    t1 = clock()
    P, T, B, M, keep, moved, ncol = _boundary_coarsen(P, T, B, M, pid, h_of, remove_factor,
                                                       corner_angle, axisymmetric)
    rep.removed_boundary = ncol
    if ncol:
        rep.volume_collapse = float(triangle_volumes(P, T, axisymmetric).sum()) - float(vols.sum())
    seg_a, seg_b, seg_m = P[B[:, 0]].copy(), P[B[:, 1]].copy(), M.copy()
    tim["coarsen"] = clock() - t1

    # ---------------------------------------------------------------- 3. interior removal
    t1 = clock()
    isb = np.zeros(n, dtype=bool)
    isb[B.reshape(-1)] = True
    alive = keep.copy()
    if T.shape[0]:
        # (a) the interior vertex opposite a boundary edge, closer than boundary_factor h to it
        if ncol:                                # the coarsening changed R
            B_sorted, B_owner, R_edges = _edge_structure(T, n)
            B, M = _reorder_like(B, M, B_sorted, n)
        opp = T[B_owner // 3, B_owner % 3]
        dseg = _point_segment_distance(P[opp], P[B[:, 0]], P[B[:, 1]])
        near = ~isb[opp]
        near[near] = dseg[near] < boundary_factor * h_of(P[opp[near]])
        gone = np.unique(opp[near])
        alive[gone] = False
        rep.removed_close += int(gone.size)
        # (b) mesh edges shorter than remove_factor h with an interior end: remove one end (the
        # interior one, else the newer particle); shortest edges first, each pair once
        E = R_edges
        L = np.hypot(*(P[E[:, 1]] - P[E[:, 0]]).T)
        short = (L < remove_factor * h_of(0.5 * (P[E[:, 0]] + P[E[:, 1]]))) & ~(isb[E[:, 0]] & isb[E[:, 1]])
        idx = np.nonzero(short)[0]
        if idx.size:
            idx = idx[np.argsort(L[idx], kind="stable")]
            for a_, b_ in E[idx].tolist():
                if not (alive[a_] and alive[b_]):
                    continue
                if isb[a_]:
                    victim = b_
                elif isb[b_]:
                    victim = a_
                else:
                    victim = a_ if pid[a_] > pid[b_] else b_
                alive[victim] = False
                rep.removed_close += 1
    tim["removal"] = clock() - t1

    # ---------------------------------------------------------------- 4a. boundary splitting
    t1 = clock()
    rows = np.nonzero(alive)[0]                      # kept rows of P, in order
    xmap = np.full(n, -1, dtype=np.int64)
    xmap[rows] = np.arange(rows.size)
    Xb = P[rows]
    Bx = xmap[B]
    Lb = np.hypot(*(Xb[Bx[:, 1]] - Xb[Bx[:, 0]]).T)
    hb = h_of(0.5 * (Xb[Bx[:, 0]] + Xb[Bx[:, 1]]))
    split = Lb > insert_factor * hb
    new_pts = [np.empty((0, 2))]
    if split.any():
        k = np.maximum(2, np.rint(Lb[split] / hb[split]).astype(np.int64))
        e = Bx[split]
        ne = e.shape[0]
        rep_e = np.repeat(np.arange(ne), k - 1)
        j = np.arange(rep_e.size) - np.repeat(np.cumsum(k - 1) - (k - 1), k - 1) + 1
        frac = (j / k[rep_e])[:, None]
        pa, pb = Xb[e[rep_e, 0]], Xb[e[rep_e, 1]]
        pts = pa + frac * (pb - pa)
        ids = Xb.shape[0] + np.arange(pts.shape[0])
        # each split edge (a, b) becomes the chain a -> new_1 -> ... -> new_{k-1} -> b
        first = np.cumsum(k - 1) - (k - 1)
        start = np.roll(ids, 1)
        start[first] = e[:, 0]
        newB = np.concatenate([np.stack([start, ids], axis=1),
                               np.stack([ids[first + k - 2], e[:, 1]], axis=1)])
        newM = np.concatenate([M[split][rep_e], M[split]])
        Bx = np.concatenate([Bx[~split], newB])
        M = np.concatenate([M[~split], newM])
        new_pts.append(pts)
        rep.inserted_boundary = int(pts.shape[0])
    X = np.concatenate([Xb] + new_pts)
    tim["insertion"] = clock() - t1

    # ---------------------------------------------------------------- 5. triangulation
    t1 = clock()
    loc = None

    def locator():
        nonlocal loc
        if loc is None:
            loc = _Locator(P, T)
        return loc

    # Four ghost nodes (rows 0-3) on a box twice the size of the domain keep every real node off
    # the convex hull: Qhull then never has to fill a dent of (nearly) collinear hull nodes with
    # flat triangles, and every real triangle comes out counter-clockwise.
    lo, hi = X.min(axis=0), X.max(axis=0)
    ext = float(max((hi - lo).max(), 1e-300))
    ghosts = 0.5 * (lo + hi) + 2.0 * ext * np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])
    NG = ghosts.shape[0]
    Bx = Bx + NG
    tri = Delaunay(np.concatenate([ghosts, X]))
    # boundary edges that cross/touch another one, or end at a node that has penetrated another
    # part of the material (strictly inside a triangle of R not its own), are not recovered:
    # splitting them would never end.  Their triangles are classified by centroid location.
    hopeless = None
    if boundary == "material_surface":
        hopeless = _touching_edges(tri.points, Bx)
        if hopeless.any():                      # only then can a node be inside another part
            bn_r = np.unique(B.reshape(-1))
            inner = locator().locate(P[bn_r], tol=-1e-9, exclude=bn_r) >= 0
        if hopeless.any() and inner.any():
            pen = np.zeros(n, dtype=bool)
            pen[bn_r[inner]] = True
            pen_x = np.zeros(tri.points.shape[0], dtype=bool)
            pen_x[NG + xmap[np.nonzero(pen)[0]]] = True
            hopeless |= pen_x[Bx].any(axis=1)
    recovery_budget = max(64, Bx.shape[0])          # splits per remesh, against pathologies
    rounds = 1
    t_tri = clock() - t1
    t_cls = 0.0
    t_ins = 0.0
    inside = conflict = None
    insert_rounds = 0
    while True:
        tc0 = clock()
        Y = tri.points
        ny = Y.shape[0]
        S, NB, area = _orient(Y, tri.simplices.astype(np.int64), tri.neighbors.astype(np.int64))
        real = (S >= NG).all(axis=1)
        esize = element_size(Y, S)
        good = real & (area > 1e-10 * esize ** 2)       # not flat, not a ghost's
        added = None
        if boundary == "material_surface":
            edges_s = _DirectedEdges(S, ny)
            present = (edges_s.find(Bx[:, 0], Bx[:, 1]) >= 0) | (edges_s.find(Bx[:, 1], Bx[:, 0]) >= 0)
            isvert = np.zeros(ny, dtype=bool)
            isvert[S.reshape(-1)] = True            # Qhull leaves out exact duplicates
            e = Bx
            lm = np.hypot(*(Y[e[:, 1]] - Y[e[:, 0]]).T)
            splittable = ~present & ~hopeless & isvert[e[:, 0]] & isvert[e[:, 1]] \
                & (lm > 0.05 * remove_factor * h_of(0.5 * (Y[e[:, 0]] + Y[e[:, 1]])))
            missing = np.nonzero(splittable)[0]
            if missing.size and rounds < max_rounds and rep.inserted_recovery < recovery_budget:
                e = Bx[missing]
                mid = 0.5 * (Y[e[:, 0]] + Y[e[:, 1]])
                ids = ny + np.arange(missing.size)
                Bx = np.concatenate([np.delete(Bx, missing, axis=0),
                                     np.stack([e[:, 0], ids], 1), np.stack([ids, e[:, 1]], 1)])
                M = np.concatenate([np.delete(M, missing), M[missing], M[missing]])
                hopeless = np.concatenate([np.delete(hopeless, missing), np.zeros(2 * missing.size, bool)])
                rep.inserted_recovery += int(missing.size)
                added = mid
            else:
                inside, conflict, rep.unrecovered_edges = _classify(S, NB, edges_s, Bx, good)
                kept = inside & good
        else:
            cr = _circumradius(Y, S, area)
            cen = Y[S].mean(axis=1)
            kept = good & (cr < alpha * h_of(cen))
        t_cls += clock() - tc0
        if added is None and insert_rounds < 3 and rounds < max_rounds:
            ti0 = clock()
            added = _insertion_candidates(Y, S, kept, Bx if boundary == "material_surface" else None,
                                          h_of, insert_factor, remove_factor, esize)
            if added is not None:
                insert_rounds += 1
                rep.inserted_interior += int(added.shape[0])
            t_ins += clock() - ti0
        if added is None:
            break
        tt0 = clock()
        tri = Delaunay(np.concatenate([tri.points, added]))
        rounds += 1
        t_tri += clock() - tt0
    # (points Qhull leaves out, e.g. exact duplicates, are in no triangle: dropped as orphans)
    rep.rounds = rounds

    tc0 = clock()
    if boundary == "material_surface":
        if conflict.any():
            cen = Y[S[conflict]].mean(axis=1)
            inside = inside.copy()
            inside[conflict] = locator().locate(cen) >= 0
            rep.located_fallback = int(conflict.sum())
        kept = inside & good
        if merge_factor > 0.0:
            merged = _merge_triangles(Y, S, NB, area, kept, good, (S >= NG).all(axis=1), Bx, h_of,
                                      merge_factor, insert_factor, obstacles)
            vm = area[merged] if not axisymmetric else 2.0 * np.pi * area[merged] * Y[S[merged], 0].mean(axis=1)
            rep.volume_merged = float(vm.sum())
            rep.merged_triangles = int(merged.sum())
            merged_at = Y[S[merged]].mean(axis=1)
            kept = kept | merged
        torn = _torn_slivers(Y, S, kept, Bx)
        if torn.any():
            vt = area[torn] if not axisymmetric else 2.0 * np.pi * area[torn] * Y[S[torn], 0].mean(axis=1)
            rep.volume_torn = float(vt.sum())
            rep.torn_triangles = int(torn.sum())
            kept = kept & ~torn
    else:
        cen = Y[S].mean(axis=1)
        in_old = locator().locate(cen) >= 0
        vt = area if not axisymmetric else 2.0 * np.pi * area * Y[S, 0].mean(axis=1)
        rep.volume_created = float(vt[kept & ~in_old & good].sum())
        rep.volume_lost = float(vt[~kept & in_old & good].sum())
    K = S[kept] - NG
    X = Y[NG:]
    Bx = Bx - NG
    t_cls += clock() - tc0
    tim["triangulation"] = t_tri
    tim["classification"] = t_cls
    tim["insertion"] += t_ins

    # ---------------------------------------------------------------- node bookkeeping
    nx_ = X.shape[0]
    nkept_old = rows.size
    source = np.full(nx_, -1, dtype=np.int64)
    source[:nkept_old] = src[rows]
    new_pid = np.full(nx_, -1, dtype=np.int64)
    new_pid[:nkept_old] = pid[rows]
    mv = np.zeros(nx_, dtype=bool)
    mv[:nkept_old] = moved[rows]
    usedx = np.zeros(nx_, dtype=bool)
    usedx[K.reshape(-1)] = True
    if not usedx.all():
        rep.removed_orphan = int((~usedx).sum())      # old particles and inserted nodes
        sel = np.nonzero(usedx)[0]
        rn = np.full(nx_, -1, dtype=np.int64)
        rn[sel] = np.arange(sel.size)
        X, K, source, new_pid, mv = X[sel], rn[K], source[sel], new_pid[sel], mv[sel]
        Bx = rn[Bx]
        okb = (Bx >= 0).all(axis=1)
        Bx, M = Bx[okb], M[okb]
        nx_ = X.shape[0]
    fresh = source < 0                                # inserted nodes that survived: new ids
    new_pid[fresh] = nid + np.arange(int(fresh.sum()))
    nid += int(fresh.sum())
    X = np.array(X, dtype=np.float64, copy=True)

    # ---------------------------------------------------------------- 6. smoothing
    t1 = clock()
    edges = _boundary_edges(K, nx_)
    if smoothing:
        fixed = np.zeros(nx_, dtype=bool)
        fixed[edges.reshape(-1)] = True
        X, smv, rep.smoothed = _smooth(X, K, fixed, max(smooth_quality, min_quality), smoothing_iterations)
        mv |= smv & (source >= 0)
    tim["smoothing"] = clock() - t1

    # ---------------------------------------------------------------- 7. output
    t1 = clock()
    K = _canonical_triangles(K)           # same boundary edges (and order) as before
    marks = np.full(edges.shape[0], FREE_SURFACE, dtype=np.int32)
    if edges.shape[0] and Bx.shape[0]:
        dk = Bx[:, 0] * nx_ + Bx[:, 1]
        o = np.argsort(dk, kind="stable")
        got, hit = _lookup(dk[o], M[o], edges[:, 0] * nx_ + edges[:, 1], FREE_SURFACE)
        marks[hit] = got[hit]
        miss = np.nonzero(~hit)[0]
        if miss.size and seg_m.size:
            mid = 0.5 * (X[edges[miss, 0]] + X[edges[miss, 1]])
            dseg, jseg = _nearest_segment(mid, seg_a, seg_b)
            on = dseg <= 0.1 * h_of(mid)
            marks[miss[on]] = seg_m[jseg[on]]
    elif edges.shape[0] and seg_m.size:
        mid = 0.5 * (X[edges[:, 0]] + X[edges[:, 1]])
        dseg, jseg = _nearest_segment(mid, seg_a, seg_b)
        on = dseg <= 0.1 * h_of(mid)
        marks[on] = seg_m[jseg[on]]
    out = ParticleMesh(points=X, triangles=K, boundary_edges=edges, boundary_markers=marks,
                       particle_id=new_pid)
    rep.nodes_after, rep.triangles_after = out.num_points, out.num_triangles
    rep.volume_after = out.volume(axisymmetric)
    rep.volume_change = rep.volume_after - rep.volume_before + rep.volume_sink
    rep.quality = quality_report(X, K)
    rep.quality_ok = bool(rep.quality["min_shape"] >= min_quality and rep.quality["inverted"] == 0)
    rep.next_id = nid
    rep.source = source
    rep.moved = mv
    tim["output"] = clock() - t1
    tim["total"] = clock() - t0
    rep.timings = tim
    if rep.merged_triangles:
        # The merged triangles join boundary nodes across a gap: slivers whose nodes, now interior, only a
        # further pass removes or smooths (left for the next remesh, one inverted within the steps between).
        second, rep2 = remesh(out, target_size, boundary=boundary, alpha=alpha, min_quality=min_quality,
                              smoothing=smoothing, axisymmetric=axisymmetric, next_id=rep.next_id,
                              remove_factor=remove_factor, boundary_factor=boundary_factor,
                              insert_factor=insert_factor, corner_angle=corner_angle,
                              smooth_quality=smooth_quality, smoothing_iterations=smoothing_iterations,
                              max_rounds=max_rounds)
        rep = _after_second_pass(rep, rep2)
        if compact:
            points, nodes, rep.volume_compacted = _compact_free_surface(
                second.points, second.triangles, rep.volume_merged, merged_at, h_of, obstacles, axisymmetric)
            rep.compacted_nodes = int(nodes.size)
            second = ParticleMesh(points=points, triangles=second.triangles, boundary_edges=second.boundary_edges,
                                  boundary_markers=second.boundary_markers, particle_id=second.particle_id)
            rep.moved[nodes[rep.source[nodes] >= 0]] = True
            rep.volume_after = second.volume(axisymmetric)
            rep.volume_change = rep.volume_after - rep.volume_before + rep.volume_sink
            rep.quality = quality_report(second.points, second.triangles)
            rep.quality_ok = bool(rep.quality["min_shape"] >= min_quality and rep.quality["inverted"] == 0)
        return second, rep
    return out, rep


def _after_second_pass(first: RemeshReport, second: RemeshReport) -> RemeshReport:
    """The report of a remesh followed by a second pass over its output: counts added, volumes and quality from
    the end, `source` and `moved` composed back to the first pass's input."""
    for name in ("removed_unused", "removed_close", "removed_boundary", "removed_orphan", "inserted_interior",
                 "inserted_boundary", "inserted_recovery", "unrecovered_edges", "located_fallback", "smoothed",
                 "rounds", "torn_triangles"):
        setattr(first, name, getattr(first, name) + getattr(second, name))
    first.volume_collapse += second.volume_collapse
    first.volume_torn += second.volume_torn
    first.nodes_after, first.triangles_after = second.nodes_after, second.triangles_after
    first.volume_after = second.volume_after
    first.volume_change = first.volume_after - first.volume_before + first.volume_sink
    first.quality, first.quality_ok, first.next_id = second.quality, second.quality_ok, second.next_id
    kept = second.source >= 0
    source = np.full(second.source.shape, -1, dtype=np.int64)
    source[kept] = first.source[second.source[kept]]
    moved = second.moved.copy()
    moved[kept] |= first.moved[second.source[kept]]
    first.source, first.moved = source, moved
    first.timings = {k: first.timings.get(k, 0.0) + second.timings.get(k, 0.0)
                     for k in set(first.timings) | set(second.timings)}
    return first
