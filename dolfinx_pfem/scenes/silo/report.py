"""Discharge results of a silo run read back from its run directory: flow pattern, pressures, snapshots.

Everything here works from the files a run writes (`markers.csv`, `wall_pressure.csv`,
`timeseries.csv`, the VTK `fields/fields*.pvtu` snapshots), so a finished run can be re-reported
(`dolfinx-pfem report DIR`) without simulating again. Pressures are positive in compression.

Whole silo. The files hold the solved domain: the (r, z) half-plane, which stands for the whole
revolution, or in plane strain the half x ≥ 0 of the slot silo, per metre of depth. The results here
are the whole silo's: the discharged volumes of a plane slot silo are `symmetry_copies` = 2 times
the half's, per metre of slot length.

Flow pattern. A marker is *stagnant* when it has moved less than `STAGNANT_SHARE` of the plug-flow
descent since the gate opened, the plug-flow descent being the discharged volume over the silo's
cross-section (the distance every marker would have fallen in perfect mass flow). A marker that
left through the outlet moved. The stagnant fraction of a level weighs its markers by the area
they stand for (`marker_areas`: the annulus between the midpoints to its neighbours in axisymmetry,
the strip between them in plane strain): 0 = the whole layer moves (mass flow), 1 = none of it does.
"""

from __future__ import annotations

import csv
import re
from pathlib import Path

import numpy as np

from dolfinx_pfem.scenes.silo.filling import Filling

STAGNANT_SHARE = 0.1
# The paper's snapshots: 1, 5, 10, 15, 17 and 20 m³ of the 20 m³ discharge (Figs. 3, 5, 6, 7), as shares.
SNAPSHOT_SHARES = (0.05, 0.25, 0.5, 0.75, 0.85, 1.0)
PRESSURE_RISE_BAND = 0.1     # bottom band of the fill height where the bottom material pressure is averaged


def read_table(path: Path) -> dict[str, np.ndarray]:
    """A CSV written by `io.TableWriter` as columns of floats (NaN where a value is missing)."""
    with open(path, newline="") as handle:
        rows = list(csv.reader(handle))
    header, body = rows[0], rows[1:]
    data = np.array([[float(v) if v not in ("", "nan") else np.nan for v in row] for row in body]).reshape(-1, len(header))
    return {name: data[:, k] for k, name in enumerate(header)}


def read_markers(path: Path):
    """Marker positions per output time: (times (T,), discharged volumes (T,), positions (T, levels, per level, 2));
    NaN positions for markers that have left, and for the lines of layers not yet placed (filling in layers)."""
    table = read_table(path)
    times, first, row_time = np.unique(table["time_s"], return_index=True, return_inverse=True)
    levels = int(np.nanmax(table["level"])) + 1
    per_level = int(np.nanmax(table["index"])) + 1
    positions = np.full((times.size, levels, per_level, 2), np.nan)
    positions[row_time, table["level"].astype(int), table["index"].astype(int)] = \
        np.stack([table["x_m"], table["y_m"]], axis=1)
    return times, table["discharged_volume_m3"][first], positions


def symmetry_copies(model: str) -> int:
    """Copies of the solved domain that make up the whole silo: 1 in axisymmetry (the (r, z) section is revolved
    whole), 2 in plane strain (the half x ≥ 0 of the slot silo and its mirror image)."""
    return 1 if model == "axisymmetric" else 2


def volume_unit(case) -> str:
    """Unit of the whole silo's volumes: m³, or m³ per metre of slot length (m³/m) in plane strain."""
    return "m³" if case.model == "axisymmetric" else "m³/m"


def cross_section(radius: float, axisymmetric: bool) -> float:
    """The whole silo's cross-section: π R², m², or the full width 2R, m² per metre of slot length, in plane
    strain."""
    return np.pi * radius**2 if axisymmetric else 2.0 * radius


def marker_areas(initial_r: np.ndarray, axisymmetric: bool) -> np.ndarray:
    """Area each marker of a level stands for, from its initial abscissae r₀ < r₁ < … (m): the annulus between
    the midpoints to its neighbours (the level's ends at the first and last markers), π (b² − a²) m², or in plane
    strain the strip b − a, m² per metre of depth. They tile the level: an axis marker (r₀ = 0) with the half gap
    w₀ = r₁/2 stands for the disc π w₀²."""
    r = np.asarray(initial_r, dtype=float)
    bounds = np.concatenate([r[:1], 0.5 * (r[1:] + r[:-1]), r[-1:]])
    inner, outer = bounds[:-1], bounds[1:]
    return np.pi * (outer**2 - inner**2) if axisymmetric else outer - inner


def marker_weights(initial_r: np.ndarray, axisymmetric: bool) -> np.ndarray:
    """Share of the level's area each marker stands for (`marker_areas` normalised to 1)."""
    areas = marker_areas(initial_r, axisymmetric)
    return areas / areas.sum()


def stagnant_fraction(initial: np.ndarray, final: np.ndarray, discharged: float, area: float,
                      axisymmetric: bool) -> list[float]:
    """Area share of each level's markers that moved less than STAGNANT_SHARE of the plug-flow descent.

    `initial`, `final`: (levels, per level, 2) positions at the opening and at the end, m (NaN: left);
    `discharged` (m³) and `area` (m²) of the same silo, both whole or both per solved domain. Returns NaN per
    level when nothing has been discharged (the pattern is undefined).
    """
    levels = initial.shape[0]
    if discharged <= 0.0:
        return [float("nan")] * levels
    threshold = STAGNANT_SHARE * discharged / area
    moved = np.linalg.norm(final - initial, axis=-1)
    stagnant = np.where(np.isnan(moved), False, moved < threshold)
    return [float(np.sum(marker_weights(initial[k, :, 0], axisymmetric) * stagnant[k])) for k in range(levels)]


def flow_pattern(fractions: list[float]) -> str:
    """'mass flow' when no level keeps a stagnant share above 5 %, 'funnel flow' otherwise."""
    finite = [f for f in fractions if np.isfinite(f)]
    if not finite:
        return "undetermined (nothing discharged)"
    return "funnel flow" if max(finite) > 0.05 else "mass flow"


def snapshot_indices(volumes: np.ndarray, opening_index: int) -> list[tuple[float, int]]:
    """Output rows closest to the paper's snapshot shares of the final discharged volume, from the opening on:
    [(target volume m³, row)], without repeats."""
    final = float(volumes[-1])
    chosen, seen = [], set()
    for share in SNAPSHOT_SHARES:
        target = share * final
        row = opening_index + int(np.argmin(np.abs(volumes[opening_index:] - target)))
        if row not in seen and final > 0.0:
            seen.add(row)
            chosen.append((target, row))
    return chosen


def bottom_pressure_rise(wall_table: dict[str, np.ndarray], opening_time: float, fill_height: float) -> dict:
    """Material pressure next to the wall averaged over the bottom band z < PRESSURE_RISE_BAND·H, at the opening
    and its maximum during the discharge (paper Fig. 10: up to +50 % as the outlet opens)."""
    times = np.unique(wall_table["time_s"])
    band = wall_table["height_m"] < PRESSURE_RISE_BAND * fill_height
    mean_at = {t: float(np.mean(wall_table["material_pressure_pa"][band & (wall_table["time_s"] == t)]))
               for t in times if np.any(band & (wall_table["time_s"] == t))}
    opening = [t for t in mean_at if t <= opening_time * (1 + 1e-9)]
    after = [t for t in mean_at if t > opening_time * (1 + 1e-9)]
    if not opening or not after:
        return {"bottom_wall_material_pressure_pa": float("nan"), "bottom_wall_pressure_rise_rel": float("nan")}
    at_opening = mean_at[max(opening)]
    peak_time = max(after, key=lambda t: mean_at[t])
    return {"bottom_wall_material_pressure_pa": at_opening,
            "bottom_wall_material_pressure_max_pa": mean_at[peak_time],
            "bottom_wall_material_pressure_max_time_s": peak_time,
            "bottom_wall_pressure_rise_rel": mean_at[peak_time] / at_opening - 1.0 if at_opening > 0 else float("nan")}


def snapshot_files(outdir: Path) -> list[Path]:
    """The VTK field snapshots of a run in output order (one per row of timeseries.csv): those `fields.pvd` lists
    (a resumed run's continue in other files), else, while a run is still going, its ``fields/fields*.pvtu``."""
    index = Path(outdir) / "fields.pvd"
    if index.is_file():
        listed = re.findall(r'<DataSet [^>]*file="([^"]+)"', index.read_text())
        return [Path(outdir) / name for name in dict.fromkeys(listed)]
    return sorted((Path(outdir) / "fields").glob("fields[0-9]*.pvtu"))


def read_snapshot(path: Path):
    """(vertices (n, 2), triangles (m, 3), speed (n,) m/s) of one VTK field snapshot, every rank's piece joined.

    DOLFINx 0.5.2 lists each piece once per written function in the .pvtu, and pieces carry ghost cells:
    each distinct piece is read once, ghost cells dropped and the nodes shared between pieces merged.
    """
    import pyvista

    pieces = dict.fromkeys(re.findall(r'<Piece Source="([^"]+)"', Path(path).read_text()))
    points, triangles, speeds, offset = [], [], [], 0
    for piece in pieces:
        grid = pyvista.read(str(Path(path).parent / piece))
        # P1 triangles are written as VTK Lagrange triangles (type 69); take the corners of any triangle kind.
        cells = np.asarray(grid.cells.reshape(-1, 4)[:, 1:]) if grid.n_cells else np.empty((0, 3), int)
        owned = np.asarray(grid.cell_data["vtkGhostType"]) == 0 if "vtkGhostType" in grid.cell_data else slice(None)
        points.append(np.asarray(grid.points)[:, :2])
        triangles.append(cells[owned] + offset)
        speeds.append(np.linalg.norm(np.asarray(grid.point_data["velocity"]), axis=1))
        offset += grid.n_points
    points, triangles, speeds = np.concatenate(points), np.concatenate(triangles), np.concatenate(speeds)
    # A node shared by two pieces may differ there by round-off (each rank moves its copy): merge within 1e-9 of
    # the extent, as the connected components of the near-pair graph.
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    extent = float(np.ptp(points, axis=0).max()) if len(points) else 1.0
    pairs = cKDTree(points).query_pairs(1e-9 * extent, output_type="ndarray")
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(len(points),) * 2)
    _, node = connected_components(graph, directed=False)
    used, triangles = np.unique(node[triangles], return_inverse=True)   # also drops nodes of ghost cells only
    first = np.full(node.max() + 1, -1)
    first[node[::-1]] = np.arange(len(node))[::-1]                      # one copy of each merged node
    return points[first[used]], triangles.reshape(-1, 3), speeds[first[used]]


def discharge_report(outdir: Path, case) -> dict:
    """Flow pattern and pressure results of a finished run from its files (rank 0 only)."""
    silo = case.silo
    axisymmetric = case.model == "axisymmetric"
    times, volumes, positions = read_markers(outdir / "markers.csv")
    volumes = symmetry_copies(case.model) * volumes
    opening = int(np.searchsorted(times, Filling.of(case).opening_time * (1 - 1e-9)))
    opening = min(opening, times.size - 1)
    fractions = stagnant_fraction(positions[opening], positions[-1], float(volumes[-1] - volumes[opening]),
                                  cross_section(0.5 * silo.diameter, axisymmetric), axisymmetric)
    report = {"stagnant_fraction": fractions,
              "marker_heights_m": [float(np.nanmean(level[:, 1])) for level in positions[opening]],
              "stagnant_share_of_plug_descent": STAGNANT_SHARE,
              "flow_pattern": flow_pattern(fractions)}
    report.update(bottom_pressure_rise(read_table(outdir / "wall_pressure.csv"), Filling.of(case).opening_time,
                                       silo.fill_height))
    return report


def rereport(outdir: Path) -> dict:
    """Recompute the discharge results and figures of a finished silo run in `outdir` from its files, and merge
    them into its summary.json (serial; the run's own figures stay). Returns the updated summary."""
    import json

    from dolfinx_pfem.config import load_case
    from dolfinx_pfem.errors import ConfigError

    outdir = Path(outdir)
    for name in ("case.toml", "summary.json", "markers.csv", "wall_pressure.csv"):
        if not (outdir / name).exists():
            raise ConfigError(f"report {str(outdir)!r}: no {name} (not a finished silo run directory)")
    case = load_case(str(outdir / "case.toml"))
    if case.scene != "silo":
        raise ConfigError(f"report {str(outdir)!r}: [case] scene = {case.scene!r}; only silo runs are re-reported")
    summary = json.loads((outdir / "summary.json").read_text())
    summary.update(discharge_report(outdir, case))
    from dolfinx_pfem.scenes.silo.figures import from_run_files

    figures = from_run_files(outdir, case)
    summary["figures"] = list(dict.fromkeys(list(summary.get("figures") or []) + figures))
    from mpi4py import MPI

    from dolfinx_pfem.io import write_summary

    write_summary(MPI.COMM_SELF, outdir / "summary.json", summary)
    return summary
