"""Interior removal: nodes of the reference mesh closer than the target size allows leave.

Of every mesh edge shorter than ``remove_factor·h`` with an interior end, one interior end is removed (the
interior one, else the newer particle, the higher id; shortest edges first, each pair once); so is an interior
node closer than ``boundary_factor·h`` to the boundary edge opposite it.  Boundary nodes are removed only by the
coarsening, so the domain does not change here (tests/test_remesh.py::test_boundary_coarsening_preserves_volume).
"""

from __future__ import annotations

import numpy as np

from .geometry import point_segment_distance
from .options import RemeshOptions
from .report import RemeshReport
from .work import WorkMesh


def _near_boundary(reference: WorkMesh, on_boundary: np.ndarray, size, boundary_factor: float) -> np.ndarray:
    """The interior nodes opposite a boundary edge and closer than ``boundary_factor·h`` to it (sorted rows)."""
    points, boundary, owner = reference.points, reference.boundary_edges, reference.boundary_owner
    opposite = reference.triangles[owner // 3, owner % 3]
    distance = point_segment_distance(points[opposite], points[boundary[:, 0]], points[boundary[:, 1]])
    near = ~on_boundary[opposite]
    near[near] = distance[near] < boundary_factor * size(points[opposite[near]])
    return np.unique(opposite[near])


def _short_edge_victims(reference: WorkMesh, on_boundary: np.ndarray, size, remove_factor: float) -> int:
    """Clear ``alive`` for one end of each short edge with an interior end; returns how many."""
    points, edges, alive, ids = reference.points, reference.edges, reference.alive, reference.particle_id
    length = np.hypot(*(points[edges[:, 1]] - points[edges[:, 0]]).T)
    short = (length < remove_factor * size(0.5 * (points[edges[:, 0]] + points[edges[:, 1]]))) \
        & ~(on_boundary[edges[:, 0]] & on_boundary[edges[:, 1]])
    rows = np.nonzero(short)[0]
    removed = 0
    if rows.size == 0:
        return removed
    rows = rows[np.argsort(length[rows], kind="stable")]
    for a, b in edges[rows].tolist():
        if not (alive[a] and alive[b]):
            continue
        if on_boundary[a]:
            victim = b
        elif on_boundary[b]:
            victim = a
        else:
            victim = a if ids[a] > ids[b] else b
        alive[victim] = False
        removed += 1
    return removed


def remove_interior_nodes(reference: WorkMesh, size, options: RemeshOptions, report: RemeshReport) -> None:
    """Clear ``reference.alive`` for the interior nodes too close to another node or to the boundary."""
    on_boundary = reference.on_boundary()
    if reference.triangles.shape[0] == 0:
        return
    if report.removed_boundary:                  # the coarsening changed the triangles
        reference.refresh_topology()
    gone = _near_boundary(reference, on_boundary, size, options.boundary_factor)
    reference.alive[gone] = False
    report.removed_close += int(gone.size)
    report.removed_close += _short_edge_victims(reference, on_boundary, size, options.remove_factor)
