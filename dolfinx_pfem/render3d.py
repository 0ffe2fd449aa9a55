"""3-D views of 2-D results (pyvista, off-screen): an axisymmetric section revolved about the axis, a plane
section extruded through its depth. Rank 0 only; no display needed.

VTK's rendering must not share a process with DOLFINx: the VTK wheel's libraries and Debian's C++ libraries
clash (std::regex aborts with bad_alloc while compiling shaders), so the picture is drawn by a child
Python process (`python -m dolfinx_pfem.render3d DATA.npz`) that never imports DOLFINx.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np


def revolved_view(path: Path, vertices: np.ndarray, triangles: np.ndarray, values: np.ndarray, label: str,
                  axisymmetric: bool, title: str, wall_radius: float | None = None, wall_height: float | None = None,
                  angle: float = 270.0, depth: float = 1.0) -> str | None:
    """Render the section (vertices (n, 2) in (r, z) or (x, y) m, triangles (m, 3), nodal `values`) as a solid:
    revolved by `angle` degrees about the vertical axis (a cut-away shows the inside) or, in plane strain,
    extruded by `depth` m. `wall_radius`/`wall_height` draw the silo wall as a transparent shell.

    Returns the file name, or None (with the renderer's message on stderr) when it could not be drawn.
    """
    options = {"path": str(path), "label": label, "axisymmetric": axisymmetric, "title": title,
               "wall_radius": wall_radius, "wall_height": wall_height, "angle": angle, "depth": depth}
    with tempfile.TemporaryDirectory() as scratch:
        data = Path(scratch) / "section.npz"
        np.savez(data, vertices=vertices, triangles=triangles, values=values, options=json.dumps(options))
        done = subprocess.run([sys.executable, "-m", "dolfinx_pfem.render3d", str(data)],
                              capture_output=True, text=True)
    if done.returncode != 0 or not Path(path).exists():
        print(f"warning: the 3-D view {Path(path).name} was not drawn: {done.stderr.strip()[-500:]}", file=sys.stderr)
        return None
    return Path(path).name


def _render(vertices, triangles, values, path, label, axisymmetric, title, wall_radius, wall_height, angle, depth):
    import pyvista

    pyvista.OFF_SCREEN = True
    points = np.column_stack([vertices[:, 0], np.zeros(len(vertices)), vertices[:, 1]])
    faces = np.column_stack([np.full(len(triangles), 3), triangles]).ravel()
    section = pyvista.PolyData(points, faces)
    section.point_data[label] = values
    section = section.clean()           # snapshot pieces of several ranks share their interface nodes
    # The solid's skin: its outline swept round (or through the depth), and the section at both ends.
    outline = section.extract_feature_edges(boundary_edges=True, feature_edges=False, manifold_edges=False,
                                            non_manifold_edges=False)
    if axisymmetric:
        skin = outline.extrude_rotate(resolution=max(8, int(angle / 5)), angle=angle, capping=False)
        end = section.rotate_z(angle, inplace=False)
    else:
        skin = outline.extrude((0.0, depth, 0.0), capping=False)
        end = section.translate((0.0, depth, 0.0), inplace=False)
    solid = section.merge([skin, end])
    plotter = pyvista.Plotter(off_screen=True, window_size=(900, 1000))
    # The colour range stops at the 99th percentile so that the few fastest nodes at the outlet don't wash it out.
    top = max(float(np.percentile(values, 99)), 1e-12)
    plotter.add_mesh(solid, scalars=label, cmap="viridis", clim=(0.0, top), show_scalar_bar=True,
                     scalar_bar_args={"title": label, "vertical": True})
    height = float(vertices[:, 1].max())
    if wall_radius is not None and wall_height is not None and axisymmetric:
        wall = pyvista.Cylinder(center=(0, 0, 0.5 * wall_height), direction=(0, 0, 1), radius=wall_radius,
                                height=wall_height, resolution=72, capping=False)
        plotter.add_mesh(wall.extract_feature_edges(), color="grey", line_width=2)
        height = max(height, wall_height)
    plotter.add_text(title, font_size=10)
    # Look into the cut-away quarter (x > 0, y < 0) from above.
    distance = 2.2 * height
    plotter.camera_position = [(distance, -distance, 1.3 * height), (0.0, 0.0, 0.45 * height), (0.0, 0.0, 1.0)]
    plotter.screenshot(str(path))
    plotter.close()
    return Path(path).name


if __name__ == "__main__":
    with np.load(sys.argv[1]) as section:
        _render(section["vertices"], section["triangles"], section["values"], **json.loads(str(section["options"])))
