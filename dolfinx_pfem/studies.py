"""Parameter studies of the silo (paper Figs. 5, 6, 9) and the mill (Fig. 17): one case key varied over a list,
one run per value.

``dolfinx-pfem study NAME [--case CASE] [--out DIR] [--set k=v ...] [--values v1,v2,...]`` runs the study's
cases sequentially, in-process through :func:`dolfinx_pfem.scenes.run`, each into its own subdirectory of DIR
(default ``results/study-<name>``) with its resolved ``case.toml``, then writes the headline table
``<name>.csv`` and combined PNG figures (`dolfinx_pfem.study_figures`) into DIR (rank 0 only; the runs
themselves are collective). ``--jobs N``, ``--plan DIR`` and ``--collect DIR`` run the cases as processes of
their own instead (`dolfinx_pfem.study_runs`), through the same `study_row`, `write_table` and `finish_study`.

Studies (:data:`STUDIES`):

- ``silo-friction``: b1 = `[material] friction` with a discharge (Figs. 5, 6): flow rate, Beverloo band,
  stagnant fraction per marker level; marker lines side by side at the end of each run.
- ``silo-outlet``: outlet radius 170, 240, 310 mm (`[silo] outlet_diameter` = 2R) with a discharge; the same,
  plus the flow rate against Beverloo's band over the outlet diameter.
- ``silo-hydrostatic`` (Fig. 9a): smooth wall (μ = 0), b1 = :data:`HYDROSTATIC_B1` = 0 (no shear strength: a
  liquid), bulk modulus κ swept, confinement only: the wall pressure against the hydrostatic ρ g (H − z), H the
  settled fill height.
- ``silo-wall-pressure`` (Fig. 9b): b1 = 0-1.15 with the case's wall friction, confinement only: wall pressure
  profiles against Janssen's law with the measured K (at b1 = 0 a liquid: the wall takes no load, K = 1).
- ``mill-speed`` (Fig. 17): the lab mill at 35, 65 and 95 % of the critical speed (`[mill] speed_fraction`):
  mean power and the three torque estimates of the measured revolution against the speed.
- ``mill-rods`` (Fig. 20): the lab mill without (value 0) and with (value 1) the paper's steel rods,
  :data:`PAPER_RODS` as `[[mill.rods]]`: the torque over time and the mean power of both.

Rules: every case is loaded and validated before anything is written (bad input: ConfigError, nothing left
behind); ``--set`` applies to every run after the study's fixed settings, but may not name the varied key (nor
`[time] end` in a confinement study, which the study sets to the outlet opening time). A run that fails
numerically leaves a row with its status and the study goes on; the study then fails (exit 1) at the end.

This module imports only the standard library at load time (the CLI lists the studies without MPI); the
scenes, NumPy and Matplotlib are imported when a study runs.
"""

from __future__ import annotations

import csv
import gc
import json
import math
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Sequence

from dolfinx_pfem.checkpoint import NAME as CHECKPOINT
from dolfinx_pfem.config import case_to_toml, load_case
from dolfinx_pfem.errors import ConfigError, SimulationError

#: The wall-pressure profile is compared with the hydrostatic line between these shares of the settled height H.
#: Below 5 % of H (0.32 m in the paper silo) lies the wall-floor corner node, held by both tools: it reads about
#: half of ρ g H as wall pressure (the nodal rule integrates its wall constraint over its floor facet too; the
#: node above it is exact, measured with b1 = 0); 5 % of H is also where `confinement.wall_pressure_bottom_pa` is
#: read. Above 95 % of H lie the free surface's corner nodes.
HYDROSTATIC_BOTTOM_SHARE = 0.05
HYDROSTATIC_TOP_SHARE = 0.95


@dataclass(frozen=True)
class Study:
    """One parameter study: the key varied, its default values, the base case and the stage simulated."""

    name: str
    key: str                                  # "section.key" varied
    values: tuple                             # default values of the varied key
    base: str                                 # default base case
    stage: str                                # "discharge", "confinement" (silo) or "mill"
    column: str                               # headline-table column of the varied value
    label: Callable[[float], str]             # run subdirectory name
    description: str
    fixed: tuple = field(default=())          # overrides the study applies before the user's --set
    figure_title: str = ""
    settings: Callable[[float], list] | None = None   # the overrides of one value (default: key = value)


#: b1 of silo-hydrostatic: the paper's b1 ≈ 0, here exactly 0 (with b2 = 0 the fill is a liquid, K = 1). A fill
#: with b1 ≤ 0.1 stays at rest only while the node on the axis is held by the gate (axisymmetric contact weight,
#: `contact.ContactState`) and the wall-floor corner node by both tools (`tools.ToolSet` corners); otherwise that
#: node sinks into the floor and an element inverts. tests/test_silo_scene.py::
#: test_frictionless_fill_on_a_smooth_wall_is_hydrostatic guards it.
HYDROSTATIC_B1 = 0.0


#: The paper's rod charge of the lab mill (Sect. 3.4.1): 10 rods of 15 mm and 5 of 10 mm, steel.
PAPER_RODS = "[{diameter = 0.015, count = 10, density = 7850.0}, {diameter = 0.010, count = 5, density = 7850.0}]"


def _rods_setting(value: float) -> list:
    if value not in (0.0, 1.0):
        raise ConfigError(f"--values: mill-rods takes 0 (no rods) and/or 1 (the paper's rods), got {value!r}")
    return [f"mill.rods={PAPER_RODS if value else '[]'}"]


def _fmt_b1(value: float) -> str:
    return f"b1-{value:.2f}"


#: silo-filling's layered runs fill the reference silo's 88.7 m³ in 0.5 s and settle 0.25 s before the gate opens
#: (the gravity ramp: 0.25 s of ramp, 0.25 s of settling).
LAYERED_FILL_RATE = 177.3
LAYERED_SETTLING = 0.25


def _filling_setting(value: float) -> list:
    if value == 0.0:
        return ['silo.filling="gravity_ramp"']
    if value < 1.0 or value != int(value):
        raise ConfigError(f"--values: silo-filling takes 0 (the gravity ramp) or a layer count >= 1, got {value!r}")
    return ['silo.filling="layers"', f"silo.fill_layers={int(value)}", f"silo.fill_rate={LAYERED_FILL_RATE!r}",
            f"silo.outlet_open_time={LAYERED_SETTLING!r}"]


STUDIES: dict[str, Study] = {s.name: s for s in (
    Study("silo-friction", "material.friction", (0.70, 0.85, 1.00, 1.15), "silo-study", "discharge", "b1",
          _fmt_b1, "b1 = material.friction 0.70-1.15 with a discharge: flow rate, stagnant zones (Figs. 5, 6)"),
    Study("silo-outlet", "silo.outlet_diameter", (0.34, 0.48, 0.62), "silo-study", "discharge",
          "outlet_diameter_m", lambda d: f"R-{1000 * d / 2:.0f}mm",
          "outlet radius R = 170, 240, 310 mm with a discharge: flow rate against Beverloo, stagnant zones"),
    Study("silo-hydrostatic", "material.bulk_modulus", (6e6, 60e6, 600e6), "silo", "confinement", "bulk_modulus_pa",
          lambda k: f"kappa-{k / 1e6:g}MPa",
          "b1 = 0.5, smooth wall, bulk modulus 6-600 MPa, confinement only: wall pressure vs rho g (H - z) (Fig. 9a)",
          fixed=(f"material.friction={HYDROSTATIC_B1!r}", "silo.wall_friction=0.0")),
    Study("silo-wall-pressure", "material.friction", (0.0, 0.1, 0.2, 0.5, 0.7, 1.0, 1.15), "silo", "confinement",
          "b1", _fmt_b1, "b1 = 0-1.15 with the case's wall friction, confinement only: wall pressure vs Janssen "
                   "(Fig. 9b)"),
    Study("silo-filling", "silo.fill_layers", (0.0, 8.0, 16.0), "silo-study", "discharge", "fill_layers",
          lambda n: "gravity-ramp" if n == 0 else f"layers-{int(n)}",
          "the silo filled by the gravity ramp (0) and in 8 and 16 layers: wall pressures against EN 1991-4 and "
          "the flow rate", settings=_filling_setting),
    Study("mill-speed", "mill.speed_fraction", (0.35, 0.65, 0.95), "mill", "mill", "speed_fraction",
          lambda f: f"speed-{100 * f:.0f}pct",
          "the lab mill at 35, 65, 95 % of critical speed: mean power and torque estimates vs speed (Fig. 17)"),
    Study("mill-rods", "mill.rods", (0.0, 1.0), "mill", "mill", "with_rods",
          lambda v: "rods" if v else "no-rods",
          "the lab mill without and with 10 rods of 15 mm and 5 of 10 mm (steel): torque and power (Fig. 20)",
          settings=_rods_setting),
)}


def _key_of(item: str) -> str:
    key = item.partition("=")[0]
    return ".".join(part.strip() for part in key.split("."))


def _literal(value: float) -> str:
    return repr(float(value))


def get_study(name: str) -> Study:
    """The study called `name`; ConfigError listing the valid names otherwise."""
    if name not in STUDIES:
        import difflib

        close = difflib.get_close_matches(name, list(STUDIES), n=1, cutoff=0.6)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise ConfigError(f"study {name!r}: no such study{hint} (studies: {', '.join(STUDIES)})")
    return STUDIES[name]


def parse_values(text: str | None) -> tuple | None:
    """`--values 0.7,0.85` -> (0.7, 0.85); None when not given."""
    if text is None:
        return None
    values = []
    for part in text.split(","):
        try:
            value = float(part)
        except ValueError:
            raise ConfigError(f"--values {text!r}: {part.strip()!r} is not a number") from None
        if not math.isfinite(value):
            raise ConfigError(f"--values {text!r}: {part.strip()!r} is not a finite number")
        values.append(value)
    if not values:
        raise ConfigError(f"--values {text!r}: give at least one value")
    return tuple(values)


def plan(name: str, base: str | None = None, overrides: Sequence[str] = (), values: Sequence[float] | None = None):
    """The study's runs as [(label, value, Case)], every case loaded and validated (raises ConfigError)."""
    from dolfinx_pfem.scenes.silo.filling import Filling     # numpy: not at import, the CLI's parser imports this module

    study = get_study(name)
    if isinstance(overrides, str):
        overrides = [overrides]
    controlled = {study.key: "the key this study varies"}
    if study.stage == "confinement":
        controlled["time.end"] = "set by this confinement-only study to the gate's opening time"
    for item in overrides:
        if _key_of(item) in controlled:
            raise ConfigError(f"--set {item!r}: {_key_of(item)} is {controlled[_key_of(item)]} "
                              f"(study {study.name}; use --values to choose its values)"
                              if _key_of(item) == study.key else
                              f"--set {item!r}: {_key_of(item)} is {controlled[_key_of(item)]}")
    values = tuple(study.values if values is None else values)
    base = base or study.base
    runs, labels = [], set()
    for value in values:
        label = study.label(value)
        if label in labels:
            raise ConfigError(f"--values: {study.key} = {value!r} repeats a value (run {label!r})")
        labels.add(label)
        varied = study.settings(value) if study.settings else [f"{study.key}={_literal(value)}"]
        items = [*study.fixed, *overrides, *varied]
        case = load_case(base, items)
        if study.stage == "confinement":
            items.append(f"time.end={_literal(Filling.of(case).opening_time)}")
        items.append(f'case.name="{study.name}-{label}"')
        case = load_case(base, items)
        scene = "mill" if study.stage == "mill" else "silo"
        if case.scene != scene:
            raise ConfigError(f"--case {base!r}: study {study.name} needs a {scene} case, got scene {case.scene!r}")
        if study.stage == "discharge" and case.time.end <= Filling.of(case).opening_time:
            raise ConfigError(f"study {study.name} needs a discharge: [time] end = {case.time.end!r} s must exceed "
                              f"the gate's opening at {Filling.of(case).opening_time!r} s")
        runs.append((label, value, case))
    return study, runs


# --------------------------------------------------------------------------------------
# Reading a run's tables and headline numbers
# --------------------------------------------------------------------------------------
def last_wall_profile(outdir: Path):
    """(heights m, wall pressure Pa, material pressure Pa) of the last output time of `wall_pressure.csv`."""
    import numpy as np

    from dolfinx_pfem.scenes.silo.report import read_table

    table = read_table(Path(outdir) / "wall_pressure.csv")
    last = table["time_s"] == np.nanmax(table["time_s"])
    order = np.argsort(table["height_m"][last])
    return (table["height_m"][last][order], table["wall_pressure_pa"][last][order],
            table["material_pressure_pa"][last][order])


def marker_lines(outdir: Path, model: str):
    """Marker positions of the first and last output times of `markers.csv`: two arrays (levels, per level, 2)
    (NaN for markers that have left), and the whole silo's discharged volume at the last time, m³ (per metre of
    slot length for `model` plane_strain: twice the solved half's)."""
    from dolfinx_pfem.scenes.silo.report import read_markers, symmetry_copies

    _, volumes, positions = read_markers(Path(outdir) / "markers.csv")
    return positions[0], positions[-1], symmetry_copies(model) * float(volumes[-1])


def hydrostatic_deviation(z, pressure, rho_g: float, height: float, bottom_share: float = HYDROSTATIC_BOTTOM_SHARE,
                          top_share: float = HYDROSTATIC_TOP_SHARE):
    """Deviation of a wall-pressure profile from the hydrostatic ρ g (H − z), relative to ρ g H (the hydrostatic
    pressure at the floor), over the wall nodes between `bottom_share`·H and `top_share`·H: (RMS, max |·|);
    NaN without such nodes."""
    import numpy as np

    from dolfinx_pfem.analytic import hydrostatic_pressure

    z, pressure = np.asarray(z, dtype=float), np.asarray(pressure, dtype=float)
    keep = np.isfinite(pressure) & (z > bottom_share * height) & (z < top_share * height)
    if not keep.any() or height <= 0:
        return float("nan"), float("nan")
    dev = (pressure[keep] - hydrostatic_pressure(height - z[keep], rho_g)) / (rho_g * height)
    return float(np.sqrt(np.mean(dev**2))), float(np.max(np.abs(dev)))


def float_list(values, count: int) -> list:
    """`values` as `count` floats (None -> NaN); all NaN unless `values` is a list of `count`."""
    if not isinstance(values, (list, tuple)) or len(values) != count:
        return [float("nan")] * count
    return [float("nan") if v is None else float(v) for v in values]


def number_at(mapping, *keys):
    """`mapping[keys[0]][keys[1]]...`, NaN where a key is missing or None."""
    for key in keys:
        if not isinstance(mapping, dict) or mapping.get(key) is None:
            return float("nan")
        mapping = mapping[key]
    return mapping


def level_count(case) -> int:
    """Marker levels of a silo run: one per layer when filled in layers, else `[output] marker_heights`/markers."""
    if case.silo.filling == "layers":
        return case.silo.fill_layers
    return len(case.output.marker_heights) if case.output.marker_heights else case.output.markers


def headline(study: Study, value: float, case, summary: dict | None, outdir: Path, status: str) -> dict:
    """One row of the study's table from a run's summary and files (rank 0)."""
    import numpy as np

    summary = summary or {}
    row = {study.column: value}
    if study.name == "silo-outlet":
        row = {"outlet_radius_mm": 1000 * value / 2, **row}
    confinement = summary.get("confinement") or {}
    if study.stage == "mill":
        from dolfinx_pfem.scenes.mill.report import study_row

        row.update(study_row(summary))
    elif study.stage == "discharge":
        levels = level_count(case)
        low, high = (summary.get("beverloo_band_m3_s") or [float("nan")] * 2)[:2]
        fractions = float_list(summary.get("stagnant_fraction"), levels)
        finite = [f for f in fractions if math.isfinite(f)]
        row.update({"volume_flow_rate_m3_s": number_at(summary, "volume_flow_rate_m3_s"),
                    "mass_flow_rate_kg_s": number_at(summary, "mass_flow_rate_kg_s"),
                    "beverloo_low_m3_s": low, "beverloo_high_m3_s": high,
                    "max_velocity_m_s": number_at(summary, "max_velocity_m_s"),
                    "discharged_volume_m3": number_at(summary, "discharged_volume_m3")})
        row.update({f"stagnant_fraction_L{k + 1}": f for k, f in enumerate(fractions)})
        row["mean_stagnant_fraction"] = float(np.mean(finite)) if len(finite) == levels and levels else float("nan")
        row["bottom_wall_pressure_rise_rel"] = number_at(summary, "bottom_wall_pressure_rise_rel")
        row["lateral_pressure_ratio"] = number_at(confinement, "lateral_pressure_ratio")
        design = summary.get("wall_pressure_design") or {}
        row.update({key: number_at(design, key) for key in ("fitted_lateral_ratio", "rms_dev_rel_en",
                                                              "rms_dev_rel_fitted", "max_over_saturation",
                                                              "discharge_over_filling_max")})
    else:
        rho_g = case.material.density * case.gravity
        height = number_at(confinement, "settled_height_m")
        try:
            z, wall, _ = last_wall_profile(outdir)
        except (OSError, KeyError, ValueError, IndexError):
            z = wall = np.empty(0)
        row["lateral_pressure_ratio"] = number_at(confinement, "lateral_pressure_ratio")
        row["settled_height_m"] = height
        row["wall_pressure_bottom_pa"] = number_at(confinement, "wall_pressure_bottom_pa")
        row["max_wall_pressure_pa"] = float(np.nanmax(wall)) if wall.size else float("nan")
        if study.name == "silo-hydrostatic":
            rms, worst = hydrostatic_deviation(z, wall, rho_g, height) if wall.size else (float("nan"),) * 2
            row["hydrostatic_floor_pressure_pa"] = rho_g * height
            row["hydrostatic_rms_dev_rel"] = rms
            row["hydrostatic_max_dev_rel"] = worst
        row["janssen_rms_dev_rel"] = number_at(confinement, "wall_pressure_rms_dev_rel")
        row["bottom_force_over_weight"] = number_at(confinement, "bottom_force_over_weight")
        row["wall_force_over_weight"] = number_at(confinement, "wall_force_over_weight")
    row["wall_time_s"] = number_at(summary, "wall_time_s")
    row["steps"] = summary.get("steps", "")
    row["nodes"] = summary.get("nodes", "")
    row["status"] = status
    return row


def write_table(path: Path, rows: list[dict]) -> None:
    columns = []
    for row in rows:
        columns += [c for c in row if c not in columns]
    with open(path, "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(columns)
        for row in rows:
            writer.writerow([f"{v:.6g}" if isinstance(v, float) else v for v in (row.get(c, "") for c in columns)])


# --------------------------------------------------------------------------------------
# Running
# --------------------------------------------------------------------------------------
def run_study(name: str, base: str | None = None, outdir: Path | None = None, overrides: Sequence[str] = (),
              values: Sequence[float] | None = None, echo: bool = True, reuse: bool = False) -> dict:
    """Run a study (collective); returns {"table", "figures", "rows", "failed", "outdir"} (rows on rank 0).

    `reuse`: a run whose directory already holds a summary.json written for the same resolved case.toml is read,
    not run again (an interrupted or extended study); one that also holds a checkpoint (stopped by a signal, or
    killed) is continued from it.

    Raises ConfigError before anything is written for bad input, SimulationError at the end when a run failed
    numerically (after the table and the figures of the others are written).
    """
    study, runs = plan(name, base, overrides, values)
    outdir = study_directory(study, outdir)

    from mpi4py import MPI  # lazily: listing the studies must not need MPI or DOLFINx

    from dolfinx_pfem import scenes

    comm = MPI.COMM_WORLD
    created, done, stopped = prepare_study(comm, runs, outdir, reuse)
    rows, failed, results = [], [], []
    for number, (label, value, case) in enumerate(runs, start=1):
        rundir = outdir / label
        if comm.rank == 0 and echo:
            echo_start(study, number, len(runs), value, rundir)
        summary, status = done.get(label), "ok"
        try:
            if label in stopped:
                summary = scenes.resume(case, rundir)
            elif summary is None:
                summary = scenes.run(case, rundir)
            elif comm.rank == 0 and echo:
                print(f"  {label}: reused {rundir}/summary.json", flush=True)
        except SimulationError as exc:
            status = f"failed: {exc}"
            failed.append(f"{label}: {exc}")
        except ConfigError:
            if comm.rank == 0 and created:
                shutil.rmtree(outdir, ignore_errors=True)
            raise
        gc.collect()  # PETSc/DOLFINx destructors are collective: run them on all ranks together
        comm.Barrier()
        if comm.rank == 0:
            rows.append(study_row(study, value, case, summary, rundir, status))
            results.append((label, value, case, summary, rundir))
            if echo:
                echo_row(label, rows[-1])
            write_table(outdir / f"{study.name}.csv", rows)   # after every run: a long study keeps its rows
    return finish_study(comm, study, base, overrides, rows, results, outdir, failed, len(runs))


def study_directory(study: Study, outdir: Path | None, option: str = "--out") -> Path:
    """The study's directory: `outdir`, by default ``results/study-<name>``; ConfigError naming `option` when it
    is a file."""
    outdir = Path(outdir) if outdir is not None else Path("results") / f"study-{study.name}"
    if outdir.exists() and not outdir.is_dir():
        raise ConfigError(f"{option} {str(outdir)!r}: exists and is not a directory")
    return outdir


def prepare_study(comm, runs, outdir: Path, reuse: bool, option: str = "--out"):
    """Collective: every case validated by its scene, then each run's directory with its resolved case.toml
    (`_prepare_run_directories`; ConfigError naming `option` on every rank when it cannot be written). Returns
    (whether rank 0 created `outdir`, {label: summary} of the runs `reuse` reads, the labels `reuse` resumes)."""
    from dolfinx_pfem import scenes

    for _, _, case in runs:
        scenes.validate(case)
    created, error, done, stopped = (_prepare_run_directories(runs, outdir, reuse, option) if comm.rank == 0
                                     else (False, None, {}, set()))
    error, done, stopped = comm.bcast((error, done, stopped), root=0)
    if error is not None:
        raise ConfigError(error)
    comm.Barrier()
    return created, done, stopped


def study_row(study: Study, value: float, case, summary: dict | None, rundir: Path, status: str) -> dict:
    """The run's row of the study's table (rank 0): `headline`, with the status "ok: <why>" when an ok run stopped
    before its end; a headline that fails leaves the value and the status with the error."""
    if status == "ok" and summary is not None and summary.get("stopped_because"):
        status = f"ok: {summary['stopped_because']}"
    try:
        return headline(study, value, case, summary, rundir, status)
    except Exception as exc:  # noqa: BLE001 - rank 0 alone must not die while the others go on
        return {study.column: value, "status": f"{status}; headline failed: {exc!r}"}


def echo_start(study: Study, number: int, count: int, value: float, rundir: Path) -> None:
    print(f"study {study.name} [{number}/{count}]: {study.key} = {value:g} -> {rundir}/", flush=True)


def echo_row(label: str, row: dict) -> None:
    print(f"  {label}: " + ", ".join(f"{k} = {row[k]:.4g}" for k in _ECHO if isinstance(row.get(k), float))
          + f" ({row['status']})", flush=True)


def finish_study(comm, study: Study, base, overrides, rows, results, outdir: Path, failed: list[str], count: int,
                 what: str = "failed") -> dict:
    """Collective: the study's record and figures (`_write_record_and_figures`); returns the result of
    `run_study`, or raises SimulationError naming the `failed` runs (`what` they did) after writing them."""
    figures = _write_record_and_figures(comm, study, base, overrides, rows, results, outdir)
    result = {"outdir": outdir, "table": outdir / f"{study.name}.csv", "figures": figures, "rows": rows,
              "failed": comm.bcast(failed, root=0)}
    if result["failed"]:
        raise SimulationError(f"study {study.name}: {len(result['failed'])} of {count} runs {what} "
                              f"(the table {result['table']} has their status): " + "; ".join(result["failed"]))
    return result


def _prepare_run_directories(runs, outdir: Path, reuse: bool, option: str):
    """Rank 0: each run's directory with its resolved case.toml; returns (whether `outdir` was created here,
    a ConfigError message naming `option` or None, {label: summary} of the runs `reuse` reads instead of
    running, the labels of the runs `reuse` resumes from their checkpoint)."""
    created, error, done, stopped = not outdir.exists(), None, {}, set()
    try:
        for label, _, case in runs:
            rundir = outdir / label
            text = case_to_toml(case)
            same = reuse and (rundir / "case.toml").is_file() and \
                (rundir / "case.toml").read_text(encoding="utf-8") == text
            if same and (rundir / CHECKPOINT).is_file():
                stopped.add(label)
                continue
            if same and (rundir / "summary.json").is_file():
                done[label] = json.loads((rundir / "summary.json").read_text(encoding="utf-8"))
                continue
            rundir.mkdir(parents=True, exist_ok=True)
            (rundir / "case.toml").write_text(text, encoding="utf-8")
    except OSError as exc:
        if created:
            shutil.rmtree(outdir, ignore_errors=True)
        error = f"{option} {str(outdir)!r}: cannot write ({exc.strerror or exc})"
    return created, error, done, stopped


def _write_record_and_figures(comm, study: Study, base, overrides, rows, results, outdir: Path) -> list[str]:
    """Collective: rank 0 writes `<name>.json` and the figures; every rank gets the figure names, or the error
    the figures raised on rank 0 (re-raised there, a RuntimeError elsewhere)."""
    figures, error = [], None
    if comm.rank == 0:
        (outdir / f"{study.name}.json").write_text(json.dumps(
            {"study": study.name, "varied": study.key, "base": base or study.base, "overrides": list(overrides),
             "rows": [{k: _json_value(v) for k, v in row.items()} for row in rows]}, indent=2) + "\n",
            encoding="utf-8")
        try:
            from dolfinx_pfem.study_figures import study_figures  # Matplotlib: only once the runs are done

            figures = study_figures(study, outdir, results)
        except Exception as exc:  # noqa: BLE001 - re-raised below, after the other ranks have heard of it
            error = exc
    figures, failure = comm.bcast((figures, None if error is None else repr(error)), root=0)
    if error is not None:
        raise error
    if failure is not None:
        raise RuntimeError(f"study {study.name}: the figures failed on rank 0: {failure}")
    return figures


def _json_value(value):
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


_ECHO = ("mean_power_w", "energy_vs_tractions_rel", "volume_flow_rate_m3_s", "mean_stagnant_fraction", "lateral_pressure_ratio", "max_wall_pressure_pa",
         "hydrostatic_rms_dev_rel", "janssen_rms_dev_rel", "wall_time_s")
