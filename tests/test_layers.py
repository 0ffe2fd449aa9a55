"""A flat layer placed on a fill's free surface (`meshing.layers.stack_layer`): a valid mesh sharing the old
surface's nodes, the volume between the surface and the flat top exactly, the markers of a silo fill."""

import numpy as np
import pytest
from mpi4py import MPI

from dolfinx_pfem.meshing import initial
from dolfinx_pfem.meshing.layers import free_surface_chain, stack_layer

# Rank 0's job in a run (`PfemDomain.add_layer`): no parallel path to test.
pytestmark = pytest.mark.serial

RADIUS, HEIGHT, SIZE = 0.5, 0.4, 0.1


def _fill():
    return initial.silo_fill(RADIUS, HEIGHT, 0.1, SIZE, 0.05, comm=MPI.COMM_SELF)


def _polygon_volume(polygon: np.ndarray, axisymmetric: bool) -> float:
    """Area, or 2π ∫∫ x dA, of a counter-clockwise polygon by its edges (Green's theorem)."""
    x, y = polygon[:, 0], polygon[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cross = x * yn - xn * y
    return float(2.0 * np.pi * np.sum((x + xn) * cross) / 6.0) if axisymmetric else float(0.5 * np.sum(cross))


@pytest.mark.parametrize("axisymmetric", [True, False])
def test_layer_on_a_wavy_surface_is_a_valid_mesh_of_the_exact_volume(axisymmetric):
    fill = _fill()
    surface = free_surface_chain(fill)
    x = fill.points[surface, 0]
    # A settled surface is not flat: lift it by up to 2 cm, higher at the wall as friction holds it.
    fill.points[surface, 1] += 0.02 * np.sin(3.0 * np.pi * x / RADIUS) ** 2 + 0.01 * x / RADIUS
    before = fill.volume(axisymmetric)
    top = HEIGHT + 0.25
    layer = stack_layer(fill, top, SIZE, next_id=int(fill.particle_id.max()) + 1, axisymmetric=axisymmetric)
    layer.mesh.check()      # CCW triangles, boundary = the triangles' oriented boundary, unique ids
    region = np.vstack([layer.surface, [[x[-1], top], [0.0, top]]])
    assert layer.volume == pytest.approx(_polygon_volume(region, axisymmetric), rel=1e-12)
    assert layer.mesh.volume(axisymmetric) == pytest.approx(before + layer.volume, rel=1e-12)
    # The old surface is interior now; the new top is flat at `top` and is the only free surface.
    new_surface = layer.mesh.points[free_surface_chain(layer.mesh)]
    np.testing.assert_allclose(new_surface[:, 1], top, rtol=0, atol=1e-14)
    assert new_surface[0, 0] == 0.0 and new_surface[-1, 0] == pytest.approx(RADIUS, abs=1e-12)
    assert np.all(layer.mesh.particle_id[layer.new_rows] > fill.particle_id.max())


def test_layer_sides_carry_the_wall_and_axis_markers():
    fill = _fill()
    layer = stack_layer(fill, HEIGHT + 0.3, SIZE, next_id=10_000, axisymmetric=True)
    mesh = layer.mesh
    for marker, x_side in ((initial.WALL, RADIUS), (initial.AXIS, 0.0)):
        nodes = mesh.points[mesh.boundary_nodes(marker)]
        np.testing.assert_allclose(nodes[:, 0], x_side, atol=1e-12)
        assert nodes[:, 1].max() == pytest.approx(HEIGHT + 0.3, abs=1e-12)
    wall_heights = np.sort(mesh.points[mesh.boundary_nodes(initial.WALL), 1])
    assert np.diff(wall_heights).max() <= 1.1 * SIZE        # the wall side is meshed at the layer's size


def test_a_top_below_the_surface_or_a_folded_surface_is_refused():
    fill = _fill()
    with pytest.raises(ValueError, match="not above the free surface"):
        stack_layer(fill, HEIGHT - 0.01, SIZE, next_id=10_000, axisymmetric=True)
    surface = free_surface_chain(fill)
    fill.points[surface[2], 0] = fill.points[surface[1], 0] - 1e-3     # the surface turns back on itself
    with pytest.raises(ValueError, match="folds over itself"):
        stack_layer(fill, HEIGHT + 0.2, SIZE, next_id=10_000, axisymmetric=True)
