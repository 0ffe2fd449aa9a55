"""The one place in :mod:`dolfinx_pfem.meshing` that knows DOLFINx (0.5.2, Debian build).

:func:`to_dolfinx_mesh` turns rank 0's :class:`~.particles.ParticleMesh` into a distributed
DOLFINx mesh with facet tags from the boundary markers, plus the maps that let nodal data travel
by particle id and cell data by input triangle.  :func:`p1_dofs_to_particles`, :func:`gather_p1`
and :func:`scatter_p1` move P1 (scalar or vector) nodal values between a DOLFINx function and
particle-ordered arrays on rank 0.

Facts this relies on (reference/dolfinx-0.5.2.md §0.7, §0.13, §3.5):

- ``create_mesh`` reorders nodes and cells; ``geometry.input_global_indices`` (a list) gives the
  input row per local geometry node, ``topology.original_cell_index`` the input row per local
  cell (owned, then ghost).  Nodes no triangle uses are dropped.
- a **new** ``ufl.Mesh`` per ``create_mesh`` call (reusing one silently rebinds old forms).
- facet tags: ``dolfinx.io.utils.distribute_entity_data`` (the wrapper, not ``dolfinx.io``'s raw
  C++ one) on pairs of *input rows*, then ``meshtags_from_entities`` (which sorts).
- a vertex is shared between ranks only through a shared facet: where triangles meet at a vertex
  only (a pinch) and the fans land on different ranks, each rank owns a copy, the fans are
  decoupled and the particle is gathered twice (measured on a bow-tie, 7 points -> 8 vertices on
  2 ranks). :func:`pinch_safe_partitioner` keeps such fans together.
- the partitioner's result is one row per local cell, the owner first, then (ghosted modes) the
  ranks owning its facet neighbours.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import ufl
from mpi4py import MPI

from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from dolfinx import cpp, fem
from dolfinx import mesh as dmesh
from dolfinx.io.utils import distribute_entity_data

from .particles import ParticleMesh
from .remesh import pinch_vertices

__all__ = ["DolfinxMesh", "to_dolfinx_mesh", "pinch_safe_partitioner", "p1_dofs_to_particles", "gather_p1",
           "scatter_p1"]


@dataclass
class DolfinxMesh:
    """A distributed DOLFINx mesh and its links back to the particle mesh.

    Attributes:
        mesh: the ``dolfinx.mesh.Mesh``.
        facet_tags: ``MeshTags`` of dimension 1, values = the particle mesh's boundary markers.
        node_particle: ``(n_geometry_nodes_local,) int64``, particle id of each local geometry
            node (owned and ghost), i.e. of each row of ``mesh.geometry.x``.
        cell_input: ``(n_cells_local,) int64``, row in ``ParticleMesh.triangles`` of each local
            cell (owned, then ghost).
    """

    mesh: dmesh.Mesh
    facet_tags: object
    node_particle: np.ndarray
    cell_input: np.ndarray

    @property
    def num_cells_owned(self) -> int:
        return int(self.mesh.topology.index_map(self.mesh.topology.dim).size_local)


def _edges(cells: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The three edges of each triangle as sorted vertex pairs ``(3m, 2)`` and their triangle ``(3m,)``."""
    edges = np.sort(np.concatenate([cells[:, [0, 1]], cells[:, [1, 2]], cells[:, [2, 0]]]), axis=1)
    return edges, np.tile(np.arange(cells.shape[0]), 3)


def _pinch_groups(cells: np.ndarray) -> np.ndarray:
    """Per triangle, the label of its group of triangles that must share a rank, or -1.

    A pinch is a vertex with more than two boundary edges (triangles meeting there at a point only);
    every triangle at a pinch joins the pinch's group, and groups sharing a triangle merge.
    """
    n_vertices = int(cells.max()) + 1
    pinch = pinch_vertices(cells, n_vertices)
    label = np.full(cells.shape[0], -1)
    at_pinch = pinch[cells]
    if not at_pinch.any():
        return label
    tri, corner = np.nonzero(at_pinch)
    m = cells.shape[0]
    graph = coo_matrix((np.ones(tri.size), (tri, m + cells[tri, corner])), shape=(m + n_vertices,) * 2)
    _, component = connected_components(graph, directed=False)
    touched = at_pinch.any(axis=1)
    label[touched] = component[:m][touched]
    return label


def pinch_safe_partitioner(comm, nparts: int, tdim: int, cells, ghost_mode):
    """DOLFINx's default cell partitioner, with all triangles at a pinch vertex sent to one rank.

    A 0.5.2 partitioner ``f(comm, nparts, tdim, cells, ghost_mode) -> AdjacencyList_int32``. Each
    pinch group goes to the rank most of its triangles were given; ghost ranks are then recomputed
    as the owners of each triangle's facet neighbours. A pinch is seen only if its triangles are
    on one process, as here, where rank 0 holds the whole mesh.
    """
    destinations = dmesh.create_cell_partitioner()(comm, nparts, tdim, cells, ghost_mode)
    if nparts == 1 or cells.num_nodes == 0:
        return destinations
    triangles = np.asarray(cells.array, dtype=np.int64).reshape(-1, 3)
    group = _pinch_groups(triangles)
    owner = np.asarray(destinations.array)[np.asarray(destinations.offsets)[:-1]].copy()
    grouped = np.flatnonzero(group >= 0)
    if grouped.size == 0:
        return destinations
    groups, member = np.unique(group[grouped], return_inverse=True)
    votes = np.zeros((groups.size, nparts), dtype=np.int64)
    np.add.at(votes, (member, owner[grouped]), 1)
    new_owner = owner.copy()
    new_owner[grouped] = np.argmax(votes, axis=1)[member]
    if np.array_equal(new_owner, owner):
        return destinations
    rows = [np.column_stack([np.arange(owner.size), new_owner])]
    if ghost_mode != dmesh.GhostMode.none:
        edges, triangle = _edges(triangles)
        order = np.lexsort((edges[:, 1], edges[:, 0]))
        edges, triangle = edges[order], triangle[order]
        twin = np.flatnonzero(np.all(edges[1:] == edges[:-1], axis=1))
        a, b = triangle[twin], triangle[twin + 1]
        across = new_owner[a] != new_owner[b]
        ghosts = np.unique(np.column_stack([np.concatenate([a[across], b[across]]),
                                            np.concatenate([new_owner[b[across]], new_owner[a[across]]])]), axis=0)
        rows.append(ghosts)
    pairs = np.concatenate(rows)
    pairs = pairs[np.lexsort((np.arange(pairs.shape[0]), pairs[:, 0]))]   # by triangle, the owner row first
    offsets = np.concatenate([[0], np.cumsum(np.bincount(pairs[:, 0], minlength=owner.size))])
    return cpp.graph.AdjacencyList_int32(np.ascontiguousarray(pairs[:, 1], dtype=np.int32),
                                         np.ascontiguousarray(offsets, dtype=np.int32))


def to_dolfinx_mesh(comm: MPI.Intracomm, particles: ParticleMesh | None, *,
                    ghost_mode: dmesh.GhostMode = dmesh.GhostMode.shared_facet,
                    partitioner=pinch_safe_partitioner) -> DolfinxMesh:
    """Build the DOLFINx mesh of rank 0's ``particles`` (collective on ``comm``).

    Only rank 0's ``particles`` is read; the other ranks may pass ``None`` or anything, and pass
    empty arrays to ``create_mesh``, which distributes with ``partitioner`` (a 0.5.2
    ``f(comm, nparts, tdim, cells, ghost_mode)``; by default :func:`pinch_safe_partitioner`).
    """
    root = comm.rank == 0
    if root:
        points = np.ascontiguousarray(particles.points, dtype=np.float64)
        cells = np.ascontiguousarray(particles.triangles, dtype=np.int64)
        facets = np.ascontiguousarray(particles.boundary_edges, dtype=np.int64).reshape(-1, 2)
        markers = np.ascontiguousarray(particles.boundary_markers, dtype=np.int32)
        pid = np.ascontiguousarray(particles.particle_id, dtype=np.int64)
    else:
        points, cells = np.empty((0, 2), np.float64), np.empty((0, 3), np.int64)
        facets, markers = np.empty((0, 2), np.int64), np.empty(0, np.int32)
        pid = None
    pid = comm.bcast(pid, root=0)   # input row -> particle id, needed wherever a node lands

    # A new domain object every call, its coordinate element as FFCx completes it when it compiles a form on it
    # (equispaced P1, the same points): a form compiled on the first mesh then has the signature of the later
    # meshes' forms (tests/test_compiled_forms.py on an empty JIT cache).
    domain = ufl.Mesh(ufl.VectorElement("Lagrange", "triangle", 1, variant="equispaced"))
    msh = dmesh.create_mesh(comm, cells, points, domain, ghost_mode=ghost_mode, partitioner=partitioner)

    input_rows = np.asarray(msh.geometry.input_global_indices, dtype=np.int64)
    node_particle = pid[input_rows]
    cell_input = np.asarray(msh.topology.original_cell_index, dtype=np.int64).copy()

    local_ent, local_val = distribute_entity_data(msh, 1, facets, markers)
    msh.topology.create_connectivity(1, 2)
    adj = cpp.graph.AdjacencyList_int32(np.asarray(local_ent, dtype=np.int32).reshape(-1, 2))
    tags = dmesh.meshtags_from_entities(msh, 1, adj, np.asarray(local_val, dtype=np.int32))
    tags.name = "boundary"
    return DolfinxMesh(mesh=msh, facet_tags=tags, node_particle=node_particle, cell_input=cell_input)


def _num_blocks(V: fem.FunctionSpace) -> int:
    imap = V.dofmap.index_map
    return int(imap.size_local + imap.num_ghosts)


def p1_dofs_to_particles(V: fem.FunctionSpace, node_particle: np.ndarray) -> np.ndarray:
    """Particle id of each local dof block (owned then ghost) of a P1 space (scalar or vector).

    Uses ``dof_to_particle[V.dofmap.list.array] = node_particle[mesh.geometry.dofmap.array]``:
    both are cell-major with the same local vertex order for P1 on P1 geometry.
    """
    dofs = V.dofmap.list.array
    geom = V.mesh.geometry.dofmap.array
    if len(dofs) != len(geom):
        raise ValueError(f"not a P1 space on a P1 geometry: dofmap has {len(dofs)} entries, "
                         f"geometry dofmap {len(geom)}")
    out = np.full(_num_blocks(V), -1, dtype=np.int64)
    out[dofs] = np.asarray(node_particle, dtype=np.int64)[geom]
    if out.size and out.min() < 0:
        raise RuntimeError("some P1 dofs are in no cell")
    return out


def _blocks(values_local, V) -> np.ndarray:
    arr = values_local.x.array if hasattr(values_local, "x") else np.asarray(values_local)
    bs = V.dofmap.index_map_bs
    return arr.reshape(-1, bs)


def gather_p1(values_local, V: fem.FunctionSpace, dof_particle: np.ndarray, *,
              order: np.ndarray | None = None, root: int = 0) -> np.ndarray | None:
    """Gather a P1 field to ``root`` as an ``(n, bs)`` array indexed by particle (collective).

    ``values_local`` is a ``Function`` or its local array (owned + ghost, ``bs`` per block); only
    owned blocks are sent.  On ``root`` the rows are sorted by ascending particle id (every
    particle in the mesh once), or, if ``order`` (particle ids, e.g. ``ParticleMesh.particle_id``)
    is given, row ``i`` is particle ``order[i]``'s value and NaN for particles not in the mesh
    (isolated ones).  Other ranks get ``None``.
    """
    comm = V.mesh.comm
    n_owned = V.dofmap.index_map.size_local
    vals = np.ascontiguousarray(_blocks(values_local, V)[:n_owned])
    ids = np.ascontiguousarray(np.asarray(dof_particle, dtype=np.int64)[:n_owned])
    all_ids = comm.gather(ids, root=root)
    all_vals = comm.gather(vals, root=root)
    if comm.rank != root:
        return None
    ids = np.concatenate(all_ids)
    vals = np.concatenate(all_vals).reshape(ids.shape[0], -1)
    srt = np.argsort(ids, kind="stable")
    ids, vals = ids[srt], vals[srt]
    if ids.size > 1 and np.any(ids[1:] == ids[:-1]):
        raise RuntimeError("a particle is owned by more than one dof")
    if order is None:
        return vals
    order = np.asarray(order, dtype=np.int64)
    out = np.full((order.shape[0], vals.shape[1]), np.nan, dtype=vals.dtype)
    pos = np.searchsorted(ids, order)
    pos_c = np.minimum(pos, max(ids.size - 1, 0))
    found = (pos < ids.size) & (ids[pos_c] == order) if ids.size else np.zeros(order.shape, bool)
    out[found] = vals[pos_c[found]]
    return out


def scatter_p1(values_root: np.ndarray | None, ids_root: np.ndarray | None, V: fem.FunctionSpace,
               dof_particle: np.ndarray, out=None, *, root: int = 0) -> np.ndarray:
    """The inverse of :func:`gather_p1` (collective): from ``values_root (n, bs)`` with particle
    ids ``ids_root (n,)`` on ``root``, fill every local block (owned and ghost) of a P1 field.

    Writes into ``out`` (a ``Function``: its ``x.array``; or an array) if given, else returns a new
    local array of length ``blocks * bs``.  Raises if a local dof's particle is not in ``ids_root``.
    """
    comm = V.mesh.comm
    bs = V.dofmap.index_map_bs
    if comm.rank == root:
        ids = np.asarray(ids_root, dtype=np.int64)
        vals = np.asarray(values_root, dtype=np.float64).reshape(ids.shape[0], bs)
        srt = np.argsort(ids, kind="stable")
        payload = (ids[srt], vals[srt])
    else:
        payload = None
    ids, vals = comm.bcast(payload, root=root)
    want = np.asarray(dof_particle, dtype=np.int64)
    pos = np.searchsorted(ids, want)
    pos_c = np.minimum(pos, max(ids.size - 1, 0))
    if want.size and (ids.size == 0 or np.any(ids[pos_c] != want)):
        raise KeyError("a local P1 dof's particle has no value")
    local = vals[pos_c].reshape(-1)
    if out is None:
        return local
    target = out.x.array if hasattr(out, "x") else out
    target[:] = local
    return target
