"""Symmetrical wall pressures of a silo with a vertical wall and a flat top surface after EN 1991-4 (2006).

The designer's frame: horizontal wall pressure p_h (Pa, compression positive) against the depth z (m) below
the equivalent surface (here the flat top of the fill), for a circular silo of diameter d_c and fill height h_c
(hydraulic radius A/U = d_c/4), bulk unit weight γ = ρ g (N/m³), wall friction μ and lateral pressure ratio K.

Filling (§5.2.1, §5.3.1), with z_o = (A/U)/(K μ) and p_ho = γ K z_o = γ (A/U)/μ:

- slender silos, h_c/d_c ≥ 2: p_hf = p_ho Y_J(z), Y_J = 1 − exp(−z/z_o) (Janssen's law);
- intermediate slenderness, 1 < h_c/d_c < 2, and squat silos: p_hf = p_ho Y_R(z),
  Y_R = 1 − (z/z_o + 1)^n, n = −(1 + tan φ_r), for the flat top (h_o = 0), φ_r the angle of repose.

Discharge (§5.2.2.2, §5.3.2): p_he = C_h p_hf, with the discharge factor C_h = C_o = 1.15 for slender silos
(action assessment classes 2 and 3: the symmetrical part, the patch load apart), 1 + 0.15 C_S with
C_S = h_c/d_c − 1 for intermediate slenderness, and 1 for squat silos (h_c/d_c ≤ 1).

K = 1.1 (1 − sin φ_i) (§ 4.2.2, with a_K ≈ 1.1 folded in) for the angle of internal friction φ_i; the
Drucker–Prager friction b1 gives φ_i by the triaxial-compression match sin φ = 3 b1/(2√6 + b1)
(`friction_angle`). Patch loads, eccentric filling or discharge and hoppers are outside this module: the
axisymmetric model has no eccentricity to give them. (tests/test_eurocode.py)
"""

from __future__ import annotations

import math

import numpy as np

from dolfinx_pfem.analytic import janssen_wall_pressure

#: Discharge load magnifier C_o of a slender silo (EN 1991-4 §5.2.2.2).
DISCHARGE_MAGNIFIER = 1.15
#: h_c/d_c at and above which a silo is slender; at and below SQUAT it is squat.
SLENDER = 2.0
SQUAT = 1.0


def friction_angle(b1: float) -> float:
    """Angle of internal friction φ, rad, of the Drucker–Prager cone ‖dev σ‖ + b1 p = b2 matched to Mohr–Coulomb
    in triaxial compression: sin φ = 3 b1/(2√6 + b1)."""
    return math.asin(3.0 * b1 / (2.0 * math.sqrt(6.0) + b1))


def lateral_pressure_ratio(internal_friction_angle: float) -> float:
    """EN 1991-4's K = 1.1 (1 − sin φ_i) for φ_i in rad."""
    return 1.1 * (1.0 - math.sin(internal_friction_angle))


def slenderness(height: float, diameter: float) -> str:
    """"slender" (h_c/d_c ≥ 2), "intermediate" or "squat" (h_c/d_c ≤ 1)."""
    ratio = height / diameter
    return "slender" if ratio >= SLENDER else ("squat" if ratio <= SQUAT else "intermediate")


def filling_pressure(depth, unit_weight: float, lateral_ratio: float, wall_friction: float, diameter: float,
                     height: float, repose_angle: float):
    """Horizontal filling pressure p_hf at `depth` (m) below the flat top, Pa: Janssen's Y_J for a slender silo,
    the intermediate/squat Y_R otherwise (module docstring). `unit_weight` γ in N/m³, `repose_angle` φ_r in rad
    (read only for a silo that is not slender)."""
    depth = np.clip(np.asarray(depth, dtype=float), 0.0, None)
    hydraulic_radius = 0.25 * diameter
    if wall_friction == 0.0 or slenderness(height, diameter) == "slender":
        return janssen_wall_pressure(depth, unit_weight, lateral_ratio, wall_friction, hydraulic_radius)
    z_o = hydraulic_radius / (lateral_ratio * wall_friction)
    p_ho = unit_weight * lateral_ratio * z_o
    exponent = -(1.0 + math.tan(repose_angle))
    return p_ho * (1.0 - (depth / z_o + 1.0) ** exponent)


def discharge_factor(height: float, diameter: float) -> float:
    """C_h of the symmetrical discharge pressure p_he = C_h p_hf (module docstring)."""
    kind = slenderness(height, diameter)
    if kind == "slender":
        return DISCHARGE_MAGNIFIER
    if kind == "squat":
        return 1.0
    return 1.0 + 0.15 * (height / diameter - 1.0)
