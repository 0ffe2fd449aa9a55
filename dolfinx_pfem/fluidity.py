"""The granular fluidity g (1/s) of the nonlocal μ(I) law on one mesh: ℓ² ∇²g + f(g) = 0, solved at each step.

One job: given the step's trial deviators and pressures (one per cell), find the cellwise field g with

  Σ_F w_F ℓ² |F| (g_K − g_L)/d_KL [φ]_F + ∫ w f(g) φ dA = 0   for every cellwise φ,

a two-point finite-volume flux across each interior facet F between cells K and L (d_KL the distance of
their centroids, w the volume weight, 2πr in axisymmetry) and no flux through the boundary (∇g·n = 0). f is
`MuI.fluidity_source` of the cell. g lives where the stress lives, one value per cell, so that as ℓ → 0 each
cell's equation is its own f(g) = 0: the local return exactly (a P1 field with the source at the centroids
does not have this limit: on the tiny silo at A = 0.01 it let out 3.2 litres where the local law lets out 1.45).
f couples g to the stress ratio of the same step, μ = μ_tr/(1 + k g), so the constitutive update stays
implicit in the stress (the explicit alternative, g from μ_n, is unstable where μ is near μs). Newton's
method, with the reaction coefficient −f′ clipped at 0 so every linear system is symmetric positive definite,
starts from the local return's fluidity, a root of every cell's f (from the previous step's g instead, twice
the iterations were measured on a slumping cylinder: the old g lies where f′ > 0 in most cells). Guarded by
tests/test_fluidity.py.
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
    """The fluidity problem of one mesh (DG0 g, reaction and source), reassembled at every iteration."""

    def __init__(self, msh, kinematics: Kinematics, cooperativity_length: float):
        self.comm = msh.comm
        self.msh = msh
        self.space = fem.FunctionSpace(msh, ("DG", 0))
        self.fluidity = fem.Function(self.space, name="fluidity")
        self.reaction = fem.Function(self.space, name="fluidity_reaction")
        self.source = fem.Function(self.space, name="fluidity_source")
        self.centroids = fem.Function(fem.VectorFunctionSpace(msh, ("DG", 0)), name="centroids")
        self.cell_nodes = msh.geometry.dofmap.array.reshape(-1, 3)
        self.iterations = 0
        g, phi = ufl.TrialFunction(self.space), ufl.TestFunction(self.space)
        w = kinematics.volume_weight()
        offset = self.centroids("+") - self.centroids("-")
        transmissibility = fem.Constant(msh, PETSc.ScalarType(cooperativity_length**2)) / ufl.sqrt(
            ufl.inner(offset, offset))
        self.a = fem.form(w * transmissibility * ufl.jump(g) * ufl.jump(phi) * ufl.dS
                          + w * self.reaction * g * phi * ufl.dx)
        self.L = fem.form(w * self.source * phi * ufl.dx)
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

    def solve(self, material, trial_deviator: np.ndarray, pressure: np.ndarray, dt: float) -> np.ndarray:
        """The step's fluidity per local cell (1/s) for the trial deviators (cells, 4) and pressures (cells,)."""
        ratio, relaxation, inertia = material.step_coefficients(trial_deviator, pressure, dt)
        self.centroids.x.array[:] = self.msh.geometry.x[self.cell_nodes, :2].mean(axis=1).ravel()
        g = self.fluidity.x.array
        g[:] = material.local_fluidity(trial_deviator, pressure, dt)
        for self.iterations in range(1, MAX_ITERATIONS + 1):
            before = g.copy()
            source, slope = material.fluidity_source(before, ratio, relaxation, inertia)
            reaction = np.maximum(-slope, 0.0)
            self.reaction.x.array[:] = reaction
            self.source.x.array[:] = source + reaction * before
            self._solve_linear()
            change = self.comm.allreduce(float(np.max(np.abs(g - before), initial=0.0)), op=MPI.MAX)
            scale = self.comm.allreduce(float(np.max(g, initial=0.0)), op=MPI.MAX)
            if change <= TOLERANCE * scale:
                break
        return g.copy()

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

    def destroy(self) -> None:
        self.ksp.destroy()
        self.A.destroy()
        self.b.destroy()
