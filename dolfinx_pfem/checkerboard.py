"""Pressure checkerboard index of a P1 nodal pressure field: how much the nodal values jump about the
smooth field their cells imply.

Definition (all sums vectorised with `np.bincount`, no loop over cells or nodes):

* cell means p̄_c = (p_a + p_b + p_c)/3 of the nodal pressure p (Pa, mean stress, negative in compression);
* the smoothed nodal field p̃_i = Σ_{c∋i} A_c p̄_c / Σ_{c∋i} A_c, the area-weighted average of the cell
  means over the node's whole patch (A_c the plane area of the cell, m²);
* over the region's nodes R (the vertices of the region's cells that are not on the mesh boundary), with
  the lumped area a_i = Σ_{c∋i, c in region} A_c / 3 as weight,

      jump_rms   = sqrt(Σ_R a_i (p_i − p̃_i)² / Σ_R a_i),   Pa,
      smooth_rms = sqrt(Σ_R a_i p̃_i² / Σ_R a_i),           Pa,
      index      = jump_rms / smooth_rms,                   dimensionless.

Properties (tests/test_checkerboard.py):

* index = 0 to round-off for a linear field on a structured mesh (every interior patch of the "right" and
  "crossed" meshes is point-symmetric about its node, so p̃_i = p(x_i)); boundary nodes are left out because a
  one-sided patch shifts p̃ by a gradient term there;
* on the "right" mesh, a nodal checkerboard ε(−1)^(i+j) has p̃ = ±ε/9 and p − p̃ = ±8ε/9, so on top of a
  constant p0 the index is (8ε/9)/sqrt(p0² + (ε/9)²).

The index is a diagnostic of a state, not of a form: it runs on plain arrays. With MPI, gather the mesh
first (the scenes' `gather_state(step, bundle, particles)` gives rank 0 the whole mesh, its nodal pressure and
velocity); `step_arrays` reads a serial step only, because a rank's patch sums at its ghost boundary would
be incomplete.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class CheckerboardIndex:
    """Result of `checkerboard_index`: `index` (dimensionless), `jump_rms_pa`, `smooth_rms_pa` (Pa), `nodes`."""

    index: float
    jump_rms_pa: float
    smooth_rms_pa: float
    nodes: int

    def as_dict(self) -> dict:
        return {"index": self.index, "jump_rms_pa": self.jump_rms_pa, "smooth_rms_pa": self.smooth_rms_pa,
                "nodes": self.nodes}


def cell_areas(points: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Unsigned plane areas of the triangles, m² (cells,)."""
    a, b, c = (points[triangles[:, k], :2] for k in range(3))
    return 0.5 * np.abs((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))


def boundary_nodes(triangles: np.ndarray, num_nodes: int) -> np.ndarray:
    """Boolean mask (nodes,) of the vertices of edges that belong to one triangle only."""
    edges = np.sort(triangles[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    unique, counts = np.unique(edges, axis=0, return_counts=True)
    mask = np.zeros(num_nodes, dtype=bool)
    mask[unique[counts == 1].ravel()] = True
    return mask


def smoothed_pressure(points: np.ndarray, triangles: np.ndarray, pressure: np.ndarray) -> np.ndarray:
    """p̃: the nodal area-weighted average of the patch's cell means, Pa (nodes,)."""
    areas = cell_areas(points, triangles)
    means = pressure[triangles].mean(axis=1)
    n = len(pressure)
    weights = np.bincount(triangles.ravel(), np.repeat(areas, 3), minlength=n)
    sums = np.bincount(triangles.ravel(), np.repeat(areas * means, 3), minlength=n)
    return np.divide(sums, weights, out=np.zeros(n), where=weights > 0.0)


def checkerboard_index(points: np.ndarray, triangles: np.ndarray, pressure: np.ndarray,
                       region: np.ndarray | None = None) -> CheckerboardIndex:
    """The checkerboard index of the nodal `pressure` (Pa) over the cells in `region` (see the module docstring).

    Args:
        points: node coordinates (nodes, ≥2), m.
        triangles: vertex indices (cells, 3).
        pressure: nodal P1 pressure (nodes,), Pa.
        region: boolean cell mask (cells,), None for all cells. An empty region gives NaN.
    """
    points, triangles, pressure = np.asarray(points, float), np.asarray(triangles), np.asarray(pressure, float)
    n = len(pressure)
    region = np.ones(len(triangles), dtype=bool) if region is None else np.asarray(region, dtype=bool)
    smooth = smoothed_pressure(points, triangles, pressure)
    areas = cell_areas(points, triangles)
    lumped = np.bincount(triangles[region].ravel(), np.repeat(areas[region] / 3.0, 3), minlength=n)
    lumped[boundary_nodes(triangles, n)] = 0.0
    total = lumped.sum()
    if total <= 0.0:
        return CheckerboardIndex(float("nan"), float("nan"), float("nan"), 0)
    jump = np.sqrt(np.sum(lumped * (pressure - smooth) ** 2) / total)
    scale = np.sqrt(np.sum(lumped * smooth ** 2) / total)
    return CheckerboardIndex(float(jump / scale) if scale > 0.0 else float("inf"), float(jump), float(scale),
                             int(np.count_nonzero(lumped)))


def step_arrays(step) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(points (nodes, 2) m, triangles (cells, 3), nodal pressure p_n (nodes,) Pa, nodal velocity v_n (nodes, 2)
    m/s) of a serial `solver.MixedStep`, indexed by its geometry nodes."""
    if step.comm.size > 1:
        raise RuntimeError("step_arrays: gather the state first in parallel (patch sums need the whole mesh)")
    return (step.msh.geometry.x[:, :2].copy(), step.cell_nodes.copy(), step.nodal_pressure().copy(),
            step.nodal_velocity().copy())
