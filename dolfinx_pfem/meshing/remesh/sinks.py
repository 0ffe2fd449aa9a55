"""Sinks, and the first stage of a remesh: the material in them leaves, the rest is the reference mesh.

Triangles in a sink region are removed before anything else: with ``sink_rule="node"`` every triangle with a
vertex in a sink, with ``"centroid"`` those whose centroid is in one.  The volume leaving is the exact volume of
those triangles, so ``remaining + removed`` is exactly the volume before
(tests/test_remesh.py::test_sink_outlet_plane).  Nodes no triangle uses any more are removed.  What is left is
the reference mesh R, a valid triangulation of the material domain D; its oriented boundary keeps the input's
markers, and edges the sinks exposed get ``sink_marker``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from ..particles import ParticleMesh, edge_structure
from ..quality import quality_report
from .geometry import triangle_volumes
from .options import RemeshOptions
from .report import RemeshReport
from .topology import lookup, undirected_keys
from .work import WorkMesh


@dataclass(frozen=True)
class HalfPlane:
    """The sink ``{x : (x - point)·normal > 0}`` (``normal`` points into the sink), m."""

    point: tuple
    normal: tuple

    def __call__(self, points: np.ndarray) -> np.ndarray:
        p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        q, n = np.asarray(self.point, float), np.asarray(self.normal, float)
        return (p - q) @ n > 0.0


@dataclass(frozen=True)
class Box:
    """The open box ``xmin < x < xmax, ymin < y < ymax`` as a sink (bounds default to ±inf), m.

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


def _sunk(points: np.ndarray, triangles: np.ndarray, sinks: Sequence[Callable], rule: str) -> np.ndarray:
    """Mask of the triangles in a sink: a vertex in one (``"node"``) or the centroid (``"centroid"``)."""
    if rule == "node":
        in_sink = np.zeros(points.shape[0], dtype=bool)
        for sink in sinks:
            in_sink |= np.asarray(sink(points), dtype=bool).reshape(-1)
        return in_sink[triangles].any(axis=1)
    centroids = points[triangles].mean(axis=1)
    sunk = np.zeros(triangles.shape[0], dtype=bool)
    for sink in sinks:
        sunk |= np.asarray(sink(centroids), dtype=bool).reshape(-1)
    return sunk


def _used(triangles: np.ndarray, n: int) -> np.ndarray:
    used = np.zeros(n, dtype=bool)
    used[triangles.reshape(-1)] = True
    return used


def reference_mesh(particles: ParticleMesh, sinks: Sequence[Callable], options: RemeshOptions,
                   report: RemeshReport) -> WorkMesh:
    """The reference mesh R of ``particles`` less the sinks; the input's volume and quality, the counts and the
    sink's volume go to ``report``."""
    points, triangles = particles.points, particles.triangles
    n_input = points.shape[0]
    volumes = triangle_volumes(points, triangles, options.axisymmetric)
    report.volume_before = float(volumes.sum())
    report.quality_before = quality_report(points, triangles)
    report.inverted_before = int(report.quality_before["inverted"])
    used_before = _used(triangles, n_input)
    if sinks and triangles.shape[0]:
        sunk = _sunk(points, triangles, sinks, options.sink_rule)
        report.volume_sink = float(volumes[sunk].sum())
        volumes, triangles = volumes[~sunk], triangles[~sunk]
    used = _used(triangles, n_input)
    report.removed_unused = int(n_input - used_before.sum())
    report.removed_sink = int(used_before.sum() - used.sum())
    source = np.nonzero(used)[0]
    renumber = np.full(n_input, -1, dtype=np.int64)
    renumber[source] = np.arange(source.size)
    triangles = renumber[triangles]
    boundary, owner, edges = edge_structure(triangles, source.size)
    # the input's markers by undirected edge, in the input's rows; an edge not found was exposed by a sink
    n_keys = max(n_input, 1)
    markers, _ = lookup(undirected_keys(particles.boundary_edges, n_keys), particles.boundary_markers,
                        undirected_keys(source[boundary], n_keys), options.sink_marker)
    return WorkMesh(points=points[source], triangles=triangles, boundary_edges=boundary,
                    markers=markers.astype(np.int32), particle_id=particles.particle_id[source], source=source,
                    moved=np.zeros(source.size, dtype=bool), alive=np.ones(source.size, dtype=bool),
                    boundary_owner=owner, edges=edges, volume=float(volumes.sum()))
