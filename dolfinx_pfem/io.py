"""Run-directory output: field snapshots for ParaView, CSV time series and the JSON summary.

Every writer is collective-safe: fields are written by all ranks through DOLFINx's VTKFile, tables
and JSON by rank 0 only. Rows are flushed as they are written, so a run that stops early keeps
everything up to its last output time.
"""

from __future__ import annotations

import csv
import json
import math
import re
from pathlib import Path

import numpy as np
from dolfinx import fem
from dolfinx.io import VTKFile


STRESS_NAMES = {"axisymmetric": ("stress_rr", "stress_zz", "stress_tt", "stress_rz"),
                "plane_strain": ("stress_xx", "stress_yy", "stress_zz", "stress_xy")}


#: The run directory's subdirectory of the VTK snapshots; the ``.pvd`` series listing them are beside it.
FIELDS_DIR = "fields"


class FieldWriter:
    """VTK series for ParaView, one ``.vtu``/``.pvtu`` per snapshot in ``fields/``; a new mesh per snapshot is fine.

    ``fields.pvd``: velocity (m/s, nodal), the cellwise stress components (Pa) and plastic factor α
    (1 elastic → 0 fully plastic). ``pressure.pvd``: the nodal mean stress p (Pa, negative in
    compression). Two series because DOLFINx 0.5.2 writes point-wise fields of one element per call. Both
    ``.pvd`` files are written at the top of the run directory at `close` (while the run goes, DOLFINx keeps its
    own in ``fields/``).

    A run resumed from a checkpoint is segment ``k`` ≥ 1: its snapshots are files ``fields-r{k}…`` (DOLFINx numbers
    each series from 0), `snapshots` are the earlier segments' ``{series: [(time, fields/….pvtu)]}`` up to the
    checkpoint, and ``fields.pvd``/``pressure.pvd`` list them all in time order at `close`.
    """

    SERIES = ("fields", "pressure")

    def __init__(self, comm, outdir: Path, snapshots: dict | None = None, segment: int = 0):
        self.comm, self.outdir = comm, Path(outdir)
        base = "" if segment == 0 else f"-r{segment}"
        self.names = {series: f"{series}{base}" for series in self.SERIES}
        self.snapshots = {series: list((snapshots or {}).get(series, [])) for series in self.SERIES}
        self.counts = {series: 0 for series in self.SERIES}
        if comm.rank == 0:
            (self.outdir / FIELDS_DIR).mkdir(exist_ok=True)
        comm.Barrier()
        self.files = {series: VTKFile(comm, str(self.outdir / FIELDS_DIR / f"{name}.pvd"), "w") for series, name in
                      self.names.items()}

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
        self.files["fields"].write_function([velocity, *components, step.plastic_factor], time)
        self.files["pressure"].write_function(pressure, time)
        for series in self.SERIES:   # DOLFINx's naming: the series' stem, then the snapshot's number in 6 digits
            name = f"{self.names[series]}{self.counts[series]:06d}.pvtu"
            self.snapshots[series].append((float(time), f"{FIELDS_DIR}/{name}"))
            self.counts[series] += 1

    def close(self):
        while self.files:   # DOLFINx's VTKFile writes its index again when destroyed: destroy each one now
            self.files.popitem()[1].close()
        if self.comm.rank == 0:
            for series, entries in self.snapshots.items():
                # DOLFINx's index of this segment, superseded by the whole series' one
                (self.outdir / FIELDS_DIR / f"{self.names[series]}.pvd").unlink(missing_ok=True)
                write_collection(self.outdir / f"{series}.pvd", entries)


def write_collection(path: Path, entries: list[tuple[float, str]]) -> None:
    """A ParaView ``.pvd`` collection of ``(time s, file relative to the .pvd)`` snapshots (read back by
    `scenes.silo.report.snapshot_files`)."""
    lines = ['<?xml version="1.0"?>', '<VTKFile type="Collection" version="1.0">', "  <Collection>"]
    lines += [f'    <DataSet timestep="{time!r}" part="0" file="{name}" />' for time, name in entries]
    lines += ["  </Collection>", "</VTKFile>", ""]
    Path(path).write_text("\n".join(lines))


def remove_snapshots_except(outdir: Path, keep: dict) -> None:
    """Delete the ``.pvtu`` snapshots of the field series (and their pieces) not listed in `keep`
    (``{series: [(time, fields/….pvtu)]}``): those an interrupted run wrote after its checkpoint."""
    folder = Path(outdir) / FIELDS_DIR
    for series in FieldWriter.SERIES:
        listed = {name for _, name in keep.get(series, [])}
        for snapshot in folder.glob(f"{series}*.pvtu"):
            if f"{FIELDS_DIR}/{snapshot.name}" in listed:
                continue
            for piece in set(re.findall(r'<Piece Source="([^"]+)"', snapshot.read_text())):
                (folder / piece).unlink(missing_ok=True)
            snapshot.unlink()


class TableWriter:
    """A CSV file written row by row on rank 0 (other ranks hold a no-op writer).

    With `keep_until` (s), a resumed run's table: the rows of the existing file up to that time (its first column
    is the time) are kept, the later ones (written after the checkpoint) dropped, and new rows appended.
    """

    def __init__(self, comm, path: Path, columns: list[str], keep_until: float | None = None):
        self.columns = columns
        self.handle = None
        if comm.rank != 0:
            return
        kept = []
        if keep_until is not None:
            if columns[0] != "time_s":
                raise ValueError(f"{path}: a resumed table needs time_s first, not {columns[0]!r}")
            with open(path, newline="") as handle:
                rows = list(csv.reader(handle))
            if rows and rows[0] != columns:
                raise ValueError(f"{path}: columns {rows[0]} are not {columns}")
            # Times are written to 9 digits: a row at the checkpoint's time may read a little later.
            kept = [row for row in rows[1:] if float(row[0]) <= keep_until * (1.0 + 1e-8)]
        self.handle = open(path, "w", newline="")
        self.writer = csv.writer(self.handle)
        self.writer.writerow(columns)
        self.writer.writerows(kept)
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
