"""One updated-Lagrangian time step of the stabilised P1-P1 mixed u-p problem.

A `MixedStep` owns everything that lives as long as one mesh: the mixed space, the state (velocity,
pressure, cellwise deviatoric stress and plastic history), the forms and their linear system
(`linear_system.LinearSystem`: matrix, supports, KSP). Between remeshes the topology is fixed: the nodes
are moved in place in ``mesh.geometry.x`` and the same forms, matrix and factorisation structure are reused.
After a remesh the new step's forms are bound to the code compiled for the first mesh (`compiled_forms`).

A step is `solve(dt)` followed by `commit()` (constitutive update at the cells, new velocity and
pressure, nodes moved). With the Impl-Ex scheme `solve` is one assembly and one linear solve with
the extrapolated plastic factors; with the implicit scheme it is a Newton loop on the return-mapped
deviator with the return map's tangent (`newton`). A step that fails its checks (NaN, inverted element,
linear or Newton failure) changes no state, so `time_control.advance` can retry it with a smaller Δt.

Sign conventions: tension positive, p = tr σ / 3 negative in compression; gravity along −y.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import ufl
from dolfinx import fem
from dolfinx.fem import petsc as fem_petsc

from dolfinx_pfem import material as mat
from dolfinx_pfem.compiled_forms import FormCompiler
from dolfinx_pfem.contact import ContactState
from dolfinx_pfem.fluidity import FluidityField
from dolfinx_pfem.integrator import Integrator
from dolfinx_pfem.linear_system import DirichletCondition, LinearSystem, release_vectors
from dolfinx_pfem.newton import ReturnMapLinearisation, newton_iterations
from dolfinx_pfem.rods import RodCoupling
from dolfinx_pfem.forms import mixed_up
from dolfinx_pfem.forms.kinematics import Kinematics

from mpi4py import MPI
from petsc4py import PETSc

SCHEMES = ("implex", "implicit")


@dataclass
class StepTimings:
    """Wall-clock seconds spent in each phase, accumulated over steps."""

    assemble: float = 0.0
    solve: float = 0.0
    material: float = 0.0
    other: float = 0.0
    rods: float = 0.0
    steps: int = 0
    iterations: int = 0

    def as_dict(self) -> dict:
        return {"assemble_s": self.assemble, "solve_s": self.solve, "material_s": self.material,
                "other_s": self.other, "rods_s": self.rods, "steps": self.steps, "linear_solves": self.iterations}


@dataclass
class StepCheck:
    """Outcome of `MixedStep.solve`: ok, or the reason the step must be retried."""

    ok: bool
    reason: str = ""
    iterations: int = 1


class MixedStep:
    """Spaces, state, forms and linear solver of one mesh.

    Args:
        msh: DOLFINx mesh of the material's current configuration Ω_n.
        facet_tags: boundary facet tags used by the Dirichlet conditions.
        model: ``"plane_strain"`` or ``"axisymmetric"``.
        material: the constitutive model (shear and bulk moduli, friction, cohesion, τ_R).
        density: ρ, kg/m³.
        gravity: g, m/s², acting along −y.
        dirichlet: fixed displacement components.
        petsc_options: options of the linear solver (MUMPS LU by default).
        stabilised: PPP stabilisation on (the unstabilised pair exists only to show its failure).
        scheme: ``"implex"`` (one linear solve per step) or ``"implicit"`` (Newton on the return map).
        integrator: time integrator of the momentum balance (backward Euler by default).
        max_iterations: Newton iterations per step (implicit scheme).
        tolerance: Newton tolerance on the residual norm relative to the weight's load vector (implicit).
        tools: rigid tools in frictional Nitsche contact with the whole boundary (`tools.ToolSet`), or None.
        contact_penalty: Nitsche parameter γ0 (γ = γ0 E/h).
        contact_recovery_speed: largest speed, m/s, at which a penetration is pushed back out (None: all of it
            in one step); see `contact.ContactState`.
        rods: free rods among the tools (`rods.RodSystem`), solved with the step (Impl-Ex only), or None.
        surface_load: external virtual work of boundary loads on Ω_n, a function of the velocity test function
            returning a UFL form (N·m per metre in plane strain), or None; e.g. the side pressure of a layer.
        forms: the run's `FormCompiler`, shared by the steps of all its meshes so each form is compiled once (None:
            a new one).
    """

    def __init__(self, msh, facet_tags, model: str, material: mat.DruckerPrager, density: float, gravity: float,
                 dirichlet: list[DirichletCondition], petsc_options: dict | None = None, stabilised: bool = True,
                 scheme: str = "implex", integrator: Integrator | None = None, max_iterations: int = 25,
                 tolerance: float = 1e-6, tools=None, contact_penalty: float = 10.0,
                 contact_recovery_speed: float | None = None, rods=None, surface_load=None,
                 forms: FormCompiler | None = None):
        if scheme not in SCHEMES:
            raise ValueError(f"scheme must be one of {SCHEMES}, got {scheme!r}")
        if scheme == "implicit" and not isinstance(material, mat.DruckerPrager):
            raise ValueError("the implicit scheme needs the Drucker–Prager law (its consistent tangent)")
        if rods is not None and (scheme != "implex" or tools is None):
            raise ValueError("free rods need the implex scheme and tools (they are tools)")
        self.msh = msh
        self.scheme = scheme
        self.integrator = integrator or Integrator()
        self.max_iterations = max_iterations
        self.tolerance = tolerance
        self.comm = msh.comm
        self.material = material
        self.forms = forms or FormCompiler()
        self.kinematics = Kinematics(msh, model)
        self.timings = StepTimings()
        self._build_spaces()
        self._build_state()
        self._build_coefficients(density, gravity)
        # One residual form serves the solve and the reactions, and the solve is a Newton method on it:
        # Impl-Ex is linear in (Δu, p), so one correction from the guess (0, p_n) solves it exactly.
        # (Splitting the residual with ufl.lhs/rhs instead silently drops the PPP term on p_n in
        # axisymmetry in UFL 2022.2: the two quadrature rules of S(p_n, q) cancel, and a column at rest
        # then creeps.)
        test = ufl.TestFunctions(self.W)
        increment, pressure = ufl.split(self.solution)
        deviator_of = self._deviator_of(increment, pressure)
        deviatoric = deviator_of(self.kinematics)
        residual = mixed_up.step_residual(self.kinematics, msh, (increment, pressure), test, self.coefficients,
                                          deviatoric, stabilised)
        if surface_load is not None:
            residual -= surface_load(test[0])
        self.contact = None
        self.rods = None
        if tools is not None:
            contact_part = self._build_contact(tools, model, deviator_of, (increment, pressure), test[0],
                                               contact_penalty, contact_recovery_speed)
            residual += contact_part
            if rods is not None:
                self.rods = RodCoupling(self, rods, contact_part)
        jacobian = ufl.derivative(residual, self.solution, ufl.TrialFunction(self.W))
        self._build_power_forms(deviatoric, increment, pressure)
        self.system = LinearSystem(self.W, facet_tags, dirichlet, residual, jacobian, petsc_options, self.forms)
        self.correction = fem.Function(self.W)
        # The implicit scheme's Newton tolerance scale; Impl-Ex takes one linear solve and needs none.
        self.force_scale = self._weight_load_norm(test[0]) if scheme == "implicit" else None
        # The nonlocal μ(I) law's fluidity g, solved with the constitutive update (dolfinx_pfem/fluidity.py).
        self.fluidity = None
        if getattr(material, "nonlocal_amplitude", 0.0) > 0.0:
            self.fluidity = FluidityField(msh, self.kinematics, material.cooperativity_length, self.forms)
        self._update_geometry_coefficients()

    def _build_spaces(self):
        """The mixed space W of (Δu, p), P1-P1, the DG0 spaces of the cell state and the maps cell → dofs of W,
        cell → geometry nodes and geometry node → dofs of W."""
        msh = self.msh
        cell = msh.ufl_cell()
        space = self.forms.space
        self.W = space(msh, ufl.MixedElement([ufl.VectorElement("Lagrange", cell, 1),
                                             ufl.FiniteElement("Lagrange", cell, 1)]))
        self.S4 = space(msh, ufl.VectorElement("DG", cell, 0, dim=4))
        self.S16 = space(msh, ufl.VectorElement("DG", cell, 0, dim=16))
        self.S = space(msh, ufl.FiniteElement("DG", cell, 0))
        cells = msh.topology.index_map(2)
        self.num_cells = cells.size_local + cells.num_ghosts
        self.num_owned_cells = cells.size_local
        for space, bs in ((self.S4, 4), (self.S16, 16), (self.S, 1)):
            if not np.array_equal(space.dofmap.list.array, np.arange(self.num_cells, dtype=np.int32)):
                raise RuntimeError("DG0 dofmap is not the identity; cell state indexing would be wrong")
            assert space.dofmap.bs == bs

        # Cell -> dofs of the mixed space (indices into the solution array) and cell -> geometry nodes.
        self.cell_ux = self.W.sub(0).sub(0).dofmap.list.array.reshape(-1, 3)
        self.cell_uy = self.W.sub(0).sub(1).dofmap.list.array.reshape(-1, 3)
        self.cell_p = self.W.sub(1).dofmap.list.array.reshape(-1, 3)
        self.cell_nodes = msh.geometry.dofmap.array.reshape(-1, 3)
        self.node_ux = np.empty(msh.geometry.x.shape[0], dtype=np.int32)
        self.node_uy = np.empty_like(self.node_ux)
        self.node_p = np.empty_like(self.node_ux)
        self.node_ux[self.cell_nodes] = self.cell_ux
        self.node_uy[self.cell_nodes] = self.cell_uy
        self.node_p[self.cell_nodes] = self.cell_p

    def _build_state(self):
        """The state at t_n, at rest and stress-free (plastic factor 1), and the step's increment."""
        # `old` holds (v_n, p_n) and `old_acceleration` (a_n, unused) in the mixed layout, so updates are array copies.
        self.solution = fem.Function(self.W, name="increment")
        self.old = fem.Function(self.W, name="state")
        self.old_acceleration = fem.Function(self.W, name="acceleration")
        self.deviator = fem.Function(self.S4, name="deviatoric_stress")
        self.multiplier = fem.Function(self.S, name="plastic_multiplier")
        self.plastic_factor = fem.Function(self.S, name="plastic_factor")
        self.plastic_factor.x.array[:] = 1.0
        self.implex_factor = fem.Function(self.S, name="implex_factor")
        self.bulk_modulus = fem.Function(self.S, name="bulk_modulus")
        self.ppp_weight = fem.Function(self.S, name="ppp_weight")
        self.dt_old = None
        self.time = 0.0
        self._iterate_update = None
        self.contact_forces = None
        self.reaction_residual = None
        self.powers = None

    def _build_coefficients(self, density: float, gravity: float):
        """The step's coefficients: ρ (kg/m³), G, Δt and the inertia weights set by `solve`, g (m/s², along −y),
        the state at t_n and the cellwise κ, β and PPP weight."""
        msh = self.msh
        self.dt = fem.Constant(msh, PETSc.ScalarType(1.0))
        self.inertia_scale = fem.Constant(msh, PETSc.ScalarType(1.0))
        self.acceleration_weight = fem.Constant(msh, PETSc.ScalarType(0.0))
        self.coefficients = mixed_up.StepCoefficients(
            density=fem.Constant(msh, PETSc.ScalarType(density)),
            shear_modulus=fem.Constant(msh, PETSc.ScalarType(self.material.shear_modulus)),
            shear_compliance=fem.Constant(msh, PETSc.ScalarType(1.0 / self.material.shear_modulus)),
            dt=self.dt,
            inertia_scale=self.inertia_scale,
            acceleration_weight=self.acceleration_weight,
            gravity=fem.Constant(msh, PETSc.ScalarType((0.0, -gravity))),
            velocity_old=ufl.split(self.old)[0],
            acceleration_old=ufl.split(self.old_acceleration)[0],
            pressure_old=ufl.split(self.old)[1],
            deviator_old=self.deviator,
            implex_factor=self.implex_factor,
            bulk_modulus=self.bulk_modulus,
            ppp_weight=self.ppp_weight if self.kinematics.axisymmetric else 1.0,
        )

    def _deviator_of(self, increment, pressure):
        """The step's deviatoric stress s_{n+1} as a UFL expression of the kinematics it is evaluated with (the
        bulk's, or the contact facets'): Impl-Ex's, linear in Δu, or the implicit scheme's Newton linearisation."""
        c = self.coefficients
        if self.scheme == "implex":
            def deviator_of(kinematics):
                return mixed_up.implex_deviator(kinematics, increment, c)
            return deviator_of
        # s_k at the Newton iterate and its linearisation: dolfinx_pfem/newton.py; `_return_map` sets them.
        self.linearisation = ReturnMapLinearisation(self.W, self.S4, self.S16, increment, pressure, c)
        return self.linearisation.deviator

    def _build_contact(self, tools, model: str, deviator_of, trial, test_velocity, penalty: float,
                       recovery_speed: float | None):
        """The tools' frictional Nitsche contact (`self.contact`, its forms built); returns its residual part."""
        increment, pressure = trial
        # The deviator in the contact traction is evaluated at facet vertices: its hoop strain uses the cell's
        # centroid radius (finite on the axis; the bulk's deviatoric work is at the centroid anyway).
        facet_deviatoric = deviator_of(Kinematics(self.msh, model, hoop_radius=self.ppp_weight / (2.0 * np.pi))
                                       if self.kinematics.axisymmetric else self.kinematics)
        shear = self.coefficients.shear_modulus
        young = 9.0 * self.bulk_modulus * shear / (3.0 * self.bulk_modulus + shear)
        self.contact = ContactState(self.msh, tools, penalty, young, recovery_speed,
                                    axisymmetric=self.kinematics.axisymmetric, forms=self.forms)
        frozen = self.scheme == "implex"
        contact_part = self.contact.residual(increment, pressure, facet_deviatoric, test_velocity, frozen=frozen)
        self.contact.build_forms(increment, pressure, facet_deviatoric, frozen=frozen)
        return contact_part

    def _build_power_forms(self, deviatoric, increment, pressure):
        """Powers of the step at its solution (v = Δu/Δt on Ω_n), W, for the energy balance of `commit`, the
        kinetic energy at t_n, J, and the volume of Ω_n, m³ (per metre of depth in plane strain)."""
        c, msh, weight = self.coefficients, self.msh, self.kinematics.volume_weight()
        dx = ufl.Measure("dx", domain=msh)
        internal = (mixed_up.deviatoric_work(self.kinematics, msh, deviatoric / self.dt, increment)
                    + weight * pressure * self.kinematics.div(increment) / self.dt * dx)
        gravity = weight * c.density * ufl.inner(c.gravity, increment) / self.dt * dx
        self._power_forms = {"internal": self.forms.form("power.internal", internal),
                             "gravity": self.forms.form("power.gravity", gravity)}
        velocity_old = ufl.split(self.old)[0]
        kinetic = 0.5 * c.density * weight * ufl.inner(velocity_old, velocity_old) * dx
        self._kinetic_energy_form = self.forms.form("kinetic_energy", kinetic)
        self._volume_form = self.forms.form("volume", fem.Constant(msh, PETSc.ScalarType(1.0)) * weight * dx)

    def _weight_load_norm(self, test_velocity) -> float:
        """‖weight's load vector‖₂, N: the scale of the implicit scheme's Newton tolerance (0 without gravity)."""
        c, dx = self.coefficients, ufl.dx(domain=self.msh)
        load = -c.density * ufl.inner(c.gravity, test_velocity) * self.kinematics.volume_weight() * dx
        load_vector = fem_petsc.assemble_vector(self.forms.form("weight_load", load))
        load_vector.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        norm = load_vector.norm()
        load_vector.destroy()
        return norm

    # ---------------------------------------------------------------- geometry helpers
    def cell_coordinates(self) -> np.ndarray:
        """Vertex coordinates of every local cell, (cells, 3, 2), m."""
        return self.msh.geometry.x[self.cell_nodes, :2]

    def _update_geometry_coefficients(self):
        centroids = self.cell_coordinates().mean(axis=1)
        self.ppp_weight.x.array[:] = 2.0 * np.pi * centroids[:, 0] if self.kinematics.axisymmetric else 1.0
        self.cell_pressure_old = self.old.x.array[self.cell_p].mean(axis=1)
        self.bulk_modulus.x.array[:] = self.material.tangent_bulk_modulus(self.cell_pressure_old)

    def cell_gradient(self, cell_values: np.ndarray) -> np.ndarray:
        """Gradient of a P1 vector field per cell, (cells, 3, 3) with the hoop entry Δu_r/r at the centroid.

        Args:
            cell_values: vertex values per cell, (cells, 3, 2).
        """
        X = self.cell_coordinates()
        e1, e2 = X[:, 1] - X[:, 0], X[:, 2] - X[:, 0]                           # edges = Jacobian columns
        du1, du2 = cell_values[:, 1] - cell_values[:, 0], cell_values[:, 2] - cell_values[:, 0]
        det = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
        # ∇u = [du1 du2] J⁻¹ with J⁻¹ = [[e2_y, −e2_x], [−e1_y, e1_x]] / det (closed-form 2×2 inverse).
        grad = np.zeros((X.shape[0], 3, 3))
        grad[:, :2, 0] = (du1 * e2[:, 1, None] - du2 * e1[:, 1, None]) / det[:, None]
        grad[:, :2, 1] = (du2 * e1[:, 0, None] - du1 * e2[:, 0, None]) / det[:, None]
        if self.kinematics.axisymmetric:
            grad[:, 2, 2] = cell_values[:, :, 0].mean(axis=1) / X[:, :, 0].mean(axis=1)
        return grad

    def signed_areas(self, displacement: np.ndarray | None = None) -> np.ndarray:
        """Signed area of every local cell after adding a per-node displacement (nodes, 2), m²."""
        x = self.msh.geometry.x[:, :2] if displacement is None else self.msh.geometry.x[:, :2] + displacement
        X = x[self.cell_nodes]
        e1, e2 = X[:, 1] - X[:, 0], X[:, 2] - X[:, 0]
        return 0.5 * (e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])

    def cell_size(self) -> np.ndarray:
        """Longest edge of every local cell, m."""
        X = self.cell_coordinates()
        edges = X[:, [1, 2, 0]] - X
        return np.sqrt((edges**2).sum(axis=2)).max(axis=1)

    # ---------------------------------------------------------------- state views
    def nodal_increment(self) -> np.ndarray:
        """Solved displacement increment per geometry node, (nodes, 2), m."""
        a = self.solution.x.array
        return np.stack([a[self.node_ux], a[self.node_uy]], axis=1)

    def nodal_velocity(self) -> np.ndarray:
        """Velocity v_n per geometry node, (nodes, 2), m/s."""
        a = self.old.x.array
        return np.stack([a[self.node_ux], a[self.node_uy]], axis=1)

    def nodal_pressure(self) -> np.ndarray:
        """Mean stress p_n per geometry node, Pa (negative in compression)."""
        return self.old.x.array[self.node_p]

    def cell_stress(self) -> np.ndarray:
        """Cauchy stress per cell as 4-vectors (s_n + p_n I), Pa."""
        stress = self.deviator.x.array.reshape(-1, 4).copy()
        stress[:, :3] += self.old.x.array[self.cell_p].mean(axis=1)[:, None]
        return stress

    def set_gravity(self, gravity: float) -> None:
        """Body acceleration along −y for the next steps, m/s² (e.g. ramped to fill a silo gradually)."""
        self.coefficients.gravity.value = (0.0, -gravity)

    # ---------------------------------------------------------------- state in and out (remeshing)
    def nodal_state(self) -> dict[str, np.ndarray]:
        """State at t_n per local geometry node (owned then ghost): velocity, acceleration (nodes, 2), pressure,
        and the contact status when there are tools."""
        acc = self.old_acceleration.x.array
        state = {"velocity": self.nodal_velocity(), "pressure": self.nodal_pressure(),
                 "acceleration": np.stack([acc[self.node_ux], acc[self.node_uy]], axis=1)}
        if self.contact is not None:
            state.update(self.contact.nodal_state())
        return state

    def cell_state(self) -> dict[str, np.ndarray]:
        """Cellwise history per local cell (owned then ghost): deviatoric stress (cells, 4), multiplier, plastic factor."""
        return {"deviator": self.deviator.x.array.reshape(-1, 4).copy(), "multiplier": self.multiplier.x.array.copy(),
                "plastic_factor": self.plastic_factor.x.array.copy()}

    def load_state(self, nodal: dict[str, np.ndarray], cells: dict[str, np.ndarray], dt_old: float | None,
                   time: float = 0.0):
        """Set the state at t_n from per-local-node and per-local-cell arrays (the layouts of `nodal_state`,
        `cell_state`), the previous Δt (for the Impl-Ex extrapolation) and the time t_n; e.g. after a remesh."""
        for array, key in ((self.old.x.array, "velocity"), (self.old_acceleration.x.array, "acceleration")):
            array[self.node_ux] = nodal[key][:, 0]
            array[self.node_uy] = nodal[key][:, 1]
        self.old.x.array[self.node_p] = nodal["pressure"]
        self.deviator.x.array[:] = np.asarray(cells["deviator"]).ravel()
        self.multiplier.x.array[:] = cells["multiplier"]
        self.plastic_factor.x.array[:] = cells["plastic_factor"]
        if self.contact is not None:
            self.contact.load_state(nodal)
        self.dt_old = dt_old
        self.time = time
        self._update_geometry_coefficients()

    # ---------------------------------------------------------------- the step
    def _cell_increment_gradient(self) -> np.ndarray:
        """∇Δu of the current iterate per cell, (cells, 3, 3)."""
        a = self.solution.x.array
        return self.cell_gradient(np.stack([a[self.cell_ux], a[self.cell_uy]], axis=2))

    def _return_map(self, dt: float, with_tangent: bool = False) -> mat.StressUpdate:
        """Material update at the current iterate: exact transport of σ_n, trial deviator, return map.

        With `with_tangent` (implicit scheme) also stores the iterate's deviator and return-map tangents in
        the DG0 coefficients of the residual and Jacobian. The update is kept for `commit`.
        """
        t0 = time.perf_counter()
        trial = mat.trial_deviator(self.material, self.cell_stress(), self._cell_increment_gradient())
        pressure = self.solution.x.array[self.cell_p].mean(axis=1)
        if self.fluidity is not None:
            fluidity = self.fluidity.solve(self.material, trial, pressure, dt)
            update = self.material.fluidity_return(trial, pressure, dt, fluidity)
        else:
            update = self.material.return_map(trial, pressure, dt)
        self._iterate_update = update
        if with_tangent:
            ds_dtrial, ds_dpressure = mat.return_map_tangent(self.material, trial, pressure, dt)
            self.linearisation.set(update.deviatoric_stress, ds_dtrial, ds_dpressure, self.solution.x.array)
        self.timings.material += time.perf_counter() - t0
        return update

    def _assemble_residual(self) -> float:
        """Residual at the current iterate into `system.b` (sign: b = −F, zero at supports); returns ‖F‖₂."""
        return self.system.assemble_residual(self.solution)

    def _newton_correction(self) -> int:
        """Assemble J, solve J δ = F(iterate) (F in `system.b`), update the iterate; returns the KSP reason."""
        t0 = time.perf_counter()
        self.system.assemble_jacobian()
        t1 = time.perf_counter()
        reason = self.system.solve(self.correction)
        self.solution.x.array[:] -= self.correction.x.array
        self.timings.assemble += t1 - t0
        self.timings.solve += time.perf_counter() - t1
        self.timings.iterations += 1
        return reason

    def _implicit_residual(self, dt: float) -> float:
        """Return map and residual at the current iterate (implicit scheme); returns ‖F‖₂."""
        self._return_map(dt, with_tangent=True)
        t0 = time.perf_counter()
        norm = self._assemble_residual()
        self.timings.assemble += time.perf_counter() - t0
        return norm

    def solve(self, dt: float) -> StepCheck:
        """Solve the step with time step `dt`; no state changes. Returns the checks' verdict.

        Impl-Ex: one linear solve with the extrapolated factors β. Implicit: Newton iterations from the
        predictor (Δt v_n, p_n) until ‖F‖₂ ≤ tolerance × ‖weight load vector‖₂ (or ×‖F₀‖₂ without gravity).
        Newton is quadratic until cells near the apex of a cohesionless cone (free surfaces, p → 0, a yield
        radius of a few Pa) dominate the residual; there its tail turns linear (~0.65 per iteration, measured
        on a slumping axisymmetric cylinder), hence the default tolerance 1e-6 of the weight.
        """
        t0 = time.perf_counter()
        self.dt.value = dt
        self.inertia_scale.value, self.acceleration_weight.value = self.integrator.inertia_coefficients(dt)
        if self.contact is not None:
            self.contact.prepare(self.time + dt, dt, self.nodal_velocity())
        guess = self.solution.x.array
        guess[:] = 0.0
        guess[self.node_p] = self.old.x.array[self.node_p]
        if self.scheme == "implex":
            dt_old = dt if self.dt_old is None else self.dt_old
            self.implex_factor.x.array[:] = mat.implex_factor(self.material, self.multiplier.x.array, dt, dt_old)
            t1 = time.perf_counter()
            self._assemble_residual()
            self.timings.assemble += time.perf_counter() - t1
            self.timings.other += t1 - t0
            reason = self._newton_correction()
            iterations = 1
            if reason < 0:
                return self._verdict(f"linear solver failed (KSP reason {reason})")
            if self.rods is not None:
                t_rods = time.perf_counter()
                failure = self.rods.solve(dt)
                self.timings.rods += time.perf_counter() - t_rods
                if failure:
                    return self._verdict(failure)
        else:
            u_dofs = np.concatenate([self.node_ux, self.node_uy])
            guess[u_dofs] = dt * self.old.x.array[u_dofs]
            self.timings.other += time.perf_counter() - t0
            iterations, failure = newton_iterations(lambda: self._implicit_residual(dt), self._newton_correction,
                                                    self.solution, self.correction, self.force_scale,
                                                    self.tolerance, self.max_iterations)
            if failure:
                return self._verdict(failure, iterations)
        t_check = time.perf_counter()
        if not np.all(np.isfinite(self.solution.x.array)):
            reason = "NaN or Inf in the solution"
        elif np.any(self.signed_areas(self.nodal_increment()) * np.sign(self.signed_areas()) <= 0.0):
            reason = "an element would invert"
        else:
            reason = ""
        verdict = self._verdict(reason, iterations)
        self.timings.other += time.perf_counter() - t_check
        return verdict

    def _verdict(self, local_reason: str, iterations: int = 1) -> StepCheck:
        reasons = [r for r in self.comm.allgather(local_reason) if r]
        return StepCheck(ok=not reasons, reason=reasons[0] if reasons else "", iterations=iterations)

    def commit(self, store_reactions: bool = False, move_mesh: bool = True):
        """Accept the solved step: constitutive update at the cells, new (v, a, p), nodes moved to Ω_{n+1}.

        With `store_reactions`, first keeps the supports' reactions of the step (one extra vector
        assembly; see `support_force`), the contact forces (`contact_forces`) and the
        step's powers (`powers`, W, per metre in plane strain): internal ∫σ:∇v, gravity ∫ρg·v, kinetic
        energy rate, and with tools the contact power Σ f·v, the slip power Σ f·(v − v_tool) and the
        tools' power Σ f·v_tool; otherwise older ones are forgotten. With `move_mesh` False the nodes stay
        where they are: an Eulerian step, exact for a flow uniform along its streamlines (an infinite layer,
        tests/test_inclined_plane.py), where the Lagrangian motion only slides the mesh along itself.
        """
        dt = float(self.dt.value)
        # The implicit solve ends with the return map at its converged iterate; Impl-Ex does it here.
        update = self._iterate_update if self.scheme == "implicit" else self._return_map(dt)
        t0 = time.perf_counter()
        if store_reactions:
            self._store_reactions()
            powers = {name: self._assemble_scalar(form) for name, form in self._power_forms.items()}
            kinetic_energy_before = self.kinetic_energy()
        else:
            self.reaction_residual = None
            self.powers = None
        if self.contact is not None:
            self.contact_forces = self.contact.nodal_forces() if store_reactions else None
            self.contact.update_status()
        if self.rods is not None:
            self.rods.commit(dt)
        self.deviator.x.array[:] = update.deviatoric_stress.ravel()
        self.multiplier.x.array[:] = update.multiplier
        self.plastic_factor.x.array[:] = update.plastic_factor

        a = self.solution.x.array
        u_dofs = np.concatenate([self.node_ux, self.node_uy])
        velocity, acceleration = self.integrator.update(a[u_dofs], self.old.x.array[u_dofs],
                                                        self.old_acceleration.x.array[u_dofs], dt)
        self.old.x.array[u_dofs] = velocity
        self.old_acceleration.x.array[u_dofs] = acceleration
        if store_reactions:
            powers["kinetic_energy_rate"] = (self.kinetic_energy() - kinetic_energy_before) / dt
            if self.contact is not None:
                powers.update(self.contact.powers(self.contact_forces, self.nodal_velocity(), dt,
                                                  self.msh.geometry.index_map().size_local))
            self.powers = powers
        self.old.x.array[self.node_p] = a[self.node_p]
        if move_mesh:
            self.msh.geometry.x[:, :2] += self.nodal_increment()
        self.dt_old = dt
        self.time += dt
        self._update_geometry_coefficients()
        self.timings.other += time.perf_counter() - t0
        self.timings.steps += 1

    # ---------------------------------------------------------------- diagnostics on the current mesh
    def node_count(self) -> int:
        """Number of nodes of the whole mesh (collective)."""
        return self.comm.allreduce(int(self.msh.geometry.index_map().size_local), op=MPI.SUM)

    def max_speed(self) -> float:
        """Largest nodal speed |v_n|, m/s (collective)."""
        speed = np.linalg.norm(self.nodal_velocity(), axis=1)
        return self.comm.allreduce(float(speed.max(initial=0.0)), op=MPI.MAX)

    def _assemble_scalar(self, form) -> float:
        return self.comm.allreduce(fem.assemble_scalar(form), op=MPI.SUM)

    def kinetic_energy(self) -> float:
        """½ ∫ ρ |v_n|² dV, J (J per metre of depth in plane strain)."""
        return self._assemble_scalar(self._kinetic_energy_form)

    def volume(self) -> float:
        """Volume of Ω_n, m³ (m² per metre of depth in plane strain)."""
        return self._assemble_scalar(self._volume_form)

    def _store_reactions(self):
        """Keep the step residual at the solution (evaluated on Ω_n with the step's coefficients).

        At a constrained dof it is the force the SUPPORT exerts on the material, N (per metre of depth
        in plane strain; full ring in axisymmetry). Called by `commit` before the state moves on.
        """
        vector = fem_petsc.assemble_vector(self.system.residual)
        vector.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        self.reaction_residual = vector.array_r.copy()
        vector.destroy()

    def support_force(self, markers: list[int], component: int) -> float:
        """Total force of the supports on `markers` along `component`, N; nodes shared by two count once."""
        if self.reaction_residual is None:
            raise RuntimeError("no reactions stored for the last step: commit it with store_reactions=True")
        dofs = np.unique(np.concatenate([self.system.constrained[(m, component)] for m in markers]))
        owned = dofs[dofs < self.reaction_residual.size]
        return self.comm.allreduce(float(self.reaction_residual[owned].sum()), op=MPI.SUM)

    def destroy(self):
        """Free the PETSc objects (collective)."""
        self.system.destroy()
        release_vectors(self.solution, self.correction)
        if self.rods is not None:
            self.rods.destroy()
        if self.fluidity is not None:
            self.fluidity.destroy()
