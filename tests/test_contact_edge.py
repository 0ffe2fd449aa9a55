"""Contact at the edge of a contact zone: the nodal contact forces of a uniformly stressed block, serial and under
mpirun.

A 0.4 m × 0.1 m plane-strain block (4 × 1 cells, bottom nodes at x = 0, 0.1, ..., 0.4 m) lies on a floor with a hole
|x| < 0.15 m (`tools.OutletFloor`, the silo's outlet without its lip rounding): the bottom nodes at x ≥ 0.2 m touch the
floor (gap 0), the node at x = 0.1 m is over the hole (gap 0.05 m to the hole's edge), so the contact zone ends in the
middle of the facet 0.1-0.2 m; at x = 0.4 m it ends at the block's corner, whose other facet is the free vertical side.
The block holds the uniform stress σ = −q I (Δu = 0, p = −q: compression) and the tool data are those `prepare`
sets, so at every node in contact the Nitsche trial is P_N = σ_NN + γ g = −q and the traction on the material is
t = −q N = (0, q), N = (0, −1) the contact normal out of the material.

Exact nodal forces f_i = ∫_Γc φ_i t ds over the facets in contact (both ends in contact): q times the node's
tributary length within them, half of each adjacent facet in contact; zero at every free node.
"""

import numpy as np
import pytest
import ufl
from dolfinx import fem, mesh
from mpi4py import MPI
from petsc4py import PETSc

from dolfinx_pfem.contact import ContactState
from dolfinx_pfem.tools import OutletFloor, ToolSet

PRESSURE = 1.0e4            # q, Pa (compression)
YOUNG = 2.0e7               # E, Pa
HOLE = 0.15                 # hole radius, m
CELL = 0.1                  # facet length along the base, m


def block_contact_forces(frozen: bool):
    """(x of the owned nodes, contact forces on them, N per m) of the block of the module docstring."""
    msh = mesh.create_rectangle(MPI.COMM_WORLD, [np.array([0.0, 0.0]), np.array([0.4, 0.1])], [4, 1],
                                mesh.CellType.triangle)
    contact = ContactState(msh, ToolSet([OutletFloor(HOLE, name="floor")]), penalty=10.0,
                           young_modulus=fem.Constant(msh, PETSc.ScalarType(YOUNG)))
    increment = fem.Function(contact.V)
    pressure = fem.Constant(msh, PETSc.ScalarType(-PRESSURE))
    deviator = ufl.as_matrix([[0.0] * 3] * 3)
    contact.build_forms(increment, pressure, deviator, frozen=frozen)
    contact.prepare(1e-3, 1e-3, np.zeros((msh.geometry.x.shape[0], 2)))
    owned = msh.geometry.index_map().size_local
    forces = contact.nodal_forces().sum(axis=0)[:owned]
    return msh.geometry.x[:owned, :2], forces


def exact_forces(x: np.ndarray) -> np.ndarray:
    """q × tributary length within the facets in contact, upwards, at the bottom nodes x ≥ 0.2 m; 0 elsewhere."""
    exact = np.zeros((x.shape[0], 2))
    base = np.isclose(x[:, 1], 0.0)
    inner = base & (x[:, 0] > 0.25) & (x[:, 0] < 0.35)              # both facets in contact
    ends = base & (np.isclose(x[:, 0], 0.2) | np.isclose(x[:, 0], 0.4))  # one facet in contact
    exact[inner, 1] = PRESSURE * CELL
    exact[ends, 1] = 0.5 * PRESSURE * CELL
    return exact


@pytest.mark.parametrize("frozen", [True, False], ids=["implex", "implicit"])
def test_contact_force_of_a_zone_edge_node_covers_only_its_facets_in_contact(frozen):
    """Each node carries q over its own tributary length within the facets in contact: the node at x = 0.2 m
    (contact zone ending mid-facet) and the corner node (free vertical side) q h/2 = 500 N/m, the middle node
    q h = 1000 N/m, free nodes 0 (to 1e-9 q h), 2 q h in all. The nodal rule over every exterior facet alone gave
    both end nodes 1000 N/m (3 q h in all): the free facet next to them carried the traction too."""
    x, forces = block_contact_forces(frozen)
    np.testing.assert_allclose(forces, exact_forces(x), rtol=0.0, atol=1e-9 * PRESSURE * CELL)
    total = MPI.COMM_WORLD.allreduce(forces[:, 1].sum(), op=MPI.SUM)
    assert total == pytest.approx(PRESSURE * 2.0 * CELL, rel=1e-12)
