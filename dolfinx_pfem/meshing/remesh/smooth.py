"""Smoothing: interior nodes of poor triangles move to the mean of their neighbours (Laplacian), guarded.

Interior nodes of triangles whose Knupp shape is below the threshold move, in independent sets (in each triangle
only the node with the worst patch), a move accepted only if every adjacent triangle stays positive and the
worst shape of the patch improves (a full step, else a half).  Interior moves do not change the union of the
triangles, so no volume (tests/test_remesh.py::test_vortex_flow_disc).
"""

from __future__ import annotations

import numpy as np

from ..quality import shape_metric
from .geometry import shape_of
from .options import RemeshOptions
from .report import RemeshReport
from .work import WorkMesh


def _independent(ok: np.ndarray, worst_old: np.ndarray, triangles: np.ndarray, incidence) -> np.ndarray:
    """Of the nodes ``ok`` to move, those that move now: in each triangle only the node with the worst old patch
    (ties to the higher row)."""
    inc_v, inc_t = incidence
    n = ok.shape[0]
    rows = np.nonzero(ok)[0]
    priority = np.full(n, -1, dtype=np.int64)
    order = np.lexsort((rows, -worst_old[rows]))      # best priority = worst patch (last)
    priority[rows[order]] = np.arange(rows.size)
    top = priority[triangles].max(axis=1)
    lose = np.zeros(n, dtype=bool)
    sel = ok[inc_v]
    lose[inc_v[sel][top[inc_t[sel]] != priority[inc_v[sel]]]] = True
    return ok & ~lose


def _best_moves(points, triangles, q, candidate, target, incidence):
    """For each candidate node, the best of the full and the half step towards ``target`` and its worst patch
    shape; returns ``(positions, worst shape after, worst shape before)``."""
    inc_v, inc_t, inc_c = incidence
    n = points.shape[0]
    sel = candidate[inc_v]
    v, t, c = inc_v[sel], inc_t[sel], inc_c[sel]
    worst_old = np.full(n, np.inf)
    np.minimum.at(worst_old, v, q[t])
    best_pos = points.copy()
    best_worst = worst_old.copy()
    for step in (1.0, 0.5):
        trial = points + step * (target - points)
        coords = points[triangles[t]]
        coords[np.arange(v.size), c] = trial[v]
        worst = np.full(n, np.inf)
        np.minimum.at(worst, v, shape_of(coords))
        better = candidate & (worst > best_worst + 1e-9) & (worst > 0.0)
        best_pos[better] = trial[better]
        best_worst[better] = worst[better]
    return best_pos, best_worst, worst_old


def _neighbour_means(points, triangles, candidate, incidence, triangle_count):
    """Mean of the neighbours of each candidate node, m.  Around a free (interior) node every neighbour is in
    exactly two of its triangles and there are as many triangles as neighbours."""
    inc_v, inc_t, _ = incidence
    n = points.shape[0]
    sel = candidate[inc_v]
    v, t = inc_v[sel], inc_t[sel]
    others = points[triangles[t]].sum(axis=1) - points[v]              # the two other vertices of each triangle
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.stack([np.bincount(v, others[:, 0], n), np.bincount(v, others[:, 1], n)],
                        axis=1) / (2.0 * triangle_count[:, None])


def smooth(points: np.ndarray, triangles: np.ndarray, fixed: np.ndarray, threshold: float, iterations: int):
    """Laplacian smoothing of the free nodes of triangles of shape below ``threshold``, at most ``iterations``
    sweeps.  Returns ``(points, moved mask, number of moves)``."""
    n, m = points.shape[0], triangles.shape[0]
    moved = np.zeros(n, dtype=bool)
    if m == 0 or iterations <= 0:
        return points, moved, 0
    q = shape_metric(points, triangles)
    if not (q < threshold).any():
        return points, moved, 0
    triangle_count = np.bincount(triangles.reshape(-1), minlength=n).astype(np.float64)
    incidence = (triangles.reshape(-1), np.repeat(np.arange(m), 3), np.tile(np.arange(3), m))
    moves = 0
    for _ in range(iterations):
        poor = q < threshold
        if not poor.any():
            break
        candidate = np.zeros(n, dtype=bool)
        candidate[triangles[poor].reshape(-1)] = True
        candidate &= ~fixed
        if not candidate.any():
            break
        target = _neighbour_means(points, triangles, candidate, incidence, triangle_count)
        best_pos, best_worst, worst_old = _best_moves(points, triangles, q, candidate, target, incidence)
        ok = candidate & (best_worst > worst_old)
        if not ok.any():
            break
        win = _independent(ok, worst_old, triangles, incidence[:2])
        points = points.copy()
        points[win] = best_pos[win]
        moved |= win
        moves += int(win.sum())
        touched = np.unique(incidence[1][win[incidence[0]]])
        q[touched] = shape_metric(points, triangles[touched])
    return points, moved, moves


def smooth_interior(mesh: WorkMesh, boundary_edges: np.ndarray, options: RemeshOptions,
                    report: RemeshReport) -> None:
    """Smooth the nodes of ``mesh`` off ``boundary_edges`` (the boundary never moves); old particles that moved
    are marked ``moved``."""
    fixed = np.zeros(mesh.num_points, dtype=bool)
    fixed[boundary_edges.reshape(-1)] = True
    mesh.points, moved, report.smoothed = smooth(mesh.points, mesh.triangles, fixed,
                                                 max(options.smooth_quality, options.min_quality),
                                                 options.smoothing_iterations)
    mesh.moved |= moved & (mesh.source >= 0)
