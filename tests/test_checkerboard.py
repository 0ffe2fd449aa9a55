"""The pressure checkerboard index (dolfinx_pfem/checkerboard.py) on structured meshes with known answers.

The meshes are numpy-built "right" meshes (each square split along its (i, j)–(i+1, j+1) diagonal) of n × n
squares on [0, 1]²: the index needs no DOLFINx, runs serially on plain arrays, and so does this test.
"""

import numpy as np
import pytest

from dolfinx_pfem.checkerboard import boundary_nodes, checkerboard_index, smoothed_pressure


def right_mesh(n: int, distort: float = 0.0):
    """Points ((n+1)², 2), triangles (2n², 3) and the lattice indices (i, j) per node of the 'right' mesh."""
    i, j = np.meshgrid(np.arange(n + 1), np.arange(n + 1), indexing="ij")
    i, j = i.ravel(), j.ravel()
    points = np.stack([i, j], axis=1) / n
    if distort:
        points = points + distort / n * np.stack([np.sin(7.0 * j), np.cos(5.0 * i)], axis=1)
    node = (lambda a, b: a * (n + 1) + b)
    a, b = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    a, b = a.ravel(), b.ravel()
    lower = np.stack([node(a, b), node(a + 1, b), node(a + 1, b + 1)], axis=1)
    upper = np.stack([node(a, b), node(a + 1, b + 1), node(a, b + 1)], axis=1)
    return points, np.concatenate([lower, upper]), i, j


def test_linear_field_has_zero_index():
    """p = 1e4 (1 + 2x − 3y) Pa: index < 1e-12 (every interior patch is point-symmetric about its node)."""
    points, triangles, _, _ = right_mesh(12)
    pressure = 1e4 * (1.0 + 2.0 * points[:, 0] - 3.0 * points[:, 1])
    result = checkerboard_index(points, triangles, pressure)
    assert result.nodes == 11 * 11
    assert result.index < 1e-12
    assert result.smooth_rms_pa > 1e3


def test_checkerboard_has_its_known_index():
    """p = p0 + ε(−1)^(i+j): p̃ = p0 ± ε/9 at interior nodes, so index = (8ε/9)/sqrt(p0² + (ε/9)²) within 1e-12."""
    points, triangles, i, j = right_mesh(11)   # 10 × 10 interior nodes: as many + as −
    p0, eps = -5e4, 2e3
    sign = np.where((i + j) % 2 == 0, 1.0, -1.0)
    pressure = p0 + eps * sign
    interior = ~boundary_nodes(triangles, len(points))
    assert np.allclose(smoothed_pressure(points, triangles, pressure)[interior], p0 + eps / 9.0 * sign[interior])
    result = checkerboard_index(points, triangles, pressure)
    assert result.index == pytest.approx((8.0 * eps / 9.0) / np.hypot(p0, eps / 9.0), rel=1e-12)
    assert result.jump_rms_pa == pytest.approx(8.0 * eps / 9.0, rel=1e-12)


def test_smoothing_weights_cells_by_area():
    """Two triangles sharing the edge 0–1, of areas 1 and 1/2 m²: p̃ at a shared node is (1·p̄_A + ½·p̄_B)/(3/2)."""
    points = np.array([[0.0, 0.0], [2.0, 0.0], [0.0, 1.0], [1.0, -0.5]])
    triangles = np.array([[0, 1, 2], [0, 3, 1]])
    pressure = np.array([0.0, 3.0, 6.0, -9.0])
    mean_a, mean_b = 3.0, -2.0
    smooth = smoothed_pressure(points, triangles, pressure)
    assert smooth[0] == pytest.approx((1.0 * mean_a + 0.5 * mean_b) / 1.5, rel=1e-14)
    assert smooth[2] == pytest.approx(mean_a, rel=1e-14)


def test_region_mask_selects_the_checkerboarded_part():
    """A checkerboard on the left half only: the index over the right-half cells is far below the left one's."""
    points, triangles, i, j = right_mesh(16)
    sign = np.where((i + j) % 2 == 0, 1.0, -1.0)
    pressure = -1e4 + 1e3 * sign * (points[:, 0] < 0.3)
    centroid_x = points[triangles, 0].mean(axis=1)
    left = checkerboard_index(points, triangles, pressure, centroid_x < 0.25).index
    right = checkerboard_index(points, triangles, pressure, centroid_x > 0.5).index
    assert left > 0.05 and right < 1e-12
    assert np.isnan(checkerboard_index(points, triangles, pressure, np.zeros(len(triangles), bool)).index)


def test_smooth_field_on_a_distorted_mesh_is_small():
    """On a distorted mesh a linear field is no longer exact, but stays an order below a 5 % checkerboard."""
    points, triangles, i, j = right_mesh(16, distort=0.15)
    smooth = -1e4 * (1.0 + points[:, 1])
    sign = np.where((i + j) % 2 == 0, 1.0, -1.0)
    base = checkerboard_index(points, triangles, smooth).index
    noisy = checkerboard_index(points, triangles, smooth + 0.05 * 1.5e4 * sign).index
    assert base < 0.1 * noisy


def test_step_arrays_read_a_mixed_step():
    """`step_arrays` on a serial MixedStep: a linear p_n set in the mixed layout has index < 1e-12 on DOLFINx's
    (reordered) "right" rectangle, and a nodal checkerboard on it the known value of the lattice."""
    from dolfinx import mesh as dmesh
    from mpi4py import MPI

    from dolfinx_pfem import material as mat
    from dolfinx_pfem.checkerboard import step_arrays
    from dolfinx_pfem.solver import MixedStep

    if MPI.COMM_WORLD.size > 1:
        pytest.skip("step_arrays is serial")
    n = 11
    msh = dmesh.create_rectangle(MPI.COMM_SELF, [[0.0, 0.0], [1.0, 1.0]], [n, n])
    msh.topology.create_connectivity(1, 2)
    tags = dmesh.meshtags(msh, 1, np.zeros(0, dtype=np.int32), np.zeros(0, dtype=np.int32))
    material = mat.DruckerPrager(shear_modulus=7e6, bulk_modulus=60e6, bulk_modulus_slope=0.0, friction=0.5,
                                 cohesion=0.0, relaxation_time=2e-7)
    step = MixedStep(msh, tags, "plane_strain", material, 2000.0, 9.81, [])
    x = msh.geometry.x
    step.old.x.array[step.node_p] = -1e4 * (1.0 + x[:, 0] + 2.0 * x[:, 1])
    points, triangles, pressure, velocity = step_arrays(step)
    assert velocity.shape == (len(points), 2)
    assert checkerboard_index(points, triangles, pressure).index < 1e-12
    lattice = np.rint(points * n).astype(int)
    sign = np.where(lattice.sum(axis=1) % 2 == 0, 1.0, -1.0)
    step.old.x.array[step.node_p] = -5e4 + 2e3 * sign
    result = checkerboard_index(*step_arrays(step)[:3])
    assert result.jump_rms_pa == pytest.approx(8.0 * 2e3 / 9.0, rel=1e-12)
    step.destroy()
