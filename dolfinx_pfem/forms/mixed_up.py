"""Incremental mixed displacement-pressure momentum and mass balance on the configuration Ω_n.

Unknowns of a step: the displacement increment Δu (P1 vector) and the new mean stress p (P1
scalar, negative in compression):

  momentum  ∫ ρ a(Δu) · w dV + ∫ (s + p I) : ∇w dV − ∫ ρ g · w dV = 0
  mass      ∫ q [div Δu − (p − p_n)/κ] dV − S(p − p_n, q) = 0

where all integrals run over Ω_n (updated Lagrangian: the mesh is moved after each step), κ is
the tangent bulk modulus κ(p_n) per cell, and S is the PPP stabilisation applied to the pressure
increment, so a body at rest (Δu = 0, p = p_n) satisfies the discrete equations exactly. The
inertia term is ρ a(Δu) = ρ [m₁ (Δu − Δt v_n) − m₂ a_n] with two scalars of the integrator
(backward Euler: m₁ = 1/Δt², m₂ = 0; Newmark–Bossak: see `integrator.Integrator`).

The trial deviator of the step is

  s_trial = dev(σ_n + L σ_n + σ_n Lᵀ) + 2G dev sym L,   L = ∇Δu,  σ_n = s_n + p_n I,

the objective (Truesdell-type) transport of the old stress linearised in Δu. Two constitutive
schemes give the deviator s of the momentum balance:

* Impl-Ex (Oliver et al. 2008): s = β·s_trial with a per-cell factor β known before the solve;
  the step is then linear in (Δu, p): one assembly and one linear solve.
* implicit: s = s(Δu, p) is the return-mapped deviator, held in a cellwise (DG0) Function the
  solver updates at every Newton iterate, and its linearisation δs = T·δs_trial + t_p δp uses
  the cellwise return-map tangents (T, t_p) of `material.return_map_tangent`.

The deviatoric work is integrated at the cell centroid, where the material update evaluates it:
the stored cellwise stress is then exactly the one that satisfied the step's equilibrium. (With
full quadrature the axisymmetric hoop strain u_r/r varies inside a cell, equilibrium and history
drift apart, and an elastic column's lateral stress is wrong by tens of per cent;
tests/test_solver.py::test_elastic_column_lateral_ratio[axisymmetric] holds it to 0.5 %.)
"""

from __future__ import annotations

from dataclasses import dataclass

import ufl

from dolfinx_pfem.forms.kinematics import Kinematics, tensor_from_vector4
from dolfinx_pfem.forms.ppp import pressure_projection


@dataclass
class StepCoefficients:
    """UFL coefficients of one step; the solver owns the Functions and Constants and updates them in place.

    Attributes:
        density: ρ, kg/m³ (Constant).
        shear_modulus: G, Pa (Constant).
        shear_compliance: 1/G, 1/Pa (Constant), the PPP scale.
        dt: Δt, s (Constant).
        inertia_scale: m₁ of the integrator, 1/s² (Constant).
        acceleration_weight: m₂ of the integrator, dimensionless (Constant).
        gravity: body acceleration vector, m/s² (Constant, e.g. (0, −9.81)).
        velocity_old: v_n, m/s (P1 vector Function).
        acceleration_old: a_n, m/s² (P1 vector Function).
        pressure_old: p_n, Pa (P1 Function), mean stress, negative in compression.
        deviator_old: s_n, Pa (DG0 4-vector Function).
        implex_factor: β ∈ (0, 1] (DG0 Function).
        bulk_modulus: κ(p_n), Pa (DG0 Function).
        ppp_weight: cellwise-constant volume weight 2π r_centroid or 1 (DG0 Function or float).
    """

    density: object
    shear_modulus: object
    shear_compliance: object
    dt: object
    inertia_scale: object
    acceleration_weight: object
    gravity: object
    velocity_old: object
    acceleration_old: object
    pressure_old: object
    deviator_old: object
    implex_factor: object
    bulk_modulus: object
    ppp_weight: object


def deviator(t):
    """Deviatoric part of a 3×3 tensor."""
    return t - ufl.tr(t) / 3.0 * ufl.Identity(3)


def vector4_from_tensor(t):
    """4-vector of tensor components (in-plane xx, yy, out-of-plane, shear) of a symmetric 3×3 tensor."""
    return ufl.as_vector([t[0, 0], t[1, 1], t[2, 2], t[0, 1]])


def trial_deviator_increment(kin: Kinematics, du, c: StepCoefficients):
    """Part of the trial deviator linear in Δu: dev(L σ_n + σ_n Lᵀ) + 2G dev sym L, Pa (3×3 UFL tensor)."""
    grad_du = kin.grad(du)
    stress_old = tensor_from_vector4(c.deviator_old) + c.pressure_old * ufl.Identity(3)
    return deviator(grad_du * stress_old + stress_old * grad_du.T) + 2.0 * c.shear_modulus * deviator(ufl.sym(grad_du))


def trial_deviator(kin: Kinematics, du, c: StepCoefficients):
    """Linearised trial deviator s_trial(Δu) of the step, Pa (3×3 UFL tensor)."""
    return tensor_from_vector4(c.deviator_old) + trial_deviator_increment(kin, du, c)


def implex_deviator(kin: Kinematics, du, c: StepCoefficients):
    """Impl-Ex deviator β·s_trial(Δu), Pa (3×3 UFL tensor): linear in Δu."""
    return c.implex_factor * trial_deviator(kin, du, c)


def trial_deviator_derivative(kin: Kinematics, du, c: StepCoefficients, increment_k):
    """Derivative of the material update's trial deviator at the iterate Δu_k in the direction δu, Pa (3×3 UFL).

    The update is s_tr = dev(ΔF σ_n ΔFᵀ) + 2G dev sym(G M⁻¹) with G = ∇Δu, ΔF = I + G, M = I + ½G (the
    midpoint strain of `material.strain_increment`). G and M commute, so d(G M⁻¹) = M⁻¹ δG M⁻¹ and

      δs_tr = dev(δG σ_n ΔF_kᵀ + ΔF_k σ_n δGᵀ) + 2G dev sym(M_k⁻¹ δG M_k⁻¹).

    At Δu_k = 0 this is `trial_deviator_increment`. Newton's quadratic convergence on the implicit scheme
    (tests/test_schemes.py) depends on it matching the update exactly.
    """
    grad_du = kin.grad(du)
    grad_k = kin.grad(increment_k)
    identity = ufl.Identity(3)
    stretch_k = identity + grad_k
    midpoint_inverse = ufl.inv(identity + 0.5 * grad_k)
    stress_old = tensor_from_vector4(c.deviator_old) + c.pressure_old * identity
    transport = grad_du * stress_old * stretch_k.T + stretch_k * stress_old * grad_du.T
    strain = ufl.sym(midpoint_inverse * grad_du * midpoint_inverse)
    return deviator(transport) + 2.0 * c.shear_modulus * deviator(strain)


def deviator_linearisation(kin: Kinematics, du, p, c: StepCoefficients, ds_dtrial, ds_dpressure, increment_k):
    """Directional derivative δs = T·δs_trial(δu) + t_p δp of the return-mapped deviator at the iterate Δu_k, Pa
    (3×3 UFL tensor).

    Args:
        du, p: the direction (δu, δp) (trial functions).
        ds_dtrial: T, cellwise 4×4 UFL matrix acting on tensor-component 4-vectors.
        ds_dpressure: t_p, cellwise 4-vector.
        increment_k: the iterate Δu_k at which the trial deviator is differentiated.
    """
    delta_trial = trial_deviator_derivative(kin, du, c, increment_k)
    delta = ds_dtrial * vector4_from_tensor(delta_trial) + ds_dpressure * p
    return tensor_from_vector4(delta)


def deviatoric_work(kin: Kinematics, msh, deviatoric_stress, w):
    """∫ s : ∇w dV at the cell centroids (the point where the cellwise history lives)."""
    dx_centroid = ufl.Measure("dx", domain=msh, metadata={"quadrature_degree": 1})
    return kin.volume_weight() * ufl.inner(deviatoric_stress, kin.grad(w)) * dx_centroid


def volume_correction(kin: Kinematics, predicted_increment):
    """det(I + G) − 1 − tr G = I₂(G) + I₃(G) for G the gradient of `predicted_increment` (Δt v_n): the part of an
    element's volume change over the step that the linear div Δu misses, taken from the predictor (Impl-Ex).

    The continuity equation is J − 1 = Δp/κ with J = det(I + ∇Δu); its linearisation div Δu = Δp/κ inflates a
    rigidly rotating element by (ω Δt)² every step (the straight-line update x + Δu leaves every circle): the mill
    charge, turning with the drum, grew 1.3 % in its first 2.3 s at Δt = 1 ms (measured). With the correction the
    rotation is area-preserving to O((ω Δt)⁴)."""
    G = kin.grad(predicted_increment)
    return 0.5 * (ufl.tr(G) ** 2 - ufl.tr(G * G)) + ufl.det(G)


def step_residual(kin: Kinematics, msh, trial, test, c: StepCoefficients, deviatoric_stress, stabilised: bool = True):
    """Residual form F((Δu, p); (w, q)) of one step.

    Args:
        kin: geometric model (plane strain or axisymmetric).
        msh: the mesh of Ω_n.
        trial: (Δu, p), components of the mixed solution Function.
        test: (w, q) test functions.
        c: the step's coefficients.
        deviatoric_stress: s of the momentum balance (3×3 UFL tensor): `implex_deviator(kin, Δu, c)` or
            the implicit scheme's cellwise return-mapped deviator.
        stabilised: include the PPP term (False only to demonstrate the unstabilised pair's failure).
    """
    du, p = trial
    w, q = test
    dx = ufl.Measure("dx", domain=msh)
    weight = kin.volume_weight()
    acceleration = c.inertia_scale * (du - c.dt * c.velocity_old) - c.acceleration_weight * c.acceleration_old
    momentum = weight * (c.density * ufl.inner(acceleration, w) + p * kin.div(w)
                         - c.density * ufl.inner(c.gravity, w)) * dx
    momentum += deviatoric_work(kin, msh, deviatoric_stress, w)
    mass = weight * q * (kin.div(du) + volume_correction(kin, c.dt * c.velocity_old)
                         - (p - c.pressure_old) / c.bulk_modulus) * dx
    if stabilised:
        # On the increment, so a body at rest satisfies the step exactly (tests/test_solver.py::
        # test_rest_state_is_preserved); scaled by the elastic 1/G, not a flowing cell's 1/(βG): measured in
        # benchmarks/ppp_checkerboard.py, see forms/ppp.py (the hydrostatic column guards it).
        mass -= pressure_projection(p - c.pressure_old, q, c.shear_compliance, msh, weight=c.ppp_weight)
    return momentum + mass
