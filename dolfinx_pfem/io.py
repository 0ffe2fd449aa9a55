"""Run-directory output: field snapshots for ParaView, CSV time series and the JSON summary.

Every writer is collective-safe: fields are written by all ranks through DOLFINx's VTKFile, tables
and JSON by rank 0 only. Rows are flushed as they are written, so a run that stops early keeps
everything up to its last output time.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
from dolfinx import fem
from dolfinx.io import VTKFile


STRESS_NAMES = {"axisymmetric": ("stress_rr", "stress_zz", "stress_tt", "stress_rz"),
                "plane_strain": ("stress_xx", "stress_yy", "stress_zz", "stress_xy")}


class FieldWriter:
    """VTK series for ParaView, one ``.vtu``/``.pvtu`` per snapshot; a new mesh per snapshot is fine.

    ``fields.pvd``: velocity (m/s, nodal), the cellwise stress components (Pa) and plastic factor α
    (1 elastic → 0 fully plastic). ``pressure.pvd``: the nodal mean stress p (Pa, negative in
    compression). Two series because DOLFINx 0.5.2 writes point-wise fields of one element per call.
    """

    def __init__(self, comm, outdir: Path):
        self.file = VTKFile(comm, str(outdir / "fields.pvd"), "w")
        self.pressure_file = VTKFile(comm, str(outdir / "pressure.pvd"), "w")

    def write(self, step, time: float):
        velocity = step.old.sub(0).collapse()
        velocity.name = "velocity"
        pressure = step.old.sub(1).collapse()
        pressure.name = "pressure"
        # 0.5.2 writes only scalar DG0 fields as cell data, and only beside a point-wise field.
        names = STRESS_NAMES[step.kinematics.model]
        stress = step.cell_stress()
        components = []
        for i, name in enumerate(names):
            component = fem.Function(step.S, name=name)
            component.x.array[:] = stress[:, i]
            components.append(component)
        self.file.write_function([velocity, *components, step.plastic_factor], time)
        self.pressure_file.write_function(pressure, time)

    def close(self):
        self.file.close()
        self.pressure_file.close()


class TableWriter:
    """A CSV file written row by row on rank 0 (other ranks hold a no-op writer)."""

    def __init__(self, comm, path: Path, columns: list[str]):
        self.columns = columns
        self.handle = open(path, "w", newline="") if comm.rank == 0 else None
        if self.handle:
            self.writer = csv.writer(self.handle)
            self.writer.writerow(columns)
            self.handle.flush()

    def write(self, row: dict):
        if self.handle:
            self.writer.writerow([_fmt(row[c]) for c in self.columns])
            self.handle.flush()

    def write_many(self, rows: list[dict]):
        for row in rows:
            self.write(row)

    def close(self):
        if self.handle:
            self.handle.close()


def write_summary(comm, path: Path, summary: dict):
    """Write the summary as JSON on rank 0 (non-finite floats become null)."""
    if comm.rank == 0:
        path.write_text(json.dumps(_jsonable(summary), indent=2, sort_keys=False) + "\n")


def _fmt(value):
    if isinstance(value, float):
        return f"{value:.9g}"
    return value


def _jsonable(value):
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, (np.floating, float)):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    return value
