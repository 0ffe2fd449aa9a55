"""Impl-Ex Coulomb friction under a changing Δt (the adaptive Δt of the scenes cuts it 10× at a lip spike, then
grows it by 1.25 per step), serial and under mpirun.

An elastic block (G = 7 MPa, κ = 60 MPa, ρ = 2000 kg/m³, a cohesion of 1 MPa keeps it elastic) on a rigid inclined
plane, held by contact alone. Its first 0.1 s run at Δt = 1 ms; from there to 0.3 s Δt follows one of the
sequences of `dt_sequence`. The trial tangential traction's penalty part γ s grows with Δt (s = Δt × slip speed):
a friction factor frozen from the previous step's trial gave μλ Δt/Δt_old (0.1 μλ after a 10× cut, ~8 μλ after a
10× raise, 1.25 μλ while Δt grows by 1.25 per step). The measured numbers are in the tests' docstrings.
"""

import itertools

import numpy as np
import pytest
from mpi4py import MPI

from dolfinx_pfem import material as mat
from dolfinx_pfem.meshing import initial
from dolfinx_pfem.meshing.to_dolfinx import to_dolfinx_mesh
from dolfinx_pfem.solver import MixedStep
from dolfinx_pfem.tools import Plane, ToolSet

DENSITY, GRAVITY = 2000.0, 9.81
SIZE = 0.02
WARM_UP, END = 0.1, 0.3            # s: constant Δt = 1 ms up to WARM_UP, then the sequence up to END
SEQUENCES = ["cut", "raise", "growth"]


def dt_sequence(kind: str):
    """The Δt (s) after the warm-up, repeated to the end:

    - ``cut``: ten steps of 1 ms, a 10× cut to 0.1 ms, then growth by 1.25 per step back to 1 ms (the adaptive
      `TimeControl` after a lip spike);
    - ``raise``: four steps of 0.1 ms and one 10× raise to 1 ms;
    - ``growth``: 0.1 ms grown by 1.25 per step for ten steps (to 0.93 ms), then again from 0.1 ms.
    """
    regrowth = [min(1e-4 * 1.25 ** k, 1e-3) for k in range(11)]
    period = {"cut": [1e-3] * 10 + regrowth, "raise": [1e-4] * 4 + [1e-3], "growth": regrowth}[kind]
    return itertools.cycle(period)


def block_on_plane(slope_deg: float, friction: float, length: float = 0.3, height: float = 0.1, gap: float = 0.0):
    """A length × height Impl-Ex block at `gap` (m) above a plane through the origin inclined at `slope_deg`."""
    theta = np.radians(slope_deg)
    along, normal = np.array([np.cos(theta), np.sin(theta)]), np.array([-np.sin(theta), np.cos(theta)])
    corners = [gap * normal, length * along + gap * normal, length * along + (gap + height) * normal,
               (gap + height) * normal]
    bundle = to_dolfinx_mesh(MPI.COMM_WORLD, initial.polygon(corners, [initial.FLOOR] + 3 * [initial.FREE_SURFACE],
                                                             SIZE, comm=MPI.COMM_WORLD))
    elastic = mat.DruckerPrager(shear_modulus=7e6, bulk_modulus=60e6, bulk_modulus_slope=0.0, friction=1.0,
                                cohesion=1e6, relaxation_time=2e-7)
    tools = ToolSet([Plane((0.0, 0.0), normal, name="plane", friction=friction)])
    step = MixedStep(bundle.mesh, bundle.facet_tags, "plane_strain", elastic, DENSITY, GRAVITY, [], tools=tools,
                     scheme="implex")
    return step, along, normal


def velocity_history(step, along, kind: str) -> tuple[np.ndarray, np.ndarray]:
    """(t, mean nodal velocity along the slope) after every step of the warm-up and the `kind` sequence."""
    owned = step.msh.geometry.index_map().size_local
    nodes = step.comm.allreduce(owned, op=MPI.SUM)
    times, speeds = [], []
    steps = itertools.chain(itertools.repeat(1e-3, round(WARM_UP / 1e-3)), dt_sequence(kind))
    for dt in steps:
        if step.time > END - 1e-12:
            break
        check = step.solve(min(dt, END - step.time))
        assert check.ok, check.reason
        step.commit()
        times.append(step.time)
        speeds.append(step.comm.allreduce(float((step.nodal_velocity()[:owned] @ along).sum()), op=MPI.SUM) / nodes)
    return np.array(times), np.array(speeds)


def penetration(step, normal) -> float:
    """Deepest node below the plane, in element sizes."""
    depth = -min(float((step.msh.geometry.x[:, :2] @ normal).min()), 0.0)
    return step.comm.allreduce(depth, op=MPI.MAX) / SIZE


@pytest.mark.parametrize("kind", SEQUENCES)
def test_sliding_block_keeps_the_coulomb_acceleration_when_dt_changes(kind):
    """30° slope, μ = 0.3: from 0.1 s to 0.3 s the mean velocity down the slope grows at g (sin θ − μ cos θ)
    = 2.356 m/s² within 1 % (a least-squares line through every step's velocity) under each Δt sequence;
    penetration < 1 % of h. Measured −0.53 %, −0.45 %, −0.34 % (cut, raise, growth; −0.61 % at a constant 1 ms:
    the friction μλ |v_{n+1}|/|v_n| lags the slip's acceleration by a step). With the factor frozen from the
    previous step's Δt: −13 %, −117 % (the block braked) and −24 %."""
    step, along, normal = block_on_plane(30.0, 0.3)
    times, speeds = velocity_history(step, along, kind)
    window = times > WARM_UP
    acceleration = -np.polyfit(times[window], speeds[window], 1)[0]
    expected = GRAVITY * (np.sin(np.radians(30.0)) - 0.3 * np.cos(np.radians(30.0)))
    assert acceleration == pytest.approx(expected, rel=0.01)
    assert penetration(step, normal) < 0.01


@pytest.mark.parametrize("kind", SEQUENCES)
def test_block_below_its_friction_angle_stays_stuck_when_dt_changes(kind):
    """20° slope, μ = 0.5 (tan 20° = 0.36 < μ): under each Δt sequence the block's mean speed along the slope stays
    below 1e-4 m/s at every step from 0.1 s to 0.3 s (measured ≤ 2.5e-5 m/s, elastic ringing; frictionless it
    would reach g sin θ t = 1 m/s); penetration < 1 % of h. (A guard: it held with the old factor too, which is
    exact while sticking.)"""
    step, along, normal = block_on_plane(20.0, 0.5)
    times, speeds = velocity_history(step, along, kind)
    assert np.abs(speeds[times > WARM_UP]).max() < 1e-4
    assert penetration(step, normal) < 0.01


def test_landing_block_has_coulomb_friction_from_its_first_contact_step():
    """A block released 1 mm above a 30° plane (μ = 0.3) lands after 15 steps of 1 ms, sliding (tangential speed
    0.054 m/s > μ × 0.094 m/s normal): in its first step in contact the plane's friction on it is μ times the
    normal force within 1 % (measured 1.000; the implicit scheme too) and opposes the slide. (It was 0: a new
    contact's friction factor came from a step without pressure.)"""
    mu = 0.3
    step, along, normal = block_on_plane(30.0, mu, gap=1e-3)
    owned = step.msh.geometry.index_map().size_local
    for _ in range(30):
        check = step.solve(1e-3)
        assert check.ok, check.reason
        step.commit(store_reactions=True)
        force = step.contact_forces.sum(axis=0)[:owned].sum(axis=0)
        normal_force, friction_force = step.comm.allreduce(np.array([force @ normal, force @ along]), op=MPI.SUM)
        if normal_force > 0.0:
            break
    assert normal_force > 0.0, "the block never landed"
    assert 0.01 < step.time < 0.02
    assert friction_force > 0.0, "friction must act up the slope, against the slide"
    assert friction_force == pytest.approx(mu * normal_force, rel=0.01)
