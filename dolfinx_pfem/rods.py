"""Free rigid rods in the material: disks moved by the contact tractions of the material, gravity and their
collisions with a wall tool (the drum) and each other, solved together with the continuum's Impl-Ex step.

Why monolithic. A rod is a `tools.Disk` in Nitsche contact with the material (the rod as a moving tool). Moving
it with the force of the previous step (staggered) is unstable: within one step the elastic material around a
rod responds with far more mass than the rod's (the pressure wave crosses the charge in ~2 ms), so the rod's
explicit update over-corrects and grows (unstable at Δt = 1 ms in the mill). Here the rod's increment
q = (ΔX, ΔY, Δθ) over the step is an unknown of the step, and tests/test_rods.py::
test_a_buried_rod_rests_on_the_material_at_a_millisecond_step guards that a rod comes to rest at that Δt:

- The Impl-Ex step is linear, and q enters it only through two nodal fields of the contact (on the nodes whose
  closest tool is the rod): the gap, by −n·ΔX, and the tool's surface displacement, by ΔX + Δθ e_z × (x_s − c).
  So the material's solution is x(q) = x₀ + Σ_l S_l (q_l − q̂_l), q̂ = Δt (v_n, ω_n) the prediction the contact
  data were set for, with S_l = −A⁻¹ ∂F/∂q_l: one vector assembly (of the contact terms only) per rod and
  component, and all their back substitutions with the step's factorised matrix in one multi-column solve.
- The material's load on the rods (force, torque about the centre; per metre of depth, from the consistent nodal
  contact forces) is affine in x and q: L(q) = L₀ + K (q − q̂), K from the forces' derivatives (three boundary
  matrices per step) times the columns of S and of the directions.
- Each rod obeys backward Euler, the continuum's own integrator: m (q_t/Δt − v_n)/Δt = L_t + m g and
  I (q_θ/Δt − ω_n)/Δt = L_θ, i.e. (M/Δt² − K) q = L₀ − K q̂ + M v_n/Δt + M g.
- Collisions: no rod comes closer than `clearance` to the wall tool or another rod at the end of the step,
  linearised about the prediction: d_w(ĉ) + n_w·(q_t − q̂_t) ≥ r + c and |ĉ_i − ĉ_j| + e_ij·(Δq_i − Δq_j) ≥
  r_i + r_j + c. An active-set solve of
  the small dense system with these as equalities (multipliers ≥ 0: pushes, never pulls) makes the impacts
  perfectly inelastic in the normal direction and frictionless; the rods' friction comes from the material.

Units: m, s, kg per metre of depth (plane strain); forces N/m, torques N·m/m. Angles counter-clockwise.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import ufl
from dolfinx import fem
from dolfinx.fem import petsc as fem_petsc
from mpi4py import MPI
from petsc4py import PETSc

from dolfinx_pfem.linear_system import release_vectors

#: Components of a rod's increment q: translation x, translation y, rotation.
COMPONENTS = 3
#: Pairs (rod–wall, rod–rod) farther apart than this many rod radii plus their predicted travel are not checked.
COLLISION_MARGIN = 0.5
#: Active-set iterations of the collision solve.
MAX_ACTIVE_SET_ITERATIONS = 30


@dataclass
class RodSystem:
    """The free rods of a scene: disks of the `ToolSet` the step contacts, moved by `RodCoupling`.

    Attributes:
        rods: the free `tools.Disk`s (their `mass`, `inertia` per metre of depth: `depth = 1`).
        tool_index: each rod's index in the `ToolSet` (to find the nodes whose closest tool it is).
        wall: the tool the rods collide with (the drum; signed distance positive in the free region).
        gravity: g, m/s², along −y.
        clearance: the gap, m, the collisions keep between two rods and between a rod and the wall. The material
            in a gap is squeezed out by remeshing only down to about an element: between two rods (whose surfaces
            never merge) a thinner layer is all boundary nodes, which no remesh removes, and inverts (measured: the
            paper's rod charge failed at 2.9 s with two rods 1.1 mm apart at 3.6 mm cells). Half an element.
        wall_penetration: deepest penetration of a rod into the wall seen at the end of a step, m.
        wall_penetration_rel: the same in rod radii (the deepest relative one).
        overlap: deepest overlap of two rods seen at the end of a step, m.
    """

    rods: list
    tool_index: list[int]
    wall: object
    gravity: float
    clearance: float = 0.0
    wall_penetration: float = field(default=0.0, init=False)
    wall_penetration_rel: float = field(default=0.0, init=False)
    overlap: float = field(default=0.0, init=False)

    def __post_init__(self):
        if len(self.rods) != len(self.tool_index):
            raise ValueError("one tool index per rod")
        if any(rod.mass is None for rod in self.rods):
            raise ValueError("every free rod needs a mass (give its density)")

    @property
    def radii(self) -> np.ndarray:
        return np.array([rod.radius for rod in self.rods])

    def mass_matrix(self) -> np.ndarray:
        """Diagonal (m, m, I) per rod, (3R,)."""
        return np.concatenate([[rod.mass, rod.mass, rod.inertia] for rod in self.rods])

    def predicted_increment(self, dt: float) -> np.ndarray:
        """q̂ = Δt (v_n, ω_n) per rod, (3R,): the increment the contact data of a step are set for."""
        return np.concatenate([dt * np.array([*rod.state.velocity, rod.state.angular_velocity])
                               for rod in self.rods])

    def centres(self, t: float) -> np.ndarray:
        return np.array([rod.centre(t) for rod in self.rods]).reshape(-1, 2)

    def kinetic_energy(self) -> float:
        """Σ (m|v|² + I ω²)/2 of the rods, J per metre."""
        return float(sum(rod.kinetic_energy() for rod in self.rods))

    def moment_of_weight(self, t: float) -> float:
        """Σ m g x_c: the moment of the rods' weight about the origin, N·m per metre (counter-clockwise positive
        is −Σ m g x; this is the drum's driving share, positive when the rods sit at x > 0)."""
        return float(sum(rod.mass * self.gravity * rod.centre(t)[0] for rod in self.rods))

    def advance(self, increment: np.ndarray, dt: float) -> None:
        """Move the rods by their solved increments q (3R,) over `dt`: backward Euler velocities q/Δt."""
        for rod, q in zip(self.rods, increment.reshape(-1, COMPONENTS)):
            s = rod.state
            s.velocity = q[:2] / dt
            s.angular_velocity = float(q[2] / dt)
            s.position = s.position + q[:2]
            s.angle = s.angle + float(q[2])
            s.time = s.time + dt
        t = self.rods[0].state.time if self.rods else 0.0
        centres = self.centres(t)
        if self.rods:
            depth = self.radii - self.wall.distance(centres, t)
            self.wall_penetration = max(self.wall_penetration, float(depth.max()))
            self.wall_penetration_rel = max(self.wall_penetration_rel, float((depth / self.radii).max()))
            gap = _pair_distances(centres) - (self.radii[:, None] + self.radii[None, :])
            np.fill_diagonal(gap, np.inf)
            self.overlap = max(self.overlap, float(-gap.min()) if len(self.rods) > 1 else 0.0)


def _pair_distances(centres: np.ndarray) -> np.ndarray:
    return np.hypot(*(centres[:, None, :] - centres[None, :, :]).transpose(2, 0, 1))


class RodCoupling:
    """The rods' share of one `solver.MixedStep` (one mesh): sensitivities, loads, the coupled solve.

    Args:
        step: the step (its solution, factorised matrix, Dirichlet conditions and `ContactState`).
        system: the `RodSystem`.
        contact_residual: the contact terms of the step's residual (UFL form; linear in the gap and the tool
            increment fields under Impl-Ex).
    """

    def __init__(self, step, system: RodSystem, contact_residual):
        self.step = step
        self.system = system
        contact = step.contact
        c = contact.coefficients
        self.gap_direction = fem.Function(contact.Q, name="rod_gap_direction")
        self.tool_direction = fem.Function(contact.V, name="rod_tool_direction")
        sensitivity = ufl.derivative(contact_residual, c.gap, self.gap_direction) \
            + ufl.derivative(contact_residual, c.tool_increment, self.tool_direction)
        self.sensitivity = step.forms.form("rods.sensitivity", sensitivity)
        self.vector = fem_petsc.create_vector(self.sensitivity)
        self.response = step.solution.vector.duplicate()
        # The nodal contact forces (closest-tool layer) are affine in the solution, the gap and the tool increment
        # under Impl-Ex: their derivatives give the loads' change along every direction by matrix products.
        force = contact.layers[0].force_expression
        self.load_sensitivity = [step.forms.form(f"rods.load_sensitivity.{name}",
                                                 ufl.derivative(force, unknown, ufl.TrialFunction(space)))
                                 for name, unknown, space in (("solution", step.solution, step.W),
                                                              ("gap", c.gap, contact.Q),
                                                              ("tool_increment", c.tool_increment, contact.V))]
        self.load_matrices = [fem_petsc.create_matrix(form) for form in self.load_sensitivity]
        self.force_change = fem.Function(contact.V, name="rod_force_change")
        self.owned = step.msh.geometry.index_map().size_local
        self.rod_of_tool = np.full(len(contact.tools.tools), -1, dtype=np.int64)   # tool index -> rod, or -1
        self.rod_of_tool[system.tool_index] = np.arange(len(system.rods))
        self.increment = None

    # ------------------------------------------------------------------ pieces
    def _rod_of(self, tool: np.ndarray) -> np.ndarray:
        """The rod of each node's tool index (−1: no tool, or a tool that is not a rod)."""
        return np.where(tool >= 0, self.rod_of_tool[tool], -1)

    def _directions(self, normal: np.ndarray, mine: np.ndarray, radius: float, component: int):
        """Nodal changes of (gap, tool increment) per unit q_component of one rod, on the nodes it is closest to."""
        gap = np.zeros(mine.size)
        tool = np.zeros((mine.size, 2))
        if component < 2:
            gap[mine] = -normal[mine, component]
            tool[mine, component] = 1.0
        else:
            tool[mine, 0] = -radius * normal[mine, 1]
            tool[mine, 1] = radius * normal[mine, 0]
        return gap, tool

    def _set_fields(self, gap: np.ndarray, tool: np.ndarray, target_gap, target_tool) -> None:
        contact = self.step.contact
        target_gap.x.array[contact.q_dof] = gap
        for k in range(2):
            target_tool.x.array[2 * contact.v_dof + k] = tool[:, k]

    def _responses(self, directions: list) -> tuple[np.ndarray, np.ndarray]:
        """For every (gap, tool) direction pair of a unit q_l: the solution's response S_l = −A⁻¹ ∂F/∂q_l (local
        array incl. ghosts, (size, columns)) and the change of the nodal contact forces on the material it brings,
        (columns, owned nodes, 2), N. One sensitivity assembly per direction; then all back substitutions with the
        step's factorisation in one multi-column solve, and the forces by three sparse-times-dense products."""
        step, contact = self.step, self.step.contact
        count = len(directions)

        def dense(local_rows: int):
            matrix = PETSc.Mat().createDense(((local_rows, PETSc.DECIDE), (PETSc.DECIDE, count)), comm=step.comm)
            matrix.setUp()
            return matrix

        rhs = dense(self.vector.getLocalSize())
        gaps = dense(self.gap_direction.vector.getLocalSize())
        tools = dense(self.tool_direction.vector.getLocalSize())
        rhs_columns, gap_columns, tool_columns = rhs.getDenseArray(), gaps.getDenseArray(), tools.getDenseArray()
        for j, (gap, tool) in enumerate(directions):
            self._set_fields(gap, tool, self.gap_direction, self.tool_direction)
            with self.vector.localForm() as local:
                local.set(0.0)
            fem_petsc.assemble_vector(self.vector, self.sensitivity)
            self.vector.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
            fem_petsc.set_bc(self.vector, step.system.bcs, scale=0.0)
            rhs_columns[:, j] = self.vector.array
            gap_columns[:, j] = self.gap_direction.vector.array
            tool_columns[:, j] = self.tool_direction.vector.array
        for matrix in (rhs, gaps, tools):
            matrix.assemble()
        solutions = rhs.duplicate()
        step.system.ksp.getPC().getFactorMatrix().matSolve(rhs, solutions)
        solutions.scale(-1.0)

        for matrix, form in zip(self.load_matrices, self.load_sensitivity):
            matrix.zeroEntries()
            fem_petsc.assemble_matrix(matrix, form)
            matrix.assemble()
        products = [matrix.matMult(columns)
                    for matrix, columns in zip(self.load_matrices, (solutions, gaps, tools))]
        force_columns = sum(product.getDenseArray() for product in products)

        responses = np.empty((step.solution.x.array.size, count))
        forces = np.empty((count, self.owned, 2))
        solution_columns = solutions.getDenseArray()
        for j in range(count):
            self.response.array[:] = solution_columns[:, j]
            self.response.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
            with self.response.localForm() as local:
                responses[:, j] = local.array
            self.force_change.vector.array[:] = force_columns[:, j]
            self.force_change.x.scatter_forward()
            forces[j] = self.force_change.x.array.reshape(-1, 2)[contact.v_dof][: self.owned]
        for matrix in (rhs, gaps, tools, solutions, *products):
            matrix.destroy()
        return responses, forces

    def _loads(self, forces: np.ndarray, t: float) -> np.ndarray:
        """Load on every rod of nodal contact forces on the material at the owned nodes, (..., owned nodes, 2), N:
        (fx, fy, torque about its centre at t) per rod, (..., 3R) (collective). The rods feel the reaction."""
        step, system = self.step, self.system
        rod = self._rod_of(step.contact.closest[: self.owned])
        mine = rod >= 0
        rod = rod[mine]
        arm = step.msh.geometry.x[: self.owned, :2][mine] - system.centres(t)[rod]
        n_rods = len(system.rods)
        batch = forces.reshape(-1, self.owned, 2)
        local = np.zeros((batch.shape[0], n_rods, COMPONENTS))
        for k, on_material in enumerate(batch):
            f = -on_material[mine]
            local[k, :, 0] = np.bincount(rod, weights=f[:, 0], minlength=n_rods)
            local[k, :, 1] = np.bincount(rod, weights=f[:, 1], minlength=n_rods)
            local[k, :, 2] = np.bincount(rod, weights=arm[:, 0] * f[:, 1] - arm[:, 1] * f[:, 0], minlength=n_rods)
        total = step.comm.allreduce(local, op=MPI.SUM)
        return total.reshape(forces.shape[:-2] + (COMPONENTS * n_rods,))

    # ------------------------------------------------------------------ the coupled solve
    def solve(self, dt: float) -> str:
        """Solve the rods with the step (after the material's Impl-Ex solve with the rods at their prediction);
        updates the step's solution and contact fields to the coupled ones. Returns '' or a failure reason."""
        step, system = self.step, self.system
        contact = step.contact
        c = contact.coefficients
        t = step.time
        n_rods = len(system.rods)
        predicted = system.predicted_increment(dt)
        base_gap = c.gap.x.array.copy()
        base_tool = c.tool_increment.x.array.copy()
        base_solution = step.solution.x.array.copy()
        normal = c.normal.x.array.reshape(-1, 2)[contact.v_dof]
        rod_of_node = self._rod_of(contact.closest)                # the rod each node is closest to, or −1
        owned_rods = rod_of_node[: self.owned]
        in_contact = step.comm.allreduce(np.bincount(owned_rods[owned_rods >= 0], minlength=n_rods), op=MPI.SUM)

        loads0 = self._loads(contact.nodal_forces()[0, : self.owned], t)   # the closest-tool layer
        gap0 = base_gap[contact.q_dof]
        tool0 = base_tool.reshape(-1, 2)[contact.v_dof]
        stiffness = np.zeros((COMPONENTS * n_rods, COMPONENTS * n_rods))
        columns = []                                   # (column, gap and tool directions) of the rods in contact
        for r, rod in enumerate(system.rods):
            if in_contact[r] == 0:
                continue
            mine = rod_of_node == r
            for component in range(COMPONENTS):
                columns.append((COMPONENTS * r + component, *self._directions(normal, mine, rod.radius, component)))
        responses = None
        if columns:
            responses, force_changes = self._responses([(gap, tool) for _, gap, tool in columns])
            stiffness[:, [column for column, _, _ in columns]] = self._loads(force_changes, t).T

        mass = system.mass_matrix()
        weight = np.tile([0.0, -system.gravity, 0.0], n_rods) * mass
        lhs = np.diag(mass / dt**2) - stiffness
        rhs = loads0 - stiffness @ predicted + mass * predicted / dt**2 + weight
        increment, reason = self._collide(lhs, rhs, predicted, t + dt)
        if reason:
            step.solution.x.array[:] = base_solution
            c.gap.x.array[:] = base_gap
            c.tool_increment.x.array[:] = base_tool
            return reason
        change = increment - predicted
        solution, gap_nodes, tool_nodes = base_solution.copy(), gap0.copy(), tool0.copy()
        for j, (column, gap, tool) in enumerate(columns):
            solution += change[column] * responses[:, j]
            gap_nodes += change[column] * gap
            tool_nodes += change[column] * tool
        step.solution.x.array[:] = solution
        self._set_fields(gap_nodes, tool_nodes, c.gap, c.tool_increment)
        self.increment = increment
        return ""

    def _collide(self, lhs: np.ndarray, rhs: np.ndarray, predicted: np.ndarray, t_end: float):
        """Solve lhs q = rhs + Gᵀλ with G q ≥ h on the active contacts, λ ≥ 0 (active set). Returns (q, reason)."""
        system = self.system
        radii = system.radii
        n_rods = radii.size
        centres = system.centres(t_end)                   # predicted centres at the end of the step
        travel = np.hypot(predicted[0::3], predicted[1::3])
        rows, bounds = [], []
        distance, wall_normal, _ = system.wall.evaluate(centres, t_end)
        clearance = system.clearance
        for r in range(n_rods):
            if distance[r] - radii[r] - clearance < COLLISION_MARGIN * radii[r] + 4.0 * travel[r]:
                g = np.zeros(COMPONENTS * n_rods)
                g[3 * r: 3 * r + 2] = wall_normal[r]
                rows.append(g)
                bounds.append(radii[r] + clearance - distance[r] + wall_normal[r] @ predicted[3 * r: 3 * r + 2])
        pairs = _pair_distances(centres)
        for i in range(n_rods):
            for j in range(i + 1, n_rods):
                gap = pairs[i, j] - radii[i] - radii[j] - clearance
                if gap < COLLISION_MARGIN * min(radii[i], radii[j]) + 4.0 * (travel[i] + travel[j]):
                    e = (centres[i] - centres[j]) / max(pairs[i, j], 1e-300)
                    g = np.zeros(COMPONENTS * n_rods)
                    g[3 * i: 3 * i + 2], g[3 * j: 3 * j + 2] = e, -e
                    rows.append(g)
                    bounds.append(radii[i] + radii[j] + clearance - pairs[i, j] + g @ predicted)
        if not rows:
            return np.linalg.solve(lhs, rhs), ""
        G, h = np.array(rows), np.array(bounds)
        active = np.zeros(h.size, dtype=bool)
        tolerance = 1e-9 * max(float(radii.max()), 1e-12)
        for _ in range(MAX_ACTIVE_SET_ITERATIONS):
            Ga = G[active]
            k = Ga.shape[0]
            kkt = np.block([[lhs, -Ga.T], [Ga, np.zeros((k, k))]])
            solution = np.linalg.solve(kkt, np.concatenate([rhs, h[active]]))
            q, multipliers = solution[: lhs.shape[0]], solution[lhs.shape[0]:]
            if k and multipliers.min() < 0.0:
                active[np.flatnonzero(active)[np.argmin(multipliers)]] = False
                continue
            violation = h - G @ q
            violation[active] = -np.inf
            if violation.max() <= tolerance:
                return q, ""
            active[np.argmax(violation)] = True
        return q, f"rod collisions unresolved after {MAX_ACTIVE_SET_ITERATIONS} active-set iterations"

    def destroy(self) -> None:
        """Free the PETSc objects (collective)."""
        for matrix in self.load_matrices:
            matrix.destroy()
        self.vector.destroy()
        self.response.destroy()
        release_vectors(self.gap_direction, self.tool_direction, self.force_change)

    def commit(self, dt: float) -> None:
        """Move the rods by the increments of the accepted step."""
        self.system.advance(self.increment, dt)
        self.increment = None
