"""A cohesionless block on a rough floor stands when its friction exceeds what its slope needs, and spreads below.

Issue test 6 (short times, no remeshing). The block is a trapezoid, height H = 0.4 m, crest half-width 0.3 m,
side slopes θ = 30°, symmetric about x = 0. Only the half x ≥ 0 is modelled: u_x = 0 on the symmetry line in plane
strain, u_r = 0 on the axis in axisymmetry (where the block is a frustum standing on its base). There is no contact
yet, so the rough floor is a no-slip floor (u_x = u_y = 0); the toe node is pinned. Sand-like Drucker–Prager fill
with b2 = 0: ρ = 2000 kg/m³, G = 7 MPa, κ = 60 MPa, τ_R = 2e-7 s (rate-independent at these Δt). The block is
released from zero stress under gravity and followed for 0.3 s on ~250 cells (h ≈ 0.05 m, the longest edge).

A cohesionless slope stands iff its friction angle φ ≥ θ (limit equilibrium of the infinite slope). In plane strain
with deviatoric flow the model's friction angle is sin φ = b1/√2, so the slope needs b1 ≥ √2 sin θ = 0.707; the tests
set b1 from φ that way in both models. The release rings elastically and backward Euler damps the ringing within
~0.1 s; its overshoot yields at most 7 of the 252 cells for the first 0.03 s at φ = θ + 5° (none at θ + 15°) and
none after, so no settling stage is needed: the metrics are taken at the end. Δt ≤ 1 ms: Impl-Ex's lagged plastic
multiplier makes the flow Δt-sensitive (the flowing block at φ = 25° moved half as far in 0.3 s at Δt = 5 ms as at
0.25 ms, and 10 % less at 1 ms); the travel rule of `TimeControl` alone would allow ~10 ms here.
"""

import functools
import math
from dataclasses import dataclass

import numpy as np
import pytest
from mpi4py import MPI

from dolfinx_pfem import material as mat
from dolfinx_pfem.meshing import initial
from dolfinx_pfem.meshing.to_dolfinx import to_dolfinx_mesh
from dolfinx_pfem.linear_system import DirichletCondition
from dolfinx_pfem.solver import MixedStep
from dolfinx_pfem.time_control import TimeControl, advance

SYMMETRY, FLOOR, FREE = initial.AXIS, initial.FLOOR, initial.FREE_SURFACE
HEIGHT, CREST = 0.4, 0.3
SLOPE = 30.0                                            # θ, degrees
TOE = CREST + HEIGHT / math.tan(math.radians(SLOPE))    # x of the toe, m
DENSITY, GRAVITY = 2000.0, 9.81
SHEAR, BULK, RELAXATION = 7e6, 60e6, 2e-7
SIZE = 0.05
END, SAMPLE = 0.3, 0.02                                 # run length and kinetic-energy sampling interval, s
MODELS = ["plane_strain", "axisymmetric"]


@dataclass(frozen=True)
class Release:
    """What a released block did: global values, identical on every rank.

    Attributes:
        element_size: mean longest cell edge h, m.
        times, kinetic_energy: samples every SAMPLE s, s and J (J per metre of depth in plane strain).
        peak_speed: largest nodal speed over the whole run, m/s.
        final_speed: largest nodal speed at END, m/s.
        crest_drop: downward displacement of the crest corner (x = CREST, y = H) at END, m.
        front_advance: how far the block reaches beyond the pinned toe (max x − TOE) at END, m.
        max_displacement: largest nodal displacement at END, m.
        yielded_fraction: fraction of the cells on the yield surface (plastic factor < 0.99) at END.
    """

    element_size: float
    times: np.ndarray
    kinetic_energy: np.ndarray
    peak_speed: float
    final_speed: float
    crest_drop: float
    front_advance: float
    max_displacement: float
    yielded_fraction: float


def friction_for(angle: float) -> float:
    """b1 of the plane-strain friction angle φ (degrees): sin φ = b1/√2."""
    return math.sqrt(2.0) * math.sin(math.radians(angle))


def block(model: str, friction: float) -> MixedStep:
    """The half block on its no-slip floor, meshed with side SIZE."""
    particles = initial.polygon([(0.0, 0.0), (TOE, 0.0), (CREST, HEIGHT), (0.0, HEIGHT)],
                                [FLOOR, FREE, FREE, SYMMETRY], SIZE)
    domain = to_dolfinx_mesh(MPI.COMM_WORLD, particles)
    material = mat.DruckerPrager(shear_modulus=SHEAR, bulk_modulus=BULK, bulk_modulus_slope=0.0,
                                 friction=friction, cohesion=0.0, relaxation_time=RELAXATION)
    supports = [DirichletCondition(SYMMETRY, 0), DirichletCondition(FLOOR, 0), DirichletCondition(FLOOR, 1)]
    return MixedStep(domain.mesh, domain.facet_tags, model, material, DENSITY, GRAVITY, supports)


def max_speed(step: MixedStep, owned: int) -> float:
    """Largest speed of the `owned` first geometry nodes over all ranks, m/s."""
    return step.comm.allreduce(float(np.linalg.norm(step.nodal_velocity()[:owned], axis=1).max(initial=0.0)),
                               op=MPI.MAX)


@functools.lru_cache(maxsize=None)
def release(model: str, angle: float) -> Release:
    """Release the block with friction angle φ = `angle` (degrees) and follow it for END s (adaptive Δt ≤ 1 ms)."""
    step = block(model, friction_for(angle))
    comm = step.comm
    owned = step.msh.geometry.index_map().size_local
    placed = step.msh.geometry.x[:owned, :2].copy()
    crest = np.isclose(placed[:, 0], CREST) & np.isclose(placed[:, 1], HEIGHT)
    cells = step.num_owned_cells
    num_cells = comm.allreduce(cells, op=MPI.SUM)
    element_size = comm.allreduce(float(step.cell_size()[:cells].sum()), op=MPI.SUM) / num_cells

    control = TimeControl(dt=1e-3, min_dt=1e-6, max_dt=1e-3)
    t, proposed, peak_speed = 0.0, control.dt, 0.0
    times, energies = [], []
    for output in np.arange(1, round(END / SAMPLE) + 1) * SAMPLE:
        while t < output * (1.0 - 1e-12):
            clipped = min(proposed, output - t)
            dt = advance(step, clipped, control, t)
            t += dt
            peak_speed = max(peak_speed, max_speed(step, owned))
            proposed = control.next_dt(step, dt if dt < clipped else proposed)
        times.append(t)
        energies.append(step.kinetic_energy())

    displacement = step.msh.geometry.x[:owned, :2] - placed
    yielded = comm.allreduce(int(np.count_nonzero(step.plastic_factor.x.array[:cells] < 0.99)), op=MPI.SUM)
    result = Release(
        element_size=element_size, times=np.array(times), kinetic_energy=np.array(energies),
        peak_speed=peak_speed, final_speed=max_speed(step, owned),
        crest_drop=comm.allreduce(float(np.max(-displacement[crest, 1], initial=-np.inf)), op=MPI.MAX),
        front_advance=comm.allreduce(float(step.msh.geometry.x[:owned, 0].max(initial=-np.inf)), op=MPI.MAX) - TOE,
        max_displacement=comm.allreduce(float(np.linalg.norm(displacement, axis=1).max(initial=0.0)), op=MPI.MAX),
        yielded_fraction=yielded / num_cells)
    step.destroy()
    return result


def assert_stands(result: Release):
    """At rest and in place: the release's ringing decays 1e4-fold (measured > 1e11-fold) and no node moves 2 % of h
    (measured ≤ 0.15 % of h: the elastic settlement); hardly any cell is on the yield surface (measured none)."""
    assert result.final_speed < 1e-4 * result.peak_speed, result
    assert result.max_displacement < 0.02 * result.element_size, result
    assert result.yielded_fraction < 0.02, result


def assert_spreads(result: Release):
    """Flowing and speeding up: the kinetic energy grows at every sample from 0.1 s on and more than doubles from
    END/2 to END (measured 3.3-3.6×), the crest drops more than h/4 (measured ≥ 0.5 h, > 100× the standing blocks),
    and more than a third of the cells yield (measured ≥ 59 %)."""
    later = result.kinetic_energy[result.times > 0.1 - 1e-9]
    assert np.all(np.diff(later) > 0.0), result
    half = np.argmin(np.abs(result.times - 0.5 * END))
    assert result.kinetic_energy[-1] > 2.0 * result.kinetic_energy[half], result
    assert result.crest_drop > 0.25 * result.element_size, result
    assert result.yielded_fraction > 1.0 / 3.0, result


@pytest.mark.parametrize("model", MODELS)
def test_block_stands_above_and_spreads_below_its_slope_friction(model):
    """φ = θ + 15° (b1 = 1.0) stands, φ = θ − 15° (b1 = 0.37) spreads: see `assert_stands`, `assert_spreads`.

    The spreading block also runs out over its pinned toe by more than h/5 (measured 0.87 h in plane strain, 0.67 h
    in axisymmetry) while the standing one stays behind it. Measured at END, plane strain / axisymmetric:
    standing max speed 1e-13 / 6e-15 m/s after a peak of 0.011 / 0.012 m/s, max displacement 4e-5 / 8e-5 m;
    spreading max speed 0.74 / 0.82 m/s, crest drop 0.074 / 0.10 m, kinetic energy 22 J/m / 86 J.
    """
    standing, spreading = release(model, SLOPE + 15.0), release(model, SLOPE - 15.0)
    assert_stands(standing)
    assert_spreads(spreading)
    assert spreading.front_advance > 0.2 * spreading.element_size, spreading
    assert standing.front_advance < 0.02 * standing.element_size, standing


@pytest.mark.parametrize("angle, stands", [(SLOPE + 5.0, True), (SLOPE - 5.0, False)])
def test_plane_strain_transition_lies_within_five_degrees_of_the_slope(angle, stands):
    """Plane strain, φ = θ ± 5° (b1 = 0.81 / 0.60): the block stands above and spreads below, so the threshold lies
    within 5° of φ = θ, i.e. of b1 = √2 sin θ.

    Measured on this mesh and Δt over 0.3 s: at φ = 28° the block still speeds up, at 29° it first flows and then
    slows down, from 30° on (b1 ≥ 0.707) it comes to rest; the bracket is (28°, 30°]. (Axisymmetric, not asserted: it
    still flows at 30° and comes to rest from 31° on.) Matching b1 to triaxial compression instead, b1 = 2√6 sin φ /
    (3 − sin φ) = 0.81 at φ = 25°, would make the θ − 5° block stand.
    """
    result = release("plane_strain", angle)
    if stands:
        assert_stands(result)
    else:
        assert_spreads(result)


@pytest.mark.parametrize("angle", [SLOPE - 15.0, SLOPE - 5.0])
def test_plane_strain_spreading_speed_is_the_sliding_speed_on_the_slope(angle):
    """Below the threshold the fastest node moves at the speed of Coulomb sliding on the slope, v = g (sin θ − cos θ
    tan φ) t: within 25 % at END (measured 0.94 and 0.98 of it at φ = 15° and 25°; 0.89-1.11 over Δt = 0.25-2 ms and
    h = 0.03-0.05 m). Earlier the release's elastic collapse adds to it and later the slope flattens, so END is
    compared."""
    result = release("plane_strain", angle)
    theta, phi = math.radians(SLOPE), math.radians(angle)
    sliding = GRAVITY * (math.sin(theta) - math.cos(theta) * math.tan(phi)) * result.times[-1]
    assert result.final_speed == pytest.approx(sliding, rel=0.25)
