"""The state survives a rebuild of the mesh from its particles: the first half of every PFEM remesh.

A slumping cohesionless cylinder (axisymmetric, b1 = 0.3, no-slip floor) flows for 20 steps; its
state is gathered to rank 0 as particle data, a new DOLFINx mesh and step are built from those
particles (same triangles, current positions, possibly another partition), the state is loaded,
and both the original and the rebuilt step take 5 more steps. Nodal pressures and velocities,
compared by particle id, agree to round-off (1e-9 relative). Serial and under `mpirun -n 2`.
"""

import numpy as np
from mpi4py import MPI

from dolfinx_pfem import material as mat
from dolfinx_pfem.meshing import initial
from dolfinx_pfem.meshing.to_dolfinx import to_dolfinx_mesh
from dolfinx_pfem.particle_state import gather_state, load_state
from dolfinx_pfem.linear_system import DirichletCondition
from dolfinx_pfem.solver import MixedStep

DT = 1e-3


def slumping_step(bundle):
    material = mat.DruckerPrager(shear_modulus=7e6, bulk_modulus=60e6, bulk_modulus_slope=0.0, friction=0.3,
                                 cohesion=0.0, relaxation_time=2e-7)
    supports = [DirichletCondition(initial.AXIS, 0), DirichletCondition(initial.BOTTOM, 0),
                DirichletCondition(initial.BOTTOM, 1)]
    return MixedStep(bundle.mesh, bundle.facet_tags, "axisymmetric", material, 2300.0, 9.81, supports)


def advance(step, steps):
    for _ in range(steps):
        check = step.solve(DT)
        assert check.ok, check.reason
        step.commit()


def by_particle(step, bundle):
    """(particle id, p, v_x, v_y) of every node, gathered over ranks and sorted by particle id."""
    owned = step.msh.geometry.index_map().size_local
    nodal = step.nodal_state()
    rows = np.column_stack([bundle.node_particle[:owned], nodal["pressure"][:owned], nodal["velocity"][:owned]])
    rows = np.vstack(step.comm.allgather(rows))
    return rows[np.argsort(rows[:, 0])]


def test_rebuilt_step_continues_exactly():
    comm = MPI.COMM_WORLD
    particles = initial.rectangle(0.5, 1.0, 0.1, comm=comm)
    bundle = to_dolfinx_mesh(comm, particles)
    step = slumping_step(bundle)
    advance(step, 20)
    state = gather_state(step, bundle, particles)
    rebuilt_bundle = to_dolfinx_mesh(comm, state.mesh if comm.rank == 0 else None)
    rebuilt = slumping_step(rebuilt_bundle)
    load_state(rebuilt, rebuilt_bundle, state)
    assert rebuilt.dt_old == DT

    before = by_particle(step, bundle)
    assert np.array_equal(before, by_particle(rebuilt, rebuilt_bundle)), "the state loaded is the state gathered"
    advance(step, 5)
    advance(rebuilt, 5)
    original, copy = by_particle(step, bundle), by_particle(rebuilt, rebuilt_bundle)
    assert np.array_equal(original[:, 0], copy[:, 0])
    speed_scale = np.abs(original[:, 2:]).max()
    assert speed_scale > 0.01, "the cylinder must be flowing"
    assert np.abs(original[:, 1] - copy[:, 1]).max() <= 1e-9 * np.abs(original[:, 1]).max()
    assert np.abs(original[:, 2:] - copy[:, 2:]).max() <= 1e-9 * speed_scale
