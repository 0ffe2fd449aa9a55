"""Memory does not grow with the number of remeshes.

A run rebuilds its step after every remesh and destroys the old one (`MixedStep.destroy`). DOLFINx 0.5.2 does not
free the PETSc vector it wraps around a function's array (`Function.vector`) with the function: each step's
solution and correction vectors (with their ghost maps) stayed behind, ~31 kB per rebuild at 750 nodes, until
`linear_system.release_vectors` destroyed them. Over 200 rebuilds and solves of a 750-node block the resident
set must now stay within 1 MB (5 kB per rebuild; it grew by 6.3 MB before).
"""

import numpy as np
import pytest
from mpi4py import MPI

from dolfinx_pfem import material as mat
from dolfinx_pfem.compiled_forms import FormCompiler
from dolfinx_pfem.linear_system import DirichletCondition
from dolfinx_pfem.meshing import initial
from dolfinx_pfem.meshing.to_dolfinx import to_dolfinx_mesh
from dolfinx_pfem.solver import MixedStep

pytestmark = pytest.mark.serial


def resident_mb() -> float:
    """This process's resident set, MB (from /proc)."""
    with open("/proc/self/status") as status:
        for line in status:
            if line.startswith("VmRSS"):
                return float(line.split()[1]) / 1024.0
    raise RuntimeError("no VmRSS in /proc/self/status")


def test_rebuilding_and_solving_the_step_200_times_does_not_grow_memory():
    bundle = to_dolfinx_mesh(MPI.COMM_WORLD, initial.rectangle(0.5, 1.0, 0.03, comm=MPI.COMM_WORLD))
    material = mat.DruckerPrager(shear_modulus=7e6, bulk_modulus=60e6, bulk_modulus_slope=0.0, friction=0.3,
                                 cohesion=0.0, relaxation_time=2e-7)
    supports = [DirichletCondition(initial.AXIS, 0), DirichletCondition(initial.BOTTOM, 0),
                DirichletCondition(initial.BOTTOM, 1)]
    forms = FormCompiler()
    marks = []
    for k in range(250):
        step = MixedStep(bundle.mesh, bundle.facet_tags, "plane_strain", material, 2000.0, 9.81, supports,
                         forms=forms)
        assert step.solve(1e-3).ok
        step.commit(store_reactions=True, move_mesh=False)
        assert np.isfinite(step.kinetic_energy())
        step.destroy()
        if k in (49, 249):
            marks.append(resident_mb())
    assert marks[1] - marks[0] < 1.0, f"resident set grew by {marks[1] - marks[0]:.2f} MB over 200 rebuilds"
