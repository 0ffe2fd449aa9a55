"""Steady flow of a μ(I) layer down an inclined plane against Bagnold's profile (the mixed step, Impl-Ex).

A layer of depth h on a rough plane tilted by θ, with tan θ = μ(I_θ) between μs and μ2, flows steadily with
the same state at every x: the stress is lithostatic, P = ρ g cos θ (h − z), τ = P tan θ, so I = I_θ
everywhere and γ̇ = I_θ √(P/ρs)/d. Integrated from the no-slip base,

  u(z) = (2/3) (I_θ/d) √(ρ g cos θ/ρs) (h^{3/2} − (h − z)^{3/2}).

The infinite layer is a strip of square cells W wide. Its two sides carry what the layer beyond them applies:
the lithostatic normal stress σ_xx = −P (simple shear has no normal stress difference) and no vertical
velocity. The mesh is held fixed (`commit(move_mesh=False)`): in a flow uniform along x the Lagrangian motion
only slides the layer along itself. The layer starts at rest under the lithostatic pressure and is run until
the surface speed stands still. Runs serially and under `mpirun -n 2`.
"""

from __future__ import annotations

import numpy as np
import pytest
import ufl
from dolfinx import mesh as dmesh
from mpi4py import MPI

from dolfinx_pfem.mu_i import MuI
from dolfinx_pfem.linear_system import DirichletCondition
from dolfinx_pfem.solver import MixedStep

DEPTH, CELL = 0.05, 0.0025          # m: h and the square cells' side (20 over the depth)
DENSITY, GRAVITY = 1500.0, 9.81     # bulk kg/m³, m/s²
SLOPE = 0.5                         # tan θ
GLASS_BEADS = dict(shear_modulus=7e6, bulk_modulus=60e6, bulk_modulus_slope=0.0, mu_static=0.38, mu_dynamic=0.64,
                   inertial_number_ref=0.279, grain_diameter=0.005, grain_density=2500.0)
LEFT, RIGHT, BASE = 1, 2, 3


def bagnold_velocity(law: MuI, z: np.ndarray) -> np.ndarray:
    """Bagnold's u(z), m/s, of a layer DEPTH deep at tan θ = SLOPE under `law`."""
    inertial_number = law.inertial_number_ref * (SLOPE - law.mu_static) / (law.mu_dynamic - SLOPE)
    cos_theta = 1.0 / np.sqrt(1.0 + SLOPE**2)
    scale = inertial_number / law.grain_diameter * np.sqrt(DENSITY * GRAVITY * cos_theta / law.grain_density)
    return 2.0 / 3.0 * scale * (DEPTH**1.5 - (DEPTH - z) ** 1.5)


def layer(law: MuI, cells_over_depth: int) -> MixedStep:
    """The strip (4 cells wide) with a no-slip base, loaded sides and tilted gravity, at rest under P."""
    cell = DEPTH / cells_over_depth
    width = 4 * cell
    msh = dmesh.create_rectangle(MPI.COMM_WORLD, [[0.0, 0.0], [width, DEPTH]], [4, cells_over_depth])
    msh.topology.create_connectivity(1, 2)
    sides = [(LEFT, lambda x: np.isclose(x[0], 0.0)), (RIGHT, lambda x: np.isclose(x[0], width)),
             (BASE, lambda x: np.isclose(x[1], 0.0))]
    facets = [dmesh.locate_entities_boundary(msh, 1, where) for _, where in sides]
    values = np.concatenate([np.full(f.size, tag, dtype=np.int32) for (tag, _), f in zip(sides, facets)])
    facets = np.concatenate(facets)
    order = np.argsort(facets)
    tags = dmesh.meshtags(msh, 1, facets[order], values[order])
    cos_theta, sin_theta = 1.0 / np.sqrt(1.0 + SLOPE**2), SLOPE / np.sqrt(1.0 + SLOPE**2)
    ds = ufl.Measure("ds", domain=msh, subdomain_data=tags)
    overburden = DENSITY * GRAVITY * cos_theta * (DEPTH - ufl.SpatialCoordinate(msh)[1])   # P, Pa

    def side_pressure(w):
        return -overburden * ufl.inner(ufl.FacetNormal(msh), w) * (ds(LEFT) + ds(RIGHT))

    supports = [DirichletCondition(BASE, 0), DirichletCondition(BASE, 1), DirichletCondition(LEFT, 1),
                DirichletCondition(RIGHT, 1)]
    step = MixedStep(msh, tags, "plane_strain", law, DENSITY, GRAVITY, supports, surface_load=side_pressure)
    step.coefficients.gravity.value = (GRAVITY * sin_theta, -GRAVITY * cos_theta)
    step.old.x.array[step.node_p] = -DENSITY * GRAVITY * cos_theta * (DEPTH - msh.geometry.x[:, 1])
    return step


def owned_profile(step: MixedStep) -> tuple[np.ndarray, np.ndarray]:
    """Heights z (m) and down-slope speeds u (m/s) of every node of the mesh, on every rank."""
    owned = step.msh.geometry.index_map().size_local
    z = np.concatenate(step.comm.allgather(step.msh.geometry.x[:owned, 1]))
    u = np.concatenate(step.comm.allgather(step.nodal_velocity()[:owned, 0]))
    return z, u


def steady_profile(cells_over_depth: int, dt: float = 0.02, end: float = 14.0, law: MuI | None = None):
    """Run the layer (of GLASS_BEADS unless `law` is given) to `end` (s); returns (z, u, the surface speed's
    change over the last second)."""
    step = layer(law or MuI(**GLASS_BEADS), cells_over_depth)
    steps = int(round(end / dt))
    surface_history = []
    for k in range(steps):
        check = step.solve(dt)
        assert check.ok, check.reason
        step.commit(move_mesh=False)
        if k in (steps - 1 - int(round(1.0 / dt)), steps - 1):
            z, u = owned_profile(step)
            surface_history.append(u[np.isclose(z, DEPTH)].mean())
    step.destroy()
    return z, u, abs(surface_history[1] - surface_history[0]) / surface_history[1]


def test_steady_layer_follows_bagnolds_profile():
    """20 cells over the depth: the surface speed within 2 % of Bagnold's and the profile u/u_s within 2 % of
    its shape at every node (measured 0.16 % and 0.15 %), steady to 1e-4 over the last second (measured 2e-5)."""
    law = MuI(**GLASS_BEADS)
    z, u, drift = steady_profile(20)
    exact = bagnold_velocity(law, z)
    surface = u[np.isclose(z, DEPTH)].mean()
    assert drift < 1e-4, "not yet steady"
    assert surface == pytest.approx(bagnold_velocity(law, np.array(DEPTH))[()], rel=0.02)
    assert np.max(np.abs(u / surface - exact / exact.max())) < 0.02


@pytest.mark.serial
def test_layer_profile_converges_under_refinement():
    """10 → 20 cells over the depth: the largest nodal error of u (relative to Bagnold's surface speed) falls by
    more than 2× (measured 0.50 % → 0.17 % → 0.05 % at 40, order 1.6: u has a (h − z)^{3/2} singularity at the
    surface)."""
    law = MuI(**GLASS_BEADS)
    errors = []
    for cells in (10, 20):
        z, u, _ = steady_profile(cells)
        errors.append(np.max(np.abs(u - bagnold_velocity(law, z))) / bagnold_velocity(law, np.array(DEPTH)))
    assert errors[1] < 0.5 * errors[0], errors
