"""Dohrmann–Bochev polynomial pressure projection (PPP) stabilisation for equal-order P1-P1.

S(p, q) = (1/G) ∫ (p − Π0 p)(q − Π0 q) dV, with Π0 the cellwise mean. For P1 on triangles this is
exactly the difference of two quadrature rules: the degree-2 rule integrates p·q exactly and the
degree-1 (centroid) rule integrates Π0p·Π0q, so S = (1/G)(∫pq dx₂ − ∫pq dx₁).

In axisymmetry the weight must be cellwise constant (the centroid radius as a DG0 field): with the
pointwise r the two rules no longer differ by a positive semi-definite term, and a hydrostatic
column's pressure came out wrong by a factor of ~100 (DESIGN.md §4).
"""

from __future__ import annotations

import ufl


def pressure_projection(p, q, shear_compliance, msh, weight=1.0):
    """The PPP stabilisation form S(p, q) (units of q × volumetric strain × volume).

    Args:
        p, q: P1 pressure trial (or increment expression) and test function.
        shear_compliance: 1/G, 1/Pa (a Constant); the scale 1/G follows Dohrmann & Bochev.
        msh: the mesh (measures are built on it so a zero integrand still has a domain).
        weight: a CELLWISE-CONSTANT volume weight (2π r_centroid as DG0 in axisymmetry, 1 in plane strain).

    Note:
        The integrand must not contain a division: with one, UFL 2022.2/FFCx 0.5 merge the two
        integrals into one quadrature rule and S vanishes identically (measured: S(p, p) = 1e-15
        instead of 0.18 for a linear p on a 2×2 square). Hence the compliance, not the modulus.
    """
    dx_exact = ufl.Measure("dx", domain=msh, metadata={"quadrature_degree": 2})
    dx_centroid = ufl.Measure("dx", domain=msh, metadata={"quadrature_degree": 1})
    integrand = weight * shear_compliance * p * q
    return integrand * dx_exact - integrand * dx_centroid
