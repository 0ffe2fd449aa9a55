"""Incremental mixed displacement-pressure momentum and mass balance on the configuration Ω_n.

Unknowns of a step: the displacement increment Δu (P1 vector) and the new mean stress p (P1
scalar, negative in compression). With backward Euler the new velocity is v = Δu/Δt, so

  momentum  ∫ ρ (Δu − Δt v_n)/Δt² · w dV + ∫ (s + p I) : ∇w dV − ∫ ρ g · w dV = 0
  mass      ∫ q [div Δu − (p − p_n)/κ] dV − S(p − p_n, q) = 0

where all integrals run over Ω_n (updated Lagrangian: the mesh is moved after each step), κ is
the tangent bulk modulus κ(p_n) per cell, and S is the PPP stabilisation applied to the pressure
increment, so a body at rest (Δu = 0, p = p_n) satisfies the discrete equations exactly.

The deviatoric stress of the step is the Impl-Ex one (Oliver et al. 2008): s = β·s_trial with a
per-cell factor β known before the solve, and the trial deviator

  s_trial = dev(σ_n + L σ_n + σ_n Lᵀ) + 2G dev sym L,   L = ∇Δu,  σ_n = s_n + p_n I,

the objective (Truesdell-type) transport of the old stress linearised in Δu. The deviatoric work is
integrated at the cell centroid, where the material update evaluates it: the stored cellwise
stress is then exactly the one that satisfied the step's equilibrium. (With full quadrature the
axisymmetric hoop strain u_r/r varies inside a cell, equilibrium and history drift apart, and an
elastic column's lateral stress came out wrong by tens of per cent.) The step is linear in (Δu, p):
one assembly and one linear solve.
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
        gravity: body acceleration vector, m/s² (Constant, e.g. (0, −9.81)).
        velocity_old: v_n, m/s (P1 vector Function).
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
    gravity: object
    velocity_old: object
    pressure_old: object
    deviator_old: object
    implex_factor: object
    bulk_modulus: object
    ppp_weight: object


def deviator(t):
    """Deviatoric part of a 3×3 tensor."""
    return t - ufl.tr(t) / 3.0 * ufl.Identity(3)


def trial_deviator(kin: Kinematics, du, c: StepCoefficients):
    """Linearised trial deviator s_trial(Δu) of the step, Pa (3×3 UFL tensor)."""
    grad_du = kin.grad(du)
    stress_old = tensor_from_vector4(c.deviator_old) + c.pressure_old * ufl.Identity(3)
    transported = stress_old + grad_du * stress_old + stress_old * grad_du.T
    return deviator(transported) + 2.0 * c.shear_modulus * deviator(ufl.sym(grad_du))


def step_residual(kin: Kinematics, msh, trial, test, c: StepCoefficients, stabilised: bool = True):
    """Residual form F((Δu, p); (w, q)) of one Impl-Ex step; linear in the trial pair.

    Args:
        kin: geometric model (plane strain or axisymmetric).
        msh: the mesh of Ω_n.
        trial: (Δu, p) trial functions (or Functions) of the mixed space.
        test: (w, q) test functions.
        c: the step's coefficients.
        stabilised: include the PPP term (False only to demonstrate the unstabilised pair's failure).
    """
    du, p = trial
    w, q = test
    dx = ufl.Measure("dx", domain=msh)
    dx_centroid = ufl.Measure("dx", domain=msh, metadata={"quadrature_degree": 1})
    weight = kin.volume_weight()
    deviatoric = c.implex_factor * trial_deviator(kin, du, c)
    inertia = c.density / c.dt**2 * ufl.inner(du - c.dt * c.velocity_old, w)
    gravity = c.density * ufl.inner(c.gravity, w)
    momentum = weight * (inertia + p * kin.div(w) - gravity) * dx
    # The deviatoric work at the centroid: exactly the cellwise (DG0) stress the material update stores,
    # so the stored history is the stress that satisfied equilibrium (hoop strain u_r/r at the centroid).
    momentum += weight * ufl.inner(deviatoric, kin.grad(w)) * dx_centroid
    mass = weight * q * (kin.div(du) - (p - c.pressure_old) / c.bulk_modulus) * dx
    if stabilised:
        mass -= pressure_projection(p - c.pressure_old, q, c.shear_compliance, msh, weight=c.ppp_weight)
    return momentum + mass
