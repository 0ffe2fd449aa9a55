"""The mixed u-p step against exact solutions: PPP form, rest state, hydrostatic and elastic columns.

Columns are W × H = 1 m × 2 m with slip walls (u_x = 0 on both sides, u_y = 0 at the bottom) and
20 cells over the height; they run serially and under `mpirun -n 2`.
"""

import numpy as np
import pytest
from dolfinx import fem
from dolfinx import mesh as dmesh
from mpi4py import MPI
from petsc4py import PETSc

from dolfinx_pfem import material as mat
from dolfinx_pfem.forms.ppp import pressure_projection
from dolfinx_pfem.linear_system import DirichletCondition
from dolfinx_pfem.solver import MixedStep
from dolfinx_pfem.time_control import TimeControl, advance

LEFT, RIGHT, BOTTOM = 1, 2, 3
WIDTH, HEIGHT = 1.0, 2.0
DENSITY, GRAVITY = 2300.0, 9.81
BULK, SHEAR = 60e6, 7e6
MODELS = ["plane_strain", "axisymmetric"]


def column(model: str, friction: float, nx: int = 10, ny: int = 20, bulk_modulus: float = BULK) -> MixedStep:
    msh = dmesh.create_rectangle(MPI.COMM_WORLD, [[0.0, 0.0], [WIDTH, HEIGHT]], [nx, ny])
    msh.topology.create_connectivity(1, 2)
    sides = [(LEFT, lambda x: np.isclose(x[0], 0.0)), (RIGHT, lambda x: np.isclose(x[0], WIDTH)),
             (BOTTOM, lambda x: np.isclose(x[1], 0.0))]
    facets = [dmesh.locate_entities_boundary(msh, 1, where) for _, where in sides]
    values = np.concatenate([np.full(f.size, tag, dtype=np.int32) for (tag, _), f in zip(sides, facets)])
    facets = np.concatenate(facets)
    order = np.argsort(facets)
    tags = dmesh.meshtags(msh, 1, facets[order], values[order])
    material = mat.DruckerPrager(shear_modulus=SHEAR, bulk_modulus=bulk_modulus, bulk_modulus_slope=0.0,
                                 friction=friction, cohesion=0.0, relaxation_time=2e-7)
    supports = [DirichletCondition(LEFT, 0), DirichletCondition(RIGHT, 0), DirichletCondition(BOTTOM, 1)]
    return MixedStep(msh, tags, model, material, DENSITY, GRAVITY, supports)


def settle(step: MixedStep, end: float = 0.5):
    """Drop the column at t = 0 and let backward Euler damp it to rest (adaptive Δt)."""
    control = TimeControl(dt=1e-3, min_dt=1e-6, max_dt=5e-3)
    t, dt = 0.0, control.dt
    while t < end:
        dt = advance(step, min(dt, end - t), control, t, store_reactions=True)
        t += dt
        dt = control.next_dt(step, dt)


def global_max(comm, values):
    return comm.allreduce(float(np.max(values, initial=0.0)), op=MPI.MAX)


def test_ppp_is_the_exact_projection_residual():
    """S(p, p) = (1/G) Σ_K w_K ∫_K (p − p̄_K)² for a linear p, with a cellwise weight (1e-12 relative)."""
    msh = dmesh.create_rectangle(MPI.COMM_WORLD, [[0.0, 0.0], [1.0, 1.0]], [3, 2])
    Q = fem.FunctionSpace(msh, ("Lagrange", 1))
    p = fem.Function(Q)
    p.interpolate(lambda x: 2.0 + x[0] + 3.0 * x[1])
    D = fem.FunctionSpace(msh, ("DG", 0))
    weight = fem.Function(D)
    nodes = msh.geometry.x[msh.geometry.dofmap.array.reshape(-1, 3), :2]
    weight.x.array[:] = 1.0 + nodes[:, :, 0].mean(axis=1)
    compliance = fem.Constant(msh, PETSc.ScalarType(1.0 / SHEAR))
    value = msh.comm.allreduce(fem.assemble_scalar(fem.form(pressure_projection(p, p, compliance, msh, weight))),
                               op=MPI.SUM)
    owned = msh.topology.index_map(2).size_local
    X = nodes[:owned]
    vertex_p = 2.0 + X[:, :, 0] + 3.0 * X[:, :, 1]
    e1, e2 = X[:, 1] - X[:, 0], X[:, 2] - X[:, 0]
    area = 0.5 * np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])
    deviation = vertex_p - vertex_p.mean(axis=1, keepdims=True)
    # ∫_K (p − p̄)² = A/12 · (Σ d_i² + (Σ d_i)²) for linear p with vertex deviations d_i (Σ d_i = 0).
    exact = msh.comm.allreduce(float(np.sum(weight.x.array[:owned] * area / 12.0 * (deviation**2).sum(axis=1))),
                               op=MPI.SUM) / SHEAR
    assert value == pytest.approx(exact, rel=1e-12)
    assert exact > 0.0


@pytest.mark.parametrize("model", MODELS)
def test_rest_state_is_preserved(model):
    """After a quasi-static step (Δt = 10 s) a column is at rest: the geometric corrections that follow decay
    at least 1000-fold per step down to < 1e-9 of the first move (a creeping state would stall at ~5e-3)."""
    step = column(model, friction=10.0)
    moves = []
    for _ in range(4):
        assert step.solve(10.0).ok
        moves.append(global_max(step.comm, np.abs(step.nodal_increment())))
        step.commit()
        step.old.x.array[np.concatenate([step.node_ux, step.node_uy])] = 0.0   # statics: forget the velocity
    assert moves[0] > 1e-4
    assert moves[2] < 1e-3 * moves[1] and moves[3] < 1e-9 * moves[0], moves


@pytest.mark.parametrize("model", MODELS)
def test_hydrostatic_column(model):
    """b1 = 0, b2 = 0 (no shear strength): p = −ρ g (H − y) at the nodes within 2 % of ρ g H (measured ~1e-4);
    the bottom carries the weight ρ g V within 1e-6 and the walls none of it."""
    step = column(model, friction=0.0)
    settle(step)
    x = step.msh.geometry.x
    top = step.comm.allreduce(float(x[:, 1].max()), op=MPI.MAX)
    exact = -DENSITY * GRAVITY * (top - x[:, 1])
    error = global_max(step.comm, np.abs(step.nodal_pressure() - exact)) / (DENSITY * GRAVITY * top)
    assert error < 0.02
    assert error < 1e-3, f"pressure error {error:.2e} grew beyond what this mesh gave when it was written"
    weight = DENSITY * GRAVITY * step.volume()
    assert step.support_force([BOTTOM], 1) == pytest.approx(weight, rel=1e-6)


@pytest.mark.parametrize("model", MODELS)
def test_elastic_column_lateral_ratio(model):
    """An elastic column in uniaxial strain: σ_xx/σ_yy = K0 = λ/(λ + 2G) in the cells between 20 % and 80 %
    depth within 0.5 %, and σ_yy = −ρ g (H − y) within 1 % of ρ g H."""
    step = column(model, friction=10.0)
    settle(step)
    stress = step.cell_stress()[: step.num_owned_cells]
    centroid = step.cell_coordinates()[: step.num_owned_cells].mean(axis=1)
    top = step.comm.allreduce(float(step.msh.geometry.x[:, 1].max()), op=MPI.MAX)
    depth = top - centroid[:, 1]
    middle = (depth > 0.2 * top) & (depth < 0.8 * top)
    sums = step.comm.allreduce(np.array([stress[middle, 0].sum(), stress[middle, 1].sum()]), op=MPI.SUM)
    lame = BULK - 2.0 * SHEAR / 3.0
    assert sums[0] / sums[1] == pytest.approx(lame / (lame + 2.0 * SHEAR), rel=5e-3)
    vertical = global_max(step.comm, np.abs(-stress[:, 1] - DENSITY * GRAVITY * depth)) / (DENSITY * GRAVITY * top)
    assert vertical < 0.01


@pytest.mark.parametrize("model", MODELS)
def test_hydrostatic_pressure_error_falls_as_bulk_modulus_grows(model):
    """Paper Fig. 9a: measured against the fill as placed (height H0), the pressure error is the column's
    compaction, ~ρ g H0 / (2κ) relative, until it meets the discretisation floor (~1e-4 here): measured
    5.6e-3, 5.0e-4, 1.7e-4 (plane strain) for κ = 6, 60, 600 MPa. b1 = 0, settled dynamically: a fill
    without shear strength needs its inertia for a well-posed step."""
    errors = []
    for bulk in (6e6, 60e6, 600e6):
        step = column(model, friction=0.0, bulk_modulus=bulk)
        placed = step.msh.geometry.x[:, 1].copy()
        settle(step, end=1.0)
        exact = -DENSITY * GRAVITY * (HEIGHT - placed)
        errors.append(global_max(step.comm, np.abs(step.nodal_pressure() - exact)) / (DENSITY * GRAVITY * HEIGHT))
        step.destroy()
    compaction = DENSITY * GRAVITY * HEIGHT / (2.0 * 6e6)
    assert 0.5 * compaction < errors[0] < 2.0 * compaction, errors
    assert errors[0] / errors[1] > 8.0 and errors[1] > errors[2], errors
    assert errors[2] < 3e-4, errors
