"""What every scene builds or measures the same way: the material model, the step on a new mesh, the penetration."""

from __future__ import annotations

import sys
from typing import Callable

from mpi4py import MPI

from dolfinx_pfem import material as mat
from dolfinx_pfem.compiled_forms import FormCompiler
from dolfinx_pfem.config import Case
from dolfinx_pfem.integrator import Integrator
from dolfinx_pfem.mu_i import MuI
from dolfinx_pfem.linear_system import DirichletCondition
from dolfinx_pfem.solver import MixedStep


def material_model(case: Case) -> mat.DruckerPrager | MuI:
    """The case's `[material]` as its flow law: Drucker–Prager / Duvaut–Lions or μ(I)."""
    m = case.material
    if m.law == "mu_i":
        return MuI(shear_modulus=m.shear_modulus, bulk_modulus=m.bulk_modulus, bulk_modulus_slope=m.bulk_modulus_slope,
                   mu_static=m.mu_static, mu_dynamic=m.mu_dynamic, inertial_number_ref=m.inertial_number_ref,
                   grain_diameter=m.grain_diameter, grain_density=m.grain_density,
                   nonlocal_amplitude=m.nonlocal_amplitude or 0.0)
    return mat.DruckerPrager(shear_modulus=m.shear_modulus, bulk_modulus=m.bulk_modulus,
                             bulk_modulus_slope=m.bulk_modulus_slope, friction=m.friction, cohesion=m.cohesion,
                             relaxation_time=m.relaxation_time)


def step_builder(case: Case, supports: list[DirichletCondition], tools, rods=None) -> Callable:
    """`build(bundle) -> MixedStep` with the case's material, gravity, `[solver]` and `[contact]` settings and the
    free rods among the tools (`rods.RodSystem`, or None): what a `PfemDomain` calls after every remesh."""
    model = material_model(case)
    solver = case.solver
    integrator = Integrator(solver.integrator, solver.bossak_alpha)
    forms = FormCompiler()      # every remesh's step binds its new mesh to the forms compiled for the first

    def build(bundle) -> MixedStep:
        return MixedStep(bundle.mesh, bundle.facet_tags, case.model, model, case.material.density, case.gravity,
                         supports, petsc_options=solver.petsc_options, scheme=solver.scheme, integrator=integrator,
                         max_iterations=solver.max_iterations, tolerance=solver.tolerance, tools=tools,
                         contact_penalty=case.contact.penalty,
                         contact_recovery_speed=case.contact.recovery_speed, rods=rods, forms=forms)

    return build


def deepest_penetration(step: MixedStep, tools, t: float) -> float:
    """Deepest penetration of a mesh node into any tool at time `t`, m (0 if none; collective)."""
    owned = step.msh.geometry.index_map().size_local
    distance = tools.distance(step.msh.geometry.x[:owned, :2], t)
    return step.comm.allreduce(float(max(0.0, -distance.min(initial=0.0))), op=MPI.MAX)


def summarise_failure(comm, write_summary: Callable[[], object]) -> None:
    """After a numerical failure (a collective SimulationError), write the run's summary so far with
    `write_summary` (collective). A second error while summarising is reported in one line on rank 0 and
    dropped: the first failure's diagnosis is the one the caller raises (tests/test_stability.py)."""
    try:
        write_summary()
    except Exception as exc:  # noqa: BLE001 - the failure being reported matters more than its summary
        if comm.rank == 0:
            print(f"note: the failed run's summary could not be written: {exc!r}", file=sys.stderr)
