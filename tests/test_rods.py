"""Free rigid rods solved with the continuum step (`dolfinx_pfem.rods`), serial and under mpirun.

- Free fall: away from the material a rod follows backward Euler's discrete free fall exactly, then lands on the
  floor tool and stays there (inelastic, no penetration); a second rod lands on the first.
- A steel rod buried in an elastic block on a floor, at Δt = 1 ms (a staggered update of the rod was unstable at
  this step): the block and the rod come to rest, the material carries the rod's weight, the floor both weights.
"""

import math

import numpy as np
import pytest
from mpi4py import MPI

from dolfinx_pfem import material as mat
from dolfinx_pfem.meshing import initial
from dolfinx_pfem.meshing.to_dolfinx import to_dolfinx_mesh
from dolfinx_pfem.rods import RodSystem
from dolfinx_pfem.solver import MixedStep
from dolfinx_pfem.tools import Disk, Plane, ToolSet

DENSITY, STEEL, GRAVITY = 1675.0, 7850.0, 9.81
SIZE = 0.01
DT = 1e-3


def elastic():
    return mat.DruckerPrager(shear_modulus=7e6, bulk_modulus=32e6, bulk_modulus_slope=0.0, friction=1.0,
                             cohesion=1e6, relaxation_time=2e-7)


def block_with_rods(rods_at, radius, hole_at=None, clearance=0.0):
    """A 0.2 × 0.1 m block on a floor at y = 0 (a tool), optionally with a hole for a rod; rods as free disks."""
    holes = [] if hole_at is None else [np.asarray(hole_at) + initial.rod_hole(radius, SIZE)]
    particles = initial.polygon([(0.0, 0.0), (0.2, 0.0), (0.2, 0.1), (0.0, 0.1)],
                                [initial.FLOOR] + 3 * [initial.FREE_SURFACE], SIZE, holes=holes, comm=MPI.COMM_WORLD)
    bundle = to_dolfinx_mesh(MPI.COMM_WORLD, particles)
    floor = Plane((0.0, 0.0), (0.0, 1.0), name="floor", friction=0.3)
    rods = [Disk(centre, radius, density=STEEL, name=f"rod{k}", friction=0.3) for k, centre in enumerate(rods_at)]
    tools = ToolSet([floor, *rods])
    system = RodSystem(rods, list(range(1, len(rods) + 1)), floor, GRAVITY, clearance=clearance)
    step = MixedStep(bundle.mesh, bundle.facet_tags, "plane_strain", elastic(), DENSITY, GRAVITY, [], tools=tools,
                     rods=system)
    return step, system


def run(step, steps):
    for _ in range(steps):
        check = step.solve(DT)
        assert check.ok, check.reason
        step.commit()


@pytest.mark.parametrize("clearance", [0.0, 0.002])
def test_free_fall_then_landing_on_the_floor_and_on_each_other(clearance):
    """Two rods (r 10 mm) far from the block fall from rest, 30 mm apart: until the first contact their heights
    are backward Euler's y0 − g Δt² n(n+1)/2 (to 1e-12 m); after 0.25 s the lower one rests on the floor (centre
    at r + c, c the collision clearance), the upper on it (at 3r + 2c), both still (speed < 1e-9 m/s:
    inelastic), no overlap above 1e-9 m."""
    radius = 0.01
    step, system = block_with_rods([(1.0, 0.05), (1.0, 0.08)], radius, clearance=clearance)
    heights = []
    for n in range(1, 251):
        run(step, 1)
        heights.append([rod.state.position[1] for rod in system.rods])
    heights = np.array(heights)
    n = np.arange(1, 251)
    euler = 0.5 * GRAVITY * DT**2 * n * (n + 1)
    before = (0.05 - euler) > radius + clearance + 1e-3
    assert before.sum() > 50
    assert np.abs(heights[before, 0] - (0.05 - euler[before])).max() < 1e-12
    assert np.abs(heights[before, 1] - (0.08 - euler[before])).max() < 1e-12
    assert heights[-1, 0] == pytest.approx(radius + clearance, abs=1e-9)
    assert heights[-1, 1] == pytest.approx(3 * radius + 2 * clearance, abs=1e-9)
    assert max(np.hypot(*rod.state.velocity) for rod in system.rods) < 1e-9
    assert system.wall_penetration < 1e-9 and system.overlap < 1e-9


def test_a_buried_rod_rests_on_the_material_at_a_millisecond_step():
    """A steel rod (r 15 mm, 5.55 kg/m) in a hole at the centre of a sand-density elastic block resting on a floor:
    300 steps of 1 ms. The rod's vertical speed decays (< 1 mm/s at the end: backward Euler damps the ringing),
    its centre sinks less than 0.5 mm (elastic indentation), the material's load on it is its weight within 2 %
    (mean over the last 50 ms), and the floor carries block + rod within 2 %."""
    radius = 0.015
    step, system = block_with_rods([(0.1, 0.05)], radius, hole_at=(0.1, 0.05))
    rod = system.rods[0]
    loads, floor = [], []
    for _ in range(300):
        check = step.solve(DT)
        assert check.ok, check.reason
        step.commit(store_reactions=True)
        loads.append(step.contact.tool_loads(step.contact_forces, step.msh.geometry.index_map().size_local,
                                             step.time)[1]["force_n"][1])
        floor.append(step.contact.tool_loads(step.contact_forces, step.msh.geometry.index_map().size_local,
                                             step.time)[0]["force_n"][1])
    weight = rod.mass * GRAVITY
    block_weight = DENSITY * GRAVITY * step.volume()
    assert abs(rod.state.velocity[1]) < 1e-3
    assert 0.0 < 0.05 - rod.state.position[1] < 5e-4
    assert np.mean(loads[-50:]) == pytest.approx(weight, rel=0.02)              # the material holds the rod up
    assert np.mean(floor[-50:]) == pytest.approx(-(weight + block_weight), rel=0.02)   # and presses on the floor
    assert system.wall_penetration <= 0.0 and math.isfinite(system.overlap)
