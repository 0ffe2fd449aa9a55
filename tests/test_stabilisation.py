"""PPP stabilisation and locking of the P1-P1 u-p pair, on a nearly incompressible cantilever under its own weight.

The beam is L × h = 10 m × 1 m in plane strain, with the neutral axis at y = 0. It is clamped at x = 0 (both
components fixed on the whole end face) and loaded by its weight, ρ g per unit volume along −y. The material is elastic
(a cohesion b2 of 1e9 Pa, ~3e5 times the largest deviator, so it never yields), with G = 7 MPa and κ/G ≥ 1e2. One step
from rest, with zero stress and Δt = 1e4 s, is the static small-strain elastic answer: the inertia term ρ/Δt² is 1e-15
of the stiffness G/h², and the step is linear in (Δu, p). ρ = 1 kg/m³ keeps the tip deflection at ~5e-4 L.

References (Timoshenko beam, plane strain, q = ρ g h, I = h³/12, k_s = 5/6):

* tip deflection δ = q L⁴/(8 E' I) + q L²/(2 k_s G h), with E' = E/(1 − ν²), which tends to 4G as κ/G → ∞;
* mean stress p = σ_xx/2 with σ_xx = q (L − x)² y/(2I). In incompressible plane strain σ_zz = p, so
  p = (σ_xx + σ_yy)/2; σ_yy = O(ρ g h) is neglected (1/300 of the top-fibre σ_xx at the clamp, at most 1/50 of it
  in the region 0.2 L < x < 0.6 L where pressures are compared).

The fully clamped end also blocks the Poisson contraction of the root section. This stiffens the beam by about
0.2 h/L relative to Timoshenko: the deflection, extrapolated from the meshes below, was measured 2 % (L/h = 10) and
1 % (L/h = 20) under the reference. Hence the 3 % tolerance on the finest mesh.

Cases: refinement at κ/G = 1e4 (no locking, convergence); a κ/G sweep on one mesh (the deflection tends to the
incompressible value, not to zero); pressure oscillations of the unstabilised pair against the stabilised one.
Every test runs serially and under ``mpirun -n 2``: metrics are sums over owned nodes and edges, reduced over ranks.
"""

from dataclasses import dataclass

import numpy as np
import pytest
from dolfinx import cpp
from dolfinx import mesh as dmesh
from mpi4py import MPI

from dolfinx_pfem import material as mat
from dolfinx_pfem.checkerboard import checkerboard_index
from dolfinx_pfem.linear_system import DirichletCondition
from dolfinx_pfem.solver import MixedStep

CLAMP = 1
LENGTH, THICKNESS = 10.0, 1.0
DENSITY, GRAVITY = 1.0, 9.81
SHEAR = 7e6
STATIC_DT = 1e4
SHEAR_CORRECTION = 5.0 / 6.0
MIDDLE = (0.2 * LENGTH, 0.6 * LENGTH)   # away from the clamp's disturbed zone (~2h) and the free tip
# Checkerboard index (dolfinx_pfem.checkerboard) of the 8-cell right-diagonal cantilever over MIDDLE, measured
# 0.0086 stabilised and 4.47 unstabilised (a ratio of 520).
INDEX_STABILISED, INDEX_RAW, INDEX_RATIO = 0.03, 1.0, 100.0


@dataclass
class StaticBeam:
    """The cantilever's static answer on the local nodes (owned first) of one rank.

    Attributes:
        comm: the communicator the mesh was built on (not ``msh.comm``, which dies with the mesh).
        nodes: undeformed node coordinates, (nodes, 2), m.
        owned: number of owned nodes.
        displacement: nodal displacement, (nodes, 2), m.
        pressure: nodal mean stress, (nodes,), Pa.
        edges: geometry nodes of the owned edges, (edges, 2).
        triangles: geometry nodes of the local cells (owned then ghost), (cells, 3).
    """

    comm: MPI.Comm
    nodes: np.ndarray
    owned: int
    displacement: np.ndarray
    pressure: np.ndarray
    edges: np.ndarray
    triangles: np.ndarray


def cantilever(cells_through_thickness: int, bulk_ratio: float, diagonal: dmesh.DiagonalType,
               stabilised: bool = True) -> StaticBeam:
    """Solve one quasi-static step of the self-weighted cantilever on square-celled triangles (h/n per side)."""
    comm = MPI.COMM_WORLD
    cells_along = round(cells_through_thickness * LENGTH / THICKNESS)
    msh = dmesh.create_rectangle(comm, [[0.0, -THICKNESS / 2], [LENGTH, THICKNESS / 2]],
                                 [cells_along, cells_through_thickness], diagonal=diagonal)
    msh.topology.create_connectivity(1, 2)
    facets = np.sort(dmesh.locate_entities_boundary(msh, 1, lambda x: np.isclose(x[0], 0.0))).astype(np.int32)
    tags = dmesh.meshtags(msh, 1, facets, np.full(facets.size, CLAMP, dtype=np.int32))
    material = mat.DruckerPrager(shear_modulus=SHEAR, bulk_modulus=bulk_ratio * SHEAR, bulk_modulus_slope=0.0,
                                 friction=0.0, cohesion=1e9, relaxation_time=0.0)
    step = MixedStep(msh, tags, "plane_strain", material, DENSITY, GRAVITY,
                     [DirichletCondition(CLAMP, 0), DirichletCondition(CLAMP, 1)], stabilised=stabilised)
    nodes = msh.geometry.x[:, :2].copy()
    check = step.solve(STATIC_DT)
    assert check.ok, check.reason
    step.commit()
    owned_edges = np.arange(msh.topology.index_map(1).size_local, dtype=np.int32)
    beam = StaticBeam(comm=comm, nodes=nodes, owned=msh.geometry.index_map().size_local,
                      displacement=step.nodal_increment().copy(), pressure=step.nodal_pressure().copy(),
                      edges=cpp.mesh.entities_to_geometry(msh._mesh, 1, owned_edges, False),
                      triangles=step.cell_nodes.copy())
    step.destroy()
    return beam


def plane_strain_modulus(bulk_ratio: float) -> float:
    """E' = E/(1 − ν²) of an isotropic material with κ = bulk_ratio·G, Pa (4G when incompressible)."""
    bulk = bulk_ratio * SHEAR
    young = 9.0 * bulk * SHEAR / (3.0 * bulk + SHEAR)
    poisson = (3.0 * bulk - 2.0 * SHEAR) / (2.0 * (3.0 * bulk + SHEAR))
    return young / (1.0 - poisson**2)


def timoshenko_tip_deflection(bulk_ratio: float) -> float:
    """Downward tip deflection of the self-weighted Timoshenko cantilever in plane strain, m."""
    load = DENSITY * GRAVITY * THICKNESS
    inertia = THICKNESS**3 / 12.0
    bending = load * LENGTH**4 / (8.0 * plane_strain_modulus(bulk_ratio) * inertia)
    shear = load * LENGTH**2 / (2.0 * SHEAR_CORRECTION * SHEAR * THICKNESS)
    return bending + shear


def beam_pressure(nodes: np.ndarray) -> np.ndarray:
    """Incompressible beam-theory mean stress p = σ_xx/2 = q (L − x)² y/(4I) at the given points, Pa."""
    load = DENSITY * GRAVITY * THICKNESS
    inertia = THICKNESS**3 / 12.0
    return load * (LENGTH - nodes[:, 0]) ** 2 * nodes[:, 1] / (4.0 * inertia)


def tip_deflection(beam: StaticBeam) -> float:
    """Downward displacement averaged over the nodes of the free end x = L, m."""
    owned = beam.nodes[: beam.owned]
    tip = np.isclose(owned[:, 0], LENGTH)
    total, count = beam.comm.allreduce(np.array([-beam.displacement[: beam.owned][tip, 1].sum(), tip.sum()]),
                                       op=MPI.SUM)
    return total / count


def in_middle(points: np.ndarray) -> np.ndarray:
    """Mask of the points in the comparison region 0.2 L < x < 0.6 L."""
    return (points[:, 0] > MIDDLE[0]) & (points[:, 0] < MIDDLE[1])


def pressure_metrics(beam: StaticBeam) -> tuple[float, float]:
    """Pressure error against beam theory in the middle region, as fractions of the reference's nodal RMS there.

    Returns:
        The nodal RMS of p_h − p_ref (accuracy), and the checkerboard index: the RMS over edges of the jump of
        p_h − p_ref along the edge (node-to-node oscillation; a smooth error gives small jumps).
    """
    owned = beam.nodes[: beam.owned]
    nodes = in_middle(owned)
    reference = beam_pressure(beam.nodes)
    error = beam.pressure - reference
    edges = beam.edges[in_middle(beam.nodes[beam.edges].mean(axis=1))]
    jumps = error[edges[:, 1]] - error[edges[:, 0]]
    sums = beam.comm.allreduce(np.array([(error[: beam.owned][nodes] ** 2).sum(),
                                         (reference[: beam.owned][nodes] ** 2).sum(), nodes.sum(),
                                         (jumps**2).sum(), jumps.size]), op=MPI.SUM)
    signal = np.sqrt(sums[1] / sums[2])
    return np.sqrt(sums[0] / sums[2]) / signal, np.sqrt(sums[3] / sums[4]) / signal


def test_nearly_incompressible_cantilever_converges_without_locking():
    """κ/G = 1e4, crossed diagonals with 2, 4, 8 and 16 cells through the thickness. The tip deflection over its
    Timoshenko value rises monotonically (measured 0.938, 0.962, 0.973, 0.977). Each refinement changes it by at
    most 2/3 of the previous change (measured ratios 2.2 and 2.5). The finest mesh is within 3 % (the clamp effect
    of the module docstring) and the coarsest, two cells through the thickness, within 10 %: not locked, which
    would make it far too stiff at κ/G = 1e4."""
    reference = timoshenko_tip_deflection(1e4)
    ratios = np.array([tip_deflection(cantilever(n, 1e4, dmesh.DiagonalType.crossed)) / reference
                       for n in (2, 4, 8, 16)])
    changes = np.diff(ratios)
    assert np.all(changes > 0.0), ratios
    assert np.all(changes[1:] < 2.0 / 3.0 * changes[:-1]), ratios
    assert abs(ratios[-1] - 1.0) < 0.03, ratios
    assert abs(ratios[0] - 1.0) < 0.10, ratios


def test_deflection_tends_to_the_incompressible_value_as_bulk_modulus_grows():
    """κ/G = 1e2, 1e4, 1e6 and 1e8 on one mesh (4 crossed cells through the thickness). The tip deflection follows
    the compressible Timoshenko value, whose E' rises from 3.96G to 4G. Its ratio to that value stays within 0.5 %
    (measured 0.9625 down to 0.9618, a spread of 0.08 %) and within 10 % of 1. So the deflection tends to the
    incompressible value, not to zero as it would for a locking element."""
    ratios = np.array([tip_deflection(cantilever(4, ratio, dmesh.DiagonalType.crossed))
                       / timoshenko_tip_deflection(ratio) for ratio in (1e2, 1e4, 1e6, 1e8)])
    assert ratios.max() - ratios.min() < 0.005, ratios
    assert np.all(np.abs(ratios - 1.0) < 0.10), ratios


def test_unstabilised_pair_oscillates_and_stabilised_does_not():
    """κ/G = 1e4, right diagonals, 8 cells through the thickness. Both metrics are over 0.2 L < x < 0.6 L, as
    fractions of the beam-theory pressure's RMS there (see `pressure_metrics`). With the PPP stabilisation the nodal
    pressure error is < 6 % (measured 2.8 %) and the checkerboard index < 4 % (measured 1.8 %). The unstabilised pair
    has a checkerboard index > 100 % of the signal (measured 670 %) and > 50 times the stabilised one (measured
    ~380): its spurious pressure mode is held back only by the weak 1/κ term. Its nodal error is also > 100 % of
    the signal (measured 420 %)."""
    error, checkerboard = pressure_metrics(cantilever(8, 1e4, dmesh.DiagonalType.right))
    raw_error, raw_checkerboard = pressure_metrics(cantilever(8, 1e4, dmesh.DiagonalType.right, stabilised=False))
    assert error < 0.06 and checkerboard < 0.04, (error, checkerboard)
    assert raw_checkerboard > 1.0 and raw_checkerboard > 50.0 * checkerboard, (raw_checkerboard, checkerboard)
    assert raw_error > 1.0, raw_error


def test_checkerboard_index_separates_the_unstabilised_pair():
    """The patch-smoothing index of `dolfinx_pfem.checkerboard` (the one benchmarks/ppp_checkerboard.py measures
    in the silo and the mill) on the cantilever of the test above, over the cells with 0.2 L < x < 0.6 L: the
    stabilised pressure's index is below INDEX_STABILISED, the unstabilised pair's above INDEX_RAW and
    INDEX_RATIO times the stabilised one, so the index sees the spurious pressure mode that the PPP term
    removes. Serial only: the patch sums need the whole mesh."""
    if MPI.COMM_WORLD.size > 1:
        pytest.skip("the checkerboard index runs on the whole (serial) mesh")
    indices = []
    for stabilised in (True, False):
        beam = cantilever(8, 1e4, dmesh.DiagonalType.right, stabilised=stabilised)
        region = in_middle(beam.nodes[beam.triangles].mean(axis=1))
        indices.append(checkerboard_index(beam.nodes, beam.triangles, beam.pressure, region).index)
    assert indices[0] < INDEX_STABILISED and indices[1] > INDEX_RAW, indices
    assert indices[1] > INDEX_RATIO * indices[0], indices
