"""The nonlocal μ(I) law (`MuI` with A > 0, `dolfinx_pfem.fluidity`): its local roots, and a layer on an inclined
plane against the same law solved in 1-D to round-off.

The steady fluidity equation ℓ² ∇²g + g (μ − μ(I)) = 0 with I = g μ d/√(P/ρs) and ℓ = A d has, in a uniform
layer at tan θ = μ, the 1-D form ℓ² g'' + g (tan θ − μ(I(g, z))) = 0 with g' = 0 at the base and the surface;
then γ̇ = g tan θ and u(z) = ∫ γ̇ dz. `fluidity_reference` solves it by finite differences (2,000 intervals,
Newton; surface speed converged to 3e-5), the reference for the 2-D step."""

from __future__ import annotations

import numpy as np
import pytest

from dolfinx import mesh as dmesh
from mpi4py import MPI

from dolfinx_pfem import material as mat
from dolfinx_pfem.fluidity import FluidityField
from dolfinx_pfem.forms.kinematics import Kinematics
from dolfinx_pfem.mu_i import MuI
from test_inclined_plane import DENSITY, DEPTH, GLASS_BEADS, GRAVITY, SLOPE, bagnold_velocity, steady_profile

NONLOCAL = dict(GLASS_BEADS, nonlocal_amplitude=0.48)   # A of Henann & Kamrin (PNAS 2013, glass beads)


def fluidity_reference(law: MuI, intervals: int = 2000) -> tuple[np.ndarray, np.ndarray]:
    """(z, u): the steady nonlocal layer of `test_inclined_plane` in 1-D (m, m/s)."""
    z = np.linspace(0.0, DEPTH, intervals + 1)
    dz = z[1] - z[0]
    pressure = DENSITY * GRAVITY / np.sqrt(1.0 + SLOPE**2) * (DEPTH - z)
    scale = np.divide(law.grain_diameter * np.sqrt(law.grain_density), np.sqrt(pressure),
                      out=np.full_like(z, np.inf), where=pressure > 0.0)      # I = scale · γ̇
    span, i0 = law.mu_dynamic - law.mu_static, law.inertial_number_ref
    laplacian = (np.diag(-2.0 * np.ones(z.size)) + np.diag(np.ones(z.size - 1), 1) + np.diag(np.ones(z.size - 1), -1))
    laplacian[0, 1] = laplacian[-1, -2] = 2.0                                # g' = 0 at both ends
    laplacian *= law.cooperativity_length**2 / dz**2
    inertial_number = i0 * (SLOPE - law.mu_static) / (law.mu_dynamic - SLOPE)
    g = np.divide(inertial_number, scale * SLOPE, out=np.zeros_like(z), where=np.isfinite(scale))   # local law
    surface = ~np.isfinite(scale)
    scale = np.where(surface, 0.0, scale)                                   # I = ∞ there: μ(I) = μ2
    for _ in range(50):
        rate_number = scale * g * SLOPE
        friction = np.where(surface, law.mu_dynamic, law.mu_static + span * rate_number / (i0 + rate_number))
        slope = np.where(surface, 0.0, span * i0 / (i0 + rate_number) ** 2 * scale * SLOPE)
        residual = laplacian @ g + g * (SLOPE - friction)
        step = np.linalg.solve(laplacian + np.diag(SLOPE - friction - g * slope), -residual)
        g = np.maximum(g + step, 0.0)
        if np.max(np.abs(step)) <= 1e-12 * np.max(g):
            break
    shear_rate = g * SLOPE
    return z, np.concatenate([[0.0], np.cumsum(0.5 * (shear_rate[1:] + shear_rate[:-1]) * dz)])


def random_states(law: MuI, count: int, seed: int = 7):
    """Trial deviators (Pa), pressures (Pa, compressive) and time steps (s) with μ_tr from 0.2 μ2 to 3 μ2."""
    rng = np.random.default_rng(seed)
    pressure = -rng.uniform(1e2, 1e5, count)
    s_tr = mat.deviator(rng.normal(size=(count, 4)))
    s_tr *= (np.sqrt(2.0) * rng.uniform(0.2, 3.0, count) * law.mu_dynamic * -pressure / mat.norm(s_tr))[:, None]
    return s_tr, pressure, rng.uniform(1e-4, 1e-2, count)


@pytest.mark.serial
def test_local_fluidity_is_the_stable_root_and_returns_the_local_stress():
    """For 400 random trial states at P > 0: the local return's fluidity g* zeroes f(g) (1e-9 of g·μ), f'(g*) < 0
    where μ_tr > μs (g = 0 is then the unstable root), g* = 0 and f'(0) < 0 below μs, and s_tr/(1 + k g*) is the
    local return's deviator (1e-9)."""
    law = MuI(**NONLOCAL)
    s_tr, pressure, dt = random_states(law, 400)
    g = law.local_fluidity(s_tr, pressure, dt)
    ratio, relaxation, inertia = law.step_coefficients(s_tr, pressure, dt)
    source, slope = law.fluidity_source(g, ratio, relaxation, inertia)
    flowing = ratio > law.mu_static
    assert np.all(g[flowing] > 0.0) and np.all(g[~flowing] == 0.0) and np.any(~flowing)
    assert np.max(np.abs(source) / np.maximum(g * ratio, 1e-300)) < 1e-9
    assert np.all(slope[flowing] < 0.0)
    assert np.all(law.fluidity_source(np.zeros(400), ratio, relaxation, inertia)[1][~flowing] < 0.0)
    local = law.return_map(s_tr, pressure, dt)
    nonlocal_update = law.fluidity_return(s_tr, pressure, dt, g)
    assert np.allclose(nonlocal_update.deviatoric_stress, local.deviatoric_stress, rtol=1e-9, atol=1e-9 * 1e5)


@pytest.mark.serial
def test_fluidity_return_at_the_local_fluidity_is_the_local_return_everywhere():
    """At the local fluidity, the nonlocal return gives the local return's deviator and multiplier (which the
    next Impl-Ex solve extrapolates) also in tension, at zero pressure and for a zero trial deviator (a
    stress-free column at its release: multiplier 0, full elastic stiffness), to 1e-9."""
    law = MuI(**NONLOCAL)
    s_tr, pressure, dt = random_states(law, 400)
    pressure[:100] = np.repeat([0.0, 1e3], 50)                  # no compression: zero and tension
    s_tr[50:75] = 0.0                                           # tension with no deviator
    s_tr[:25] = 0.0                                             # the released, stress-free state
    g = law.local_fluidity(s_tr, pressure, dt)
    local = law.return_map(s_tr, pressure, dt)
    nonlocal_update = law.fluidity_return(s_tr, pressure, dt, g)
    assert np.allclose(nonlocal_update.deviatoric_stress, local.deviatoric_stress, rtol=1e-9, atol=1e-9 * 1e5)
    assert np.allclose(nonlocal_update.multiplier, local.multiplier, rtol=1e-9, atol=1e-12)
    assert np.all(local.multiplier[:25] == 0.0) and np.all(local.multiplier[75:100] > 1e9)


@pytest.mark.parametrize("model", ["plane_strain", "axisymmetric"])
def test_fluidity_field_tends_to_the_local_law_as_its_length_vanishes(model):
    """ℓ = 1e-9 m on a 1 m square of 128 cells with random cell states, flowing and static side by side: the
    solved g equals every cell's local fluidity to 1e-6 (the cellwise field's local limit; a vertex field with
    the source at the centroids misses it)."""
    law = MuI(**NONLOCAL)
    msh = dmesh.create_unit_square(MPI.COMM_WORLD, 8, 8)
    field = FluidityField(msh, Kinematics(msh, model), cooperativity_length=1e-9)
    cells = msh.topology.index_map(2).size_local + msh.topology.index_map(2).num_ghosts
    s_tr, pressure, _ = random_states(law, cells, seed=msh.comm.rank)
    g = field.solve(law, s_tr, pressure, 1e-3)
    local = law.local_fluidity(s_tr, pressure, 1e-3)
    owned = msh.topology.index_map(2).size_local
    assert np.any(local[:owned] == 0.0) and np.any(local[:owned] > 0.0)
    assert np.allclose(g[:owned], local[:owned], rtol=1e-6, atol=1e-9 * local.max())
    field.destroy()


def test_nonlocal_layer_matches_the_one_dimensional_solution():
    """A = 0.48, d = 5 mm (h = 10 d): the 1-D solution flows 1.2 % slower than Bagnold's (the layer's finite size).
    On 20 cells over the depth the 2-D step's nodal speeds lie within 1 % of it (of the surface speed; measured
    1.07 / 0.79 / 0.32 % on 10 / 20 / 40 cells) and its surface speed within 0.5 % (measured +0.19 / −0.27 /
    −0.24 %: the two-point flux between centroids is not consistent on these right triangles, so the surface
    speed settles 0.24 % low instead of converging)."""
    law = MuI(**NONLOCAL)
    z_ref, u_ref = fluidity_reference(law)
    surface_ref = u_ref[-1]
    assert surface_ref < 0.99 * bagnold_velocity(law, np.array(DEPTH))
    z, u, drift = steady_profile(20, law=law, end=16.0)
    assert drift < 1e-4, "not yet steady"
    assert np.max(np.abs(u - np.interp(z, z_ref, u_ref))) < 0.01 * surface_ref
    assert u[np.isclose(z, DEPTH)].mean() == pytest.approx(surface_ref, rel=0.005)
