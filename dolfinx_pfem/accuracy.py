"""``dolfinx-pfem study accuracy-silo | accuracy-mill | accuracy-column``: each headline's error against its cost,
over the fidelity knobs of a scene.

Around a base case (the scene's built-in case, or ``--case``) the study runs one variant per knob value
(:func:`variants`): the mesh (size and fine_size × 2, √2, 1, 1/√2), the Δt control (`[time] max_dt` × 2, ½, ¼ and
the other `travel_limit`), the scheme (implicit Newton), the remesh interval (`[mesh] remesh_every` 2 and 10)
and the law (the μ(I) twin of the base case, ``<base>-mu-i``). The ×1 mesh is the base case itself. Each run is
a process of its own (`run_processes`: wall and CPU seconds, peak memory).

The reference of a headline is the Richardson value of the three finest meshes (`grid_convergence`), with the
finest mesh's error bar as its uncertainty: an error below it is not resolved. Each run's error is
(value − reference)/|reference|. Output in DIR (default ``results/study-<name>``): ``<name>.csv`` (one row per
run: knob, settings, headlines and their errors, cost), ``<name>.json`` (with the references) and
``<name>_<headline>.png``, the error against CPU seconds on log-log axes with the Pareto front (no run both
cheaper and more accurate) and the base case marked (`accuracy_figures`).
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

from dolfinx_pfem.error_bar import FORMAL_ORDER, HEADLINES
from dolfinx_pfem.errors import ConfigError
from dolfinx_pfem.grid_convergence import grid_convergence
from dolfinx_pfem.run_processes import Job, execute, read_run, sweep_directory

QUIET = ("output.fields=false", "output.figures=false")
MESH_FACTORS = (2.0, math.sqrt(2.0), 1.0, 1.0 / math.sqrt(2.0))
MAX_DT_FACTORS = (2.0, 0.5, 0.25)
REMESH_EVERY = (2, 10)
TIME_LIMIT_S = 900.0


@dataclass(frozen=True)
class AccuracyStudy:
    """One accuracy study: its scene, base case and the settings every one of its runs gets."""

    name: str
    scene: str
    base: str
    settings: tuple
    description: str


ACCURACY_STUDIES = {s.name: s for s in (
    AccuracyStudy("accuracy-silo", "silo", "silo-quick", (),
                  "the quick silo: flow rate, stagnant fraction, peak wall pressure against CPU seconds"),
    AccuracyStudy("accuracy-column", "column", "column", (),
                  "the lab column collapse: runout and final height against CPU seconds"),
    AccuracyStudy("accuracy-mill", "mill", "mill", ("mesh.size=0.006", "mesh.fine_size=0.006",
                                                    "mill.revolutions=1.0"),
                  "the lab mill at 35 %, 6 mm cells, one revolution: mean power and torque period against CPU "
                  "seconds"),
)}


@dataclass(frozen=True)
class Variant:
    """One run of the study: its label, the knob it turns, its base case and its overrides."""

    label: str
    knob: str
    base: str
    overrides: tuple
    mesh_factor: float = 1.0


def variants(study: AccuracyStudy, base: str | None = None, extra: Sequence[str] = ()) -> list[Variant]:
    """The study's runs around `base` (default the study's), every case loaded and checked (ConfigError)."""
    from dolfinx_pfem.config import builtin_cases, load_case

    base = base or study.base
    common = (*study.settings, *QUIET, *extra)
    case = load_case(base, common)
    if case.scene != study.scene:
        raise ConfigError(f"--case {base!r}: a {case.scene} case, study {study.name} needs a {study.scene} case")
    size, fine, max_dt = case.mesh.size, case.mesh.fine_size, case.time.max_dt
    out = [Variant(f"mesh-x{f:.2f}", "mesh", base, (*common, f"mesh.size={size * f!r}",
                                                      f"mesh.fine_size={fine * f!r}"), f)
           for f in MESH_FACTORS]
    out += [Variant(f"max-dt-x{f:g}", "time step", base, (*common, f"time.max_dt={max_dt * f!r}",
                                                           f"time.dt={min(case.time.dt, max_dt * f)!r}"))
            for f in MAX_DT_FACTORS]
    other = "speed" if case.time.travel_limit == "deformation" else "deformation"
    out.append(Variant(f"travel-{other}", "time step", base, (*common, f'time.travel_limit="{other}"')))
    if case.solver.scheme == "implex":
        out.append(Variant("implicit", "scheme", base, (*common, 'solver.scheme="implicit"')))
    out += [Variant(f"remesh-every-{n}", "remesh", base, (*common, f"mesh.remesh_every={n}"))
            for n in REMESH_EVERY if n != case.mesh.remesh_every]
    twin = f"{base}-mu-i"
    if case.material.law == "drucker_prager" and twin in builtin_cases():
        out.append(Variant("law-mu-i", "law", twin, common))
    from dolfinx_pfem import scenes

    for variant in out:
        try:
            scenes.validate(load_case(variant.base, variant.overrides))
        except ConfigError as exc:
            raise ConfigError(f"study {study.name}, run {variant.label}: {exc}") from None
    return out


def references(study: AccuracyStudy, variants_: list[Variant], summaries: dict[str, dict | None]) -> dict:
    """{headline: reference} from the three finest meshes: Richardson value, uncertainty and how it was found."""
    meshes = sorted((v for v in variants_ if v.knob == "mesh"), key=lambda v: v.mesh_factor)[:3]
    out = {}
    for headline in HEADLINES[study.scene]:
        values = [headline.read(summaries.get(v.label) or {}) for v in meshes]
        if len(values) < 3 or any(value is None or not math.isfinite(value) for value in values):
            out[headline.name] = {"value": None, "reason": "a finest-mesh run lacks it"}
            continue
        bar = grid_convergence(tuple(v.mesh_factor for v in meshes), tuple(values), FORMAL_ORDER)
        out[headline.name] = {"value": bar.extrapolated, "uncertainty": bar.error_bar,
                              "uncertainty_rel": bar.error_bar / abs(bar.extrapolated) if bar.extrapolated else None,
                              "convergence": bar.convergence, "observed_order": bar.observed_order,
                              "from_runs": [v.label for v in meshes], "values": values}
    return out


def rows_of(study: AccuracyStudy, variants_: list[Variant], ended: dict, summaries: dict, refs: dict,
            built_in: str | None) -> list[dict]:
    """One row per run: its knob, status, headline values and relative errors, and cost. `built_in` names the
    built-in case the ×1 mesh run is (None when the study's settings or --set change it)."""
    rows = []
    for variant in variants_:
        (summary, error), run = summaries.get(variant.label, (None, "")), ended[variant.label]
        status = "ok" if run.returncode == 0 and summary else (
            "time limit" if run.returncode is None else
            f"failed: {(summary or {}).get('stopped_because') or error or f'exit status {run.returncode}'}")
        row = {"run": variant.label, "knob": variant.knob, "base": variant.base, "status": status,
               "cpu_s": run.cpu_s, "wall_s": run.wall_s, "peak_memory_mb": run.peak_memory_mb,
               "built_in": built_in if variant.label == "mesh-x1.00" else "",
               "settings": " ".join(variant.overrides)}
        for headline in HEADLINES[study.scene]:
            value = headline.read(summary or {}) if status == "ok" else None
            reference = refs[headline.name].get("value")
            row[headline.name] = value
            row[f"{headline.name}_error"] = (value - reference) / abs(reference) \
                if value is not None and reference not in (None, 0.0) else None
        rows.append(row)
    return rows


def run_accuracy(name: str, base: str | None = None, outdir: Path | None = None, extra: Sequence[str] = (),
                 jobs: int = 1, echo: bool = True) -> dict:
    """The whole study: every case checked, the runs, the references, the table and the charts."""
    from dolfinx_pfem.config import builtin_cases

    study = ACCURACY_STUDIES[name]
    planned = variants(study, base, extra)
    outdir = sweep_directory(Path(outdir) if outdir is not None else Path("results") / f"study-{name}",
                             [v.label for v in planned], f"study {name}", jobs, echo)
    ended = execute([Job(v.label, v.base, v.overrides) for v in planned], outdir, jobs, echo, TIME_LIMIT_S)
    summaries = {v.label: read_run(outdir / v.label) for v in planned}
    refs = references(study, planned, {label: summary for label, (summary, _) in summaries.items()})
    built_in = (base or study.base) if not study.settings and not extra and (base or study.base) in \
        builtin_cases() else None
    rows = rows_of(study, planned, ended, summaries, refs, built_in)
    with (outdir / f"{name}.csv").open("w", newline="", encoding="utf-8") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows({k: "" if v is None else v for k, v in row.items()} for row in rows)
    (outdir / f"{name}.json").write_text(json.dumps({"study": name, "base": base or study.base,
                                                      "references": refs, "runs": rows}, indent=2) + "\n",
                                         encoding="utf-8")
    from dolfinx_pfem.accuracy_figures import draw_charts

    figures = draw_charts(outdir, name, HEADLINES[study.scene], rows, refs)
    failed = [row["run"] for row in rows if row["status"] != "ok"]
    return {"outdir": outdir, "table": outdir / f"{name}.csv", "figures": figures, "rows": rows, "failed": failed}
