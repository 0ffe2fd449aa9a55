"""The granular fluidity g (1/s) of the nonlocal μ(I) law on one mesh: ℓ² ∇²g + f(g) = 0, solved at each step.

One job: given the step's trial deviators and pressures (one per cell), find the nodal P1 field g with

  ∫ w ℓ² ∇g·∇φ dA − ∫ w f(ḡ) φ dA = 0   for every P1 φ,   ∇g·n = 0 on the whole boundary,

where ḡ is g at the cell's centroid (the mean of its vertex values), f is `MuI.fluidity_source` of the cell
and w the volume weight (2πr in axisymmetry). The reaction and source are integrated at the centroid, where
the cell's stress lives. f couples g to the stress ratio of the same step, μ = μ_tr/(1 + k ḡ), so the
constitutive update stays implicit in the stress (the local limit ℓ → 0 is the local return exactly; the
explicit alternative, g from μ_n, is unstable where μ is near μs). Newton's method, with the reaction
coefficient −f′ clipped at 0 so every linear system is symmetric positive definite, starts from the local
return's fluidity, a root of every cell's f (from the previous step's g instead, twice the iterations were
measured on a slumping cylinder: the old g lies where f′ > 0 in most cells). Guarded by tests/test_fluidity.py.
"""

from __future__ import annotations

import numpy as np
import ufl
from dolfinx import fem
from dolfinx.fem import petsc as fem_petsc
from mpi4py import MPI
from petsc4py import PETSc

from dolfinx_pfem.forms.kinematics import Kinematics

TOLERANCE = 1e-4        # Newton stops when max |Δḡ| ≤ TOLERANCE · max ḡ (or all ḡ are 0): 3–4 iterations
MAX_ITERATIONS = 20
# Symmetric positive definite: conjugate gradients with algebraic multigrid (robust from ℓ ≪ h, where the
# reaction dominates, to ℓ ≫ h), converged far below the Newton tolerance.
PETSC_OPTIONS = {"ksp_type": "cg", "pc_type": "hypre", "ksp_rtol": 1e-10}


class FluidityField:
    """The fluidity problem of one mesh (P1 g, DG0 reaction and source), reassembled at every iteration."""

    def __init__(self, msh, kinematics: Kinematics, cooperativity_length: float):
        self.comm = msh.comm
        self.space = fem.FunctionSpace(msh, ("Lagrange", 1))
        cells = fem.FunctionSpace(msh, ("DG", 0))
        self.fluidity = fem.Function(self.space, name="fluidity")
        self.reaction = fem.Function(cells, name="fluidity_reaction")
        self.source = fem.Function(cells, name="fluidity_source")
        self.cell_dofs = self.space.dofmap.list.array.reshape(-1, 3)
        self.iterations = 0
        g, phi = ufl.TrialFunction(self.space), ufl.TestFunction(self.space)
        w = kinematics.volume_weight()
        centroid = ufl.Measure("dx", domain=msh, metadata={"quadrature_degree": 1})
        length = fem.Constant(msh, PETSc.ScalarType(cooperativity_length))
        self.a = fem.form(w * length**2 * ufl.inner(ufl.grad(g), ufl.grad(phi)) * ufl.dx
                          + w * self.reaction * g * phi * centroid)
        self.L = fem.form(w * self.source * phi * centroid)
        self.A = fem_petsc.create_matrix(self.a)
        self.b = fem_petsc.create_vector(self.L)
        self.ksp = PETSc.KSP().create(self.comm)
        self.ksp.setOperators(self.A)
        prefix = f"pfem_fluidity_{id(self)}_"
        self.ksp.setOptionsPrefix(prefix)
        options = PETSc.Options()
        for key, value in PETSC_OPTIONS.items():
            options[f"{prefix}{key}"] = value
        self.ksp.setFromOptions()
        for key in PETSC_OPTIONS:
            del options[f"{prefix}{key}"]

    def cell_values(self) -> np.ndarray:
        """ḡ per local cell (owned then ghost), 1/s."""
        return self.fluidity.x.array[self.cell_dofs].mean(axis=1)

    def solve(self, material, trial_deviator: np.ndarray, pressure: np.ndarray, dt: float) -> np.ndarray:
        """The step's fluidity per local cell (1/s) for the trial deviators (cells, 4) and pressures (cells,)."""
        ratio, relaxation, inertia = material.step_coefficients(trial_deviator, pressure, dt)
        self._set_from_cells(material.local_fluidity(trial_deviator, pressure, dt))
        for self.iterations in range(1, MAX_ITERATIONS + 1):
            before = self.cell_values()
            source, slope = material.fluidity_source(before, ratio, relaxation, inertia)
            reaction = np.maximum(-slope, 0.0)
            self.reaction.x.array[:] = reaction
            self.source.x.array[:] = source + reaction * before
            self._solve_linear()
            after = self.cell_values()
            change = self.comm.allreduce(float(np.max(np.abs(after - before), initial=0.0)), op=MPI.MAX)
            scale = self.comm.allreduce(float(np.max(after, initial=0.0)), op=MPI.MAX)
            if change <= TOLERANCE * scale:
                break
        return self.cell_values()

    def _solve_linear(self) -> None:
        self.A.zeroEntries()
        fem_petsc.assemble_matrix(self.A, self.a)
        self.A.assemble()
        with self.b.localForm() as local:
            local.set(0.0)
        fem_petsc.assemble_vector(self.b, self.L)
        self.b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        self.ksp.solve(self.b, self.fluidity.vector)
        self.fluidity.x.scatter_forward()
        np.maximum(self.fluidity.x.array, 0.0, out=self.fluidity.x.array)

    def _set_from_cells(self, cell_fluidity: np.ndarray) -> None:
        """Nodal g as the mean of the adjacent local cells' values (the starting guess)."""
        total = np.zeros(self.fluidity.x.array.size)
        count = np.zeros_like(total)
        np.add.at(total, self.cell_dofs, np.repeat(cell_fluidity[:, None], 3, axis=1))
        np.add.at(count, self.cell_dofs, 1.0)
        self.fluidity.x.array[:] = np.divide(total, count, out=np.zeros_like(total), where=count > 0)

    def destroy(self) -> None:
        self.ksp.destroy()
        self.A.destroy()
        self.b.destroy()
