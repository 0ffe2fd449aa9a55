"""Objectivity of the stress update under rigid rotation: the material points and the mixed step.

A rigid rotation by θ per step gives ∇Δu = R(θ) − I. An objective strain increment is then exactly zero and the
stress is only turned, σ_{n+1} = R σ_n Rᵀ. The mill's charge turns with the drum at 2e-3 rad per step, so every
cell of its bulk sees this increment thousands of times: an error of O(θ²) per step accumulates into a spurious
deviator that drives the bulk to the yield cone.
"""

from __future__ import annotations

import numpy as np
import pytest
from dolfinx import mesh as dmesh
from mpi4py import MPI

from dolfinx_pfem import material as mat
from dolfinx_pfem.solver import MixedStep

G = 7.0e6          # Pa, the mill's sand
A1 = 32.0e6        # Pa
STEP_ANGLE = 2.0e-3  # rad per step, the mill's step_angle
DT = 1.0e-3        # s


def sand(friction=0.30, cohesion=0.01):
    return mat.DruckerPrager(shear_modulus=G, bulk_modulus=A1, bulk_modulus_slope=0.0, friction=friction,
                             cohesion=cohesion, relaxation_time=5e-6)


def rotation_increment(theta: float, steps: int) -> np.ndarray:
    """∇Δu = R(θ) − I for `steps` steps, (steps, 3, 3) (plane rotation about the out-of-plane axis)."""
    c, s = np.cos(theta), np.sin(theta)
    grad = np.zeros((steps, 3, 3))
    grad[:, 0, 0], grad[:, 0, 1], grad[:, 1, 0], grad[:, 1, 1] = c - 1.0, -s, s, c - 1.0
    return grad


@pytest.mark.serial
def test_strain_increment_of_a_rigid_rotation_is_zero():
    """Δε(R − I) = 0 to round-off for any angle (the midpoint-configuration strain is skew-free for rotations)."""
    for theta in (1e-4, STEP_ANGLE, 0.3, 1.5):
        strain = mat.strain_increment(rotation_increment(theta, 1))
        assert np.max(np.abs(strain)) <= 1e-15, f"Δε of a {theta} rad rotation = {strain} (|Δε| <= 1e-15)"


@pytest.mark.serial
def test_strain_increment_of_a_uniaxial_stretch_is_the_midpoint_strain():
    """ΔF = diag(1 + e, 1, 1) gives Δε_xx = e/(1 + e/2): the stretch over the midpoint length (1e-15 relative)."""
    for e in (1e-3, -0.05, 0.2):
        grad = np.zeros((1, 3, 3))
        grad[0, 0, 0] = e
        strain = mat.strain_increment(grad)[0]
        expected = np.array([e / (1.0 + 0.5 * e), 0.0, 0.0, 0.0])
        assert np.allclose(strain, expected, rtol=1e-15, atol=1e-18), f"stretch {e}: Δε = {strain}, expected {expected}"


@pytest.mark.serial
def test_stress_free_block_turned_ten_revolutions_stays_stress_free():
    """10 revolutions at the mill's step angle: ‖σ‖ ≤ 1e-9 G at every step, and no step is plastic."""
    model = sand(cohesion=1.0e3)       # a little cohesion, so that the stress-free state is inside the cone
    steps = int(round(10 * 2.0 * np.pi / STEP_ANGLE))
    history = mat.integrate_strain_path(model, rotation_increment(STEP_ANGLE, steps), DT)
    worst = np.max(mat.norm(history["stress"]))
    assert worst <= 1e-9 * G, f"largest ‖σ‖ over {steps} steps {worst:.3g} Pa > 1e-9 G"
    assert np.all(history["plastic_factor"] == 1.0), "a rigidly turning block never yields (α = 1 at every step)"


@pytest.mark.serial
def test_prestressed_block_turned_by_90_degrees_exchanges_its_components():
    """σ = (xx, yy, zz, xy) turned by +90° becomes (yy, xx, zz, −xy), to 1e-6 of ‖σ‖, over 785 small steps."""
    model = sand(friction=1.0, cohesion=0.0)
    stress0 = np.array([-3.0e4, -1.0e4, -2.0e4, 4.0e3])
    steps = 785
    history = mat.integrate_strain_path(model, rotation_increment(0.5 * np.pi / steps, steps), DT, stress0)
    expected = np.array([stress0[1], stress0[0], stress0[2], -stress0[3]])
    error = mat.norm(history["stress"][-1] - expected) / mat.norm(stress0)
    assert error <= 1e-6, f"after 90°: {history['stress'][-1]} vs {expected} (relative error {error:.2e} > 1e-6)"
    assert np.all(history["plastic_factor"] == 1.0), "the pre-stress is inside the cone and stays there"


@pytest.mark.serial
def test_material_point_at_one_kilopascal_stays_off_the_cone():
    """The mill's sand at p = −1 kPa with half its strength in use, turned 10⁴ steps: φ never rises."""
    model = sand()
    radius = model.yield_radius(-1.0e3)
    stress0 = np.array([-1.0e3 + 0.5 * radius / np.sqrt(2.0), -1.0e3 - 0.5 * radius / np.sqrt(2.0), -1.0e3, 0.0])
    history = mat.integrate_strain_path(model, rotation_increment(STEP_ANGLE, 10_000), DT, stress0)
    phi = model.yield_function(mat.deviator(history["stress"]), mat.mean_stress(history["stress"]))
    assert np.all(history["plastic_factor"] == 1.0), "no step of a rigid rotation is plastic"
    # round-off in tr Δε times κ moves p by ~1e-10 Pa a step; the sym ∇Δu increment moved φ by ~20 Pa a step
    assert np.max(np.abs(phi - phi[0])) <= 1e-6 * radius, \
        f"φ drifts by {np.max(np.abs(phi - phi[0])):.3g} Pa over 10⁴ steps (allowed 1e-6 R = {1e-6 * radius:.3g})"


def rotate_mesh_block(model: str, steps: int, theta: float):
    """A 1 m × 1 m block of the mixed step, stress-free, turned rigidly about the origin by prescribing the
    increment Δu = (R − I) x and the pressure p = 0 and committing: the constitutive update the scenes run."""
    msh = dmesh.create_rectangle(MPI.COMM_WORLD, [[0.5, 0.5], [1.5, 1.5]], [4, 4])
    tags = dmesh.meshtags(msh, 1, np.array([], dtype=np.int32), np.array([], dtype=np.int32))
    step = MixedStep(msh, tags, model, sand(cohesion=1.0e3), 1675.0, 0.0, [])
    rotation = np.array([[np.cos(theta), -np.sin(theta)], [np.sin(theta), np.cos(theta)]])
    worst_stress, plastic = 0.0, False
    for _ in range(steps):
        x = msh.geometry.x[:, :2]
        increment = x @ rotation.T - x
        step.solution.x.array[:] = 0.0
        step.solution.x.array[step.node_ux] = increment[:, 0]
        step.solution.x.array[step.node_uy] = increment[:, 1]
        step.dt.value = DT
        step.commit()
        worst_stress = max(worst_stress, float(np.max(mat.norm(step.cell_stress()), initial=0.0)))
        plastic = plastic or bool(np.any(step.plastic_factor.x.array < 1.0))
    return worst_stress, plastic


@pytest.mark.parametrize("model", ["plane_strain"])
def test_mixed_step_commit_of_a_rigid_rotation_keeps_the_block_stress_free(model):
    """The mixed step's commit (cell gradients on Ω_n, transport, return map) on a block turned 2,000 steps at the
    mill's step angle: ‖σ‖ ≤ 1e-9 G in every cell, no cell plastic."""
    worst, plastic = rotate_mesh_block(model, 2000, STEP_ANGLE)
    worst = MPI.COMM_WORLD.allreduce(worst, op=MPI.MAX)
    assert worst <= 1e-9 * G, f"largest cell ‖σ‖ {worst:.3g} Pa > 1e-9 G after 2,000 steps of rigid rotation"
    assert not MPI.COMM_WORLD.allreduce(plastic, op=MPI.LOR), "a cell of the rigidly turning block yielded"
