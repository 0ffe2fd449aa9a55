"""Dohrmann–Bochev polynomial pressure projection (PPP) stabilisation for equal-order P1-P1.

S(p, q) = (1/G) ∫ (p − Π0 p)(q − Π0 q) dV, with Π0 the cellwise mean. For P1 on triangles this is
exactly the difference of two quadrature rules: the degree-2 rule integrates p·q exactly and the
degree-1 (centroid) rule integrates Π0p·Π0q, so S = (1/G)(∫pq dx₂ − ∫pq dx₁).

In axisymmetry the weight must be cellwise constant (the centroid radius as a DG0 field): with the
pointwise r the two rules no longer differ by a positive semi-definite term, and a hydrostatic
column's pressure is wrong by a factor of ~100. tests/test_solver.py::test_hydrostatic_column[axisymmetric]
guards it (pressure error < 1e-3 of ρgH), test_ppp_is_the_exact_projection_residual the cellwise-weighted form.

Argument and scale, chosen by measurement (benchmarks/ppp_checkerboard.py, results/ppp_checkerboard.json):
the term acts on the increment p − p_n with the elastic 1/G, although Dohrmann–Bochev's scale for a flowing
cell would be 1/(βG) (β the Impl-Ex deviator factor: median ~0.1 in the quick silo's outlet region, ~0.006 in
the mill's cascade). Measured with the patch-smoothing checkerboard index (`dolfinx_pfem.checkerboard`):

* 1/(max(β, β_min) G) halves the index in the mill (and lowers it 1.5–2.6× in the silo, whose baseline
  copies alone span 0.20–0.50) only for β_min ≤ 0.01, and then the hydrostatic column (b1 = 0: every cell on
  the yield surface) no longer settles to p = −ρg(H − y): pressure error 4.2e-3 at β_min = 0.01 and
  1.2e-2/2.9e-2 (plane strain/axisymmetric) at 1e-3, against 1e-4 with 1/G (tests/test_solver.py::
  test_hydrostatic_column asserts 1e-3); at 1e-3 the silo's flow rate also fell by a third, below the Beverloo
  band. β_min ≥ 0.1 keeps the tests (0.1 by a hair) and gives no reduction. (A likely mechanism: the term
  then dominates the mass balance for the cell-fluctuating part of Δp, whose effective bulk modulus drops
  towards βG.)
* S(p) instead of S(p − p_n) leaves S(p_n, q) ≠ 0 at rest for any p_n that is not cellwise constant, so a body
  at rest creeps (tests/test_solver.py::test_rest_state_is_preserved fails in plane strain); with 1/(βG) it cut
  the mill's index 17×, but failed six column tests and lowered the silo's flow rate by 40 %.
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
