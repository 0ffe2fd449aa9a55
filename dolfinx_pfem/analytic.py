"""The closed-form laws the scenes are measured against: Beverloo's discharge rate, the hydrostatic and Janssen
wall pressures, a mill's critical speed and its torque from the angle of repose, and the collapse runout.

numpy only (no DOLFINx, UFL, PETSc or MPI), so the scenes' reports and figures, the studies and the tests share
one copy of each law. SI units throughout (m, s, kg, N, Pa, rad/s). Pressures are positive in compression (the
laws' convention; the solver's mean stress p is negative in compression); a depth is measured down from the
free surface, gravity g is its magnitude (> 0).
"""

from __future__ import annotations

import math

import numpy as np

#: Grain diameter d of the Beverloo bands, m.
BEVERLOO_GRAIN_M = 0.013
#: Beverloo's circular orifice, Q = C √g (D − k d)^{5/2}: the discharge coefficient C and the empty-annulus
#: factor k over the ranges reported for cohesionless grains (Beverloo, Leniger & van de Velde, Chem. Eng. Sci.
#: 15 (1961) 260; C ≈ 0.58, k ≈ 1.4 the usual fit).
BEVERLOO_CIRCULAR_C = (0.45, 0.65)
BEVERLOO_CIRCULAR_K = (0.0, 1.5)
#: The 2-D law of a long slot of width D, W = C ρ_b √g (D − k d)^{3/2} per metre of slot length: C = 1.03 with
#: k = 2.9 is the slot fit of Myers & Sellers (1978) as given in Nedderman, Statics and Kinematics of Granular
#: Materials (1992), ch. 10; the band spans C 1.0-1.1 and k from Beverloo's 1.4 to that fit's 2.9.
BEVERLOO_SLOT_C = (1.0, 1.1)
BEVERLOO_SLOT_K = (1.4, 2.9)


def beverloo_band(outlet_diameter: float, gravity: float, axisymmetric: bool, grain: float = BEVERLOO_GRAIN_M):
    """Beverloo's volume flow rate over its coefficient ranges, (low, high): for the circular outlet of diameter
    D, Q = C √g (D − k d)^{5/2}, m³/s, C and k over BEVERLOO_CIRCULAR_C, _K; for the slot of full width D (plane
    strain), the 2-D law's W/ρ_b = C √g (D − k d)^{3/2}, m³ s⁻¹ per metre of slot length, over BEVERLOO_SLOT_C,
    _K. `outlet_diameter` D and `grain` d in m, `gravity` g in m/s²."""
    if axisymmetric:
        coefficients, factors, exponent = BEVERLOO_CIRCULAR_C, BEVERLOO_CIRCULAR_K, 2.5
    else:
        coefficients, factors, exponent = BEVERLOO_SLOT_C, BEVERLOO_SLOT_K, 1.5
    rates = [c * np.sqrt(gravity) * max(outlet_diameter - k * grain, 0.0) ** exponent
             for c in coefficients for k in factors]
    return float(min(rates)), float(max(rates))


def hydrostatic_pressure(depth, density_gravity: float):
    """The hydrostatic pressure ρ g depth, Pa (compression positive), zero above the surface (depth < 0);
    `density_gravity` ρ g in N/m³, `depth` in m (a number or an array)."""
    return density_gravity * np.clip(depth, 0.0, None)


def janssen_wall_pressure(depth, density_gravity: float, lateral_ratio: float, friction: float,
                          hydraulic_radius: float):
    """Janssen's wall pressure K σ_v at `depth` below the surface, Pa (compression positive):
    (ρ g R_h/μ)(1 − exp(−μ K depth/R_h)), K ρ g depth for μ = 0. `density_gravity` ρ g in N/m³, `lateral_ratio` K
    = σ_h/σ_v, `friction` the wall's Coulomb μ, `hydraulic_radius` R_h = area/perimeter of the section in m (R/2
    for a cylinder of radius R, the half-width for a long slot silo); zero above the surface."""
    depth = np.clip(depth, 0.0, None)
    if friction == 0.0:
        return lateral_ratio * density_gravity * depth
    asymptote = density_gravity * hydraulic_radius / friction
    return asymptote * (1.0 - np.exp(-friction * lateral_ratio * depth / hydraulic_radius))


def critical_speed(radius: float, gravity: float) -> float:
    """Critical speed of a mill of inner radius r, rad/s: ω_c = √(g/r), at which a particle on the shell's top
    presses on it no more (r in m, g in m/s²)."""
    return math.sqrt(gravity / radius)


def repose_torque(mass: float, gravity: float, centroid_distance: float, repose_angle_deg: float) -> float:
    """The driving torque of a charge held at its dynamic angle of repose θ_r (degrees), N·m: M g d_c sin θ_r, the
    weight M g (kg, m/s²) at the lever arm of its rest centroid, d_c (m) below the drum's axis, turned with the
    charge by θ_r; positive when it drives the drum the way it turns (the motor's torque)."""
    return mass * gravity * centroid_distance * math.sin(math.radians(repose_angle_deg))


def collapse_runout(aspect_ratio: float, axisymmetric: bool) -> dict:
    """The granular-collapse literature's normalised runout at aspect ratio a = H0/L0 (laws for real grains on a
    rough bed, valid at small a): quasi-2D (L∞ − L0)/L0 = 1.2 a … 1.6 a for a < ~1.8 (Lube et al. 2005, Lajeunesse
    et al. 2005), axisymmetric ΔR/R0 = 1.24 a for a < 1.7 (Lube et al. 2004, Lajeunesse et al. 2004). Returns the
    law in words, `aspect_ratio`, the band's `low` and `high` (dimensionless) and whether a is in the law's range
    (`valid`)."""
    a = aspect_ratio
    if axisymmetric:
        return {"law": "Lube et al. 2004 / Lajeunesse et al. 2004 (axisymmetric): dR/R0 = 1.24 a for a < 1.7",
                "aspect_ratio": a, "low": 1.24 * a, "high": 1.24 * a, "valid": a < 1.7}
    return {"law": "Lube et al. 2005 / Lajeunesse et al. 2005 (quasi-2D): (Linf - L0)/L0 = 1.2 a ... 1.6 a "
                   "for a < ~1.8", "aspect_ratio": a, "low": 1.2 * a, "high": 1.6 * a, "valid": a < 1.8}
