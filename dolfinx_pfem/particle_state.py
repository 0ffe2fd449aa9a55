"""The material state as particle data on rank 0, and back: what a PFEM remesh hands over.

Between two meshes the state lives on the particles (nodes: position, velocity, acceleration, mean
stress p) and on the triangles (cellwise deviatoric stress and plastic history), indexed by
particle id and by triangle row of a `ParticleMesh` on rank 0. `gather_state` collects it from a
distributed `MixedStep`; `load_state` sets a new step (built on the mesh of those particles,
possibly remeshed) from rank 0's arrays. Units SI; p negative in compression.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from dolfinx_pfem.meshing.particles import ParticleMesh
from dolfinx_pfem.meshing.to_dolfinx import DolfinxMesh
from dolfinx_pfem.solver import MixedStep

CELL_FIELDS = ("deviator", "multiplier", "plastic_factor")


@dataclass
class ParticleState:
    """Rank 0's copy of the state at t_n.

    Attributes:
        mesh: particles at their current positions and the triangles of the mesh they came from.
        nodal: per particle (rows in `mesh.particle_id` order): velocity, acceleration (n, 2), pressure (n,),
            and the contact status when there are tools (`MixedStep.nodal_state`).
        cells: per triangle row of `mesh.triangles`: deviator (m, 4), multiplier, plastic_factor (m,).
        dt_old: the last Δt taken, s (the Impl-Ex extrapolation needs it), or None before the first step.
        time: t_n, s.
    """

    mesh: ParticleMesh
    nodal: dict
    cells: dict
    dt_old: float | None
    time: float = 0.0


def _gather_rows(comm, keys: np.ndarray, rows: dict[str, np.ndarray], size: int) -> dict[str, np.ndarray] | None:
    """Gather owned rows keyed by integer `keys` into arrays of length `size` on rank 0 (collective)."""
    gathered_keys = comm.gather(keys, root=0)
    gathered = {name: comm.gather(values, root=0) for name, values in rows.items()}
    if comm.rank != 0:
        return None
    keys = np.concatenate(gathered_keys)
    if np.unique(keys).size != keys.size or keys.size != size:
        raise RuntimeError(f"gathered {keys.size} rows for {size} entities (duplicates or gaps)")
    out = {}
    for name, parts in gathered.items():
        values = np.concatenate(parts)
        target = np.empty((size,) + values.shape[1:])
        target[keys] = values
        out[name] = target
    return out


def gather_state(step: MixedStep, bundle: DolfinxMesh, particles: ParticleMesh | None) -> ParticleState | None:
    """The step's state at t_n as particle data on rank 0 (collective; None on the other ranks).

    Args:
        step: the step whose mesh `bundle.mesh` was built from rank 0's `particles`.
        bundle: the DOLFINx mesh with its particle ids and input-triangle rows.
        particles: rank 0's particle mesh the step was built from (ignored elsewhere).
    """
    comm = step.comm
    owned_nodes = step.msh.geometry.index_map().size_local
    owned_cells = step.num_owned_cells
    lookup = None
    if comm.rank == 0:
        ids = np.asarray(particles.particle_id, dtype=np.int64)
        order = np.argsort(ids)
        lookup = (ids[order], order, particles.triangles.shape[0])
    ids_sorted, order, n_triangles = comm.bcast(lookup, root=0)
    nodal = step.nodal_state()
    node_rows = {name: values[:owned_nodes] for name, values in sorted(nodal.items())}
    node_rows["position"] = step.msh.geometry.x[:owned_nodes, :2]
    node_keys = order[np.searchsorted(ids_sorted, bundle.node_particle[:owned_nodes])]
    n_particles = ids_sorted.size
    nodal_root = _gather_rows(comm, node_keys, node_rows, n_particles)
    cells = step.cell_state()
    cell_root = _gather_rows(comm, np.asarray(bundle.cell_input[:owned_cells], dtype=np.int64),
                             {name: cells[name][:owned_cells] for name in CELL_FIELDS}, n_triangles)
    if comm.rank != 0:
        return None
    moved = replace(particles, points=nodal_root.pop("position"))
    return ParticleState(mesh=moved, nodal=nodal_root, cells=cell_root, dt_old=step.dt_old, time=step.time)


def load_state(step: MixedStep, bundle: DolfinxMesh, state: ParticleState | None) -> None:
    """Set a new step's state from rank 0's particle data (collective).

    `bundle.mesh` must have been built from `state.mesh` (or a remesh of it whose particle data and
    triangle data were transferred into `state`): nodal rows are found by particle id, cell rows
    by input triangle.
    """
    comm = step.comm
    payload = None
    if comm.rank == 0:
        ids = np.asarray(state.mesh.particle_id, dtype=np.int64)
        order = np.argsort(ids)
        payload = (ids[order], {k: np.asarray(v)[order] for k, v in state.nodal.items()}, state.cells, state.dt_old,
                   state.time)
    ids_sorted, nodal_sorted, cells, dt_old, time = comm.bcast(payload, root=0)
    rows = np.searchsorted(ids_sorted, bundle.node_particle)
    if np.any(ids_sorted[np.minimum(rows, ids_sorted.size - 1)] != bundle.node_particle):
        raise KeyError("a mesh node's particle has no state")
    nodal = {name: values[rows] for name, values in nodal_sorted.items()}
    local_cells = {name: np.asarray(cells[name])[bundle.cell_input] for name in CELL_FIELDS}
    step.load_state(nodal, local_cells, dt_old, time)


#: A cell's history in a fresh step (`MixedStep`'s initial state): no deviator, no plastic multiplier, the
#: Impl-Ex plastic factor of an elastic cell.
FRESH_CELL_VALUES = {"deviator": 0.0, "multiplier": 0.0, "plastic_factor": 1.0}


def with_new_material(state: ParticleState, mesh: ParticleMesh) -> ParticleState:
    """`state` on `mesh`, which is `state.mesh` with particles and triangles appended after its own rows (a
    layer placed on the fill): the new particles at rest and stress-free (every nodal field 0, contact
    status included), the new cells fresh (`FRESH_CELL_VALUES`)."""
    new_nodes = mesh.num_points - state.mesh.num_points
    new_cells = mesh.num_triangles - state.mesh.num_triangles
    if new_nodes < 0 or new_cells < 0 or not np.array_equal(mesh.particle_id[:state.mesh.num_points],
                                                            state.mesh.particle_id):
        raise ValueError("the grown mesh must keep the state's particles and triangles as its first rows")
    nodal = {name: np.concatenate([values, np.zeros((new_nodes,) + values.shape[1:])])
             for name, values in state.nodal.items()}
    cells = {name: np.concatenate([values, np.full((new_cells,) + values.shape[1:], FRESH_CELL_VALUES[name])])
             for name, values in state.cells.items()}
    return ParticleState(mesh=mesh, nodal=nodal, cells=cells, dt_old=state.dt_old, time=state.time)
