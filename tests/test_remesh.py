"""Tests for dolfinx_pfem.meshing.remesh: the geometric PFEM remesh pass (numpy/scipy only).

Issue 4, tests 2 and 3 at the geometric level (prescribed node motion, no solver):

- large-deformation motion with a remesh every 5 steps (full rigid rotation of a notched block,
  a decaying single-vortex flow on a disc, simple shear of a notched block): the volume change
  made by the remeshes stays below 0.1 % with the material surface; the alpha shape's is
  measured and printed; quality above a stated threshold; no inverted element, ever;
- a sink: a block pushed through an outlet plane loses exactly the volume reported as removed;
- unit checks: a good mesh is left alone, the pass is deterministic, particle ids survive.

Every mesh a remesh returns is also checked with ``ParticleMesh.check()`` (indices, counter-
clockwise triangles, boundary edges equal to the oriented boundary, unique particle ids).

The gmsh meshes are built on ``MPI.COMM_SELF``; the tests are ``serial`` (pure numpy).
"""

import math

import numpy as np
import pytest
from mpi4py import MPI

from dolfinx_pfem.meshing import ParticleMesh, quality_report, rectangle, silo_fill
from dolfinx_pfem.meshing.initial import AXIS, BOTTOM, FREE_SURFACE, WALL, polygon
from dolfinx_pfem.meshing.particles import boundary_edges_of
from dolfinx_pfem.meshing.remesh import (Box, HalfPlane, RemeshReport, SizeField, below, locate,
                                         remesh, triangle_volumes)

SELF = MPI.COMM_SELF
pytestmark = pytest.mark.serial


# ----------------------------------------------------------------------------- helpers
def copy_mesh(m: ParticleMesh) -> ParticleMesh:
    return ParticleMesh(m.points.copy(), m.triangles.copy(), m.boundary_edges.copy(),
                        m.boundary_markers.copy(), m.particle_id.copy())


def notched_block(h):
    """A 1.0 x 0.6 block with a 3h wide, 0.3 deep notch from the top (re-entrant corners)."""
    w = 3.0 * h
    v = [(-0.5, -0.3), (0.5, -0.3), (0.5, 0.3), (w / 2, 0.3), (w / 2, 0.0), (-w / 2, 0.0),
         (-w / 2, 0.3), (-0.5, 0.3)]
    return polygon(v, [BOTTOM, WALL, FREE_SURFACE, FREE_SURFACE, FREE_SURFACE, FREE_SURFACE,
                       FREE_SURFACE, AXIS], h, comm=SELF)


def disc(cx, cy, radius, h, n=64):
    th = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    v = np.stack([cx + radius * np.cos(th), cy + radius * np.sin(th)], axis=1)
    return polygon(v, [FREE_SURFACE] * n, h, comm=SELF)


def rk4(vel, p, t, dt):
    k1 = vel(p, t)
    k2 = vel(p + 0.5 * dt * k1, t + 0.5 * dt)
    k3 = vel(p + 0.5 * dt * k2, t + 0.5 * dt)
    k4 = vel(p + dt * k3, t + dt)
    return p + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def run_motion(mesh, move, nsteps, every, h, boundary, axisymmetric=False):
    """Move the nodes with ``move(points, step) -> points`` and remesh every ``every`` steps.

    Returns the final mesh and a dict of the measured quantities; the volume change *of the
    remeshes* is the sum of the reports' ``volume_change`` (the motion itself may change the
    discrete volume, e.g. a non-affine incompressible flow, and is not counted)."""
    m = copy_mesh(mesh)
    start = dict(zip(mesh.particle_id.tolist(), mesh.points))
    v0 = m.volume(axisymmetric)
    stats = dict(sum_abs=0.0, net=0.0, created=0.0, lost=0.0, min_shape=np.inf, min_angle=np.inf,
                 mean_shape=np.inf, inverted=0, inverted_motion=0, removed=0, inserted=0, remeshes=0,
                 collapsed=0)
    next_id = None
    for k in range(1, nsteps + 1):
        m.points = move(m.points, k)
        if k % every:
            continue
        stats["inverted_motion"] += quality_report(m.points, m.triangles)["inverted"]
        m, rep = remesh(m, h, boundary=boundary, axisymmetric=axisymmetric, next_id=next_id)
        m.check()
        next_id = rep.next_id
        assert rep.volume_after == pytest.approx(rep.volume_before - rep.volume_sink + rep.volume_change,
                                                 rel=0, abs=1e-14 * abs(v0))
        q = rep.quality
        stats["sum_abs"] += abs(rep.volume_change) / v0
        stats["net"] += rep.volume_change / v0
        stats["created"] += rep.volume_created / v0
        stats["lost"] += rep.volume_lost / v0
        stats["min_shape"] = min(stats["min_shape"], q["min_shape"])
        stats["mean_shape"] = min(stats["mean_shape"], q["mean_shape"])
        stats["min_angle"] = min(stats["min_angle"], q["min_angle_deg"])
        stats["inverted"] += q["inverted"]
        stats["removed"] += rep.removed
        stats["inserted"] += rep.inserted
        stats["collapsed"] += rep.removed_boundary
        stats["remeshes"] += 1
    # displacement of the particles that survived, by identity
    disp = [np.hypot(*(p - start[i])) for i, p in zip(m.particle_id.tolist(), m.points) if i in start]
    stats["max_displacement"] = float(max(disp)) if disp else 0.0
    stats["survivors"] = len(disp)
    return m, stats


def show(name, boundary, s, h):
    print(f"\n{name:9s} {boundary:17s} remeshes {s['remeshes']}  sum|dV|/V {s['sum_abs']:.2e}  net {s['net']:+.2e}"
          f"  created {s['created']:.2e} lost {s['lost']:.2e}  min shape {s['min_shape']:.3f}"
          f"  min mean shape {s['mean_shape']:.3f}  min angle {s['min_angle']:.1f}  inverted {s['inverted']}"
          f"  removed {s['removed']} inserted {s['inserted']}  max disp {s['max_displacement'] / h:.1f} h")


# ----------------------------------------------------------------------------- 1. large motion
def rotation(n_steps):
    c, s = math.cos(2.0 * math.pi / n_steps), math.sin(2.0 * math.pi / n_steps)
    R = np.array([[c, -s], [s, c]])
    return lambda p, k: p @ R.T


def test_full_rotation_notched_block():
    """A notched block (re-entrant corners) rotated 360° rigidly in 100 exact steps, remeshed every 5.

    Metric: sum over the 20 remeshes of |volume change made by the remesh| / initial volume.
    Material surface: < 0.1 % (the issue's bound); measured ~1e-16, so also < 1e-12; nothing is
    inserted or removed and every particle returns to where it started (< 1e-12).
    Alpha shape (alpha = 1.4): measured and printed (it fills the re-entrant corners of the notch
    on the first remesh: +0.45 % measured); asserted finite and > 0.1 %.
    Both: min shape > 0.8 (measured 0.90 / 0.87), zero inverted elements after every remesh.
    """
    h = 0.05
    mesh = notched_block(h)
    ms, s = run_motion(mesh, rotation(100), 100, 5, h, "material_surface")
    show("rotation", "material_surface", s, h)
    assert s["remeshes"] == 20
    assert s["sum_abs"] < 1e-3
    assert s["sum_abs"] < 1e-12
    assert s["inverted"] == 0 and s["inverted_motion"] == 0
    assert s["min_shape"] > 0.8
    assert s["removed"] == 0 and s["inserted"] == 0
    np.testing.assert_array_equal(ms.particle_id, mesh.particle_id)
    np.testing.assert_allclose(ms.points, mesh.points, rtol=0, atol=1e-12)

    _, a = run_motion(mesh, rotation(100), 100, 5, h, "alpha_shape")
    show("rotation", "alpha_shape", a, h)
    assert np.isfinite(a["sum_abs"]) and np.isfinite(a["created"]) and np.isfinite(a["lost"])
    assert a["sum_abs"] > 1e-3 > s["sum_abs"]
    assert a["created"] > 0.0
    assert a["inverted"] == 0 and a["min_shape"] > 0.8


def single_vortex(period=4.0):
    """LeVeque's single vortex on the unit square, slowing down as cos(pi t / period)."""
    def vel(p, t):
        x, y = p[:, 0], p[:, 1]
        u = -np.sin(np.pi * x) ** 2 * np.sin(2 * np.pi * y)
        v = np.sin(np.pi * y) ** 2 * np.sin(2 * np.pi * x)
        return math.cos(np.pi * t / period) * np.stack([u, v], axis=1)
    return vel


@pytest.mark.parametrize("axisymmetric", [False, True])
def test_vortex_flow_disc(axisymmetric):
    """A disc (r 0.15 at (0.5, 0.75), h 0.02, ~280 nodes) in a single-vortex flow for t = 0..1
    (RK4, 100 steps, remesh every 5): it is stretched into a curved filament, the particles
    move by > 20 h (asserted >= 5 h), nodes are removed and inserted inside and on the boundary.

    Metric: sum over the remeshes of |volume change made by the remesh| / initial volume, as areas
    and (parametrised) as 2π ∫ r dA with x as the radius.  Material surface: < 0.1 % (the
    issue's bound); measured 2e-15 / 6e-15, so also < 1e-12.  The boundary coarsening is volume
    preserving by construction: its term < 1e-12 too.  Alpha shape: measured and printed
    (the disc stays nearly convex at this scale, so it is ~1e-15 here too), asserted finite.
    Quality: min shape > 0.4 (measured 0.56), min angle > 15° (measured 20.6°), mean shape > 0.8
    (measured 0.87) after every remesh; zero inverted elements.
    """
    h = 0.02
    mesh = disc(0.5, 0.75, 0.15, h)
    vel = single_vortex()
    dt = 1.0 / 100

    def move(p, k):
        return rk4(vel, p, (k - 1) * dt, dt)

    m, s = run_motion(mesh, move, 100, 5, h, "material_surface", axisymmetric)
    show("vortex", "material_surface", s, h)
    assert s["max_displacement"] >= 5 * h
    assert s["removed"] > 0 and s["inserted"] > 0 and s["collapsed"] > 0
    assert s["sum_abs"] < 1e-3
    assert s["sum_abs"] < 1e-12
    assert s["inverted"] == 0 and s["inverted_motion"] == 0
    assert s["min_shape"] > 0.4
    assert s["min_angle"] > 15.0
    assert s["mean_shape"] > 0.8

    _, a = run_motion(mesh, move, 100, 5, h, "alpha_shape", axisymmetric)
    show("vortex", "alpha_shape", a, h)
    assert np.isfinite(a["sum_abs"]) and np.isfinite(a["created"]) and np.isfinite(a["lost"])
    assert a["inverted"] == 0


def test_simple_shear_notched_block():
    """Simple shear of the notched block (h 0.05): u = 2 y, top and bottom displaced by ±0.3 =
    6 h relative to the middle (12 h between them), 60 steps, remesh every 5.

    Metric: sum over the remeshes of |volume change made by the remesh| / initial volume.
    Material surface: < 0.1 % (measured ~1e-15, so also < 1e-12).  Alpha shape: printed
    (measured +7.9 %: the sheared notch narrows to ~2 h across, below 2 alpha h, and is welded
    shut), asserted finite and larger than the material surface's.  Quality (material surface):
    min shape > 0.5 (measured 0.65), zero inverted.
    """
    h = 0.05
    mesh = notched_block(h)
    dt = 0.5 / 60

    def move(p, k):            # exact (the velocity depends on y only)
        return p + dt * np.stack([2.0 * p[:, 1], np.zeros(p.shape[0])], axis=1)

    _, s = run_motion(mesh, move, 60, 5, h, "material_surface")
    show("shear", "material_surface", s, h)
    assert s["max_displacement"] >= 5 * h
    assert s["sum_abs"] < 1e-3
    assert s["sum_abs"] < 1e-12
    assert s["inverted"] == 0 and s["inverted_motion"] == 0
    assert s["min_shape"] > 0.5

    _, a = run_motion(mesh, move, 60, 5, h, "alpha_shape")
    show("shear", "alpha_shape", a, h)
    assert np.isfinite(a["sum_abs"])
    assert a["sum_abs"] > s["sum_abs"]
    assert a["inverted"] == 0


# ----------------------------------------------------------------------------- 2. sinks
@pytest.mark.parametrize("axisymmetric, sink", [
    (False, below(0.0)),
    (True, below(0.0)),
    (True, Box(xmax=0.3, ymax=0.0)),          # an outlet slot r < 0.3 at z = 0
], ids=["plane-halfplane", "axisym-halfplane", "axisym-slot"])
def test_sink_outlet_plane(axisymmetric, sink):
    """A 1.0 x 0.5 block (h 0.05) starting at y = 0.1 is translated down by 0.02 (0.4 h) per
    step through the outlet plane y = 0, remeshed every step with the sink, 32 steps (0.64:
    the half-plane sink swallows it all).

    Metric: |remaining + sum of removed - initial| / initial volume after every remesh (areas or
    2π ∫ r dA).  Bound: 0.1 % (the issue's); measured ~1e-16 (the removed volume is the exact
    volume of the removed triangles and the rigid motion keeps areas), so also < 1e-12.  After
    every remesh no node is in the sink; nodes were removed; quality min shape > 0.8, no
    inverted element.
    """
    h = 0.05
    m = rectangle(1.0, 0.5, h, origin=(0.0, 0.1), comm=SELF)
    v0 = m.volume(axisymmetric)
    removed_volume, removed_nodes, next_id = 0.0, 0, None
    worst = 0.0
    for _ in range(32):
        m.points = m.points - np.array([0.0, 0.02])
        m, rep = remesh(m, h, sinks=[sink], axisymmetric=axisymmetric, next_id=next_id)
        next_id = rep.next_id
        m.check()
        removed_volume += rep.volume_sink
        removed_nodes += rep.removed_sink
        assert not np.any(sink(m.points))
        assert rep.quality["inverted"] == 0
        if m.num_triangles:
            assert rep.quality["min_shape"] > 0.8
        worst = max(worst, abs(m.volume(axisymmetric) + removed_volume - v0) / v0)
    print(f"\nsink {axisymmetric=} {sink}: remaining {m.volume(axisymmetric) / v0:.4f}, removed "
          f"{removed_volume / v0:.4f} of the initial volume, {removed_nodes} nodes; worst balance {worst:.1e}")
    assert removed_nodes > 0 and removed_volume > 0
    assert worst < 1e-3
    assert worst < 1e-12
    if isinstance(sink, HalfPlane):
        assert m.num_points == 0 and removed_volume == pytest.approx(v0, rel=1e-12)


def test_sink_centroid_rule_and_marker():
    """``sink_rule="centroid"`` removes the triangles whose centroid is in the sink (nodes below
    the plane may stay, attached to triangles above); the balance is exact (< 1e-12) and the
    exposed edges get ``sink_marker``."""
    h = 0.05
    m = rectangle(1.0, 0.5, h, comm=SELF)
    m.points = m.points - np.array([0.0, 0.12])
    v0 = m.volume(False)
    out, rep = remesh(m, h, sinks=below(0.0), sink_rule="centroid", sink_marker=4)
    out.check()
    assert abs(out.volume(False) + rep.volume_sink - v0) / v0 < 1e-12
    assert np.all(out.centroids()[:, 1] > 0.0)
    assert 4 in set(out.boundary_markers.tolist())
    assert rep.removed_sink > 0


# ----------------------------------------------------------------------------- 3. unit checks
@pytest.fixture(scope="module")
def silo():
    return silo_fill(1.0, 2.0, 0.12, 0.1, 0.04, comm=SELF)


def test_good_mesh_unchanged(silo):
    """A remesh of a good gmsh mesh (the graded silo fill, with its own size field) and no motion:
    same particles (positions bit-identical, same ids in the same order), same boundary edges and
    markers, volume to 1e-12 (relative; also axisymmetric), quality not worse (min shape and
    min angle >= before - 1e-12), nothing inserted or removed."""
    field = SizeField.silo(0.12, 0.1, 0.04)
    for axisymmetric in (False, True):
        out, rep = remesh(silo, field, axisymmetric=axisymmetric)
        out.check()
        np.testing.assert_array_equal(out.points, silo.points)
        np.testing.assert_array_equal(out.particle_id, silo.particle_id)
        np.testing.assert_array_equal(rep.source, np.arange(silo.num_points))
        assert not rep.moved.any()
        assert rep.inserted == 0 and rep.removed == 0
        e_old = {tuple(e): m for e, m in zip(silo.boundary_edges.tolist(), silo.boundary_markers.tolist())}
        e_new = {tuple(e): m for e, m in zip(out.boundary_edges.tolist(), out.boundary_markers.tolist())}
        assert e_new == e_old
        np.testing.assert_array_equal(out.boundary_edges, boundary_edges_of(out.triangles))
        v0 = silo.volume(axisymmetric)
        assert abs(out.volume(axisymmetric) - v0) / v0 < 1e-12
        assert abs(rep.volume_change) / v0 < 1e-12
        q0 = quality_report(silo.points, silo.triangles)
        assert rep.quality["min_shape"] >= q0["min_shape"] - 1e-12
        assert rep.quality["min_angle_deg"] >= q0["min_angle_deg"] - 1e-12
        assert rep.quality["inverted"] == 0 and rep.quality_ok
        assert rep.next_id == silo.particle_id.max() + 1


def _vortex_moved(mesh, amp=0.03):
    p = mesh.points
    lo, hi = p.min(axis=0), p.max(axis=0)
    q = (p - lo) / (hi - lo)
    d = np.stack([-np.sin(np.pi * q[:, 0]) ** 2 * np.sin(2 * np.pi * q[:, 1]),
                  np.sin(np.pi * q[:, 1]) ** 2 * np.sin(2 * np.pi * q[:, 0])], axis=1)
    m = copy_mesh(mesh)
    m.points = p + amp * d * (hi - lo)
    return m


def test_deterministic_and_ids(silo):
    """Two remeshes of the same (moved) input give bit-identical arrays; old particles keep their
    ids and positions (unless reported ``moved``); new particles get fresh ids from ``next_id`` up,
    and ``source`` maps every new row to its old row (-1 for inserted nodes)."""
    moved = _vortex_moved(silo, amp=0.06)
    field = SizeField.silo(0.12, 0.1, 0.04)
    a, ra = remesh(moved, field, next_id=10_000)
    b, rb = remesh(copy_mesh(moved), field, next_id=10_000)
    a.check()
    for name in ("points", "triangles", "boundary_edges", "boundary_markers", "particle_id"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    np.testing.assert_array_equal(ra.source, rb.source)
    np.testing.assert_array_equal(ra.moved, rb.moved)
    assert ra.inserted > 0 or ra.removed > 0          # the motion made it do something

    old = ra.source >= 0
    np.testing.assert_array_equal(a.particle_id[old], moved.particle_id[ra.source[old]])
    still = old & ~ra.moved
    np.testing.assert_array_equal(a.points[still], moved.points[ra.source[still]])
    new_ids = a.particle_id[~old]
    assert ra.removed_orphan == 0 and new_ids.size == ra.inserted
    assert np.all(new_ids >= 10_000) and np.all(new_ids < ra.next_id)
    assert np.unique(a.particle_id).size == a.num_points
    assert np.all(np.diff(ra.source[old]) > 0)        # survivors keep their relative order
    # a second pass continues the numbering
    c, rc = remesh(_vortex_moved(a, amp=0.06), field, next_id=ra.next_id)
    fresh = c.particle_id[rc.source < 0]
    assert np.all(fresh >= ra.next_id)


def test_boundary_coarsening_preserves_volume():
    """Compress the right half of a rectangle 3x in x: top and bottom boundary edges there
    shrink to ~h/3 and are collapsed (area-preserving in plane strain, volume-preserving in
    axisymmetry); interior nodes too close are removed.  Metric: relative volume change of the
    remesh, < 1e-12 (measured ~1e-16); the rectangle's corners (marker changes) survive."""
    h = 0.05
    base = rectangle(1.0, 0.5, h, comm=SELF)
    corners = np.array([[0.0, 0.0], [0.6667, 0.0], [0.6667, 0.5], [0.0, 0.5]])
    for axisymmetric in (False, True):
        m = copy_mesh(base)
        x = m.points[:, 0]
        m.points[:, 0] = np.where(x > 0.5, 0.5 + (x - 0.5) / 3.0, x)
        v0 = m.volume(axisymmetric)
        out, rep = remesh(m, h, axisymmetric=axisymmetric)
        out.check()
        assert rep.removed_boundary > 0 and rep.removed_close > 0
        assert abs(rep.volume_change) / v0 < 1e-12
        assert abs(rep.volume_collapse) / v0 < 1e-12
        assert rep.quality["inverted"] == 0 and rep.quality["min_shape"] > 0.5
        d = np.min(np.hypot(*(out.points[:, None, :] - corners[None, :, :]).transpose(2, 0, 1)), axis=0)
        assert np.all(d < 1e-3)


def test_boundary_recovery_and_fallback():
    """A boundary edge that is not Delaunay (another part of the material 0.05 below it) is
    recovered by splitting it at its midpoint: volume exact (< 1e-15 absolute), markers inherited.
    With recovery disabled (``max_rounds=1``) the classification falls back to locating centroids
    in the old mesh and the weld between the two parts shows up as a reported volume change."""
    P = np.array([[0, 0], [1, 0], [0.5, 0.8],
                  [0, -0.05], [0.5, -0.05], [1, -0.05], [0, -0.8], [1, -0.8]], float)
    T = np.array([[0, 1, 2], [3, 6, 4], [4, 6, 7], [4, 7, 5]])
    E = boundary_edges_of(T)
    mk = np.where((E >= 3).all(axis=1), 3, 2).astype(np.int32)
    pm = ParticleMesh(P, T, E, mk)
    out, rep = remesh(pm, 1.0)
    out.check()
    assert rep.inserted_recovery == 1 and rep.unrecovered_edges == 0 and rep.located_fallback == 0
    assert abs(rep.volume_change) < 1e-15
    upper = (out.points[out.boundary_edges][..., 1] >= 0).all(axis=1)
    assert set(out.boundary_markers[upper].tolist()) == {2}
    assert set(out.boundary_markers[~upper].tolist()) == {3}
    out1, rep1 = remesh(pm, 1.0, max_rounds=1)
    out1.check()
    assert rep1.unrecovered_edges > 0 and rep1.located_fallback > 0
    assert rep1.volume_change == pytest.approx(out1.volume(False) - pm.volume(False), abs=1e-15)
    assert rep1.volume_change > 0.0


@pytest.mark.parametrize("shift", [(0.5, 0.1), (0.43, 0.12), (0.2, 0.2)], ids=["touching", "overlap", "deep"])
def test_overlapping_parts(shift):
    """Two 0.5 x 0.5 blocks (h 0.05) in one particle mesh, the second moved to ``shift`` so that
    it touches (duplicate nodes on a common side) or overlaps the first: a self-intersecting
    boundary that no triangulation can conform to.  Its edges are not split (no blow-up: one
    Delaunay round); the triangles are classified by centroid location in the old mesh, i.e. the
    result is the union.  Metric: volume change of the remesh vs. minus the overlap area
    (the doubly counted volume): within 5 % of the overlap (measured 1.5 % and 6e-13 relative),
    and |change| < 1e-10 when touching (measured 1.4e-13, a sliver at the duplicate nodes);
    valid mesh, no inverted element, min shape > 0.4 (measured >= 0.58)."""
    h = 0.05
    a = rectangle(0.5, 0.5, h, comm=SELF)
    b = rectangle(0.5, 0.5, h, origin=shift, comm=SELF)
    n = a.num_points
    m = ParticleMesh(np.vstack([a.points, b.points]), np.vstack([a.triangles, b.triangles + n]),
                     np.vstack([a.boundary_edges, b.boundary_edges + n]),
                     np.concatenate([a.boundary_markers, b.boundary_markers]))
    out, rep = remesh(m, h)
    out.check()
    overlap = (0.5 - shift[0]) * (0.5 - shift[1])
    print(f"\noverlap {shift}: volume change {rep.volume_change:+.3e} vs -{overlap:.3e}; unrecovered "
          f"{rep.unrecovered_edges}, located {rep.located_fallback}, min shape {rep.quality['min_shape']:.3f}")
    assert rep.rounds == 1 and rep.inserted_recovery == 0
    assert rep.unrecovered_edges > 0 and rep.located_fallback > 0
    if overlap == 0.0:
        assert abs(rep.volume_change) < 1e-10
    else:
        assert abs(rep.volume_change + overlap) < 0.05 * overlap
    assert rep.quality["inverted"] == 0 and rep.quality["min_shape"] > 0.4


def test_size_field_convention():
    """SizeField follows initial.polygon's Threshold field: fine within fine_distance of the
    features, linear over transition, coarse beyond; SizeField.silo matches silo_fill."""
    f = SizeField(0.1, 0.02, fine_near=[(0.0, 0.0), ((1.0, 0.0), (1.0, 1.0))], fine_distance=0.1,
                  transition=0.2)
    p = np.array([[0.05, 0.0], [0.2, 0.0], [0.3, 0.0], [0.5, 0.5], [1.0, 0.5], [0.9, 2.0]])
    # distances: 0.05, 0.2, 0.3, min(0.707, 0.5) = 0.5, 0, hypot(0.1, 1.0) = 1.005
    np.testing.assert_allclose(f(p), [0.02, 0.06, 0.1, 0.1, 0.02, 0.1], rtol=0, atol=1e-15)
    assert SizeField(0.1, 0.02, fine_near=[(0, 0)]).transition == pytest.approx(0.2)
    np.testing.assert_array_equal(SizeField.uniform(0.3)(p), np.full(6, 0.3))
    s = SizeField.silo(0.24, 0.1, 0.025)
    assert s(np.array([[0.1, 0.0]]))[0] == 0.025 and s(np.array([[2.0, 6.0]]))[0] == 0.1
    with pytest.raises(ValueError):
        SizeField(0.1, 0.2, fine_near=[(0, 0)])
    assert np.all(below(0.0)(np.array([[0.0, -1e-9], [0.0, 0.0]])) == [True, False])
    assert np.all(HalfPlane((1.0, 0.0), (1.0, 0.0))(np.array([[2.0, 0.0], [0.5, 0.0]])) == [True, False])


def test_locate_non_convex():
    """locate() finds the containing triangle in a non-convex mesh (the notched block): every
    centroid in its own triangle, points in the notch and outside -> -1."""
    m = notched_block(0.05)
    c = m.centroids()
    np.testing.assert_array_equal(locate(m.points, m.triangles, c), np.arange(m.num_triangles))
    out = np.array([[0.0, 0.2], [0.0, 0.29], [2.0, 2.0], [-0.6, 0.0]])
    np.testing.assert_array_equal(locate(m.points, m.triangles, out), -1)


def test_volumes_and_report_fields():
    """triangle_volumes is Pappus' 2π A r_c in axisymmetry; the report's scalars serialise; an
    empty input and a fully sunk input give an empty mesh; bad options raise."""
    m = rectangle(1.0, 0.5, 0.1, origin=(1.0, 0.0), comm=SELF)
    assert triangle_volumes(m.points, m.triangles, True).sum() == pytest.approx(np.pi * (4 - 1) * 0.5, rel=1e-12)
    out, rep = remesh(m, 0.1)
    d = rep.as_dict()
    assert isinstance(rep, RemeshReport) and "source" not in d and d["nodes_after"] == out.num_points
    assert set(rep.timings) >= {"sink", "triangulation", "classification", "smoothing", "total"}
    gone, rg = remesh(m, 0.1, sinks=[Box()])
    assert gone.num_points == 0 and rg.volume_sink == pytest.approx(0.5, rel=1e-12)
    empty, re = remesh(ParticleMesh.empty(), 0.1)
    assert empty.num_points == 0 and re.volume_before == 0.0
    with pytest.raises(ValueError):
        remesh(m, 0.1, boundary="voronoi")
    with pytest.raises(ValueError):
        remesh(m, -1.0)


# ----------------------------------------------------------------------------- merging
def two_blocks(gap, h=0.05):
    """Two 0.5 x 0.5 blocks side by side, `gap` apart along x, as one particle mesh (free surfaces all round)."""
    a = rectangle(0.5, 0.5, h, comm=SELF)
    b = rectangle(0.5, 0.5, h, origin=(0.5 + gap, 0.0), comm=SELF)
    n = a.num_points
    return ParticleMesh(np.vstack([a.points, b.points]), np.vstack([a.triangles, b.triangles + n]),
                        np.vstack([a.boundary_edges, b.boundary_edges + n]),
                        np.full(a.boundary_markers.size + b.boundary_markers.size, FREE_SURFACE, np.int32))


def _loops(mesh):
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    e = mesh.boundary_edges
    g = coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(mesh.num_points,) * 2)
    labels = connected_components(g, directed=False)[1]
    return np.unique(labels[np.unique(e)]).size


def test_merging_closes_a_narrow_gap():
    """Two blocks 0.1 h apart (h 0.05) are two bodies without merging and one with merge_factor 1: the gap's
    void triangles join, adding the gap's area 0.5 × 0.005 = 2.5e-3 (within 1 %: the Delaunay triangles of the gap
    cover it exactly, the blocks' nodes being aligned), reported as volume_merged; the mesh is valid, one
    boundary loop, min shape > 0.3.  Without compaction that is the volume change; with it (the default) the
    free surface gives it back to rounding, every moved node a boundary node moved inward by at most 0.05 h,
    none at the floor (an obstacle below y = 0), the triangles the same."""
    h, gap = 0.05, 0.005
    mesh = two_blocks(gap, h)
    apart, rep0 = remesh(copy_mesh(mesh), h)
    assert _loops(apart) == 2 and rep0.volume_merged == 0.0
    floor = [lambda p: p[:, 1] < 0.0]
    plain, rep = remesh(copy_mesh(mesh), h, merge_factor=1.0, compact=False, obstacles=floor)
    plain.check()
    assert _loops(plain) == 1
    assert rep.volume_merged == pytest.approx(0.5 * gap, rel=0.01)
    assert rep.volume_change == pytest.approx(rep.volume_merged, rel=1e-9)
    assert rep.quality["inverted"] == 0 and rep.quality["min_shape"] > 0.3

    joined, rep = remesh(copy_mesh(mesh), h, merge_factor=1.0, obstacles=floor)
    joined.check()
    np.testing.assert_array_equal(joined.triangles, plain.triangles)
    assert rep.volume_compacted == pytest.approx(rep.volume_merged, rel=1e-9)
    assert abs(rep.volume_change) < 1e-9 * rep.volume_before
    move = joined.points - plain.points
    moved = np.nonzero(np.hypot(*move.T) > 0.0)[0]
    assert moved.size == rep.compacted_nodes > 0
    assert np.isin(moved, joined.boundary_edges).all()
    assert np.hypot(*move.T).max() <= 0.05 * h * (1 + 1e-9)
    assert (plain.points[moved, 1] > 1e-9).all()
    assert rep.moved[moved].all()
    assert rep.quality["inverted"] == 0 and rep.quality["min_shape"] > 0.3


def test_merging_leaves_wide_gaps_dents_and_obstacles():
    """Not merged: a gap wider than merge_factor · h (0.06 at h 0.05), the 3h-wide notch of a block (a dent of
    one portion), and a narrow gap blocked by an obstacle (a tool in the gap)."""
    h = 0.05
    wide, rep = remesh(two_blocks(0.06, h), h, merge_factor=1.0)
    assert _loops(wide) == 2 and rep.volume_merged == 0.0
    _, rep = remesh(notched_block(h), h, merge_factor=1.0)
    assert rep.volume_merged == 0.0
    blocked, rep = remesh(two_blocks(0.01, h), h, merge_factor=1.0,
                          obstacles=[lambda p: (p[:, 0] > 0.499) & (p[:, 0] < 0.511)])
    assert _loops(blocked) == 2 and rep.volume_merged == 0.0


def test_merging_fills_an_enclosed_pocket_only_when_small():
    """A block (h 0.05) with a hole cut out of its triangles: a pocket of area < (merge_factor h)^2 is filled
    (the enclosed-pocket rule) and the volume created is exactly its area; a larger one (radius 0.08) stays."""
    h = 0.05
    block = rectangle(0.5, 0.5, h, comm=SELF)
    centroids = block.points[block.triangles].mean(axis=1)
    distance = np.hypot(*(centroids - 0.25).T)
    for radius, filled in ((0.02, True), (0.08, False)):
        cut = distance < radius
        triangles = block.triangles[~cut]
        edges = boundary_edges_of(triangles)
        holed = ParticleMesh(block.points.copy(), triangles, edges, np.full(len(edges), FREE_SURFACE, np.int32),
                             block.particle_id.copy())
        hole = triangle_volumes(block.points, block.triangles[cut]).sum()
        assert 0.0 < hole
        out, rep = remesh(holed, h, merge_factor=1.0)
        out.check()
        if filled:
            assert hole < h**2
            assert _loops(out) == 1 and rep.volume_merged == pytest.approx(hole, rel=1e-6)
        else:
            assert hole > h**2
            assert _loops(out) == 2 and rep.volume_merged == 0.0


def test_a_film_too_thin_to_mesh_tears():
    """Beside a block (h 0.05) a film 3 h long and 0.002 h thick, one element across: its six triangles have all
    three vertices on the boundary and shape ~0.002 (< TEAR_SHAPE).  The remesh drops them (their area
    3 h × 0.002 h, reported as volume_torn, the only volume change) and their nodes with them; the block stays."""
    h = 0.05
    block = rectangle(0.5, 0.5, h, comm=SELF)
    thickness = 0.002 * h
    x = 0.6 + h * np.arange(4)
    film = np.vstack([np.stack([x, np.zeros(4)], 1), np.stack([x, np.full(4, thickness)], 1)])
    n = block.num_points
    quads = [(n + i, n + i + 1, n + 5 + i, n + 4 + i) for i in range(3)]
    film_triangles = np.array([t for a, b, c, d in quads for t in ((a, b, c), (a, c, d))])
    points = np.vstack([block.points, film])
    triangles = np.vstack([block.triangles, film_triangles])
    assert (triangle_volumes(points, film_triangles) > 0).all()
    boundary = boundary_edges_of(triangles)
    with_film = ParticleMesh(points, triangles, boundary, np.full(len(boundary), FREE_SURFACE, np.int32),
                             np.arange(points.shape[0]))
    out, rep = remesh(with_film, h)
    out.check()
    torn = 3 * h * thickness
    assert rep.torn_triangles >= 6 and rep.volume_torn == pytest.approx(torn, rel=1e-6)
    assert rep.volume_change == pytest.approx(-torn, rel=1e-6)
    assert out.volume(False) == pytest.approx(0.25, rel=1e-9)
    assert out.points[:, 0].max() <= 0.5 + 1e-12


def test_boundary_neighbourhood_through_a_pinch():
    """A square loop 0-1-2-3 and a pentagon 3-4-5-6-7 touching at node 3 (non-manifold): within 3 boundary edges
    of node 1 are 0, 2, 3 and, through the pinch, 4 and 7; nodes 5 and 6 (4 edges away) are not."""
    from dolfinx_pfem.meshing.remesh.merge import boundary_neighbourhood

    boundary = np.array([[0, 1], [1, 2], [2, 3], [3, 0], [3, 4], [4, 5], [5, 6], [6, 7], [7, 3]])
    reach = boundary_neighbourhood(boundary, 9).toarray() != 0
    assert reach[1, [0, 1, 2, 3, 4, 7]].all() and not reach[1, [5, 6, 8]].any()
    assert (reach == reach.T).all()
