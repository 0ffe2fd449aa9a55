"""PFEM remeshing of a running step (issue 4 tests 1, 4, 5): rest state kept, a collapse run through, MPI = serial.

Each remesh gathers the state to rank 0, remeshes the particles (material-surface boundary), transfers
nodal data by particle and cell history by the containing old cell, rebuilds the distributed mesh and
step, and loads the state (`dolfinx_pfem.pfem`).
"""

import numpy as np
import pytest
from mpi4py import MPI

from dolfinx_pfem import material as mat
from dolfinx_pfem.meshing import initial
from dolfinx_pfem.meshing.remesh import Box, RemeshOptions
from dolfinx_pfem.pfem import PfemDomain, RemeshSettings
from dolfinx_pfem.linear_system import DirichletCondition
from dolfinx_pfem.solver import MixedStep

DENSITY, GRAVITY = 2000.0, 9.81


def granular(friction: float) -> mat.DruckerPrager:
    return mat.DruckerPrager(shear_modulus=7e6, bulk_modulus=60e6, bulk_modulus_slope=0.0, friction=friction,
                             cohesion=0.0, relaxation_time=2e-7)


def column_builder(model: str, friction: float, supports):
    def build(bundle) -> MixedStep:
        return MixedStep(bundle.mesh, bundle.facet_tags, model, granular(friction), DENSITY, GRAVITY, supports)
    return build


def run(domain: PfemDomain, dt: float, steps: int, store_reactions: bool = False):
    for _ in range(steps):
        check = domain.step.solve(dt)
        assert check.ok, check.reason
        domain.step.commit(store_reactions)
        domain.step_taken()
        if domain.due():
            domain.remesh()


def bottom_and_wall(domain: PfemDomain) -> tuple[float, float]:
    step = domain.step
    return step.support_force([initial.BOTTOM], 1), step.support_force([initial.WALL], 0)


def pressure_error(domain: PfemDomain) -> tuple[float, float]:
    """Max nodal error of p against the elastic column's p = −ρ g (H − z)(1 + 2 K0)/3, over all nodes and over the
    interior (0.15 m away from the base, top and wall), relative to ρ g H."""
    G, K = 7e6, 60e6
    lame = K - 2.0 * G / 3.0
    k0 = lame / (lame + 2.0 * G)
    x = domain.step.msh.geometry.x
    height = domain.comm.allreduce(float(x[:, 1].max()), op=MPI.MAX)
    exact = -DENSITY * GRAVITY * (height - x[:, 1]) * (1.0 + 2.0 * k0) / 3.0
    error = np.abs(domain.step.nodal_pressure() - exact) / (DENSITY * GRAVITY * height)
    interior = (x[:, 1] > 0.15) & (x[:, 1] < height - 0.15) & (x[:, 0] < 0.85)
    return (domain.comm.allreduce(float(error.max()), op=MPI.MAX),
            domain.comm.allreduce(float(error[interior].max(initial=0.0)), op=MPI.MAX))


@pytest.mark.parametrize("target", [0.1, 0.06])
def test_rest_state_survives_fifty_remeshes(target):
    """A settled axisymmetric column in slip-walled confinement (1 m × 1 m, b1 = 1, elastic K0 state, gmsh size
    0.1 m) is remeshed 50 times (smoothing on, 4 steps between remeshes) to the same target size and to 0.06 m
    (144 → 449 nodes at the first remesh, history transferred by containing cell): the bottom force stays the
    weight (0.5 %), the wall force within 0.5 % of its settled value (measured +0.022 % when refined), and the
    pressure no farther from the exact K0 column than before: refined, its max error falls 2.7 % → 1.6 % of
    ρ g H (interior 0.63 % → 0.45 %); at the same size the remesh is the identity (pressure to 1e-12)."""
    comm = MPI.COMM_WORLD
    supports = [DirichletCondition(initial.AXIS, 0), DirichletCondition(initial.WALL, 0),
                DirichletCondition(initial.BOTTOM, 1)]
    settings = RemeshSettings(target_size=target, every=0, options=RemeshOptions(min_quality=0.0))
    domain = PfemDomain(comm, initial.rectangle(1.0, 1.0, 0.1, comm=comm),
                        column_builder("axisymmetric", 1.0, supports), settings, axisymmetric=True)
    run(domain, 5e-3, 100, store_reactions=True)
    bottom0, wall0 = bottom_and_wall(domain)
    assert bottom0 == pytest.approx(DENSITY * GRAVITY * domain.step.volume(), rel=1e-3)
    error0 = pressure_error(domain)
    for _ in range(50):
        domain.remesh()
        run(domain, 5e-3, 4, store_reactions=True)
    bottom, wall = bottom_and_wall(domain)
    error = pressure_error(domain)
    assert bottom == pytest.approx(DENSITY * GRAVITY * domain.step.volume(), rel=5e-3)
    assert wall == pytest.approx(wall0, rel=5e-3)
    assert error[0] <= error0[0] + 1e-12 and error[1] <= error0[1] + 1e-12
    if target == 0.1:
        assert error == pytest.approx(error0, abs=1e-12)
    else:
        assert sum(r.inserted for r in domain.reports) > 200
    assert all(r.quality["inverted"] == 0 for r in domain.reports)
    assert abs(domain.ledger.remeshing) < 1e-12 * domain.ledger.initial


def collapse(comm, steps: int = 400) -> PfemDomain:
    """Plane-strain granular column 0.5 m × 0.5 m (b1 = 0.3) against a symmetry wall on a no-slip floor."""
    supports = [DirichletCondition(initial.AXIS, 0), DirichletCondition(initial.BOTTOM, 0),
                DirichletCondition(initial.BOTTOM, 1)]
    domain = PfemDomain(comm, initial.rectangle(0.5, 0.5, 0.05, comm=comm),
                        column_builder("plane_strain", 0.3, supports), RemeshSettings(target_size=0.05, every=10))
    run(domain, 1e-3, steps)
    return domain


def test_granular_column_collapse_with_remeshing():
    """The collapse runs 0.4 s with ~40 remeshes: the front runs out past 1.6 L0, volume change < 0.5 %
    (measured 1.6e-5, all of it the material's compaction; the remeshes change it by < 1e-12), no inverted cell."""
    comm = MPI.COMM_WORLD
    domain = collapse(comm)
    front = comm.allreduce(float(domain.step.msh.geometry.x[:, 0].max()), op=MPI.MAX)
    volume = domain.step.volume()
    assert front > 0.8
    assert len(domain.reports) >= 35
    assert abs(volume / domain.ledger.initial - 1.0) < 5e-3
    assert abs(domain.ledger.remeshing) < 1e-12 * domain.ledger.initial
    assert all(r.quality["inverted"] == 0 and r.quality["min_shape"] > 0.2 for r in domain.reports)


def particles_by_id(domain: PfemDomain) -> np.ndarray:
    """(id, x, y, p) of every particle, gathered over ranks, sorted by id."""
    step, bundle = domain.step, domain.bundle
    owned = step.msh.geometry.index_map().size_local
    rows = np.column_stack([bundle.node_particle[:owned], step.msh.geometry.x[:owned, :2],
                            step.nodal_pressure()[:owned]])
    rows = np.vstack(step.comm.allgather(rows))
    return rows[np.argsort(rows[:, 0])]


def test_parallel_run_equals_serial():
    """The collapse (100 steps, 10 remeshes) on all ranks and on one rank (COMM_SELF, in the same test):
    the same particles, positions and pressures within 1e-8 (trivial serially; meaningful under mpirun -n 2)."""
    parallel = particles_by_id(collapse(MPI.COMM_WORLD, steps=100))
    serial = particles_by_id(collapse(MPI.COMM_SELF, steps=100))
    assert np.array_equal(parallel[:, 0], serial[:, 0])
    assert np.abs(parallel[:, 1:3] - serial[:, 1:3]).max() < 1e-8
    assert np.abs(parallel[:, 3] - serial[:, 3]).max() < 1e-8 * np.abs(serial[:, 3]).max()


def test_sink_volume_is_accounted_for():
    """An unsupported block (plane strain, 0.5 m × 0.5 m) falls through an outlet plane y = −0.3 m that is a sink,
    remeshed every 5 steps: material below the plane is removed, and remaining + removed through the sink equals
    the initial volume within 0.1 % (measured: 31 % removed, balance exact to 1e-16 — a stress-free fall does not
    change the material's volume, and the remeshes change it by ~1e-16)."""
    comm = MPI.COMM_WORLD
    settings = RemeshSettings(target_size=0.05, every=5, sinks=(Box(ymax=-0.3),))
    domain = PfemDomain(comm, initial.rectangle(0.5, 0.5, 0.05, comm=comm),
                        column_builder("plane_strain", 0.3, []), settings)
    run(domain, 2e-3, 150)                     # 0.3 s: the block falls 0.44 m, its lower half past the plane
    volume = domain.step.volume()
    ledger = domain.ledger
    assert ledger.sinks > 0.25 * ledger.initial, "a good part of the block must have left"
    assert abs(volume + ledger.sinks - ledger.initial) < 1e-3 * ledger.initial
    assert abs(ledger.remeshing) < 1e-12 * ledger.initial
    lowest = comm.allreduce(float(domain.step.msh.geometry.x[:, 1].min(initial=np.inf)), op=MPI.MIN)
    assert lowest > -0.3 - 5 * 2e-3 * GRAVITY * 0.3, "only what fell in since the last remesh is below the plane"


def test_settings_from_the_case_file():
    """`[mesh]` keys reach the remesh settings unchanged."""
    from dolfinx_pfem.config import load_case

    case = load_case("silo-quick", ["mesh.remesh_every=7", "mesh.boundary=alpha_shape", "mesh.alpha=1.6",
                                    "mesh.min_quality=0.25", "mesh.cell_transfer=projection"])
    settings = RemeshSettings.from_case(case.mesh, target_size=0.1, sinks=(Box(ymax=0.0),))
    options = settings.options
    assert (settings.every, options.boundary, options.alpha, options.min_quality, settings.cell_transfer) == \
        (7, "alpha_shape", 1.6, 0.25, "projection")
    assert settings.target_size == 0.1 and len(settings.sinks) == 1


def test_case_file_defaults_are_the_remesh_options():
    """A case that sets none of the `[mesh]` remesh keys remeshes with `RemeshOptions`' own defaults (the case
    schema repeats them for its documentation; this keeps the two the same)."""
    from dolfinx_pfem.config import MeshConfig

    assert RemeshSettings.from_case(MeshConfig(), target_size=0.1).options == RemeshOptions()


def test_tracers_follow_the_material_through_remeshes():
    """Tracers in an unsupported falling block (stress-free rigid fall, 0.3 s, remeshed every 5 steps) fall with it
    exactly: Δy = −g Δt² n(n+1)/2 (backward Euler) within 1e-9 m, x unchanged; those that cross the sink plane
    y = −0.3 m are dropped (NaN), the others kept."""
    comm = MPI.COMM_WORLD
    settings = RemeshSettings(target_size=0.05, every=5, sinks=(Box(ymax=-0.3),))
    domain = PfemDomain(comm, initial.rectangle(0.5, 0.5, 0.05, comm=comm),
                        column_builder("plane_strain", 0.3, []), settings)
    seeds = np.array([[0.1, 0.05], [0.25, 0.25], [0.4, 0.45], [0.2, 0.49]]) if comm.rank == 0 else None
    domain.add_tracers(seeds)
    steps, dt = 150, 2e-3
    run(domain, dt, steps)
    positions = domain.tracer_positions()
    if comm.rank == 0:
        drop = -0.5 * GRAVITY * dt**2 * steps * (steps + 1)
        expected = seeds + np.array([0.0, drop])
        gone = expected[:, 1] < -0.3 + 5 * dt * GRAVITY * steps * dt      # crossed the plane before the last remesh
        assert np.all(np.isnan(positions[gone])) and gone.any()
        assert np.allclose(positions[~gone], expected[~gone], atol=1e-9) and (~gone).any()
