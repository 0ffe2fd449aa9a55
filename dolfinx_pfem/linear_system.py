"""The linear algebra of a step on one mesh: J δ = F with the supports as Dirichlet conditions.

A `LinearSystem` holds the compiled residual F and Jacobian J of a `solver.MixedStep`, the supports (fixed
displacement components on tagged facets, zero increment), the matrix, the right-hand side and the KSP. Between
remeshes the topology is fixed, so the matrix keeps its nonzero pattern and PETSc reuses the symbolic LU
analysis; only the values are assembled again.
"""

from __future__ import annotations

from dataclasses import dataclass

from dolfinx import fem
from dolfinx.fem import petsc as fem_petsc
from petsc4py import PETSc

from dolfinx_pfem.compiled_forms import FormCompiler


@dataclass(frozen=True)
class DirichletCondition:
    """A fixed displacement component on tagged boundary facets (slip walls, symmetry axis, closed gate).

    Attributes:
        marker: facet tag value.
        component: 0 for x (r), 1 for y (z).
    """

    marker: int
    component: int


DEFAULT_PETSC_OPTIONS = {"ksp_type": "preonly", "pc_type": "lu", "pc_factor_mat_solver_type": "mumps"}


def release_vectors(*functions: fem.Function) -> None:
    """Destroy the PETSc vectors DOLFINx wrapped around these functions' arrays (`Function.vector`, with their
    ghost maps): DOLFINx 0.5.2 does not free them with the function, so every rebuilt step left its own behind
    (tests/test_memory.py). Call it when the functions are no longer used (collective)."""
    for function in functions:
        function.vector.destroy()


def ksp_with_options(comm, matrix: PETSc.Mat, options: dict, prefix: str) -> PETSc.KSP:
    """A KSP on `matrix` set from `options` under its own `prefix`; the options are taken out of PETSc's global
    database again, so no later solver inherits them."""
    ksp = PETSc.KSP().create(comm)
    ksp.setOperators(matrix)
    ksp.setOptionsPrefix(prefix)
    database = PETSc.Options()
    for key, value in options.items():
        database[f"{prefix}{key}"] = value
    ksp.setFromOptions()
    for key in options:
        del database[f"{prefix}{key}"]
    return ksp


class LinearSystem:
    """F and J of a step compiled, its supports, matrix, right-hand side and KSP.

    Args:
        space: the step's mixed space (Δu, p).
        facet_tags: boundary facet tags of the supports.
        dirichlet: the supports (`DirichletCondition`: a facet marker and a displacement component).
        residual: UFL residual F of the step.
        jacobian: UFL Jacobian J = ∂F/∂(Δu, p).
        petsc_options: options of the KSP (MUMPS LU by default).
    """

    def __init__(self, space, facet_tags, dirichlet, residual, jacobian, petsc_options: dict | None = None,
                 forms: FormCompiler | None = None):
        msh = space.mesh
        forms = forms or FormCompiler()
        self.residual = forms.form("step.residual", residual)
        self.jacobian = forms.form("step.jacobian", jacobian)
        msh.topology.create_connectivity(1, 2)
        self.bcs = []
        #: (marker, component) → the constrained dofs of that support, local indices of the mixed space.
        self.constrained = {}
        for condition in dirichlet:
            facets = facet_tags.find(condition.marker)
            sub = space.sub(0).sub(condition.component)
            dofs = fem.locate_dofs_topological(sub, 1, facets)
            self.bcs.append(fem.dirichletbc(PETSc.ScalarType(0.0), dofs, sub))
            self.constrained[(condition.marker, condition.component)] = dofs
        self.A = fem_petsc.create_matrix(self.jacobian)
        self.b = fem_petsc.create_vector(self.residual)
        self.ksp = ksp_with_options(msh.comm, self.A, petsc_options or DEFAULT_PETSC_OPTIONS, f"pfem_step_{id(self)}_")

    def assemble_residual(self, solution: fem.Function) -> float:
        """Residual at the iterate `solution` into `b` (sign: b = −F, zero at supports); returns ‖F‖₂."""
        with self.b.localForm() as b_local:
            b_local.set(0.0)
        fem_petsc.assemble_vector(self.b, self.residual)
        fem_petsc.apply_lifting(self.b, [self.jacobian], bcs=[self.bcs], x0=[solution.vector], scale=-1.0)
        self.b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        fem_petsc.set_bc(self.b, self.bcs, solution.vector, -1.0)
        return self.b.norm()

    def assemble_jacobian(self) -> None:
        """J at the iterate the forms' coefficients hold into `A`, identity rows at the supports."""
        self.A.zeroEntries()
        fem_petsc.assemble_matrix(self.A, self.jacobian, bcs=self.bcs)
        self.A.assemble()

    def solve(self, correction: fem.Function) -> int:
        """Solve J δ = F (F in `b`) into `correction`, ghosts updated; returns the KSP's converged reason."""
        self.ksp.solve(self.b, correction.vector)
        correction.x.scatter_forward()
        return self.ksp.getConvergedReason()

    def destroy(self) -> None:
        """Free the PETSc objects (collective)."""
        self.ksp.destroy()
        self.A.destroy()
        self.b.destroy()
