"""A flat layer of new material placed on a fill's free surface: filling a silo layer by layer.

The fill lies between the axis (or symmetry line) ``x = 0`` and the wall ``x = wall``; its free surface is the
chain of ``FREE_SURFACE`` boundary edges from the wall to the axis (material on the left, so the chain runs
towards ``x = 0``). :func:`stack_layer` meshes the region between that chain and the flat height ``top``. The
new layer shares the old surface's nodes,
so it rests on the fill with no gap and no overlap; the old surface edges become interior, the layer's side
edges take the ``WALL`` and ``AXIS`` markers and its top is the new ``FREE_SURFACE``
(tests/test_layers.py). Lengths in m; volumes as in :func:`~.remesh.triangle_volumes`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mpi4py import MPI
from scipy.spatial import cKDTree

from .initial import AXIS, FREE_SURFACE, WALL, polygon
from .particles import ParticleMesh
from .remesh.geometry import triangle_volumes


#: The meshing size is at least this factor times the longest surface edge, so no node lands on the surface.
SURFACE_EDGE_MARGIN = 1.05
#: A block node within this fraction of the size of a surface node is that node.
COINCIDENT = 1e-9


@dataclass(frozen=True)
class Layer:
    """What :func:`stack_layer` added.

    Attributes:
        mesh: the fill with the layer on top.
        new_rows: rows of ``mesh.points`` that are the layer's new particles.
        new_triangles: rows of ``mesh.triangles`` that are the layer's triangles.
        volume: the layer's volume, m³ (m² per metre of depth in plane strain).
        surface: the old free surface's nodes, from the axis to the wall, ``(n, 2)``, m.
        surface_rows: their rows of ``mesh.points``.
    """

    mesh: ParticleMesh
    new_rows: np.ndarray
    new_triangles: np.ndarray
    volume: float
    surface: np.ndarray
    surface_rows: np.ndarray


def free_surface_chain(mesh: ParticleMesh) -> np.ndarray:
    """Rows of the free-surface nodes from the axis (x = 0) to the wall, the chain of ``FREE_SURFACE`` edges.

    Raises ValueError unless those edges form one open chain along which x grows strictly from the axis: the
    fill's top must be a graph over x for a flat layer to be extruded onto it.
    """
    edges = mesh.boundary_edges[mesh.boundary_markers == FREE_SURFACE]
    if edges.shape[0] == 0:
        raise ValueError("the fill has no free surface to place a layer on")
    following = dict(zip(edges[:, 0].tolist(), edges[:, 1].tolist()))
    if len(following) != edges.shape[0]:
        raise ValueError("the free surface branches: a node starts two free-surface edges")
    starts = set(following) - set(edges[:, 1].tolist())
    if len(starts) != 1:
        raise ValueError(f"the free surface is {len(starts) or 'a closed loop, not'} one open chain")
    chain = [starts.pop()]
    while chain[-1] in following and len(chain) <= edges.shape[0]:
        chain.append(following[chain[-1]])
    if len(chain) != edges.shape[0] + 1:
        raise ValueError("the free surface is not one open chain")
    rows = np.array(chain[::-1], dtype=np.int64)          # wall → axis reversed: axis → wall
    x = mesh.points[rows, 0]
    if not np.all(np.diff(x) > 0.0):
        raise ValueError("the free surface folds over itself (x does not grow from the axis to the wall)")
    return rows


def stack_layer(mesh: ParticleMesh, top: float, size: float, next_id: int, axisymmetric: bool) -> Layer:
    """The fill `mesh` with a flat layer from its free surface up to the height `top`, m.

    The layer is the polygon bounded by the surface chain, the wall above the surface's wall node, the flat top
    and the axis, meshed unstructured at `size` (`initial.polygon`: a structured grid of split quadrilaterals
    carries a locked-in odd-even pressure mode under a stiff fill). The surface's own nodes are its bottom
    nodes, so the mesh conforms across the old surface: the meshing size is raised to the longest surface edge
    when that is longer, so that no node is added on the surface. The new particles get the ids
    ``next_id, next_id + 1, …``. Raises ValueError when `top` is not above every surface node.
    """
    surface = free_surface_chain(mesh)
    base = mesh.points[surface]
    if not np.all(base[:, 1] < top):
        raise ValueError(f"the layer's top {top:.6g} m is not above the free surface (highest "
                         f"{base[:, 1].max():.6g} m)")
    longest = float(np.max(np.hypot(*np.diff(base, axis=0).T)))
    outline = np.vstack([base, [[base[-1, 0], top], [0.0, top]]])
    sides = [FREE_SURFACE] * (surface.size - 1) + [WALL, FREE_SURFACE, AXIS]
    # Meshed by this process alone: the caller holds the particles (rank 0 of a run).
    block = polygon(outline, sides, max(size, SURFACE_EDGE_MARGIN * longest), comm=MPI.COMM_SELF, name="layer")
    # The block's nodes on the old surface are the surface's own nodes; the rest are new particles.
    distance, nearest = cKDTree(base).query(block.points)
    on_surface = distance <= COINCIDENT * max(size, longest)
    if np.count_nonzero(on_surface) != surface.size or np.unique(nearest[on_surface]).size != surface.size:
        raise ValueError("the layer's mesh does not conform to the free surface")
    row = np.empty(block.num_points, dtype=np.int64)
    row[on_surface] = surface[nearest[on_surface]]
    added = np.flatnonzero(~on_surface)
    first = mesh.num_points
    row[added] = first + np.arange(added.size)
    triangles = row[block.triangles]
    points = np.vstack([mesh.points, block.points[added]])

    # Boundary: the old one without its free surface, the block's without its bottom (now interior).
    block_edges = row[block.boundary_edges]
    bottom = on_surface[block.boundary_edges].all(axis=1) & (block.boundary_markers == FREE_SURFACE) & \
        (block.points[block.boundary_edges, 1].max(axis=1) < top)
    kept = mesh.boundary_markers != FREE_SURFACE
    boundary_edges = np.vstack([mesh.boundary_edges[kept], block_edges[~bottom]])
    boundary_markers = np.concatenate([mesh.boundary_markers[kept], block.boundary_markers[~bottom]])
    particle_id = np.concatenate([mesh.particle_id, next_id + np.arange(added.size)])
    stacked = ParticleMesh(points, np.vstack([mesh.triangles, triangles]), boundary_edges,
                           boundary_markers.astype(np.int32), particle_id)
    volume = float(triangle_volumes(points, triangles, axisymmetric).sum())
    return Layer(stacked, np.arange(first, points.shape[0]),
                 np.arange(mesh.num_triangles, stacked.num_triangles), volume, base, surface)
