"""Frictional Nitsche contact with rigid tools (issue 5 tests 1, 2, 3, 5), serial and under mpirun.

Blocks: an elastic block (G = 7 MPa, κ = 60 MPa, ρ = 2000 kg/m³, a cohesion of 1 MPa keeps it elastic) held
only by contact with a rigid plane, no Dirichlet condition at all. Impl-Ex freezes contact and
stick/slip from the previous step (one linear solve); the implicit scheme solves them by semi-smooth
Newton with a backtracking line search. Silo: a granular fill (b1 = 1) filled gradually against a
rough wall tool; Janssen's law. Friction under a changing Δt: tests/test_friction_dt.py.
"""

import numpy as np
import pytest
from mpi4py import MPI

from dolfinx_pfem import material as mat
from dolfinx_pfem.analytic import janssen_wall_pressure
from dolfinx_pfem.meshing import initial
from dolfinx_pfem.meshing.to_dolfinx import to_dolfinx_mesh
from dolfinx_pfem.linear_system import DirichletCondition
from dolfinx_pfem.solver import MixedStep
from dolfinx_pfem.time_control import TimeControl, advance
from dolfinx_pfem.tools import CylinderWall, Drum, Plane, Ramp, ToolSet

DENSITY, GRAVITY = 2000.0, 9.81
SIZE = 0.02
SCHEMES = ["implex", "implicit"]


def elastic():
    return mat.DruckerPrager(shear_modulus=7e6, bulk_modulus=60e6, bulk_modulus_slope=0.0, friction=1.0,
                             cohesion=1e6, relaxation_time=2e-7)


def block_on_plane(scheme: str, slope_deg: float, friction: float, length: float = 0.3, height: float = 0.1):
    """A length × height block lying on a plane through the origin inclined at `slope_deg` (up the +x side)."""
    theta = np.radians(slope_deg)
    along, normal = np.array([np.cos(theta), np.sin(theta)]), np.array([-np.sin(theta), np.cos(theta)])
    corners = [0.0 * along, length * along, length * along + height * normal, height * normal]
    bundle = to_dolfinx_mesh(MPI.COMM_WORLD, initial.polygon(corners, [initial.FLOOR] + 3 * [initial.FREE_SURFACE],
                                                             SIZE, comm=MPI.COMM_WORLD))
    tools = ToolSet([Plane((0.0, 0.0), normal, name="plane", friction=friction)])
    step = MixedStep(bundle.mesh, bundle.facet_tags, "plane_strain", elastic(), DENSITY, GRAVITY, [], tools=tools,
                     scheme=scheme)
    return step, along, normal


def mean_over_nodes(step, values):
    owned = step.msh.geometry.index_map().size_local
    total = step.comm.allreduce(np.asarray(values[:owned]).sum(axis=0), op=MPI.SUM)
    return total / step.comm.allreduce(owned, op=MPI.SUM)


def penetration(step, normal, size=SIZE) -> float:
    """Deepest node below the plane, in element sizes."""
    depth = -min(float((step.msh.geometry.x[:, :2] @ normal).min()), 0.0)
    return step.comm.allreduce(depth, op=MPI.MAX) / size


@pytest.mark.parametrize("scheme", SCHEMES)
def test_block_on_an_incline_slides_at_the_coulomb_acceleration(scheme):
    """30° slope, μ = 0.3 (tan 30° = 0.58 > μ): the mean velocity along the slope grows at g (sin θ − μ cos θ)
    = 2.356 m/s² within 3 % (0.1 s-0.3 s; measured −0.6 % Impl-Ex, whose friction μλ |v_{n+1}|/|v_n| lags the
    slip's acceleration by a step, and 1e-15 implicit); penetration < 1 % of h."""
    step, along, normal = block_on_plane(scheme, 30.0, 0.3)
    times, speeds = [], []
    for _ in range(300):
        check = step.solve(1e-3)
        assert check.ok, check.reason
        step.commit()
        times.append(step.time)
        speeds.append(mean_over_nodes(step, step.nodal_velocity() @ along))
    times, speeds = np.array(times), np.array(speeds)
    late = times > 0.1
    acceleration = -np.polyfit(times[late], speeds[late], 1)[0]
    expected = GRAVITY * (np.sin(np.radians(30.0)) - 0.3 * np.cos(np.radians(30.0)))
    assert acceleration == pytest.approx(expected, rel=0.03)
    assert penetration(step, normal) < 0.01


@pytest.mark.parametrize("scheme", SCHEMES)
def test_block_on_an_incline_sticks_below_its_friction_angle(scheme):
    """20° slope, μ = 0.5 (tan 20° = 0.36 < μ): after 0.2 s the block's mean speed is below 1 % of the
    frictionless g sin θ t (measured ~1e-3 of it: elastic ringing); penetration < 1 % of h."""
    step, along, normal = block_on_plane(scheme, 20.0, 0.5)
    for _ in range(200):
        check = step.solve(1e-3)
        assert check.ok, check.reason
        step.commit()
    speed = abs(mean_over_nodes(step, step.nodal_velocity() @ along))
    assert speed < 0.01 * GRAVITY * np.sin(np.radians(20.0)) * step.time
    assert penetration(step, normal) < 0.01


@pytest.mark.parametrize("scheme", SCHEMES)
def test_block_resting_on_a_floor_carries_its_weight(scheme):
    """A 0.4 m × 0.2 m block settled 0.3 s on a rough floor (μ = 0.5): the floor's reaction equals the weight
    within 0.5 % (measured 1e-6), the nodal contact pressure over the middle 60 % of the base is uniform
    (spread < 2 %, measured 0.7 %) and equals ρ g H within 3 % (measured −0.9 % / −0.3 %); penetration < 1 % of h
    (measured 2e-7)."""
    step, _, normal = block_on_plane(scheme, 0.0, 0.5, length=0.4, height=0.2)
    for k in range(300):
        check = step.solve(1e-3)
        assert check.ok, check.reason
        step.commit(store_reactions=k == 299)
    owned = step.msh.geometry.index_map().size_local
    floor = step.contact.tool_loads(step.contact_forces, owned, step.time)[0]
    weight = DENSITY * GRAVITY * step.volume()
    assert floor["force_n"][1] == pytest.approx(-weight, rel=5e-3)
    assert abs(floor["force_n"][0]) < 1e-3 * weight
    x = step.msh.geometry.x[:owned]
    middle = (x[:, 1] < 0.5 * SIZE) & (x[:, 0] > 0.08) & (x[:, 0] < 0.32)
    pressures = np.concatenate(step.comm.allgather(step.contact.pressure[:owned][middle]))
    assert pressures.std() < 0.02 * pressures.mean()
    assert pressures.mean() == pytest.approx(DENSITY * GRAVITY * 0.2, rel=0.03)
    assert penetration(step, normal) < 0.01


def filled_silo(scheme: str, wall_friction: float, size: float, radius: float = 0.5, height: float = 3.0,
                fill_time: float = 0.5, rest_time: float = 0.3):
    """An axisymmetric silo (D = 1 m, H = 3 m) filled gradually: gravity ramps from 0 to g over `fill_time`, then
    holds for `rest_time`. Frictionless closed floor (u_z = 0), axis u_r = 0, the wall a contact tool."""
    bundle = to_dolfinx_mesh(MPI.COMM_WORLD, initial.rectangle(radius, height, size, comm=MPI.COMM_WORLD))
    fill = mat.DruckerPrager(shear_modulus=7e6, bulk_modulus=60e6, bulk_modulus_slope=0.0, friction=1.0,
                             cohesion=0.0, relaxation_time=2e-7)
    supports = [DirichletCondition(initial.AXIS, 0), DirichletCondition(initial.BOTTOM, 1)]
    step = MixedStep(bundle.mesh, bundle.facet_tags, "axisymmetric", fill, DENSITY, GRAVITY, supports,
                     tools=ToolSet([CylinderWall(radius, friction=wall_friction)]), scheme=scheme, tolerance=1e-5,
                     max_iterations=40)
    control = TimeControl(dt=1e-3, min_dt=1e-6, max_dt=5e-3)
    end, t, dt = fill_time + rest_time, 0.0, 1e-3
    while t < end - 1e-12:
        dt = min(dt, end - t)
        step.set_gravity(GRAVITY * min(1.0, (t + dt) / fill_time))
        dt = advance(step, dt, control, t, store_reactions=True)
        t += dt
        dt = control.next_dt(step, dt)
    return step


def wall_profile(step, radius: float, size: float):
    """(z, wall pressure) of the wall nodes sorted by height, and K = σ_rr/σ_zz of the cells along the wall between
    0.2 H and 0.9 H, all ranks."""
    owned = step.msh.geometry.index_map().size_local
    x = step.msh.geometry.x[:owned]
    wall = np.abs(x[:, 0] - radius) < 1e-6
    rows = np.vstack(step.comm.allgather(np.column_stack([x[wall, 1], step.contact.pressure[:owned][wall]])))
    rows = rows[np.argsort(rows[:, 0])]
    height = rows[-1, 0]
    stress = step.cell_stress()[: step.num_owned_cells]
    centre = step.cell_coordinates()[: step.num_owned_cells].mean(axis=1)
    near = (centre[:, 0] > radius - 1.5 * size) & (centre[:, 1] > 0.2 * height) & (centre[:, 1] < 0.9 * height)
    ratios = np.concatenate(step.comm.allgather(stress[near, 0] / stress[near, 1]))
    return rows[:, 0], rows[:, 1], float(ratios.mean()), height


def wall_penetration(step, radius: float) -> float:
    """Deepest node beyond the wall, m."""
    return step.comm.allreduce(max(float(step.msh.geometry.x[:, 0].max()) - radius, 0.0), op=MPI.MAX)


def test_filled_silo_wall_pressure_follows_janssen():
    """Wall friction μ = 0.6, Impl-Ex (the scheme the scenes run), 0.07 m cells: above z = D/2 (the floor's zone of
    influence) the wall's contact pressure follows Janssen's p_w with K the simulation's own σ_rr/σ_zz next to the
    wall, RMS deviation < 10 % of the asymptote ρ g D/4μ (measured 7.6 %; Janssen curves with 0.85 μ and 0.9 μ
    lie 11 % and 7 % from the one with μ). The Janssen curve fitted over the mobilised friction μ' has
    0.85 ≤ μ'/μ ≤ 1 (measured 0.90) and fits within 4 % (measured 2.6 %). (The implicit scheme: 4.3 %, μ'/μ = 0.95.
    Impl-Ex freezes stick/slip for a step, so the wall friction creeps between stick and slip at ~0.9 μλ.)"""
    radius, size, mu = 0.5, 0.07, 0.6
    step = filled_silo("implex", mu, size)
    z, pressure, k, height = wall_profile(step, radius, size)
    diameter = 2.0 * radius
    asymptote = DENSITY * GRAVITY * diameter / (4.0 * mu)
    upper = (z > 0.5 * diameter) & (z < height - 0.5 * size)

    def rms(friction):
        janssen = janssen_wall_pressure(height - z[upper], DENSITY * GRAVITY, k, friction, 0.25 * diameter)
        return np.sqrt(np.mean((pressure[upper] - janssen) ** 2)) / asymptote

    fractions = np.linspace(0.5, 1.2, 71)
    fits = np.array([rms(fraction * mu) for fraction in fractions])
    assert 0.6 < k < 0.9
    assert rms(mu) < 0.10, rms(mu)
    assert 0.85 <= fractions[fits.argmin()] <= 1.0, fractions[fits.argmin()]
    assert fits.min() < 0.04, fits.min()
    assert pressure[upper].max() < 1.25 * asymptote, "the wall pressure saturates"
    assert wall_penetration(step, radius) < 0.01 * size


def test_frictionless_silo_wall_pressure_is_k_rho_g_depth():
    """μ = 0 (Impl-Ex): the wall pressure is K ρ g (H − z) with the measured K (0.7985, the elastic K0 = 0.798),
    RMS deviation < 1 % of K ρ g H above z = D/2 (measured 0.02 %); the floor carries the weight (0.5 %)."""
    radius, size = 0.5, 0.1
    step = filled_silo("implex", 0.0, size)
    z, pressure, k, height = wall_profile(step, radius, size)
    hydrostatic = janssen_wall_pressure(height - z, DENSITY * GRAVITY, k, 0.0, 0.5 * radius)
    upper = (z > radius) & (z < height - 0.5 * size)
    rms = np.sqrt(np.mean((pressure[upper] - hydrostatic[upper]) ** 2)) / (k * DENSITY * GRAVITY * height)
    assert k == pytest.approx(0.798, rel=0.01)
    assert rms < 0.01
    assert wall_penetration(step, radius) < 0.01 * size
    assert step.support_force([initial.BOTTOM], 1) == pytest.approx(DENSITY * GRAVITY * step.volume(), rel=5e-3)


def test_charge_turning_with_a_drum_needs_the_lever_arm_torque():
    """A cohesive charge (b2 = 1 MPa: it turns as a rigid body) in a drum of radius 0.142 m with μ = 1, spun up to
    1 rad/s over 0.2 s and turned to 0.6 s. The torque of the charge on the drum from the contact tractions equals
    −M g x_cm (the lever arm of its weight about the axis) within 2 % (measured +0.9 %; +1.4 % with 0.01 m cells),
    and so does the energy-balance torque −(dKE/dt + P_int − P_gravity − P_slip)/ω (measured −0.2 %)."""
    radius, size, density, omega = 0.142, 0.005, 1650.0, 1.0
    half_angle = np.arccos(0.3)                   # charge below the chord y = −0.3 R
    arc = np.linspace(-np.pi / 2 - half_angle, -np.pi / 2 + half_angle, 40)
    corners = np.column_stack([radius * np.cos(arc), radius * np.sin(arc)])
    markers = [initial.WALL] * (len(corners) - 1) + [initial.FREE_SURFACE]
    bundle = to_dolfinx_mesh(MPI.COMM_WORLD, initial.polygon(corners, markers, size, comm=MPI.COMM_WORLD))
    cohesive = mat.DruckerPrager(shear_modulus=7e6, bulk_modulus=32e6, bulk_modulus_slope=0.0, friction=0.3,
                                 cohesion=1e6, relaxation_time=5e-6)
    drum = Drum(radius, angular_velocity=Ramp(omega, 0.2), friction=1.0)
    step = MixedStep(bundle.mesh, bundle.facet_tags, "plane_strain", cohesive, density, GRAVITY, [],
                     tools=ToolSet([drum]))
    for k in range(600):
        check = step.solve(1e-3)
        assert check.ok, check.reason
        step.commit(store_reactions=k == 599)
    owned_cells = step.num_owned_cells
    areas = np.abs(step.signed_areas()[:owned_cells])
    centroids = step.cell_coordinates()[:owned_cells].mean(axis=1)
    mass = density * step.comm.allreduce(float(areas.sum()), op=MPI.SUM)
    x_cm = step.comm.allreduce(float((areas * centroids[:, 0]).sum()), op=MPI.SUM) * density / mass
    lever_arm_torque = -mass * GRAVITY * x_cm
    owned = step.msh.geometry.index_map().size_local
    traction_torque = step.contact.tool_loads(step.contact_forces, owned, step.time)[0]["torque_nm"]
    p = step.powers
    energy_torque = -(p["kinetic_energy_rate"] + p["internal"] - p["gravity"] - p["slip_power"]) / omega
    assert x_cm > 0.02, "the charge must have been carried up the rising (+x) side"
    assert traction_torque == pytest.approx(lever_arm_torque, rel=0.02)
    assert energy_torque == pytest.approx(lever_arm_torque, rel=0.02)
    assert -min(float((radius - np.hypot(*step.msh.geometry.x[:, :2].T)).min()), 0.0) < 0.01 * size


def test_axisymmetric_contact_weights_integrate_the_ring_exactly():
    """On an axisymmetric rectangle resting on a floor tool, the nodal rule with the weight 2π r̃ gives every
    boundary node ∫_Γ φ_i 2π r ds exactly (for P1 φ_i; r̃ = ∫φ_i r / ∫φ_i), so the node on the axis gets a
    positive weight (2π r at the node gave it none), and the weights sum to the floor's area π a² (+ the side's)."""
    import ufl
    from dolfinx import fem
    from dolfinx_pfem.contact import _assemble
    from dolfinx_pfem.forms.contact import nodal_ds

    radius, height = 0.3, 0.2
    bundle = to_dolfinx_mesh(MPI.COMM_WORLD, initial.rectangle(radius, height, 0.05, comm=MPI.COMM_WORLD))
    step = MixedStep(bundle.mesh, bundle.facet_tags, "axisymmetric", elastic(), DENSITY, GRAVITY,
                     [DirichletCondition(initial.AXIS, 0)], tools=ToolSet([Plane((0.0, 0.0), (0.0, 1.0))]))
    contact = step.contact
    contact.prepare(1e-3, 1e-3, np.zeros((step.msh.geometry.x.shape[0], 2)))
    q = ufl.TestFunction(contact.Q)
    r = ufl.SpatialCoordinate(step.msh)[0]
    nodal = _assemble(fem.form(contact.weight * q * nodal_ds(step.msh)))
    exact = _assemble(fem.form(2.0 * np.pi * r * q * ufl.ds(domain=step.msh, metadata={"quadrature_degree": 2})))
    np.testing.assert_allclose(nodal, exact, rtol=1e-12, atol=1e-14)
    x = step.msh.geometry.x
    owned = step.msh.geometry.index_map().size_local
    on_axis_floor = (np.abs(x[:owned, 0]) < 1e-12) & (np.abs(x[:owned, 1]) < 1e-12)
    assert np.all(nodal[contact.q_dof[:owned][on_axis_floor]] > 0.0)
    dofs_owned = contact.Q.dofmap.index_map.size_local
    total = step.comm.allreduce(nodal[:dofs_owned].sum(), op=MPI.SUM)
    # Boundary: floor and top discs (π a² each) and the side 2π a H; the axis has r = 0.
    assert total == pytest.approx(2.0 * np.pi * radius ** 2 + 2.0 * np.pi * radius * height, rel=1e-12)
