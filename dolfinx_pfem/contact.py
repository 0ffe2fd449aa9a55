"""The numpy side of tool contact: nodal tool data before a solve, contact status after it, tool loads.

`ContactState` owns the P1 fields of `forms.contact.ContactCoefficients` on one mesh. After a step
(`update_status`, before the nodes move) it projects onto the boundary nodes (lumped, one vector assembly
each) the Nitsche normal trial P_N and the material's boundary stresses σ_NN, σ_Nτ, and commits for the next
step: the contact status (P_N < 0), the contact pressure λ_n = −min(P_N, 0) ≥ 0 (clipped to compression: a node
that ended the step in tension is released and carries no friction bound) and σ_NN, σ_Nτ. Before each solve
(`prepare`) it evaluates the tools (signed distances, normals, surface velocities, friction) at the boundary
nodes for the end of the step and sets the Impl-Ex state of the step:

- contact a = 1 if the node was pressed at the end of the last step (and is not now clearly away) or if its
  predicted gap d + n·Δt v_n is closed;
- the friction of the step from the tangential trial predicted for *this* step at *its* Δt,
  P̂_T = σ_Nτ,n − γ Δt τ·(v_n − v_tool) (Pa; γ = γ0 E/h projected on the current mesh): for a node held from the
  last step the factor β_T = min(1, μλ_n/|P̂_T|); for a new contact, tested against the predicted pressure
  λ̂ = −min(σ_NN,n + γ ĝ, 0), ĝ = g + Δt n·v_n, stick (β_T = 1) or Coulomb sliding μ times the step's own normal
  traction against the predicted slip (`_friction_state`).
- the share χ of each node's boundary length in facets whose both ends are in contact (`_contact_share`): the
  traction acts over that length only, so a free facet next to the last node of a contact zone carries none.

What is lagged: the status, λ_n and the boundary stresses σ_NN, σ_Nτ come from the end of the last step; the slip
is predicted from v_n. Nothing depends on the previous Δt, so a change of Δt leaves the mobilised friction at
μλ |s|/|ŝ| (s the step's slip, ŝ the predicted one: 1 + a Δt/v for a slip accelerating at a); the factor frozen
from the previous step's trial, whose penalty part γ s scales with Δt, gave μλ Δt/Δt_old. Within a step the
linear Impl-Ex traction is not clipped (a node held from the last step can carry tension for that step); the
committed status and λ are.

`nodal_forces` gives the consistent nodal contact forces f_i = ∫_Γ φ_i t dV_Γ, N (per metre in
plane strain, full ring in axisymmetry), from which tool forces and torques are sums.

Each node is held by its closest tool (the first constraint layer) and, if the tool set has corner pairs
(`tools.ToolSet`), by the closest tool's partner as well (a second layer with its own fields and status): at the
silo's wall-floor corner the closest tool alone leaves the node free to slide along it, and with little internal
friction (b1 ≤ 0.1) the corner node sinks into the floor until an element inverts.
tests/test_silo_scene.py::test_frictionless_fill_on_a_smooth_wall_is_hydrostatic guards it (b1 = 0 at rest).
"""

from __future__ import annotations

import numpy as np
import ufl
from dolfinx import fem
from dolfinx.fem import petsc as fem_petsc
from mpi4py import MPI
from petsc4py import PETSc

from dolfinx_pfem.compiled_forms import FormCompiler
from dolfinx_pfem.forms.contact import (ContactCoefficients, contact_residual, contact_traction, nitsche_parts,
                                        nitsche_quantities, nodal_ds)

FAR = 1.0e3
"""Distance, m, standing in for "no tool here" (keeps the assembled forms finite)."""
RELEASE_GAP = 0.05
"""Predicted gap, in element sizes, beyond which a node's frozen contact status is dropped."""


def _node_to_dof(space: fem.FunctionSpace, msh) -> np.ndarray:
    """Dof block of a P1 space per local geometry node."""
    out = np.empty(msh.geometry.x.shape[0], dtype=np.int32)
    out[msh.geometry.dofmap.array] = space.dofmap.list.array
    return out


def _assemble(form) -> np.ndarray:
    vector = fem_petsc.assemble_vector(form)
    vector.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
    vector.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
    with vector.localForm() as local:
        values = local.array.copy()
    vector.destroy()
    return values


class ContactLayer:
    """One constraint per node: the P1 fields of `ContactCoefficients`, the Impl-Ex status and the tool (index per
    local node, −1 for none) they refer to. `suffix` names the layer's fields ("" for the closest tool)."""

    def __init__(self, Q, V, penalty, young_modulus, suffix: str, nodes: int, forms: FormCompiler):
        self.suffix = suffix
        self.coefficients = ContactCoefficients(
            gap=fem.Function(Q, name="gap" + suffix), normal=fem.Function(V, name="tool_normal" + suffix),
            tool_increment=fem.Function(V, name="tool_increment" + suffix),
            friction=fem.Function(Q, name="friction" + suffix),
            active=fem.Function(Q, name="contact_active" + suffix),
            friction_factor=fem.Function(Q, name="friction_factor" + suffix),
            slide_direction=fem.Function(Q, name="slide_direction" + suffix),
            share=fem.Function(Q, name="contact_share" + suffix), penalty=penalty, young_modulus=young_modulus)
        self.coefficients.share.x.array[:] = 1.0
        # ∫_Γ a φ_i ds, exact for P1 a (2-point Gauss): the facets in contact at each node, `_contact_share`.
        self.active_moment = forms.form(f"contact.active_moment{suffix}", self.coefficients.active * ufl.TestFunction(Q)
                                      * ufl.ds(domain=Q.mesh, metadata={"quadrature_degree": 2}))
        self.status_active = np.zeros(nodes, dtype=bool)   # last Nitsche normal trial compressive
        self.friction_factor = np.ones(nodes)               # β_T of the step last prepared
        self.pressure = np.zeros(nodes)                     # committed contact pressure λ ≥ 0 at the nodes, Pa
        self.normal_stress = np.zeros(nodes)                # σ_NN of the material at the end of the last step, Pa
        self.shear_stress = np.zeros(nodes)                 # σ_Nτ of the material at the end of the last step, Pa
        self.tool = np.zeros(nodes, dtype=np.int64)
        self.forms = None
        self.force_expression = None                        # UFL of the nodal contact forces (test function of V)


class ContactState:
    """Tool data, contact status and tool loads on one mesh.

    Args:
        msh: the mesh.
        tools: a `tools.ToolSet` (closest tool, signed distance, normal, surface velocity, friction per tool;
            corner pairs add a second constraint layer, see the module docstring).
        penalty: Nitsche γ0 (dimensionless; γ = γ0 E/h).
        young_modulus: E of the material, Pa (UFL expression, e.g. from the cellwise bulk modulus).
        axisymmetric: the section is (r, z): the boundary terms carry the weight 2π r̃ (`_update_surface_radius`).
        recovery_speed: largest speed, m/s, at which a node that has penetrated a tool is pushed back out, or
            (Impl-Ex) an active node slightly off the tool is pulled back onto it (None:
            the whole penetration in one step). The Impl-Ex status lags one step, so a moving tool (a lifter)
            penetrates nodes that were free; removing that in one step gives them a velocity penetration/Δt, which
            grows as Δt shrinks and makes the adaptive Δt collapse. Of the penetration at the start of the step,
            only recovery_speed·Δt is asked back; the tool's own advance over the step is always enforced.
    """

    def __init__(self, msh, tools, penalty: float, young_modulus, recovery_speed: float | None = None, *,
                 axisymmetric: bool = False, forms: FormCompiler | None = None):
        self.msh = msh
        self.forms = forms or FormCompiler()
        self.tools = tools
        self.recovery_speed = recovery_speed
        self.Q = self.forms.space(msh, ufl.FiniteElement("Lagrange", msh.ufl_cell(), 1))
        self.V = self.forms.space(msh, ufl.VectorElement("Lagrange", msh.ufl_cell(), 1))
        self.q_dof = _node_to_dof(self.Q, msh)
        self.v_dof = _node_to_dof(self.V, msh)
        self.surface_radius = None
        self.weight = 1.0                               # dV_Γ / ds: 1 m of depth in plane strain
        q = ufl.TestFunction(self.Q)
        self._facet_length = self.forms.form("contact.facet_length", q * nodal_ds(msh))
        # Local nodes (ghosts too) on the exterior facets: the contact terms see only these, so the tools are
        # evaluated there alone (interior nodes hold no tool).
        self.boundary_nodes = np.flatnonzero(_assemble(self._facet_length)[self.q_dof] > 0.0)
        if axisymmetric:
            self.surface_radius = fem.Function(self.Q, name="contact_radius")
            self.weight = 2.0 * np.pi * self.surface_radius
            radius = ufl.SpatialCoordinate(msh)[0]
            exact = ufl.ds(domain=msh, metadata={"quadrature_degree": 2})
            self._radius_moment = self.forms.form("contact.radius_moment", radius * q * exact)
        n = msh.geometry.x.shape[0]
        penalty = fem.Constant(msh, PETSc.ScalarType(penalty))
        self.layers = [ContactLayer(self.Q, self.V, penalty, young_modulus, "", n, self.forms)]
        if tools.has_corners:
            self.layers.append(ContactLayer(self.Q, self.V, penalty, young_modulus, "_corner", n, self.forms))
        self.frozen = False                             # Impl-Ex: the status is frozen over the step
        self._measure = None

    @property
    def coefficients(self) -> ContactCoefficients:
        """The closest tool's fields (the rods' coupling acts on these only: rods are in no corner pair)."""
        return self.layers[0].coefficients

    @property
    def closest(self) -> np.ndarray:
        """Index of the closest tool per local node."""
        return self.layers[0].tool

    @property
    def pressure(self) -> np.ndarray:
        """Contact pressure λ ≥ 0 of the closest tool per local node, Pa."""
        return self.layers[0].pressure

    def tool_pressure(self, name: str) -> np.ndarray:
        """Contact pressure λ ≥ 0 of the tool `name` per local node (whichever layer holds it; 0 elsewhere), Pa."""
        k = self.tools.index(name)
        return sum(np.where(layer.tool == k, layer.pressure, 0.0) for layer in self.layers)

    # ---------------------------------------------------------------- wiring
    def residual(self, du, p, deviatoric_stress, w, frozen: bool):
        """The contact terms of the momentum residual, all layers (UFL form)."""
        return sum(contact_residual(self.weight, self.msh, du, p, deviatoric_stress, w, layer.coefficients, frozen)
                   for layer in self.layers)

    def build_forms(self, du, p, deviatoric_stress, frozen: bool):
        """Compile the projection and nodal-force forms for the step's unknowns (called once by the step)."""
        self.frozen = frozen
        weight = self.weight
        q = ufl.TestFunction(self.Q)
        v = ufl.TestFunction(self.V)
        ds = nodal_ds(self.msh)
        form = self.forms.form
        self._measure = form("contact.measure", weight * q * ds)
        # γ = γ0 E/h depends on the mesh and E only (the same for every layer).
        self._gamma = form("contact.gamma", weight * nitsche_parts(self.msh, du, p, deviatoric_stress,
                                                      self.layers[0].coefficients)["gamma"] * q * ds)
        for layer in self.layers:
            c = layer.coefficients
            parts = nitsche_parts(self.msh, du, p, deviatoric_stress, c)
            _, _, normal_trial, _ = nitsche_quantities(self.msh, du, p, deviatoric_stress, c)
            traction = contact_traction(self.msh, du, p, deviatoric_stress, c, frozen)
            layer.force_expression = weight * ufl.dot(traction, v) * ds
            layer.forms = {
                "normal_trial": form(f"contact.normal_trial{layer.suffix}", weight * normal_trial * q * ds),
                "normal_stress": form(f"contact.normal_stress{layer.suffix}", weight * parts["normal_stress"] * q * ds),
                "shear_stress": form(f"contact.shear_stress{layer.suffix}", weight * parts["shear_stress"] * q * ds),
                "force": form(f"contact.force{layer.suffix}", layer.force_expression),
            }

    # ---------------------------------------------------------------- before a solve
    def prepare(self, time_end: float, dt: float, velocity: np.ndarray) -> None:
        """Tool data at the nodes for a step ending at `time_end`, and the Impl-Ex status.

        Args:
            time_end: t_{n+1}, s.
            dt: Δt, s.
            velocity: v_n per local geometry node, (nodes, 2), m/s.
        """
        x = self.msh.geometry.x[:, :2]
        length = _assemble(self._facet_length)[self.q_dof]     # L_i = ∫_Γ φ_i ds, m, on the current mesh
        if self.surface_radius is not None:
            self._update_surface_radius(length)
        size = self._node_size()
        on = self.boundary_nodes
        xb = x[on]

        def everywhere(tool, distance, normal, tool_velocity, now):
            """Boundary values on all local nodes: no tool (−1), far, zero normal and velocity inside."""
            full = (np.full(x.shape[0], -1, dtype=np.int64), np.full(x.shape[0], FAR), np.zeros(x.shape),
                    np.zeros(x.shape), None if now is None else np.full(x.shape[0], FAR))
            for target, values in zip(full, (tool, distance, normal, tool_velocity, now)):
                if target is not None:
                    target[on] = values
            return full

        index, distance, normal, tool_velocity = self.tools.closest(xb, time_end)
        now = np.minimum(self.tools.distance(xb, time_end - dt), FAR) if self.recovery_speed is not None else None
        gamma = self._lumped(self._gamma, _assemble(self._measure)[self.q_dof])
        increment = dt * velocity                     # the predicted increment Δû = Δt v_n, m
        self._prepare_layer(self.layers[0], *everywhere(index, distance, normal, tool_velocity, now), dt, velocity,
                            size, gamma, increment, length)
        if len(self.layers) > 1:
            partner, distance, normal, tool_velocity = self.tools.partner(xb, index, time_end)
            if self.recovery_speed is not None:
                now = np.minimum(self.tools.partner(xb, index, time_end - dt)[1], FAR)
            self._prepare_layer(self.layers[1], *everywhere(partner, distance, normal, tool_velocity, now), dt,
                                velocity, size, gamma, increment, length)

    def _lumped(self, form, measure: np.ndarray) -> np.ndarray:
        """Lumped boundary projection ∫_Γ φ_i f dV_Γ / ∫_Γ φ_i dV_Γ per local node for `form` = ∫_Γ f φ dV_Γ, given
        `measure` = ∫_Γ φ_i dV_Γ per local node (0 off the boundary)."""
        on_boundary = measure > 0.0
        return np.where(on_boundary, _assemble(form)[self.q_dof] / np.where(on_boundary, measure, 1.0), 0.0)

    def _prepare_layer(self, layer: ContactLayer, index, distance, normal, tool_velocity, now, dt, velocity,
                       size, gamma, increment, length) -> None:
        """One layer's fields: tool `index` per node (−1: none), its signed distance at t_{n+1} and at t_n (`now`,
        with a recovery speed), normal and surface velocity; `gamma` is γ = γ0 E/h per node, Pa/m; `length` the
        nodes' boundary lengths ∫_Γ φ_i ds, m."""
        distance = np.minimum(distance, FAR)          # absent tools (an open gate) are at +inf
        c = layer.coefficients
        layer.tool = index
        predicted_gap = distance + dt * np.einsum("ij,ij->i", normal, velocity)
        # A node pressed last step stays in contact unless it is now clearly away from every tool (a gate that
        # opened, a change of the closest tool): its frozen status would otherwise pull it across the gap.
        released = predicted_gap > RELEASE_GAP * size
        active = ((layer.status_active & ~released) | (predicted_gap <= 0.0)) & (index >= 0)
        gap = distance
        if self.recovery_speed is not None:
            reach = self.recovery_speed * dt
            penetration = np.clip(-now, 0.0, None)
            gap = gap + penetration - np.minimum(penetration, reach)
            if self.frozen:
                # The frozen status holds an active node to the tool for the whole step: a separation it already
                # has (below the release gap) would be shut within the step at separation/Δt, a speed that grows
                # without bound as an adaptive Δt shrinks (bursts of 8-20 m/s at a lifter came before the 95 % mill
                # stopped).  It closes at the recovery speed too.
                separation = np.where(active, np.clip(now, 0.0, None), 0.0)
                gap = gap - separation + np.minimum(separation, reach)
        c.gap.x.array[self.q_dof] = gap
        c.friction.x.array[self.q_dof] = np.where(index >= 0, self.tools.friction[index], 0.0)
        for component in range(2):
            c.normal.x.array[2 * self.v_dof + component] = normal[:, component]
            c.tool_increment.x.array[2 * self.v_dof + component] = dt * tool_velocity[:, component]
        c.active.x.array[self.q_dof] = active
        c.share.x.array[self.q_dof] = self._contact_share(layer, active, length)
        layer.friction_factor, direction = self._friction_state(layer, index, active & ~released & layer.status_active,
                                                                gap, normal, tool_velocity, dt, increment, gamma)
        c.friction_factor.x.array[self.q_dof] = layer.friction_factor
        c.slide_direction.x.array[self.q_dof] = direction

    def _friction_state(self, layer: ContactLayer, index, held, gap, normal, tool_velocity, dt, increment,
                        gamma) -> tuple[np.ndarray, np.ndarray]:
        """(β_T, δ) per local node for the step about to be solved with `dt`; the step's tangential traction is
        t_T = a (β_T P_T − δ μ P_N) (`forms.contact`).

        The tangential trial is predicted at the increment Δû = `increment` (Δt v_n): P̂_T = σ_Nτ,n − γ ŝ,
        ŝ = τ·(Δû − Δt v_tool) (Pa, m). Its penalty part scales with this step's Δt exactly as the trial of the solve
        will, so β_T |P̂_T| = μλ whatever the previous Δt was.

        - Nodes `held` from the last step (pressed at its end): β_T = min(1, μλ_n/|P̂_T|) with the committed
          λ_n ≥ 0; δ = 0.
        - New contacts (no committed λ): the trial is tested against the predicted λ̂ = −min(σ_NN,n + γ ĝ, 0) ≥ 0,
          ĝ = g + n·Δû (m). Sticking: β_T = 1, δ = 0. Sliding with λ̂ > 0: β_T = 0, δ = sign(P̂_T) (against the
          predicted slip), so t_T = δ μ λ with the step's own λ = −P_N. Sliding with λ̂ = 0 (no compression
          predicted): no friction.

        λ̂ only chooses between stick and slide, it never bounds the friction: it extrapolates a landing's approach
        that the solve arrests (as a bound it gave 6.5 μλ in a block's landing step, tests/test_friction_dt.py). The
        slide direction is frozen for a new contact's first step only: frozen for every sliding node, a fill
        ringing against its wall drives the wall load up (tests/test_contact.py, the Janssen silo).
        """
        tangent = np.column_stack([normal[:, 1], -normal[:, 0]])            # τ = (−N_y, N_x), N = −n
        predicted_slip = np.einsum("ij,ij->i", tangent, increment - dt * tool_velocity)
        predicted_gap = gap + np.einsum("ij,ij->i", normal, increment)
        predicted_pressure = np.clip(-(layer.normal_stress + gamma * predicted_gap), 0.0, None)
        friction = np.where(index >= 0, self.tools.friction[index], 0.0)
        trial = layer.shear_stress - gamma * predicted_slip
        magnitude = np.abs(trial)
        limit = friction * np.where(held, layer.pressure, predicted_pressure)
        slides = magnitude > limit
        new_slide = slides & ~held & (limit > 0.0)
        beta = np.where(slides & ~new_slide, limit / np.maximum(magnitude, 1e-300), np.where(new_slide, 0.0, 1.0))
        return beta, np.where(new_slide, np.sign(trial), 0.0)

    def _contact_share(self, layer: ContactLayer, active: np.ndarray, length: np.ndarray) -> np.ndarray:
        """χ per local node (`forms.contact.ContactCoefficients.share`), 1: the fraction of the node's boundary
        length L_i = Σ_F |F|/2 (exterior facets F at node i, m) in facets whose other end is in contact too.

        For P1 a ∈ {0, 1} and a node i in contact, ∫_F a φ_i ds = |F| (1/3 + a_j/6) (j the facet's other end),
        so the length in contact is L_c = Σ_F a_j |F|/2 = 3 ∫_Γ a φ_i ds − 2 L_i. A node with L_c = 0 (free, or in
        contact alone: a point contact needs its whole length to be held) keeps χ = 1.
        """
        in_contact = np.clip(3.0 * _assemble(layer.active_moment)[self.q_dof] - 2.0 * length, 0.0, None)
        shared = active & (in_contact > 1e-9 * length)
        return np.where(shared, np.minimum(in_contact / np.where(shared, length, 1.0), 1.0), 1.0)

    def _update_surface_radius(self, length: np.ndarray) -> None:
        """r̃_i = ∫_Γ φ_i r ds / ∫_Γ φ_i ds at the boundary nodes (r elsewhere), m: with it the nodal rule integrates
        φ_i 2π r exactly; 2π r at the node would give an axis node no contact force at all (r = 0), and a
        frictionless fill would sink through the gate there. Guarded by tests/test_contact.py::
        test_axisymmetric_contact_weights_integrate_the_ring_exactly."""
        moment = _assemble(self._radius_moment)[self.q_dof]
        radius = self.msh.geometry.x[:, 0]
        on_boundary = length > 0.0
        self.surface_radius.x.array[self.q_dof] = np.where(on_boundary, moment / np.where(on_boundary, length, 1.0),
                                                           radius)

    def _node_size(self) -> np.ndarray:
        """Largest edge of the cells around each local node, m."""
        cells = self.msh.geometry.dofmap.array.reshape(-1, 3)
        x = self.msh.geometry.x[:, :2][cells]
        edges = np.sqrt(((x[:, [1, 2, 0]] - x) ** 2).sum(axis=2)).max(axis=1)
        size = np.zeros(self.msh.geometry.x.shape[0])
        np.maximum.at(size, cells.ravel(), np.repeat(edges, 3))
        return size

    # ---------------------------------------------------------------- after a solve
    def update_status(self) -> None:
        """Commit the contact state for the next step from this step's solution (before the mesh moves): status
        P_N < 0, pressure λ = −min(P_N, 0) ≥ 0 (no adhesion), boundary stresses σ_NN, σ_Nτ (Pa)."""
        measure = _assemble(self._measure)[self.q_dof]
        on_boundary = measure > 0.0

        def nodal(form):
            return self._lumped(form, measure)

        for layer in self.layers:
            normal_trial = nodal(layer.forms["normal_trial"])
            layer.status_active = on_boundary & (normal_trial < 0.0) & (layer.tool >= 0)
            layer.pressure = np.where(layer.status_active, -normal_trial, 0.0)
            layer.normal_stress = nodal(layer.forms["normal_stress"])
            layer.shear_stress = nodal(layer.forms["shear_stress"])

    def nodal_forces(self) -> np.ndarray:
        """Consistent nodal contact forces on the material at the current solution, per layer: (layers, nodes, 2),
        N (sum over the first axis for the total on each node)."""
        return np.stack([_assemble(layer.forms["force"]).reshape(-1, 2)[self.v_dof] for layer in self.layers])

    def powers(self, forces: np.ndarray, velocity: np.ndarray, dt: float, owned_nodes: int) -> dict[str, float]:
        """Powers of the contact forces on the material over the last step, W (collective).

        Args:
            forces: `nodal_forces()` (tools on the material, per layer), N.
            velocity: the material's new nodal velocity, (nodes, 2), m/s.
            dt: the step, s (the tools' velocity is their displacement over it / dt).
            owned_nodes: number of owned geometry nodes.

        Returns:
            ``contact_power`` Σ f·v, ``slip_power`` Σ f·(v − v_tool) (≤ 0: friction dissipation), ``tool_power``
            Σ f·v_tool (what the tools put in) and, per tool, ``tool_power:NAME`` (of the forces it exerts).
        """
        local = np.zeros(3 + len(self.tools.tools))
        v = velocity[:owned_nodes]
        for layer, layer_forces in zip(self.layers, forces):
            f = layer_forces[:owned_nodes]
            w = layer.coefficients.tool_increment.x.array.reshape(-1, 2)[self.v_dof][:owned_nodes] / dt
            per_node = np.sum(f * w, axis=1)
            held = layer.tool[:owned_nodes] >= 0
            local[:3] += [np.sum(f * v), np.sum(f * (v - w)), per_node.sum()]
            local[3:] += np.bincount(layer.tool[:owned_nodes][held], weights=per_node[held],
                                     minlength=len(self.tools.tools))
        total = self.msh.comm.allreduce(local, op=MPI.SUM)
        out = {"contact_power": float(total[0]), "slip_power": float(total[1]), "tool_power": float(total[2])}
        out.update({f"tool_power:{tool.name}": float(value) for tool, value in zip(self.tools.tools, total[3:])})
        return out

    def tool_loads(self, forces: np.ndarray, owned_nodes: int, time: float) -> list[dict]:
        """Force (N) and torque about each tool's centre (N·m) exerted BY THE MATERIAL ON each tool (collective).

        Args:
            forces: `nodal_forces()` (force of the tools on the material per layer and node).
            owned_nodes: number of owned geometry nodes (the first rows), so shared nodes count once.
            time: t at which the tools' centres are taken, s.
        """
        comm = self.msh.comm
        x = self.msh.geometry.x[:owned_nodes, :2]
        loads = []
        for k, tool in enumerate(self.tools.tools):
            centre = np.asarray(tool.reference_point(time), dtype=float)
            local = np.zeros(3)
            for layer, layer_forces in zip(self.layers, forces):
                mine = layer.tool[:owned_nodes] == k
                f = -layer_forces[:owned_nodes][mine]
                arm = x[mine] - centre
                local += [f[:, 0].sum(), f[:, 1].sum(), (arm[:, 0] * f[:, 1] - arm[:, 1] * f[:, 0]).sum()]
            total = comm.allreduce(local, op=MPI.SUM)
            loads.append({"tool": tool.name, "force_n": total[:2], "torque_nm": float(total[2])})
        return loads

    # ---------------------------------------------------------------- remeshing
    def nodal_state(self) -> dict[str, np.ndarray]:
        """Status per local node, to carry over a remesh."""
        state = {}
        for layer in self.layers:
            state.update({"contact_active" + layer.suffix: layer.status_active.astype(float),
                          "contact_pressure" + layer.suffix: layer.pressure.copy(),
                          "contact_normal_stress" + layer.suffix: layer.normal_stress.copy(),
                          "contact_shear_stress" + layer.suffix: layer.shear_stress.copy()})
        return state

    def load_state(self, nodal: dict[str, np.ndarray]) -> None:
        """Set the committed status from `nodal_state` arrays (a state written before the boundary stresses were
        kept has none: they start at 0, and the first step's friction comes from its predicted slip alone)."""
        for layer in self.layers:
            layer.status_active = nodal["contact_active" + layer.suffix] > 0.5
            layer.pressure = np.clip(nodal["contact_pressure" + layer.suffix], 0.0, None)
            zero = np.zeros_like(layer.pressure)
            layer.normal_stress = np.asarray(nodal.get("contact_normal_stress" + layer.suffix, zero), dtype=float)
            layer.shear_stress = np.asarray(nodal.get("contact_shear_stress" + layer.suffix, zero), dtype=float)
