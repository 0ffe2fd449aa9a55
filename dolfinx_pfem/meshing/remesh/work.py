"""The work mesh the remesh stages hand on (:class:`WorkMesh`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..particles import edge_structure
from .topology import markers_in_order


@dataclass
class WorkMesh:
    """Nodes, triangles and the oriented boundary of a remesh stage, with each node's bookkeeping.

    Up to the boundary split it is the *reference mesh* R: a valid triangulation of the material domain D
    (the input after the sinks), whose boundary ``boundary_edges`` (material on the left) carries the
    markers.  From the boundary split on it is the new node set, whose ``triangles`` the triangulation makes.

    Attributes:
        points: ``(N, 2)`` positions, m.
        triangles: ``(M, 3)`` rows of ``points``, counter-clockwise.
        boundary_edges: ``(E, 2)`` rows of ``points``, the material on the left of each.
        markers: ``(E,) int32`` marker of each boundary edge.
        particle_id: ``(N,)`` identity of each node, ``-1`` for a node inserted by this remesh.
        source: ``(N,)`` row of each node in the remesh's input, ``-1`` for an inserted node.
        moved: ``(N,) bool``, the remesh changed this particle's position.
        alive: ``(N,) bool``, the node stays (the removal stages clear it; the reference mesh only).
        boundary_owner: ``(E,)`` slot ``3 t + i`` of each boundary edge (opposite vertex ``i`` of triangle ``t``;
            the reference mesh only).
        edges: every undirected edge ``(low, high)`` of the triangles, sorted (the reference mesh only).
        volume: volume of the triangles as the sinks left them, m² or m³ (the reference mesh only).
    """

    points: np.ndarray
    triangles: np.ndarray
    boundary_edges: np.ndarray
    markers: np.ndarray
    particle_id: np.ndarray
    source: np.ndarray
    moved: np.ndarray
    alive: np.ndarray | None = None
    boundary_owner: np.ndarray | None = None
    edges: np.ndarray | None = None
    volume: float = 0.0

    @property
    def num_points(self) -> int:
        return int(self.points.shape[0])

    def refresh_topology(self) -> None:
        """Boundary (re-sorted, markers carried), owners and edges again from the triangles."""
        boundary, self.boundary_owner, self.edges = edge_structure(self.triangles, self.num_points)
        self.markers = markers_in_order(self.boundary_edges, self.markers, boundary, self.num_points)
        self.boundary_edges = boundary

    def on_boundary(self) -> np.ndarray:
        """``(N,) bool``: the node is on a boundary edge."""
        mask = np.zeros(self.num_points, dtype=bool)
        mask[self.boundary_edges.reshape(-1)] = True
        return mask

    def drop_orphans(self) -> int:
        """Remove the nodes no triangle uses (old particles Qhull left out, inserted nodes of no kept triangle),
        with the carried boundary edges at them; returns how many."""
        used = np.zeros(self.num_points, dtype=bool)
        used[self.triangles.reshape(-1)] = True
        if used.all():
            return 0
        rows = np.nonzero(used)[0]
        renumber = np.full(self.num_points, -1, dtype=np.int64)
        renumber[rows] = np.arange(rows.size)
        self.points, self.triangles = self.points[rows], renumber[self.triangles]
        self.source, self.particle_id, self.moved = self.source[rows], self.particle_id[rows], self.moved[rows]
        boundary = renumber[self.boundary_edges]
        ok = (boundary >= 0).all(axis=1)
        self.boundary_edges, self.markers = boundary[ok], self.markers[ok]
        return int((~used).sum())

    def give_ids(self, next_id: int) -> int:
        """Fresh particle ids from ``next_id`` up for the nodes without a source; returns the next free id."""
        fresh = self.source < 0
        self.particle_id[fresh] = next_id + np.arange(int(fresh.sum()))
        return next_id + int(fresh.sum())
