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

from dolfinx_pfem.compiled_forms import FormCompiler
from dolfinx_pfem.forms.kinematics import Kinematics
from dolfinx_pfem.linear_system import ksp_with_options, release_vectors

TOLERANCE = 1e-4        # Newton stops when max |Δg| ≤ TOLERANCE · max g (or all g are 0): 3–4 iterations
MAX_ITERATIONS = 20
# Symmetric positive definite: conjugate gradients with symmetric SOR sweeps (per process), converged far below
# the Newton tolerance. Measured on the slumping cylinder of benchmarks/step_cost.py at 12k nodes (CPU per
# step, Drucker–Prager's 240 ms): SOR 254, Jacobi 273 (at 1e-6), GAMG 290, BoomerAMG 350–500 (its setup).
PETSC_OPTIONS = {"ksp_type": "cg", "pc_type": "sor", "ksp_rtol": 1e-8}


class FluidityField:
    """The fluidity problem of one mesh: DG0 g, the flux matrix assembled once per step, the reaction and the
    source of each Newton iteration set per cell (a DG0 mass matrix is diagonal)."""

    def __init__(self, msh, kinematics: Kinematics, cooperativity_length: float, forms: FormCompiler | None = None):
        self.comm = msh.comm
        self.msh = msh
        self.axisymmetric = kinematics.axisymmetric
        forms = forms or FormCompiler()
        cell = msh.ufl_cell()
        self.space = forms.space(msh, ufl.FiniteElement("DG", cell, 0))
        self.fluidity = fem.Function(self.space, name="fluidity")
        self.centroids = fem.Function(forms.space(msh, ufl.VectorElement("DG", cell, 0)), name="centroids")
        self.cell_nodes = msh.geometry.dofmap.array.reshape(-1, 3)
        self.owned = msh.topology.index_map(2).size_local
        self.iterations = 0
        g, phi = ufl.TrialFunction(self.space), ufl.TestFunction(self.space)
        offset = self.centroids("+") - self.centroids("-")
        transmissibility = fem.Constant(msh, PETSc.ScalarType(cooperativity_length**2)) / ufl.sqrt(
            ufl.inner(offset, offset))
        # The zero mass term puts every cell's diagonal in the sparsity, also a cell with no neighbour.
        no_mass = fem.Constant(msh, PETSc.ScalarType(0.0))
        w = kinematics.volume_weight()
        self.flux = forms.form("fluidity.flux", w * transmissibility * ufl.jump(g) * ufl.jump(phi) * ufl.dS
                             + w * no_mass * g * phi * ufl.dx)
        self.A = fem_petsc.create_matrix(self.flux)
        self.b = self.fluidity.vector.duplicate()
        self.flux_diagonal = self.A.createVecLeft()
        self.diagonal = self.A.createVecLeft()
        self.ksp = ksp_with_options(self.comm, self.A, PETSC_OPTIONS, f"pfem_fluidity_{id(self)}_")

    def solve(self, material, trial_deviator: np.ndarray, pressure: np.ndarray, dt: float) -> np.ndarray:
        """The step's fluidity per local cell (1/s) for the trial deviators (cells, 4) and pressures (cells,)."""
        ratio, relaxation, inertia = material.step_coefficients(trial_deviator, pressure, dt)
        mass = self._update_geometry()[: self.owned]
        g = self.fluidity.x.array
        g[:] = material.local_fluidity(trial_deviator, pressure, dt)
        for self.iterations in range(1, MAX_ITERATIONS + 1):
            before = g.copy()
            source, slope = material.fluidity_source(before, ratio, relaxation, inertia)
            reaction = np.maximum(-slope, 0.0)[: self.owned]
            self.diagonal.array[:] = self.flux_diagonal.array + mass * reaction
            self.A.setDiagonal(self.diagonal, addv=PETSc.InsertMode.INSERT_VALUES)
            self.b.array[:] = mass * (source[: self.owned] + reaction * before[: self.owned])
            self.ksp.solve(self.b, self.fluidity.vector)
            self.fluidity.x.scatter_forward()
            np.maximum(g, 0.0, out=g)
            change = self.comm.allreduce(float(np.max(np.abs(g - before), initial=0.0)), op=MPI.MAX)
            scale = self.comm.allreduce(float(np.max(g, initial=0.0)), op=MPI.MAX)
            if change <= TOLERANCE * scale:
                break
        return g.copy()

    def _update_geometry(self) -> np.ndarray:
        """Centroids and flux matrix of the current configuration; returns ∫ w dA per local cell (m², m³)."""
        vertices = self.msh.geometry.x[self.cell_nodes, :2]
        centroids = vertices.mean(axis=1)
        self.centroids.x.array[:] = centroids.ravel()
        e1, e2 = vertices[:, 1] - vertices[:, 0], vertices[:, 2] - vertices[:, 0]
        area = 0.5 * np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])
        self.A.zeroEntries()
        fem_petsc.assemble_matrix(self.A, self.flux)
        self.A.assemble()
        self.A.getDiagonal(self.flux_diagonal)
        return area * (2.0 * np.pi * centroids[:, 0] if self.axisymmetric else 1.0)

    def destroy(self) -> None:
        for handle in (self.ksp, self.A, self.b, self.flux_diagonal, self.diagonal):
            handle.destroy()
        release_vectors(self.fluidity)
