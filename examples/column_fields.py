"""A granular column collapse, its VTK fields read back after the run.

Runs the built-in ``column`` case through the Python interface, then reads the ParaView series the run wrote
(``fields.pvd`` and ``pressure.pvd`` at the top of the run directory, the snapshots in ``fields/``) with pyvista:
the largest speed at every output time, the runout from the last snapshot's nodes against the summary's, and a
figure of the final deposit coloured by its pressure (the mean stress, positive in compression). Serial or under ``mpirun`` (every rank runs the script; rank 0 reads, writes and prints)::

    python examples/column_fields.py                     # the 0.2 m lab column to rest, about a minute
    mpirun -n 2 python examples/column_fields.py --tiny  # a 0.1 m column on a coarse mesh for 0.15 s
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path

import numpy as np
from mpi4py import MPI

import dolfinx_pfem

TINY = {"column": {"width": 0.1, "height": 0.1}, "mesh": {"size": 0.025, "fine_size": 0.025},
        "time": {"end": 0.15}, "output": {"every": 0.05, "figures": False}}


def series(rundir: Path, name: str) -> list[tuple[float, Path]]:
    """The (time s, .pvtu path) snapshots a ``.pvd`` series lists, in time order."""
    text = (rundir / f"{name}.pvd").read_text()
    return [(float(t), rundir / f) for t, f in re.findall(r'timestep="([^"]+)"[^>]*file="([^"]+)"', text)]


def read(path: Path):
    """One snapshot as a pyvista grid, the ranks' pieces merged and their ghost cells dropped (a node two ranks
    share may differ there by round-off, each rank moving its own copy: merged within 1e-9 of the extent)."""
    import pyvista

    pieces = dict.fromkeys(re.findall(r'<Piece Source="([^"]+)"', path.read_text()))  # each listed once per field
    grids = []
    for piece in pieces:
        grid = pyvista.read(path.parent / piece)
        if "vtkGhostType" in grid.cell_data:
            grid = grid.extract_cells(np.flatnonzero(np.asarray(grid.cell_data["vtkGhostType"]) == 0))
        grids.append(grid)
    if len(grids) == 1:
        return grids[0]
    extent = max(float(np.ptp(grid.points, axis=0).max()) for grid in grids)
    return grids[0].merge(grids[1:], merge_points=True, tolerance=1e-9 * extent)


def figure(path: Path, grid) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.tri import Triangulation

    triangles = np.asarray(grid.cells.reshape(-1, 4)[:, 1:])   # P1 triangles, whatever VTK cell type
    fig, ax = plt.subplots(figsize=(6, 2.5))
    shading = ax.tripcolor(Triangulation(grid.points[:, 0], grid.points[:, 1], triangles),
                           -np.asarray(grid.point_data["pressure"]) / 1e3, shading="gouraud")
    fig.colorbar(shading, ax=ax, label="pressure [kPa]")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None) -> dict | None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tiny", action="store_true", help="CI settings: a 0.1 m column, a coarse mesh, 0.15 s")
    parser.add_argument("--out", type=Path, default=Path("results/example-column"))
    args = parser.parse_args(argv)
    case = dolfinx_pfem.load_case("column", **(TINY if args.tiny else {}))
    summary = dolfinx_pfem.run(case, args.out)
    if MPI.COMM_WORLD.rank != 0:
        return None
    speeds = [(t, float(np.linalg.norm(read(path).point_data["velocity"], axis=1).max()))
              for t, path in series(args.out, "fields")]
    last = read(series(args.out, "fields")[-1][1])
    pressure = read(series(args.out, "pressure")[-1][1])
    figure(args.out / "deposit_pressure_field.png", pressure)
    for t, speed in speeds:
        print(f"t = {t:.3g} s: largest speed {speed:.3g} m/s")
    print(f"runout from the fields {last.points[:, 0].max():.4g} m, summary {summary['runout_m']:.4g} m; "
          f"figure: {args.out / 'deposit_pressure_field.png'}")
    return {"speeds": speeds, "runout_fields_m": float(last.points[:, 0].max()), "runout_m": summary["runout_m"],
            "nodes": last.n_points, "summary_nodes": summary["nodes"]}


if __name__ == "__main__":
    main()
