"""Frictional contact of the material with rigid tools, imposed with Nitsche's method (Chouly, Hild & Renard).

Tools are signed distance functions d (positive in the free region, `dolfinx_pfem.tools`). At the
material's boundary nodes the solver stores, before each solve, the distance d(x_n, t_{n+1}) to the
closest tool at the end of the step, the tool's unit normal n = ∇d (pointing into the free region),
the tool's displacement over the step Δt·v_tool and its friction coefficient μ, as P1 fields. With
the contact normal N = −n (out of the material, into the tool) and the tangent τ = (−N_y, N_x):

  gap         g = d + n·Δu                          (linearised; > 0 open, < 0 penetrating)
  slip        s = τ·(Δu − Δu_tool)                  (relative tangential displacement of the step)
  Nitsche     P_N = σ_NN(Δu, p) + γ g,  P_T = σ_Nτ(Δu, p) − γ s,  γ = γ0 E / h  (h: `nitsche_size`)

The material's contact traction is t = t_N N + t_T τ with (Coulomb, contact pressure λ = −t_N ≥ 0)

  t_N = min(P_N, 0),  t_T = clamp(P_T, −μ λ, μ λ)      (implicit: semi-smooth Newton via UFL derivative)
  t_N = a P_N,        t_T = a (β_T P_T − δ μ P_N)       (Impl-Ex: contact a ∈ {0, 1}, friction factor β_T ∈ [0, 1]
                                                       and δ ∈ {−1, 0, 1}, all set before the solve)

Impl-Ex friction is the analogue of its plasticity (s = β s_trial): the tangential trial is scaled by a
factor known before the solve, so the traction opposes the current trial slip. (Freezing the slip
*direction* instead pumped energy into a silo fill ringing against a rough wall: whenever the relative
motion reversed, the lagged friction pushed along it, and the wall came to carry 1.4 times the weight.)
The factor is set at the start of each step, at that step's Δt, from the trial predicted for it
(`contact.ContactState`; units Pa, Pa, m):

  β_T = min(1, μ λ / |P̂_T|),  P̂_T = σ_Nτ,n − γ ŝ,  ŝ = Δt τ·(v_n − v_tool)

with σ_Nτ,n the material's boundary shear stress at the end of the last step (a stress: independent of Δt)
and ŝ the slip predicted over *this* step. While sliding the trial is dominated by its penalty part γ s,
proportional to Δt × slip speed (γ s/μλ ~ 1e4 on a block sliding at 0.5 m/s, Δt = 1 ms), so a factor taken from
a trial at another Δt would give |t_T| = μλ Δt/Δt_old (0.1 μλ after a 10× cut of Δt). Predicted at this step's Δt,
|t_T| = μλ |s|/|ŝ| (1 + O(β_T))
with s the step's own slip: the Coulomb bound at any Δt, up to the change of the slip speed over the step
(1 + a Δt/v for a slip accelerating at a; 0.3-0.6 % on the block of tests/test_friction_dt.py).

What is lagged: λ = λ_n = −min(P_N, 0) ≥ 0 committed at the end of the last step (on a node held from it,
δ = 0), the boundary stresses σ_NN,n, σ_Nτ,n, the contact status, and the slip speed (v_n). A new contact has
no λ_n: its predicted trial is tested against λ̂ = −min(σ_NN,n + γ ĝ, 0) (ĝ its gap at Δu = Δt v_n); sticking,
β_T = 1, δ = 0; sliding, β_T = 0 and δ = sign(P̂_T), so t_T = δ μ λ with the step's own λ = −P_N (its direction
frozen for that one step). Within a step nothing is clipped (a linear step cannot): a held node may carry
tension until the step ends, when its status and λ are committed clipped to compression.

The momentum residual gains −∫_Γ t·w dV_Γ (the θ = 0 Nitsche variant: consistent, no symmetry
term). Tension positive: σ_NN < 0 presses the material on the tool.

The boundary integrals use the nodal (trapezoidal, 2-point Gauss–Lobatto) rule, `nodal_ds`: the gap,
the contact status and the stick/slip state are then exactly the nodal ones at every quadrature point.
(With Gauss points a facet joining a node in contact to an open node would see the open node's large gap
interpolated under a partial contact factor: a spurious pull of γ·g that sinks a block 9 mm in one step;
tests/test_contact.py::test_block_resting_on_a_floor_carries_its_weight bounds the penetration at 1 % of h.)
The rule alone gives a node in contact half of *every* adjacent exterior facet, so the last node of a contact
zone also carried the traction over half of the free facet next to it (the free side of a block's corner, the
jet's free surface below an outlet lip): twice its contact length. The traction is therefore scaled per node by
its share χ of boundary length within facets whose both ends are in contact (`ContactCoefficients.share`, set
with the status by `contact.ContactState`); the free node of such a facet gets nothing in either scheme.
"""

from __future__ import annotations

from dataclasses import dataclass

import ufl


@dataclass
class ContactCoefficients:
    """P1 fields at the material's nodes (set by the solver each step) and the Nitsche parameter.

    Attributes:
        gap: d(x_n, t_{n+1}), m (P1 scalar).
        normal: tool normal n into the free region (P1 vector).
        tool_increment: the tool surface's displacement over the step, m (P1 vector).
        friction: Coulomb coefficient μ of the closest tool (P1 scalar).
        active: Impl-Ex contact status a (P1 scalar, 1 in contact).
        friction_factor: Impl-Ex friction factor β_T ∈ [0, 1] of the step (P1 scalar, 1 sticking).
        slide_direction: Impl-Ex δ ∈ {−1, 0, 1} of the step (P1 scalar): ±1 on a new contact predicted to slide,
            whose tangential traction is then δ μ λ with the step's own λ = −P_N; 0 elsewhere.
        share: χ ∈ [0, 1] of the step (P1 scalar): the fraction of a node's boundary length (half of each adjacent
            exterior facet) that lies in facets with both ends in contact; 1 at a node with no such facet (free, or
            an isolated contact, which keeps its whole length). Scales the whole traction in both schemes (the
            implicit one takes it from the status predicted before the solve).
        penalty: γ0, dimensionless (Constant).
        young_modulus: E of the material, Pa (UFL expression).
    """

    gap: object
    normal: object
    tool_increment: object
    friction: object
    active: object
    friction_factor: object
    slide_direction: object
    share: object
    penalty: object
    young_modulus: object


def nodal_ds(msh):
    """Boundary measure with the quadrature points at the facet vertices (2-point Gauss–Lobatto)."""
    return ufl.Measure("ds", domain=msh, metadata={"quadrature_rule": "GLL", "quadrature_degree": 1})


def in_plane(t):
    """In-plane 2×2 block of a 3×3 tensor."""
    return ufl.as_matrix([[t[0, 0], t[0, 1]], [t[1, 0], t[1, 1]]])


def nitsche_size(msh):
    """The h of γ = γ0 E / h at a boundary facet F of a cell K, m: the cell's diameter, or, if smaller, its
    height over F scaled to equal the diameter on an equilateral cell, (2/√3)·2|K|/|F|.  The stress term's
    inverse estimate grows like 1/height: with the diameter, nodes of slivers lying along the drum burst to
    16 m/s and the mill at 65 % of critical speed stopped at 2.15 s; with this h it ran to the end.  (Twice the
    height, which leaves right isosceles cells their diameter, let the 95 % mill stop at 2.47 s.)"""
    height = 2.0 * ufl.CellVolume(msh) / ufl.FacetArea(msh)
    return ufl.min_value(ufl.CellDiameter(msh), (2.0 / 3.0 ** 0.5) * height)


def nitsche_parts(msh, du, p, deviatoric_stress, c: ContactCoefficients) -> dict:
    """The pieces of the Nitsche trials at the boundary, as UFL expressions.

    Returns:
        ``N``, ``tangent`` (τ), ``gamma`` (γ = γ0 E/h, Pa/m), ``normal_stress`` σ_NN and ``shear_stress`` σ_Nτ of
        the material at (Δu, p) (Pa, tension positive), ``gap`` g = d + n·Δu and ``slip`` s = τ·(Δu − Δu_tool) (m),
        so that P_N = σ_NN + γ g and P_T = σ_Nτ − γ s.
    """
    n = c.normal
    N = -n
    tangent = ufl.as_vector((-N[1], N[0]))
    stress = in_plane(deviatoric_stress) + p * ufl.Identity(2)
    return {"N": N, "tangent": tangent, "gamma": c.penalty * c.young_modulus / nitsche_size(msh),
            "normal_stress": ufl.dot(N, stress * N), "shear_stress": ufl.dot(tangent, stress * N),
            "gap": c.gap + ufl.dot(n, du), "slip": ufl.dot(tangent, du - c.tool_increment)}


def nitsche_quantities(msh, du, p, deviatoric_stress, c: ContactCoefficients):
    """(N, τ, P_N, P_T) of the module docstring at the boundary, as UFL expressions."""
    q = nitsche_parts(msh, du, p, deviatoric_stress, c)
    normal_trial = q["normal_stress"] + q["gamma"] * q["gap"]
    tangential_trial = q["shear_stress"] - q["gamma"] * q["slip"]
    return q["N"], q["tangent"], normal_trial, tangential_trial


def contact_traction(msh, du, p, deviatoric_stress, c: ContactCoefficients, frozen: bool):
    """The material's contact traction t (UFL 2-vector), Pa: Impl-Ex (`frozen` status) or semi-smooth."""
    N, tangent, normal_trial, tangential_trial = nitsche_quantities(msh, du, p, deviatoric_stress, c)
    if frozen:
        t_normal = c.active * normal_trial
        # a ∈ {0, 1}: −δ μ t_N = −δ μ a P_N.
        t_tangential = c.active * c.friction_factor * tangential_trial - c.slide_direction * c.friction * t_normal
    else:
        t_normal = ufl.min_value(normal_trial, 0.0)
        bound = -c.friction * t_normal                                  # μ λ ≥ 0
        t_tangential = ufl.max_value(ufl.min_value(tangential_trial, bound), -bound)
    # With the nodal rule χ restricts each node to its half of the facets in contact (tests/test_contact_edge.py).
    return c.share * (t_normal * N + t_tangential * tangent)


def contact_residual(weight, msh, du, p, deviatoric_stress, w, c: ContactCoefficients, frozen: bool,
                     ds=None):
    """−∫_Γ t·w dV_Γ over the boundary facets (`ds`: all exterior facets, nodal rule, by default)."""
    ds = ds or nodal_ds(msh)
    return -weight * ufl.dot(contact_traction(msh, du, p, deviatoric_stress, c, frozen), w) * ds
