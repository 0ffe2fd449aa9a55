"""The remesh pipeline: :func:`remesh`, one PFEM remesh of moved particles, stage after stage."""

from __future__ import annotations

import time
from dataclasses import replace
from typing import Callable, Sequence

import numpy as np

from ..particles import ParticleMesh, boundary_edges_of
from ..quality import quality_report
from .coarsen import coarsen_boundary
from .insert import split_boundary
from .locate import Locator
from .mark import BoundarySegments, output_mesh
from .merge import compact_free_surface, merge_gaps, tear_films
from .options import RemeshOptions
from .removal import remove_interior_nodes
from .report import RemeshReport, after_second_pass, timed
from .sinks import reference_mesh
from .sizes import size_function
from .smooth import smooth_interior
from .triangulate import Triangulation, alpha_shape_volumes, locate_conflicts, triangulate
from .work import WorkMesh


def first_new_id(particles: ParticleMesh, next_id: int | None) -> int:
    """The first id for new particles: above every id used so far, and at least ``next_id``."""
    first = int(particles.particle_id.max()) + 1 if particles.num_points else 0
    return max(first, int(next_id)) if next_id is not None else first


def _kept(tri: Triangulation, locator: Locator, size, options: RemeshOptions, obstacles: Sequence[Callable],
          report: RemeshReport):
    """Settle ``tri.kept``: the fallback location, the merge and the tearing (material surface) or the alpha
    shape's volume terms.  Returns the merged triangles' centroids (m), None without merging."""
    if not options.material_surface:
        alpha_shape_volumes(tri, locator, options.axisymmetric, report)
        return None
    locate_conflicts(tri, locator, report)
    merged_at = merge_gaps(tri, size, options, obstacles, report) if options.merge_factor > 0.0 else None
    tear_films(tri, options.axisymmetric, report)
    return merged_at


def _nothing_left(report: RemeshReport, next_id: int, start: float) -> RemeshReport:
    """The report of a remesh whose sinks took everything (or of an empty input)."""
    report.next_id = next_id
    report.volume_change = report.volume_after - report.volume_before + report.volume_sink
    report.quality = quality_report(np.empty((0, 2)), np.empty((0, 3), np.int64))
    report.timings["total"] = time.perf_counter() - start
    return report


def _renumbered(mesh: WorkMesh, next_id: int, report: RemeshReport) -> WorkMesh:
    """``mesh`` without orphan nodes, its new particles given ids from ``next_id`` up, its points its own."""
    report.removed_orphan = mesh.drop_orphans()
    report.next_id = mesh.give_ids(next_id)
    mesh.points = np.array(mesh.points, dtype=np.float64, copy=True)
    return mesh


def _second_pass(first: ParticleMesh, target_size, size, options: RemeshOptions, obstacles: Sequence[Callable],
                 merged_at: np.ndarray, report: RemeshReport):
    """A pass without merging over ``first``, then the compaction that gives the merged volume back.

    The merged triangles join boundary nodes across a gap: slivers whose nodes, now interior, only a further
    pass removes or smooths (tests/test_remesh.py::test_merging_closes_a_narrow_gap)."""
    second, second_report = remesh(first, target_size, replace(options, merge_factor=0.0), next_id=report.next_id)
    report = after_second_pass(report, second_report)
    if not options.compact:
        return second, report
    points, nodes, report.volume_compacted = compact_free_surface(
        second.points, second.triangles, report.volume_merged, merged_at, size, obstacles, options.axisymmetric)
    report.compacted_nodes = int(nodes.size)
    second = replace(second, points=points)
    report.moved[nodes[report.source[nodes] >= 0]] = True
    report.measure(second, options.axisymmetric, options.min_quality)
    return second, report


def remesh(particles: ParticleMesh, target_size, options: RemeshOptions | None = None, *,
           sinks: Sequence[Callable] | Callable = (), next_id: int | None = None,
           obstacles: Sequence[Callable] = (), **overrides) -> tuple[ParticleMesh, RemeshReport]:
    """One PFEM remesh of ``particles`` (moved nodes, old connectivity): a new mesh and its report.

    The stages, each its own module of this package:

    1. sinks (:mod:`.sinks`): the material in a sink leaves; the rest is the reference mesh R of the domain D;
    2. coarsen (:mod:`.coarsen`): short boundary edges collapse, the volume of D kept;
    3. interior removal (:mod:`.removal`): interior nodes too close to another node or to the boundary leave;
    4. boundary split (:mod:`.insert`): long boundary edges get nodes on them;
    5. triangulate/classify (:mod:`.triangulate`): Delaunay rounds (boundary recovery, interior insertion),
       the triangles inside D kept (flood fill; centroid location where recovery failed), or the alpha shape;
    6. merge (:mod:`.merge`): gaps between boundary portions close, films too thin to mesh tear;
    7. renumber/smooth (:mod:`.work`, :mod:`.smooth`): orphans dropped, new ids given, poor patches smoothed;
    8. mark (:mod:`.mark`): the new boundary edges' markers.

    After a merge a second pass (no merging) cleans the slivers across the closed gap, and the free surface
    near it gives the merged volume back (``compact``).  Everything is deterministic (no random numbers,
    deterministic sorts, Qhull with fixed options, triangles in a canonical order): the same input gives
    bit-identical output, so a rank-0 remesh under MPI equals the serial one
    (tests/test_remesh.py::test_deterministic_and_ids).
    Loops in Python run only over the few changed items, never over the whole mesh.

    Args:
        particles: the current particles and their (moved) triangulation.  The material surface takes the
            domain from the oriented boundary of the triangles, so inverted triangles inside a
            non-self-intersecting boundary are tolerated (reported as ``inverted_before``).
        target_size: ``h``, m: a number, a :class:`~.sizes.SizeField` or a callable ``(N, 2) -> (N,)``.
        options: the :class:`~.options.RemeshOptions` (default: its defaults); ``overrides`` replace fields.
        sinks: predicates ``(N, 2) points -> (N,) bool`` (e.g. :class:`~.sinks.Box`); material there leaves.
        next_id: first particle id for new particles (default: max id + 1); the report's ``next_id`` is the
            value to pass next time.
        obstacles: predicates ``(N, 2) points -> (N,) bool``, true inside rigid bodies at the remesh time: no
            merged triangle has its centroid or an edge midpoint there, no compaction moves a node at one.
        overrides: fields of :class:`~.options.RemeshOptions`, e.g. ``boundary="alpha_shape"``.

    Returns:
        ``(ParticleMesh, RemeshReport)``: the new particles (old ones keep their ids; new ones get ids from
        ``next_id`` up) and the report, with ``source`` (new row -> old row, ``-1`` for inserted nodes) and
        ``moved`` (kept particles whose position the remesh changed).
    """
    options = replace(options, **overrides) if options is not None else RemeshOptions(**overrides)
    sinks = (sinks,) if callable(sinks) else tuple(sinks)
    size = size_function(target_size)
    start = time.perf_counter()
    report = RemeshReport(boundary=options.boundary, axisymmetric=bool(options.axisymmetric),
                          nodes_before=particles.num_points, triangles_before=particles.num_triangles)
    timings = report.timings
    with timed(timings, "sink"):
        reference = reference_mesh(particles, sinks, options, report)
    next_id = first_new_id(particles, next_id)
    if reference.triangles.shape[0] == 0:                # nothing left (or nothing given)
        return ParticleMesh.empty(), _nothing_left(report, next_id, start)
    with timed(timings, "coarsen"):
        coarsen_boundary(reference, size, options, report)
        segments = BoundarySegments.of(reference)
    with timed(timings, "removal"):
        remove_interior_nodes(reference, size, options, report)
    with timed(timings, "insertion"):
        nodes = split_boundary(reference, size, options, report)
    locator = Locator(reference.points, reference.triangles)
    tri = triangulate(reference, nodes, locator, size, options, report)
    with timed(timings, "classification"):
        merged_at = _kept(tri, locator, size, options, obstacles, report)
        mesh = _renumbered(tri.kept_mesh(nodes), next_id, report)
    with timed(timings, "smoothing"):
        edges = boundary_edges_of(mesh.triangles)
        if options.smoothing:
            smooth_interior(mesh, edges, options, report)
    with timed(timings, "output"):
        out = output_mesh(mesh, edges, segments, size)
        report.measure(out, options.axisymmetric, options.min_quality)
        report.source, report.moved = mesh.source, mesh.moved
    timings["total"] = time.perf_counter() - start
    if report.merged_triangles:
        return _second_pass(out, target_size, size, options, tuple(obstacles), merged_at, report)
    return out, report
