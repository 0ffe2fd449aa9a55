"""The scene-independent plotting helpers: matplotlib's `plt` with the Agg backend (import it from here), a step's
triangles gathered to rank 0, a section mirrored about its axis, and saving a figure. Each scene draws its own figures
(`scenes/<scene>/figures.py`); nothing here knows a scene.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.tri import Triangulation  # noqa: E402

__all__ = ["plt", "gather_soup", "mirrored_triangulation", "save"]


def gather_soup(step, nodal_values=None, cell_values=None):
    """Owned triangles of every rank as a triangle soup on rank 0.

    Returns (vertices (3m, 2), nodal values (3m,) or None, cell values (m,) or None) on rank 0,
    None elsewhere.
    """
    owned = slice(0, step.num_owned_cells)
    vertices = step.cell_coordinates()[owned].reshape(-1, 2)
    nodal = None if nodal_values is None else nodal_values[step.cell_nodes[owned]].reshape(-1)
    cells = None if cell_values is None else cell_values[owned]
    parts = step.comm.gather((vertices, nodal, cells), root=0)
    if step.comm.rank != 0:
        return None
    join = (lambda k: None if parts[0][k] is None else np.concatenate([p[k] for p in parts]))
    return join(0), join(1), join(2)


def mirrored_triangulation(vertices, mirror: bool):
    """The triangle soup `vertices` (3m, 2) as a Triangulation, with its mirror image in x = 0 when `mirror`
    (an axisymmetric section drawn whole); returns it and the number of copies (1 or 2)."""
    tris = np.arange(vertices.shape[0]).reshape(-1, 3)
    if not mirror:
        return Triangulation(vertices[:, 0], vertices[:, 1], tris), 1
    both = np.concatenate([vertices, vertices * [-1.0, 1.0]])
    return Triangulation(both[:, 0], both[:, 1], np.concatenate([tris, tris + vertices.shape[0]])), 2


def save(fig, path: Path, dpi: int = 130) -> str:
    """Lay the figure out, write it to `path` at `dpi` and close it; returns the file's name."""
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path.name
