"""Boundary coarsening: short boundary edges of the reference mesh collapse, the domain's volume kept.

A boundary edge shorter than ``remove_factor·h`` is collapsed: its two nodes merge into one placed so that the
volume of the domain D is unchanged (the area in plane strain, the volume of revolution in axisymmetry: the
closest such point to the midpoint), only if every triangle of R around it stays clearly positive (shape above
0.01) and the link condition holds; R and its boundary are updated, so the domain is still exactly known
(tests/test_remesh.py::test_boundary_coarsening_preserves_volume).  Corners are kept: a node where the marker
changes is never moved (a short edge ending at one merges its other end with the next node instead), and nodes
turning by more than ``corner_angle`` merge only for edges below ``0.7·remove_factor·h`` (no longer resolved;
never beyond a 120° turn).  Of the two merged particles the older (lower id) stays.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .geometry import shape_of, triangle_volumes
from .options import RemeshOptions
from .report import RemeshReport
from .topology import vertex_triangles
from .work import WorkMesh

#: Edges below this share of ``remove_factor·h`` collapse at corners of one marker too.
UNRESOLVED_SHARE = 0.7
#: A boundary node turning more than this, degrees, is a spike: never collapsed.
SPIKE_ANGLE = 120.0
#: Every triangle around a collapse keeps a shape above this.
MIN_STAR_SHAPE = 0.01


def collapse_position(a, b, c, d, axisymmetric: bool) -> np.ndarray:
    """Where to put the node replacing ``b, c`` on the chain ``a→b→c→d`` so that the region
    between the chain and the chord ``a–d`` keeps its area (or volume of revolution), m."""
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


@dataclass
class _Candidates:
    """The short boundary edges to try, shortest first: nodes ``b, c`` to merge on the chain ``a→b→c→d``."""

    order: np.ndarray
    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    d: np.ndarray
    size: np.ndarray        # h at each edge's midpoint, m


def _chain(reference: WorkMesh, corner_angle: float):
    """Along the oriented boundary: next and previous node (``-1`` off a simple chain), and the masks of fixed
    nodes (marker change, non-manifold), corners (turn above ``corner_angle``) and spikes."""
    points, boundary, markers, n = reference.points, reference.boundary_edges, reference.markers, reference.num_points
    count_out = np.bincount(boundary[:, 0], minlength=n)
    count_in = np.bincount(boundary[:, 1], minlength=n)
    nxt = np.full(n, -1, dtype=np.int64)
    prv = np.full(n, -1, dtype=np.int64)
    edge_out = np.full(n, -1, dtype=np.int64)
    edge_in = np.full(n, -1, dtype=np.int64)
    nxt[boundary[:, 0]], edge_out[boundary[:, 0]] = boundary[:, 1], np.arange(boundary.shape[0])
    prv[boundary[:, 1]], edge_in[boundary[:, 1]] = boundary[:, 0], np.arange(boundary.shape[0])
    simple = np.nonzero((count_out == 1) & (count_in == 1))[0]
    u, w = points[simple] - points[prv[simple]], points[nxt[simple]] - points[simple]
    turn = np.degrees(np.abs(np.arctan2(u[:, 0] * w[:, 1] - u[:, 1] * w[:, 0],
                                        u[:, 0] * w[:, 0] + u[:, 1] * w[:, 1])))
    fixed, sharp, spike = np.ones(n, dtype=bool), np.ones(n, dtype=bool), np.ones(n, dtype=bool)
    fixed[simple] = markers[edge_in[simple]] != markers[edge_out[simple]]
    sharp[simple] = turn > corner_angle
    spike[simple] = turn > SPIKE_ANGLE
    return nxt, prv, fixed, sharp, spike


def _candidates(reference: WorkMesh, size, options: RemeshOptions) -> _Candidates | None:
    """The boundary edges shorter than ``remove_factor·h`` that may collapse, or None."""
    points, boundary = reference.points, reference.boundary_edges
    if boundary.shape[0] < 5 or reference.triangles.shape[0] == 0:
        return None
    nxt, prv, fixed, sharp, spike = _chain(reference, options.corner_angle)
    length = np.hypot(*(points[boundary[:, 1]] - points[boundary[:, 0]]).T)
    h = size(0.5 * (points[boundary[:, 0]] + points[boundary[:, 1]]))
    short = length < options.remove_factor * h
    if not short.any():
        return None
    # the pair merged for a short edge b→c: (b, c) itself, or, when exactly one end is fixed (a corner), the
    # free end and its other neighbour, so that the corner stays and the short edge still disappears
    b, c = boundary[:, 0].copy(), boundary[:, 1].copy()
    fb, fc = fixed[b], fixed[c]
    forward = fb & ~fc
    backward = fc & ~fb
    b[forward], c[forward] = c[forward], nxt[c[forward]]
    b[backward], c[backward] = prv[b[backward]], b[backward]
    ok = (b >= 0) & (c >= 0)
    b, c = np.where(ok, b, 0), np.where(ok, c, 0)
    unresolved = length < UNRESOLVED_SHARE * options.remove_factor * h
    chosen = short & ok & ~fixed[b] & ~fixed[c] & (
        (~sharp[b] & ~sharp[c]) | (unresolved & ~spike[b] & ~spike[c]))
    if not chosen.any():
        return None
    a, d = prv[b], nxt[c]
    chosen &= (a >= 0) & (d >= 0) & (a != c) & (d != b) & (a != d)
    chosen &= np.where(d >= 0, nxt[np.maximum(d, 0)] != a, False)
    order = np.nonzero(chosen)[0]
    if order.size == 0:
        return None
    return _Candidates(order[np.argsort(length[order], kind="stable")], a, b, c, d, h)


def _merged_position(reference: WorkMesh, star, b: int, c: int, a: int, d: int, h: float, axisymmetric: bool):
    """``(position, neighbours of b and c)`` for merging ``b`` and ``c``, or None where the link condition
    fails, the node would shoot out (beyond ``h/2`` of the midpoint, e.g. a thin tip) or a triangle of the
    star would flatten."""
    points, triangles = reference.points, reference.triangles
    ptr, around = star
    tb, tc = around[ptr[b]:ptr[b + 1]], around[ptr[c]:ptr[c + 1]]
    both = np.intersect1d(tb, tc)
    if both.size != 1:
        return None
    opposite = set(triangles[both[0]].tolist()) - {b, c}
    neighbours_b = set(triangles[tb].ravel().tolist()) - {b}
    neighbours_c = set(triangles[tc].ravel().tolist()) - {c}
    if (neighbours_b & neighbours_c) != opposite:            # link condition
        return None
    m = collapse_position(points[a], points[b], points[c], points[d], axisymmetric)
    if math.hypot(*(m - 0.5 * (points[b] + points[c]))) > 0.5 * h:
        return None
    tri = triangles[np.setdiff1d(np.union1d(tb, tc), both)]
    coords = points[tri].copy()
    coords[(tri == b) | (tri == c)] = m
    if np.any(shape_of(coords) <= MIN_STAR_SHAPE):
        return None
    return m, neighbours_b | neighbours_c


def _collapse(reference: WorkMesh, plan: _Candidates, axisymmetric: bool):
    """Merge the candidate pairs, shortest first, none touching an earlier one's star; returns the count and the
    node replacing each node."""
    n = reference.num_points
    star = vertex_triangles(reference.triangles, n)
    locked = np.zeros(n, dtype=bool)
    replacement = np.arange(n)
    count = 0
    for e in plan.order:
        b, c = int(plan.b[e]), int(plan.c[e])
        if locked[b] or locked[c]:
            continue
        merged = _merged_position(reference, star, b, c, plan.a[e], plan.d[e], plan.size[e], axisymmetric)
        if merged is None:
            continue
        position, neighbours = merged
        survivor, removed = (b, c) if reference.particle_id[b] <= reference.particle_id[c] else (c, b)
        reference.points[survivor] = position
        reference.moved[survivor] = True
        reference.alive[removed] = False
        replacement[removed] = survivor
        locked[list(neighbours | {b, c})] = True
        count += 1
    return count, replacement


def coarsen_boundary(reference: WorkMesh, size, options: RemeshOptions, report: RemeshReport) -> None:
    """Collapse the short boundary edges of ``reference`` in place (its triangles, boundary and markers follow);
    the count and the volume change (zero up to rounding) go to ``report``."""
    plan = _candidates(reference, size, options)
    if plan is None:
        return
    count, replacement = _collapse(reference, plan, options.axisymmetric)
    if count == 0:
        return
    t = replacement[reference.triangles]
    reference.triangles = t[(t[:, 0] != t[:, 1]) & (t[:, 1] != t[:, 2]) & (t[:, 2] != t[:, 0])]
    boundary = replacement[reference.boundary_edges]
    ok = boundary[:, 0] != boundary[:, 1]
    reference.boundary_edges, reference.markers = boundary[ok], reference.markers[ok]
    report.removed_boundary = count
    report.volume_collapse = float(triangle_volumes(reference.points, reference.triangles,
                                                    options.axisymmetric).sum()) - reference.volume
