"""Tests for dolfinx_pfem.meshing: particle-mesh data, gmsh initial meshes, quality, DOLFINx bridge.

The gmsh/numpy tests build on ``MPI.COMM_SELF`` (so they also pass if run on every rank) and are
marked ``serial``; the DOLFINx-bridge tests are collective and run serial and under ``mpirun -n 2``.
"""

import math

import numpy as np
import pytest
import ufl
from mpi4py import MPI

from dolfinx_pfem.meshing import (AXIS, BOTTOM, FLOOR, FREE_SURFACE, OUTLET, WALL, ParticleMesh,
                                  boundary_edges_of, column, element_size, quality_report,
                                  rectangle, silo_fill)
from dolfinx_pfem.meshing.initial import SILO_FINE_DISTANCE, SILO_TRANSITION
from dolfinx_pfem.meshing.quality import inverted_count, min_angles, shape_metric

SELF = MPI.COMM_SELF
# the quick silo of the report (R 1.0, H 2.0, r_o 0.12, size 0.1, fine 0.04)
R, H, RO, SIZE, FINE = 1.0, 2.0, 0.12, 0.1, 0.04


@pytest.fixture(scope="module")
def silo():
    return silo_fill(R, H, RO, SIZE, FINE, comm=SELF)


# ----------------------------------------------------------------------------- quality (numpy)
@pytest.mark.serial
def test_quality_known_triangles():
    s3 = math.sqrt(3.0)
    pts = np.array([[0, 0], [1, 0], [0.5, s3 / 2], [0, 1]], dtype=float)
    equi, right, flipped = [0, 1, 2], [0, 1, 3], [0, 3, 1]
    q = shape_metric(pts, [equi, right, flipped])
    np.testing.assert_allclose(q, [1.0, s3 / 2, -s3 / 2], rtol=0, atol=1e-14)   # 4√3·(1/2)/4
    np.testing.assert_allclose(min_angles(pts, [equi, right, flipped]), [60.0, 45.0, 45.0], atol=1e-12)
    assert inverted_count(pts, [equi, right]) == 0
    rep = quality_report(pts, [equi, right, flipped])
    assert rep["inverted"] == 1
    assert rep["min_angle_deg"] == pytest.approx(45.0, abs=1e-12)
    assert rep["min_shape"] == pytest.approx(-s3 / 2, abs=1e-14)
    assert rep["mean_shape"] == pytest.approx(1.0 / 3.0, abs=1e-14)
    degenerate = np.array([[0, 0], [1, 0], [2, 0]], float)
    assert shape_metric(degenerate, [[0, 1, 2]])[0] == 0.0
    assert inverted_count(degenerate, [[0, 1, 2]]) == 1
    assert quality_report(pts, np.empty((0, 3), int))["inverted"] == 0


# ----------------------------------------------------------------------------- ParticleMesh (numpy)
@pytest.mark.serial
def test_particle_mesh_basics():
    # unit square split into two CCW triangles, plus the triangle (1,0),(2,0),(1,1) for Pappus
    pts = np.array([[0, 0], [1, 0], [1, 1], [0, 1], [2, 0]], float)
    tri = np.array([[0, 1, 2], [0, 2, 3], [1, 4, 2]])
    e, owner = boundary_edges_of(tri, return_triangle=True)
    assert {tuple(x) for x in e} == {(0, 1), (1, 4), (4, 2), (2, 3), (3, 0)}
    for (a, b), t in zip(e, owner):            # material (the third vertex) on the left
        c = (set(tri[t]) - {a, b}).pop()
        u, w = pts[b] - pts[a], pts[c] - pts[a]
        assert u[0] * w[1] - u[1] * w[0] > 0
    m = ParticleMesh(pts, tri, e, np.ones(len(e), np.int32))
    m.check()
    np.testing.assert_array_equal(m.particle_id, np.arange(5))
    assert m.volume(axisymmetric=False) == pytest.approx(1.5, abs=1e-15)
    # square: 2π ∫ r dA = π; triangle: 2π · 1/2 · 4/3
    assert m.volume(axisymmetric=True) == pytest.approx(math.pi + 4 * math.pi / 3, rel=1e-14)
    np.testing.assert_allclose(element_size(pts, tri), [math.sqrt(2)] * 3, rtol=1e-15)
    with pytest.raises(ValueError):
        ParticleMesh(pts, tri[:, [0, 2, 1]], e, np.ones(len(e))).check()       # clockwise
    with pytest.raises(ValueError):
        ParticleMesh(pts, tri, e[:-1], np.ones(len(e) - 1)).check()            # edge missing
    with pytest.raises(ValueError):
        ParticleMesh(pts, tri, particle_id=np.arange(4))


# ----------------------------------------------------------------------------- gmsh builders
@pytest.mark.serial
def test_silo_volume_orientation_quality(silo):
    silo.check()                                  # CCW, boundary = oriented boundary of triangles
    assert silo.areas().min() > 0
    assert silo.volume(axisymmetric=True) == pytest.approx(math.pi * R**2 * H, rel=1e-10)
    assert silo.volume(axisymmetric=False) == pytest.approx(R * H, rel=1e-12)
    rep = quality_report(silo.points, silo.triangles)
    assert rep["inverted"] == 0 and rep["min_shape"] > 0.3 and rep["min_angle_deg"] > 20
    assert rep["mean_shape"] > 0.9


@pytest.mark.serial
def test_silo_markers_cover_boundary(silo):
    assert (AXIS, WALL, BOTTOM, OUTLET, FREE_SURFACE) == (1, 2, 3, 4, 5)
    hit = np.nonzero((silo.points[:, 0] == RO) & (silo.points[:, 1] == 0.0))[0]
    assert hit.size == 1                          # a node exactly at the gate edge
    assert hit[0] in silo.boundary_nodes(OUTLET) and hit[0] in silo.boundary_nodes(BOTTOM)
    L = silo.boundary_lengths()
    expected = {AXIS: H, WALL: H, BOTTOM: R - RO, OUTLET: RO, FREE_SURFACE: R}
    assert set(L) == set(expected)
    for k, v in expected.items():
        assert abs(L[k] - v) <= 1e-12, (k, L[k], v)
    p = silo.points
    for k, coord, value in [(AXIS, 0, 0.0), (WALL, 0, R), (BOTTOM, 1, 0.0), (OUTLET, 1, 0.0),
                            (FREE_SURFACE, 1, H)]:
        assert np.all(p[silo.boundary_nodes(k), coord] == value), k
    assert np.all(p[silo.boundary_nodes(OUTLET), 0] <= RO)
    assert np.all(p[silo.boundary_nodes(BOTTOM), 0] >= RO)


@pytest.mark.serial
def test_silo_size_field(silo):
    h = silo.element_size()
    c = silo.centroids()
    d = np.hypot(np.maximum(c[:, 0] - RO, 0.0), c[:, 1])     # distance to the outlet segment
    near = d < 0.25 * RO * SILO_FINE_DISTANCE  # well inside the fine zone
    bulk = d > (SILO_FINE_DISTANCE + SILO_TRANSITION) * RO + SIZE  # beyond the transition
    assert near.sum() > 50 and bulk.sum() > 50
    assert h[near].mean() <= 1.5 * FINE
    assert 0.7 * SIZE <= h[bulk].mean() <= 1.5 * SIZE


@pytest.mark.serial
def test_builders_rectangle_column_deterministic():
    W, Hh, x0, y0 = 1.3, 0.7, -0.4, 2.0
    m = rectangle(W, Hh, 0.1, fine_size=0.02, fine_near=[(x0 + W, y0)], origin=(x0, y0), comm=SELF)
    m.check()
    assert m.volume(axisymmetric=False) == pytest.approx(W * Hh, rel=1e-14)
    L = m.boundary_lengths()
    for k, v in {AXIS: Hh, WALL: Hh, BOTTOM: W, FREE_SURFACE: W}.items():
        assert abs(L[k] - v) <= 1e-12
    h, c = m.element_size(), m.centroids()
    dist = np.hypot(c[:, 0] - (x0 + W), c[:, 1] - y0)
    assert h[dist < 0.05].mean() < 0.5 * h[dist > 0.5].mean()
    m2 = rectangle(W, Hh, 0.1, fine_size=0.02, fine_near=[(x0 + W, y0)], origin=(x0, y0), comm=SELF)
    np.testing.assert_array_equal(m.points, m2.points)
    np.testing.assert_array_equal(m.triangles, m2.triangles)
    np.testing.assert_array_equal(m.boundary_markers, m2.boundary_markers)

    col = column(0.5, 1.0, 0.1, comm=SELF)
    col.check()
    L = col.boundary_lengths()
    assert set(L) == {AXIS, FLOOR, FREE_SURFACE}
    assert abs(L[AXIS] - 1.0) <= 1e-12 and abs(L[FLOOR] - 0.5) <= 1e-12
    assert abs(L[FREE_SURFACE] - 1.5) <= 1e-12
    assert quality_report(col.points, col.triangles)["min_shape"] > 0.5
    assert 0.7 * 0.1 <= col.element_size().mean() <= 1.5 * 0.1


def test_builders_only_rank0_meshes():
    comm = MPI.COMM_WORLD
    m = column(0.3, 0.3, 0.1, comm=comm)
    assert (m.num_points > 0) == (comm.rank == 0)
    assert m.triangles.shape[1] == 3 and m.points.shape[1] == 2


# ----------------------------------------------------------------------------- DOLFINx bridge
def _shared_particles(builder):
    """Build on rank 0 and broadcast, so each rank can check its local part against the truth."""
    comm = MPI.COMM_WORLD
    pm = builder() if comm.rank == 0 else None
    return comm.bcast(pm, root=0)


def _permuted(pm, extra_isolated=False):
    """The same mesh with non-trivial particle ids (and optionally one isolated particle)."""
    rng = np.random.default_rng(3)
    pts = pm.points
    if extra_isolated:
        pts = np.vstack([pts, [[0.5 * R, 0.5 * H]]])
    pid = 7 + 3 * rng.permutation(pts.shape[0]).astype(np.int64)
    return ParticleMesh(pts, pm.triangles, pm.boundary_edges, pm.boundary_markers, pid)


def test_to_dolfinx_area_and_tagged_lengths():
    from dolfinx import fem
    from dolfinx_pfem.meshing.to_dolfinx import to_dolfinx_mesh
    comm = MPI.COMM_WORLD
    pm = _shared_particles(lambda: _permuted(silo_fill(R, H, RO, SIZE, FINE, comm=SELF)))
    dm = to_dolfinx_mesh(comm, pm if comm.rank == 0 else None)
    msh = dm.mesh
    one = fem.Constant(msh, 1.0)
    area = comm.allreduce(fem.assemble_scalar(fem.form(one * ufl.dx(domain=msh))), op=MPI.SUM)
    assert abs(area - pm.volume(False)) <= 1e-12 * pm.volume(False)
    r = ufl.SpatialCoordinate(msh)[0]
    vol = comm.allreduce(fem.assemble_scalar(fem.form(2 * math.pi * r * ufl.dx(domain=msh))), op=MPI.SUM)
    assert abs(vol - pm.volume(True)) <= 1e-12 * pm.volume(True)
    ds = ufl.Measure("ds", domain=msh, subdomain_data=dm.facet_tags)
    for k, v in pm.boundary_lengths().items():
        Lk = comm.allreduce(fem.assemble_scalar(fem.form(one * ds(k))), op=MPI.SUM)
        assert abs(Lk - v) <= 1e-12, (k, Lk, v)
    untagged = comm.allreduce(fem.assemble_scalar(fem.form(one * ds)), op=MPI.SUM)
    assert abs(untagged - sum(pm.boundary_lengths().values())) <= 1e-12
    idx = dm.facet_tags.indices
    assert np.all(np.diff(idx) > 0)
    assert dm.facet_tags.dim == 1


def test_to_dolfinx_maps_nodes_and_cells():
    from dolfinx_pfem.meshing.to_dolfinx import to_dolfinx_mesh
    comm = MPI.COMM_WORLD
    pm = _shared_particles(lambda: _permuted(column(0.4, 0.6, 0.1, comm=SELF)))
    dm = to_dolfinx_mesh(comm, pm if comm.rank == 0 else None)
    x = dm.mesh.geometry.x
    row_of = dict(zip(pm.particle_id.tolist(), range(pm.num_points)))
    rows = np.array([row_of[p] for p in dm.node_particle])
    np.testing.assert_array_equal(x[:, :2], pm.points[rows])
    assert np.all(x[:, 2] == 0.0)
    n_cells = dm.mesh.topology.index_map(2).size_local + dm.mesh.topology.index_map(2).num_ghosts
    assert dm.cell_input.shape == (n_cells,)
    g = dm.mesh.geometry.dofmap.array.reshape(-1, 3)
    got = np.sort(dm.node_particle[g], axis=1)
    want = np.sort(pm.particle_id[pm.triangles[dm.cell_input]], axis=1)
    np.testing.assert_array_equal(got, want)
    n_owned = comm.allreduce(dm.num_cells_owned, op=MPI.SUM)
    assert n_owned == pm.num_triangles


def test_p1_transfer_by_particle_id():
    from dolfinx import fem
    from dolfinx_pfem.meshing.to_dolfinx import (gather_p1, p1_dofs_to_particles, scatter_p1,
                                                 to_dolfinx_mesh)
    comm = MPI.COMM_WORLD
    pm = _shared_particles(lambda: _permuted(silo_fill(R, H, RO, SIZE, FINE, comm=SELF),
                                             extra_isolated=True))
    dm = to_dolfinx_mesh(comm, pm if comm.rank == 0 else None)
    V = fem.FunctionSpace(dm.mesh, ("Lagrange", 1))
    dp = p1_dofs_to_particles(V, dm.node_particle)
    u = fem.Function(V)
    u.interpolate(lambda x: x[0] * x[1])
    by_row = gather_p1(u, V, dp, order=pm.particle_id)
    by_id = gather_p1(u.x.array, V, dp)
    if comm.rank == 0:
        exact = pm.points[:, 0] * pm.points[:, 1]
        assert by_row.shape == (pm.num_points, 1)
        # interpolation pushes reference points forward, so x*y is exact only to round-off
        np.testing.assert_allclose(by_row[:-1, 0], exact[:-1], rtol=0, atol=1e-14)
        assert np.isnan(by_row[-1, 0])                            # the isolated particle
        srt = np.argsort(pm.particle_id[:-1])
        np.testing.assert_allclose(by_id[:, 0], exact[:-1][srt], rtol=0, atol=1e-14)
    else:
        assert by_row is None and by_id is None

    W = fem.VectorFunctionSpace(dm.mesh, ("Lagrange", 1))
    dw = p1_dofs_to_particles(W, dm.node_particle)
    assert dw.shape == (W.dofmap.index_map.size_local + W.dofmap.index_map.num_ghosts,)
    w = fem.Function(W)
    w.interpolate(lambda x: np.vstack([x[0], x[1]]))
    xy = gather_p1(w, W, dw, order=pm.particle_id)
    if comm.rank == 0:
        np.testing.assert_allclose(xy[:-1], pm.points[:-1], rtol=0, atol=1e-14)
    # and back: particle-ordered values on rank 0 -> every local dof (owned and ghost)
    vals = 10.0 * pm.points if comm.rank == 0 else None
    w2 = fem.Function(W)
    scatter_p1(vals, pm.particle_id if comm.rank == 0 else None, W, dw, out=w2)
    row_of = dict(zip(pm.particle_id.tolist(), range(pm.num_points)))
    rows = np.array([row_of[p] for p in dw], dtype=np.int64)
    np.testing.assert_array_equal(w2.x.array.reshape(-1, 2), 10.0 * pm.points[rows])   # exact copy
    np.testing.assert_allclose(w2.x.array, 10.0 * w.x.array, rtol=0, atol=1e-13)


def test_new_ufl_domain_per_mesh():
    """Two meshes alive at once integrate over themselves (reference §0.13)."""
    from dolfinx import fem
    from dolfinx_pfem.meshing.to_dolfinx import to_dolfinx_mesh
    comm = MPI.COMM_WORLD
    a = to_dolfinx_mesh(comm, column(1.0, 1.0, 0.25, comm=SELF) if comm.rank == 0 else None)
    b = to_dolfinx_mesh(comm, column(2.0, 1.0, 0.25, comm=SELF) if comm.rank == 0 else None)
    assert a.mesh.ufl_domain() is not b.mesh.ufl_domain()
    area = [comm.allreduce(fem.assemble_scalar(fem.form(fem.Constant(m.mesh, 1.0) * ufl.dx(domain=m.mesh))),
                           op=MPI.SUM) for m in (a, b)]
    assert area == pytest.approx([1.0, 2.0], abs=1e-13)


def _bow_tie(n: int = 6) -> ParticleMesh:
    """Two unit squares of n×n right triangles meeting at the single vertex (1, 1) (a pinch)."""
    ticks = np.linspace(0.0, 1.0, n + 1)
    gx, gy = np.meshgrid(ticks, ticks)
    square = np.column_stack([gx.ravel(), gy.ravel()])
    i, j = np.meshgrid(np.arange(n), np.arange(n))
    a = (j * (n + 1) + i).ravel()
    tris = np.concatenate([np.column_stack([a, a + 1, a + n + 2]), np.column_stack([a, a + n + 2, a + n + 1])])
    corner = n * (n + 1) + n                                   # (1, 1) in the first square, (0, 0) in the second
    # rows of the second square's points: its (0, 0) is the corner, the others follow the first square's
    second = np.concatenate([[corner], square.shape[0] + np.arange(square.shape[0] - 1)])
    points = np.vstack([square, (square + 1.0)[1:]])
    tris = np.vstack([tris, second[tris]])
    edges = boundary_edges_of(tris)
    return ParticleMesh(points, tris, edges, np.full(edges.shape[0], FREE_SURFACE, np.int32))


@pytest.mark.serial
def test_pinch_groups_of_a_bow_tie():
    from dolfinx_pfem.meshing.to_dolfinx import _pinch_groups
    pm = _bow_tie(3)
    pm.check()
    label = _pinch_groups(pm.triangles)
    at_pinch = np.any(pm.triangles == 15, axis=1)   # (1, 1) is row 3·4 + 3
    assert at_pinch.sum() == 4                        # two triangles of each fan
    assert np.unique(label[at_pinch]).size == 1 and np.all(label[~at_pinch] == -1)
    assert np.all(_pinch_groups(pm.triangles[:18]) == -1)   # the first square alone: no pinch


def test_pinch_vertex_stays_one_vertex():
    """Under `mpirun -n 2` the default partitioner puts each square of a bow-tie on its own rank and DOLFINx
    then owns the pinch vertex twice (7·7·2 − 1 points, one more vertex); the pinch-safe partitioner keeps
    the pinch's fans on one rank: one vertex, one P1 dof per particle, the state gathered once per particle."""
    from dolfinx import fem
    from dolfinx import mesh as dmesh
    from dolfinx_pfem.meshing.to_dolfinx import gather_p1, p1_dofs_to_particles, to_dolfinx_mesh
    comm = MPI.COMM_WORLD
    pm = _bow_tie()
    if comm.size == 2:
        default = to_dolfinx_mesh(comm, pm if comm.rank == 0 else None, partitioner=dmesh.create_cell_partitioner())
        assert default.mesh.topology.index_map(0).size_global == pm.num_points + 1   # the failure guarded against
    for ghost_mode in (dmesh.GhostMode.shared_facet, dmesh.GhostMode.none):
        dm = to_dolfinx_mesh(comm, pm if comm.rank == 0 else None, ghost_mode=ghost_mode)
        assert dm.mesh.topology.index_map(0).size_global == pm.num_points
        assert comm.allreduce(dm.num_cells_owned, op=MPI.SUM) == pm.num_triangles
        V = fem.FunctionSpace(dm.mesh, ("Lagrange", 1))
        assert V.dofmap.index_map.size_global == pm.num_points
        area = comm.allreduce(fem.assemble_scalar(fem.form(fem.Constant(dm.mesh, 1.0) * ufl.dx(domain=dm.mesh))),
                              op=MPI.SUM)
        assert area == pytest.approx(2.0, abs=1e-13)
        u = fem.Function(V)
        u.interpolate(lambda x: x[0] + 10 * x[1])
        by_row = gather_p1(u, V, p1_dofs_to_particles(V, dm.node_particle), order=pm.particle_id)
        if comm.rank == 0:
            np.testing.assert_allclose(by_row[:, 0], pm.points[:, 0] + 10 * pm.points[:, 1], rtol=0, atol=1e-13)
