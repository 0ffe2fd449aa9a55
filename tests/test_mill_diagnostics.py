"""The mill's share of the rigidly turning charge on the yield surface, on a block of known state."""

from __future__ import annotations

import math

import numpy as np
from dolfinx import mesh as dmesh
from mpi4py import MPI

from dolfinx_pfem import material as mat
from dolfinx_pfem.scenes.mill.driver import rigid_bulk_plastic_share
from dolfinx_pfem.solver import MixedStep
from dolfinx_pfem.tools import mill_tools

RADIUS, OMEGA = 0.142, 2.9      # m, rad/s


def turning_block() -> tuple[MixedStep, object]:
    """A 0.1 m × 0.1 m block inside the drum, every node moving with the drum's rigid rotation at full speed."""
    msh = dmesh.create_rectangle(MPI.COMM_WORLD, [[-0.05, -0.12], [0.05, -0.02]], [4, 4])
    tags = dmesh.meshtags(msh, 1, np.array([], dtype=np.int32), np.array([], dtype=np.int32))
    material = mat.DruckerPrager(shear_modulus=7e6, bulk_modulus=32e6, bulk_modulus_slope=0.0, friction=0.3,
                                 cohesion=0.01, relaxation_time=5e-6)
    step = MixedStep(msh, tags, "plane_strain", material, 1675.0, 9.81, [])
    drum = mill_tools(2.0 * RADIUS, 8, 0.025, OMEGA)[0]
    rigid = drum.body_velocity(msh.geometry.x[:, :2], 1.0)
    step.old.x.array[step.node_ux] = rigid[:, 0]
    step.old.x.array[step.node_uy] = rigid[:, 1]
    return step, drum


def test_share_is_the_yielded_area_of_the_rigid_cells():
    """Cells with centroid x < 0 yielded (α = 0.5): their area share, exactly 1/2 of the block (1e-12)."""
    step, drum = turning_block()
    centroids = step.cell_coordinates().mean(axis=1)
    step.plastic_factor.x.array[:] = np.where(centroids[:, 0] < 0.0, 0.5, 1.0)
    share = rigid_bulk_plastic_share(step, drum, 1.0, RADIUS)
    assert math.isclose(share, 0.5, rel_tol=1e-12), f"share {share} of a half-yielded rigid block"


def test_cells_that_do_not_turn_with_the_drum_are_left_out():
    """The right half moved 10 % of the rim speed off the rigid motion: only the left half counts (all yielded)."""
    step, drum = turning_block()
    x = step.msh.geometry.x[:, :2]
    step.old.x.array[step.node_uy[x[:, 0] > 1e-9]] += 0.1 * OMEGA * RADIUS
    step.plastic_factor.x.array[:] = 0.5
    share = rigid_bulk_plastic_share(step, drum, 1.0, RADIUS)
    assert share == 1.0, f"share {share}: the off-rigid half must be excluded and the rest is yielded"
    step.old.x.array[step.node_ux] += OMEGA * RADIUS
    assert math.isnan(rigid_bulk_plastic_share(step, drum, 1.0, RADIUS)), "no rigid cell: NaN"
